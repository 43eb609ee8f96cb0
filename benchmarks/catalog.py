"""Run catalogue speed: N indexed runs (default 10,000) on SQLite and, where the server binaries
are on the machine, on a PostgreSQL server this script starts in a temporary directory; for
each query of tests/test_catalog.py (QUERIES), the best of five wall times for the whole answer
and for its first page of 100, and whether PostgreSQL gave the same rows as SQLite.

Run: python benchmarks/catalog.py [N]. The target on SQLite: the headline query (sample, protocol
and a result with units, HEADLINE) answers whole in <= 0.1 s, and every query's first page of
100 rows does. A whole answer of thousands of runs costs its rows (about 0.05-0.1 ms a row here,
most of it decoding each run's sample, settings and results): those times are printed, not held
to the target. Exit 0 when the target was met, 1 when a query missed it or PostgreSQL's rows
differed, 2 when nothing was measured."""
import sys
import tempfile
import time
from pathlib import Path

TARGET = 0.1
REPEATS = 5
HEADLINE = "protocol = pull-off and sample.liquid = water and pull_off_force_mean > 250 uN"


def best_of(cat, where, limit=None):
    """(best wall time in s, rows) of ``REPEATS`` runs of the query: the machine is shared."""
    best, rows = float("inf"), None
    for _ in range(REPEATS):
        t = time.perf_counter()
        rows = cat.query(where, limit=limit)
        best = min(best, time.perf_counter() - t)
    return best, rows


def measure(cat, queries) -> dict:
    """{query: (whole s, rows, first page s)}."""
    out = {}
    for q in queries:
        whole, rows = best_of(cat, q)
        page, _ = best_of(cat, q, limit=100)
        out[q] = (whole, rows, page)
    return out


def report(label: str, timings: dict, reference: dict | None = None) -> tuple[int, int]:
    """Print one line per query; (queries measured, problems)."""
    problems = 0
    print(f"{label}:")
    for q, (whole, rows, page) in timings.items():
        flag = ""
        if reference is None and (page > TARGET or (q == HEADLINE and whole > TARGET)):
            flag, problems = f"  OVER {TARGET} s", problems + 1
        if reference is not None:
            same = [r["uid"] for r in rows] == [r["uid"] for r in reference[q][1]] and rows == reference[q][1]
            flag = "  same rows as SQLite" if same else "  ROWS DIFFER from SQLite"
            problems += 0 if same else 1
        print(f"  {whole * 1e3:7.1f} ms whole ({len(rows):5d} rows), {page * 1e3:6.1f} ms first 100"
              f"  {q}{flag}")
    return len(timings), problems


def add_timed(cat, records) -> float:
    t = time.perf_counter()
    cat.add_records(records)
    return time.perf_counter() - t


def main() -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_catalog import QUERIES, _new_database, postgres_server, synthetic_records

    from capillab.daq.catalog import Catalog, resolve_url

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    records = synthetic_records(n)
    queries = [HEADLINE, *QUERIES]
    measured = problems = 0
    with tempfile.TemporaryDirectory() as tmp:
        lite = Catalog(resolve_url(str(Path(tmp) / "bench.sqlite")))
        print(f"SQLite: {n} runs added in {add_timed(lite, records):.1f} s")
        ref = measure(lite, queries)
        lite.close()
        m, p = report(f"SQLite, {n} runs (target <= {TARGET} s: the first 100 rows, and the "
                      "first query's whole answer)", ref)
        measured, problems = measured + m, problems + p
        try:
            import psycopg  # noqa: F401
        except ImportError:
            print("PostgreSQL: not measured (psycopg is not installed)")
            return finish(measured, problems)
        import os

        with postgres_server() as server:
            if server is None:
                print("PostgreSQL: not measured (no initdb/pg_ctl on this machine)")
                return finish(measured, problems)
            url, pgpass = server
            os.environ["PGPASSFILE"] = str(pgpass)
            pg = Catalog(resolve_url(_new_database(url, "bench")))
            print(f"PostgreSQL: {n} runs added in {add_timed(pg, records):.1f} s")
            got = measure(pg, queries)
            pg.close()
        m, p = report(f"PostgreSQL, {n} runs", got, reference=ref)
        measured, problems = measured + m, problems + p
    return finish(measured, problems)


def finish(measured: int, problems: int) -> int:
    if measured == 0:
        print("nothing measured")
        return 2
    print(f"{measured} query timings, {problems} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
