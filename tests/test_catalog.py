"""The run catalogue (issue 28): run files indexed incrementally into SQLite beside the runs or
a PostgreSQL server (one the test starts itself, in a temporary directory, as an unprivileged
user); queries by protocol, status, time, sample keys, settings and results with units; the
same rows on both (benchmarks/catalog.py times 10,000 runs on each); a moved or copied file is
found again by its uid; a password is never printed."""
import contextlib
import json
import os
import pwd
import shutil
import socket
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

import h5py
import pytest
from test_nexus_files import make_run

from capillab.daq.catalog import Catalog, mask, resolve_url
from capillab.daq.cli import main
from capillab.daq.errors import ConfigError

QUERIES = [
    "protocol = pull-off",
    "protocol = pull-off and sample.liquid = water",
    "pull_off_force_mean > 250 uN",
    "result.pull_off_force_mean > 0.00025 and sample.volume < 0.1 uL",
    "status != completed",
    "sample.theta_gripper_deg >= 35",
    "settings.contact_force = 20 uN",
    "start_time >= 2026-01-01T00:00:00 and start_time < 2026-01-01T00:30:00",
    "operator = ana and duration < 100",
]


# --- a folder of runs ---------------------------------------------------------------------------
def _retouch(path, liquid="water", volume=0.05e-9, theta=30.0, force=None, status=None):
    """Vary a synthetic run's sample, results and status (the analysis itself is tested elsewhere)."""
    with h5py.File(path, "r+") as f:
        sample = json.loads(f.attrs["sample"])
        sample.update(liquid=liquid, volume=volume, theta_gripper_deg=theta)
        f.attrs["sample"] = json.dumps(sample)
        if status:
            f.attrs["status"] = status
        if force is not None:
            r = json.loads(f["results"].attrs["json"])
            r["pull_off_force_mean"] = force
            f["results"].attrs["json"] = json.dumps(r)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    a = make_run(d / "a.h5")
    _retouch(a, force=300e-6)
    b = make_run(d / "b.h5")
    _retouch(b, liquid="isopropanol", volume=0.2e-9, theta=40.0, force=200e-6)
    c = make_run(d / "c.h5")
    _retouch(c, force=260e-6, status="aborted")
    (d / "junk.h5").write_bytes(b"not hdf5")
    return d


def test_index_is_incremental_and_queries_use_units(runs, tmp_path, capsys):
    d = tmp_path / "runs"
    shutil.copytree(runs, d)
    assert main(["catalog", "index", str(d)]) == 0
    out = capsys.readouterr()
    assert "3 indexed, 0 unchanged" in out.out and "1 unreadable" in out.out
    assert "junk.h5" in out.err
    assert (d / "capillab-catalog.sqlite").exists()                 # beside the runs
    assert main(["catalog", "index", str(d)]) == 0
    assert "0 indexed, 3 unchanged" in capsys.readouterr().out
    cat = Catalog(resolve_url(str(d)))
    names = lambda answer: sorted(Path(p).name for p in answer.column("path"))  # noqa: E731
    assert names(cat.query("protocol = pull-off")) == ["a.h5", "b.h5", "c.h5"]
    assert names(cat.query("sample.liquid = water")) == ["a.h5", "c.h5"]
    assert names(cat.query("pull_off_force_mean > 250 uN")) == ["a.h5", "c.h5"]
    assert names(cat.query("pull_off_force_mean > 0.25 mN and status = completed")) == ["a.h5"]
    assert names(cat.query("sample.volume >= 0.1 uL")) == ["b.h5"]
    assert names(cat.query("sample.theta_gripper_deg > 35")) == ["b.h5"]
    assert names(cat.query("settings.contact_force = 20 uN")) == ["a.h5", "b.h5", "c.h5"]
    assert names(cat.query("sample.liquid != water")) == ["b.h5"]
    assert names(cat.query("start_time >= 2000-01-01 and start_time < 2100-01-01")) == ["a.h5", "b.h5", "c.h5"]
    assert len(cat.query("start_time < 2000-01-01")) == 0
    answer = cat.query("pull_off_force_mean > 250 uN and status = aborted")
    assert answer.columns == ("uid", "path", "protocol", "status", "start_time",
                              "result.pull_off_force_mean")
    assert answer.units == {"result.pull_off_force_mean": "N"}
    assert answer.column("result.pull_off_force_mean") == [pytest.approx(260e-6)]
    (row,) = cat.records("status = aborted")
    assert row["paths"] == [answer[0][1]] and row["uid"] == answer[0][0]
    assert row["units"]["results"]["pull_off_force_mean"] == "N"
    assert row["units"]["sample"]["volume"] == "m^3"
    assert row["analysis_versions"] == 1 and row["sample"]["liquid"] == "water"
    with pytest.raises(ConfigError, match="pull_off_force_mean"):
        cat.query("pull_off_force_mean > 3 m/s")                  # not a force
    with pytest.raises(ConfigError, match="cannot read"):
        cat.query("protocol pull-off")
    cat.close()
    # the CLI's outputs: a table with units, CSV with units in the header, JSON, paths
    where = "protocol = pull-off and sample.liquid = water and pull_off_force_mean > 250 uN"
    assert main(["catalog", "query", "--db", str(d), "--where", where]) == 0
    text = capsys.readouterr().out
    assert "a.h5" in text and "pull_off_force_mean 300 uN" in text and "b.h5" not in text
    assert main(["catalog", "query", "--db", str(d), "--protocol", "pull-off", "--status", "completed",
                 "--sample", "liquid=water", "--csv"]) == 0
    header = capsys.readouterr().out.splitlines()[0]
    assert "pull_off_force_mean (N)" in header
    assert main(["catalog", "query", "--db", str(d), "--where", "status = aborted", "--json"]) == 0
    (got,) = json.loads(capsys.readouterr().out)
    assert got["uid"] and got["paths"] == [str((d / "c.h5").resolve())]
    assert main(["catalog", "query", "--db", str(d), "--where", "sample.liquid = water", "--paths"]) == 0
    paths = capsys.readouterr().out.split()
    assert [Path(p).name for p in paths] == ["a.h5", "c.h5"]
    # straight into analyze
    assert main(["analyze", *paths, "--json"]) == 0
    assert [r["file"] for r in json.loads(capsys.readouterr().out)] == ["a.h5", "c.h5"]
    assert main(["catalog", "query", "--db", str(d), "--where", "protocol = harmonic"]) == 1
    capsys.readouterr()
    # a query process reads SQLite with the sqlite3 module: neither SQLAlchemy, pint nor
    # pydantic is imported ("250 uN" is converted by capillab.quantities itself)
    code = ("import sys; from capillab.daq.cli import main; "
            f"rc = main(['catalog', 'query', '--db', {str(d)!r}, '--where', {where!r}]); "
            "print(rc, sorted(m for m in ('sqlalchemy', 'pint', 'pydantic') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "pull_off_force_mean 300 uN" in out.stdout and out.stdout.splitlines()[-1] == "0 []"


def test_a_catalogue_of_the_first_layout_is_rebuilt(tmp_path):
    import sqlite3

    db = tmp_path / "old.sqlite"
    with sqlite3.connect(db) as cx:       # the first layout: runs keyed by uid, JSON in each row
        cx.execute("CREATE TABLE runs (uid VARCHAR(36) PRIMARY KEY, protocol VARCHAR(64), sample TEXT)")
        cx.execute("INSERT INTO runs VALUES ('x', 'pull-off', '{}')")
    cx.close()
    cat = Catalog(resolve_url(str(db)), read_only=True)     # another layout: not read as is
    assert cat.lite is None and len(cat.query("")) == 0
    cat.add_records(synthetic_records(3))
    cat.close()
    cat = Catalog(resolve_url(str(db)), read_only=True)
    assert cat.lite is not None and len(cat.query("protocol = pull-off")) == 1
    cat.close()


def test_a_moved_or_copied_file_is_found_by_its_uid(runs, tmp_path, capsys):
    d = tmp_path / "runs"
    shutil.copytree(runs, d)
    db = str(tmp_path / "cat.sqlite")
    assert main(["catalog", "index", str(d), "--db", db]) == 0
    uid = h5py.File(d / "a.h5", "r").attrs["uid"]
    shutil.copy(d / "a.h5", d / "a-copy.h5")
    (d / "old").mkdir()
    (d / "b.h5").rename(d / "old" / "b-moved.h5")
    assert main(["catalog", "index", str(d), "--db", db]) == 0
    assert "2 indexed, 2 unchanged, 1 gone" in capsys.readouterr().out
    assert main(["catalog", "find", uid, "--db", db]) == 0
    assert [Path(p).name for p in capsys.readouterr().out.split()] == ["a-copy.h5", "a.h5"]
    cat = Catalog(resolve_url(db))
    (b,) = cat.records("sample.liquid = isopropanol")
    assert [Path(p).name for p in b["paths"]] == ["b-moved.h5"]
    # the run's first path follows its files: the moved one, and the original before its copy
    assert [Path(p).name for p in cat.query("sample.liquid = isopropanol").column("path")] == ["b-moved.h5"]
    (a,) = cat.records(f"uid = {uid}")
    assert [Path(p).name for p in a["paths"]] == ["a-copy.h5", "a.h5"]
    assert Path(cat.query(f"uid = {uid}")[0][1]).name == "a-copy.h5"
    assert len(cat.query("")) == 3 and len(cat.records("")) == 3   # one row per run, not per file
    cat.close()
    assert main(["catalog", "find", str(uuid.uuid4()), "--db", db]) == 1
    capsys.readouterr()
    # two copies of one run met in one index call: one run, both paths (it failed on the
    # catalogue's unique uid)
    fresh = tmp_path / "copies"
    fresh.mkdir()
    shutil.copy(d / "a.h5", fresh / "x.h5")
    shutil.copy(d / "a.h5", fresh / "y.h5")
    assert main(["catalog", "index", str(fresh)]) == 0
    assert "2 indexed" in capsys.readouterr().out
    cat = Catalog(resolve_url(str(fresh)))
    (a,) = cat.records("")
    assert a["uid"] == uid and [Path(p).name for p in a["paths"]] == ["x.h5", "y.h5"]
    cat.close()


# --- many runs ------------------------------------------------------------------------------------
def synthetic_records(n: int) -> list[dict]:
    """``n`` catalogue records as record_of makes them (the files themselves are not needed)."""
    import random

    rng = random.Random(28)
    protocols = ["pull-off", "harmonic", "lateral-static", "afm-pull-off"]
    liquids = ["water", "isopropanol", "R47V500", "DC200"]
    out = []
    t0 = 1767225600.0         # 2026-01-01T00:00:00Z
    for i in range(n):
        uid = str(uuid.UUID(int=rng.getrandbits(128), version=4))
        proto = protocols[i % 4]
        start = t0 + 60.0 * i
        force = rng.uniform(50e-6, 400e-6)
        sample = {"liquid": liquids[(i // 4) % 4], "volume": rng.choice([0.05e-9, 0.1e-9, 0.2e-9]),
                  "theta_gripper_deg": float(rng.choice([20, 30, 40]))}
        settings = {"contact_force": 20e-6, "cycles": 3}
        results = {"pull_off_force_mean": force, "cycles": 3}
        import datetime as dt

        iso = dt.datetime.fromtimestamp(start, dt.UTC).isoformat()
        row = {"uid": uid, "protocol": proto, "status": "completed" if i % 10 else "aborted",
               "reason": "", "start_time": iso, "start_epoch": start, "end_time": iso,
               "end_epoch": start + 30, "duration": 30.0 + i % 50, "operator": "ana" if i % 3 else "bo",
               "format_version": "1.2", "capillab_version": "0.1.0", "git_commit": "",
               "simulated": True, "analysis_versions": 1, "sample": json.dumps(sample),
               "settings": json.dumps(settings), "results": json.dumps(results),
               "units": json.dumps({"sample": {"volume": "m^3", "theta_gripper_deg": "degree"},
                                    "settings": {"contact_force": "N"},
                                    "results": {"pull_off_force_mean": "N", "cycles": ""}}),
               "indexed_at": start}
        values = [{"uid": uid, "kind": "sample", "key": "liquid", "num": None, "text": sample["liquid"], "units": ""},
                  {"uid": uid, "kind": "sample", "key": "volume", "num": sample["volume"], "text": None,
                   "units": "m^3"},
                  {"uid": uid, "kind": "sample", "key": "theta_gripper_deg", "num": sample["theta_gripper_deg"],
                   "text": None, "units": "degree"},
                  {"uid": uid, "kind": "setting", "key": "contact_force", "num": 20e-6, "text": None, "units": "N"},
                  {"uid": uid, "kind": "setting", "key": "cycles", "num": 3.0, "text": None, "units": ""},
                  {"uid": uid, "kind": "result", "key": "pull_off_force_mean", "num": force, "text": None,
                   "units": "N"},
                  {"uid": uid, "kind": "result", "key": "cycles", "num": 3.0, "text": None, "units": ""}]
        out.append({"run": row, "values": values,
                    "file": {"path": f"/lab/runs/{i:05d}-{proto}.h5", "uid": uid, "size": 1000,
                             "mtime": start, "seen_at": start}})
    return out


#: enough runs for every query to find some; benchmarks/catalog.py times 10,000
MANY = 2000


@pytest.fixture(scope="module")
def many():
    return synthetic_records(MANY)


def test_queries_over_many_runs_give_the_right_rows(many, tmp_path):
    """Each query's rows are exactly the runs that satisfy it (checked against the records
    themselves), oldest first; how fast they come is benchmarks/catalog.py's business."""
    cat = Catalog(resolve_url(str(tmp_path / "big.sqlite")))
    cat.add_records(many)
    where = "protocol = pull-off and sample.liquid = water and pull_off_force_mean > 250 uN"
    rows = cat.query(where)
    want = [r["run"]["uid"] for r in many if r["run"]["protocol"] == "pull-off"
            and json.loads(r["run"]["sample"])["liquid"] == "water"
            and json.loads(r["run"]["results"])["pull_off_force_mean"] > 250e-6]
    assert 20 < len(want) and rows.column("uid") == want
    path_of = {r["run"]["uid"]: r["file"]["path"] for r in many}
    force_of = {r["run"]["uid"]: json.loads(r["run"]["results"])["pull_off_force_mean"] for r in many}
    assert [(r[0], r[1], r[-1]) for r in rows] == [(u, path_of[u], force_of[u]) for u in want]
    recs = cat.records(where)
    assert [r["uid"] for r in recs] == want and all(r["paths"] == [path_of[r["uid"]]] for r in recs)
    by_uid = {r["run"]["uid"]: r["run"] for r in many}
    for rec in recs:        # the texts stored once and the results decoded in bulk: as indexed
        run = by_uid[rec["uid"]]
        assert [rec[k] for k in ("sample", "settings", "results", "units")] == [
            json.loads(run[k]) for k in ("sample", "settings", "results", "units")]
        assert rec["protocol"] == run["protocol"] and rec["simulated"] is True
    reader = Catalog(cat.url, read_only=True)          # sqlite3 alone, read-only
    assert reader.lite is not None
    for q in QUERIES:
        page = cat.query(q, limit=100)
        assert 0 < len(page) <= 100, q
        assert page == cat.query(q)[:100] == reader.query(q)[:100], q
        assert cat.records(q, limit=100) == cat.records(q)[:100], q
    assert reader.records(where) == recs and reader.paths_of(want[0]) == [path_of[want[0]]]
    import sqlite3

    with pytest.raises(sqlite3.OperationalError, match="readonly"):
        reader.lite.execute("DELETE FROM runs")
    reader.close()
    cat.close()


# --- PostgreSQL ----------------------------------------------------------------------------------
def _pg_bin() -> Path | None:
    found = shutil.which("initdb")
    if found:
        return Path(found).parent
    for d in sorted(Path("/usr/lib/postgresql").glob("*/bin"), reverse=True):
        if (d / "initdb").exists() and (d / "pg_ctl").exists():
            return d
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pg_user() -> str | None:
    """Who runs the server: ourselves unless root (PostgreSQL refuses root), then ``postgres``
    or a system user made for it."""
    if os.geteuid() != 0:
        return None
    for name in ("postgres", "capillab-pg"):
        try:
            pwd.getpwnam(name)
            return name
        except KeyError:
            continue
    subprocess.run(["useradd", "--system", "--no-create-home", "--shell", "/usr/sbin/nologin",
                    "capillab-pg"], check=True, capture_output=True)
    return "capillab-pg"


PG_PASSWORD = "s3cret-" + uuid.uuid4().hex[:8]


@contextlib.contextmanager
def postgres_server():
    """(url without password, pgpass file) of a PostgreSQL server started in a temporary
    directory for as long as the block runs (benchmarks/catalog.py uses it too); None when the
    server binaries are not on this machine."""
    bindir = _pg_bin()
    if bindir is None:
        yield None
        return
    # not under pytest's folder: it is 0700 root's, and the server's user must reach its own
    base = Path(tempfile.mkdtemp(prefix="capillab-pg-"))
    data, sock = base / "data", base / "sock"
    sock.mkdir()
    pwfile = base / "pw"
    pwfile.write_text(PG_PASSWORD + "\n")
    user = _pg_user()
    prefix = ["runuser", "-u", user, "--"] if user else []
    if user:
        shutil.chown(base, user)
        shutil.chown(sock, user)
        shutil.chown(pwfile, user)
        os.chmod(base, 0o755)
    port = _free_port()
    subprocess.run(prefix + [str(bindir / "initdb"), "-D", str(data), "-U", "capillab",
                             "--auth=scram-sha-256", f"--pwfile={pwfile}", "-E", "UTF8"],
                   check=True, capture_output=True, cwd=base)
    subprocess.run(prefix + [str(bindir / "pg_ctl"), "-D", str(data), "-w", "-t", "60", "-l",
                             str(base / "log"), "-o", f"-h 127.0.0.1 -p {port} -k {sock} -F",
                             "start"], check=True, capture_output=True, cwd=base)
    pgpass = base / "pgpass"
    pgpass.write_text(f"127.0.0.1:{port}:*:capillab:{PG_PASSWORD}\n")
    os.chmod(pgpass, 0o600)
    try:
        yield f"postgresql://capillab@127.0.0.1:{port}/postgres", pgpass
    finally:
        subprocess.run(prefix + [str(bindir / "pg_ctl"), "-D", str(data), "-m", "fast", "-w", "stop"],
                       capture_output=True, cwd=base)
        shutil.rmtree(base, ignore_errors=True)


@pytest.fixture(scope="module")
def postgres():
    """(url without password, pgpass file) of a PostgreSQL server started for these tests."""
    pytest.importorskip("psycopg", reason="psycopg is not installed (pip install 'psycopg[binary]')")
    with postgres_server() as server:
        if server is None:
            pytest.skip("PostgreSQL server binaries (initdb, pg_ctl) not found")
        yield server


def _new_database(url: str, name: str) -> str:
    """A fresh database on the test server: its URL."""
    from sqlalchemy import create_engine, text

    engine = create_engine(resolve_url(url), isolation_level="AUTOCOMMIT")
    with engine.connect() as cx:
        cx.execute(text(f"DROP DATABASE IF EXISTS {name}"))
        cx.execute(text(f"CREATE DATABASE {name}"))
    engine.dispose()
    return url.rsplit("/", 1)[0] + f"/{name}"


def test_postgres_gives_the_same_rows_as_sqlite(postgres, many, tmp_path, monkeypatch):
    url, pgpass = postgres
    monkeypatch.setenv("PGPASSFILE", str(pgpass))
    url = _new_database(url, "same_rows")
    lite = Catalog(resolve_url(str(tmp_path / "same.sqlite")))
    pg = Catalog(resolve_url(url))
    for cat in (lite, pg):
        cat.add_records(many)
    for q in QUERIES:
        a, b = lite.query(q), pg.query(q)
        assert a.column("uid") == b.column("uid"), q
        assert a == b, q
        assert lite.records(q) == pg.records(q), q
        assert lite.query(q, limit=100) == pg.query(q, limit=100), q
    from capillab.daq.catalog import _insert_new

    for cat in (lite, pg):       # a text another bench added meanwhile is skipped, not an error
        with cat.engine.begin() as cx:
            n = cx.exec_driver_sql("SELECT count(*) FROM run_texts").scalar()
            cx.execute(_insert_new(cat.dialect, cat.texts), [{"digest": "d" * 64, "text": "{}"}] * 2)
            assert cx.exec_driver_sql("SELECT count(*) FROM run_texts").scalar() == n + 1
    lite.close()
    pg.close()


def test_postgres_catalogue_from_the_cli_never_prints_the_password(postgres, runs, tmp_path,
                                                                   monkeypatch, capsys):
    url, pgpass = postgres
    monkeypatch.setenv("PGPASSFILE", str(pgpass))
    url = _new_database(url, "from_cli")
    d = tmp_path / "runs"
    shutil.copytree(runs, d)
    monkeypatch.setenv("CAPILLAB_CATALOG", url)
    assert main(["catalog", "index", str(d)]) == 0
    out = capsys.readouterr()
    assert "3 indexed" in out.out and url.split("//")[1] in out.out.replace("postgresql+psycopg", "")
    assert main(["catalog", "query", "--where", "sample.liquid = water", "--paths"]) == 0
    assert [Path(p).name for p in capsys.readouterr().out.split()] == ["a.h5", "c.h5"]
    # a password in the URL works too, and is masked wherever the URL is shown
    with_pw = url.replace("capillab@", f"capillab:{PG_PASSWORD}@")
    monkeypatch.setenv("PGPASSFILE", str(tmp_path / "none"))
    assert main(["catalog", "index", str(d), "--db", with_pw]) == 0
    out = capsys.readouterr()
    assert PG_PASSWORD not in out.out + out.err and "***" in out.out
    # a wrong password: one line, exit 2, no password in it
    bad = url.replace("capillab@", "capillab:wrong-pw-123@")
    assert main(["catalog", "query", "--db", bad]) == 2
    err = capsys.readouterr().err
    assert "cannot open" in err and "wrong-pw-123" not in err and PG_PASSWORD not in err
    assert len(err.strip().splitlines()) == 1
    assert mask(with_pw).count("***") == 1 and PG_PASSWORD not in mask(with_pw)


@pytest.mark.parametrize("text", ["/lab/runs/a.h5 pull-off", "a\\b", "a\x1b[31mred", "é x",
                                  "tab\there", "a\u202eb", "line\nforged"])
def test_table_lines_are_shown_as_printable_shows_them(text):
    from capillab.daq.catalog_cli import _safe
    from capillab.daq.runfile_cli import printable

    assert _safe(text) == printable(text)


def test_nested_results_are_indexed_and_queried_by_their_dotted_key(tmp_path, capsys):
    """granular-evaporation keeps its drying curve under ``evaporation``: the catalogue indexes
    evaporation.rate (with its units, a nested result's keyed by its own name) and a query
    names it bare or as result.evaporation.rate; a misspelt table is refused, not taken for a
    result nobody has."""
    d = tmp_path / "runs"
    d.mkdir()
    for name, rate in (("slow.h5", 1.2e-8), ("fast.h5", 1.9e-8)):
        p = make_run(d / name)
        with h5py.File(p, "r+") as f:
            r = json.loads(f["results"].attrs["json"])
            r["evaporation"] = {"rate": rate, "rate_std": 2e-10, "model": "constant rate only"}
            r["units"] = dict(r.get("units") or {}) | {"rate": "kg/s"}
            f["results"].attrs["json"] = json.dumps(r)
    assert main(["catalog", "index", str(d)]) == 0
    cat = Catalog(resolve_url(str(d)))
    names = lambda answer: sorted(Path(p).name for p in answer.column("path"))  # noqa: E731
    assert names(cat.query("evaporation.rate > 15 ug/s")) == ["fast.h5"]
    assert names(cat.query("result.evaporation.rate < 15 ug/s")) == ["slow.h5"]
    assert names(cat.query("evaporation.model = constant rate only")) == ["fast.h5", "slow.h5"]
    assert "evaporation.rate_std" in cat.result_keys()
    with pytest.raises(ConfigError, match="did you mean sample.liquid"):
        cat.query("sampel.liquid = water")
    cat.close()
    capsys.readouterr()
    assert main(["catalog", "query", "--db", str(d), "--where", "evaporation.rate > 15 ug/s"]) == 0
    assert "evaporation.rate 19 ug/s" in capsys.readouterr().out


def test_a_query_names_what_no_run_has_and_leaves_no_catalogue_behind(runs, tmp_path, capsys):
    """A misspelt result or run column is named with its near matches (it answered '0 runs');
    a query where there is no catalogue says so and makes none."""
    d = tmp_path / "runs"
    shutil.copytree(runs, d)
    assert main(["catalog", "index", str(d)]) == 0
    capsys.readouterr()
    assert main(["catalog", "query", "--db", str(d), "--where", "protocl = pull-off"]) == 2
    assert "protocl: no run in the catalogue has this result (did you mean protocol" in capsys.readouterr().err
    assert main(["catalog", "query", "--db", str(d), "--where", "pull_off_force > 250 uN"]) == 2
    assert "pull_off_force_mean" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["catalog", "query", "--db", str(empty), "--where", "status = completed"]) == 2
    assert "no catalogue there" in capsys.readouterr().err
    assert not list(empty.iterdir())
