"""The run catalogue: run files indexed into a database (SQLAlchemy 2 Core) so a lab can ask
which runs used water, which pull-off forces exceeded 250 uN, or where a run's file went.

SQLite beside the runs by default (``DIR/capillab-catalog.sqlite``); PostgreSQL by URL
(``postgresql://user@host:5432/db``) for a catalogue shared by several benches and analysts.
A password never travels in text capillab prints: it comes from ``PGPASSWORD`` or a pgpass file
(libpq's own lookup, done by psycopg), and every URL shown has its password masked (a URL that
carries one still works, masked the same way).

Tables (created on first use):

- ``runs``: one row per run (an integer id and its uid): protocol, status, reason, start/end
  time (ISO text and seconds since the epoch), duration, operator, format and capillab
  versions, git commit, simulated, the number of analysis versions, the numeric results (JSON),
  the ids of its sample, settings and units texts, and its first path;
- ``run_texts``: each distinct sample, settings or units text (JSON, with their units) once,
  found by its SHA-256: thousands of runs share a handful;
- ``run_files``: one row per path (a copied file is a second path of the same uid; a moved one
  is found again by its uid when its new folder is indexed), with size and mtime, so indexing is
  incremental: an unchanged file is not opened again;
- ``run_values``: one row per sample value, setting and scalar result (run id, kind, key,
  number or text, units), with covering indexes, for the queries.

A query (:meth:`Catalog.query`) fetches only the columns its answer shows, as the database
driver's own tuples (:class:`Answer`); whole records, JSON decoded, come from
:meth:`Catalog.records`.

Queries (``where``): clauses joined by ``and``, each ``FIELD OP VALUE`` with OP one of
``= != < <= > >=``; FIELD is a run column (``protocol``, ``status``, ``operator``, ``uid``,
``start_time``, ``end_time``, ``duration``, ``analysis_versions``, ``format_version``,
``git_commit``), ``sample.KEY``, ``settings.KEY`` or ``result.KEY`` (a bare KEY is a result). A
VALUE may carry units (``250 uN``): it is converted to the units the catalogue holds for that
key. Times are ISO 8601 (``2026-12-01``, UTC when no offset is given).
"""
from __future__ import annotations

import datetime as _dt
import difflib
import json
import math
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError

DEFAULT_NAME = "capillab-catalog.sqlite"
ENV_URL = "CAPILLAB_CATALOG"
RUN_COLUMNS = ("uid", "protocol", "status", "reason", "start_time", "end_time", "duration",
               "operator", "format_version", "capillab_version", "git_commit", "simulated",
               "analysis_versions")
TIME_COLUMNS = {"start_time": "start_epoch", "end_time": "end_epoch"}
NUMERIC_COLUMNS = ("duration", "analysis_versions")
OPS = ("<=", ">=", "!=", "=", "<", ">")
_CLAUSE = re.compile(r"^\s*(?P<field>[A-Za-z_][\w.]*)\s*(?P<op><=|>=|!=|==|=|<|>)\s*(?P<value>.+?)\s*$")


# --- URLs and secrets --------------------------------------------------------------------------
def mask(url) -> str:
    """The URL as text with any password replaced by ``***``."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(str(url)).render_as_string(hide_password=True)
    except Exception:   # not a URL: hide anything between ':' and '@' after the scheme
        return re.sub(r"(//[^:/@]*:)[^@]*@", r"\1***@", str(url))


def _scrub(text: str, url) -> str:
    """An error message with the URL's password (if any) removed."""
    from sqlalchemy.engine import make_url

    try:
        pw = make_url(str(url)).password
    except Exception:
        pw = None
    text = str(text)
    if pw:
        text = text.replace(str(pw), "***")
    return re.sub(r"(password\s*=\s*)\S+", r"\1***", text, flags=re.I)


def resolve_url(db: str | None, folder: str | Path | None = None) -> str:
    """The database URL: ``db`` (a URL or a file path), else $CAPILLAB_CATALOG, else the SQLite
    file beside the runs (``folder``, default ``runs``)."""
    db = db or os.environ.get(ENV_URL) or str(Path(folder or "runs") / DEFAULT_NAME)
    if "://" not in db and Path(db).is_dir():
        db = str(Path(db) / DEFAULT_NAME)
    if "://" not in db:
        return f"sqlite:///{Path(db).resolve()}"
    if db.startswith("postgresql://") or db.startswith("postgres://"):
        db = "postgresql+psycopg://" + db.split("://", 1)[1]
    return db


# --- schema ------------------------------------------------------------------------------------
def _schema():
    from sqlalchemy import (
        Boolean,
        Column,
        Float,
        Index,
        Integer,
        MetaData,
        String,
        Table,
        Text,
    )

    md = MetaData()
    runs = Table(
        "runs", md,
        # an integer key: the values' and the answers' joins compare 8-byte integers, not
        # 36-character uids (half the time of a 10,000-run answer on SQLite)
        Column("id", Integer, primary_key=True, autoincrement=True),
        Column("uid", String(36), nullable=False, unique=True),
        Column("protocol", String(64), index=True), Column("status", String(16), index=True),
        Column("reason", Text), Column("start_time", String(40)),
        Column("start_epoch", Float, index=True), Column("end_time", String(40)),
        Column("end_epoch", Float), Column("duration", Float), Column("operator", String(128)),
        Column("format_version", String(8)), Column("capillab_version", String(32)),
        Column("git_commit", String(40)), Column("simulated", Boolean),
        Column("analysis_versions", Integer),
        # sample, settings and units texts repeat across runs: stored once in run_texts
        Column("sample_id", Integer), Column("settings_id", Integer), Column("units_id", Integer),
        Column("results", Text),
        # the run's first path (by byte order), kept with its files: a table answer reads it
        # from the run's own row instead of a lookup in run_files per run
        Column("path", String(1024)), Column("indexed_at", Float),
        # the answers' order, so that no query sorts its rows in a temporary tree
        Index("ix_runs_order", "start_epoch", "uid"))
    texts = Table(
        "run_texts", md,
        Column("id", Integer, primary_key=True, autoincrement=True),
        Column("digest", String(64), nullable=False, unique=True), Column("text", Text))
    files = Table(
        "run_files", md,
        Column("path", String(1024), primary_key=True),
        Column("uid", String(36), index=True, nullable=False),
        Column("size", Integer), Column("mtime", Float), Column("seen_at", Float))
    values = Table(
        "run_values", md,
        Column("run", Integer, nullable=False),
        Column("kind", String(8), nullable=False), Column("key", String(128), nullable=False),
        Column("num", Float), Column("text", String(256)), Column("units", String(64)),
        # covering indexes: a clause is one range scan that yields the run ids, and a result
        # shown beside a run is one probe of (run, kind, key)
        Index("ix_values_num", "kind", "key", "num", "run"),
        Index("ix_values_text", "kind", "key", "text", "run"),
        Index("ix_values_units", "kind", "key", "units"),
        Index("ix_values_run", "run", "kind", "key", "num", "text"))
    return md, runs, texts, files, values


#: columns an answer may show: the run columns, ``path`` (the first file) and ``result.KEY``
TABLE_COLUMNS = ("uid", "path", "protocol", "status", "start_time")


@dataclass(frozen=True)
class Answer:
    """The rows of a query: ``columns`` names, ``rows`` the driver's own tuples (no object per
    row or per value beyond them), ``units`` the catalogue's units of each ``result.KEY``
    column. Equal answers have the same columns, rows and units."""
    columns: tuple[str, ...]
    rows: list[tuple]
    units: dict[str, str]

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return Answer(self.columns, self.rows[i], self.units)
        return self.rows[i]

    def column(self, name: str) -> list:
        k = self.columns.index(name)
        return [row[k] for row in self.rows]


def _sqlite_pragmas(dbapi_cx, _record) -> None:
    """Per connection: the file mapped into memory and a 32 MiB page cache (a 10,000-run
    catalogue is a few MB, so a warm connection reads no page twice), temporary trees in
    memory."""
    cur = dbapi_cx.cursor()
    for pragma in ("mmap_size = 268435456", "cache_size = -32768", "temp_store = MEMORY"):
        cur.execute(f"PRAGMA {pragma}")
    cur.close()


#: PRAGMA user_version of a SQLite catalogue of this layout
SCHEMA_VERSION = 2


@dataclass
class Catalog:
    """A catalogue at ``url``. ``read_only``: only queries will be made; a SQLite catalogue
    of this layout is then opened with the sqlite3 module alone, read-only."""
    url: str
    read_only: bool = False

    def __post_init__(self):
        self.lite = None
        self.dialect = self.url.split(":", 1)[0].split("+", 1)[0]
        if self.read_only and self._open_lite():
            return
        if self.read_only and self.url.startswith("sqlite:///") and not Path(self.url[len("sqlite:///"):]).exists():
            # a query must not leave an empty catalogue behind where none was
            raise ConfigError(f"catalog {self.url[len('sqlite:///'):]}: no catalogue there "
                              "(capillab catalog index DIR makes one)")
        from sqlalchemy import create_engine, event

        self.md, self.runs, self.texts, self.files, self.values = _schema()
        if self.url.startswith("sqlite:///"):
            Path(self.url[len("sqlite:///"):]).parent.mkdir(parents=True, exist_ok=True)
        try:
            self.engine = create_engine(self.url, future=True)
            self.dialect = self.engine.dialect.name
            if self.dialect == "sqlite":
                event.listen(self.engine, "connect", _sqlite_pragmas)
            self._upgrade()
            self.md.create_all(self.engine)
            if self.dialect == "sqlite":
                with self.engine.begin() as cx:
                    cx.exec_driver_sql(f"PRAGMA user_version = {SCHEMA_VERSION}")
        except Exception as exc:   # a bad URL, server down, refused password: one line, masked
            raise ConfigError(f"catalog {mask(self.url)}: cannot open "
                              f"({_scrub(' '.join(str(exc).split()), self.url)[:300]})") from None

    def _open_lite(self) -> bool:
        """Open a SQLite catalogue of this layout read-only with sqlite3 (True), or leave it
        to SQLAlchemy (False: not SQLite, missing, damaged or of another layout)."""
        import sqlite3
        from urllib.parse import quote

        if not self.url.startswith("sqlite:///"):
            return False
        path = self.url[len("sqlite:///"):]
        if not Path(path).is_file():
            return False
        try:
            cx = sqlite3.connect(f"file:{quote(path)}?mode=ro", uri=True)
            if cx.execute("PRAGMA user_version").fetchone()[0] != SCHEMA_VERSION:
                cx.close()
                return False
            _sqlite_pragmas(cx, None)
            cx.execute("PRAGMA query_only = ON")
        except sqlite3.Error:
            return False
        self.lite = cx
        return True

    def _upgrade(self) -> None:
        """A catalogue of the first layout (runs keyed by uid, JSON texts in every row) is
        dropped: it is an index of run files, rebuilt by the next ``catalog index``."""
        from sqlalchemy import inspect

        have = inspect(self.engine)
        if have.has_table("runs") and "sample_id" not in {c["name"] for c in have.get_columns("runs")}:
            with self.engine.begin() as cx:
                for table in ("run_values", "run_files", "runs"):
                    cx.exec_driver_sql(f"DROP TABLE IF EXISTS {table}")

    @property
    def shown_url(self) -> str:
        # a SQLite URL carries no password: no need to import SQLAlchemy to mask it
        return self.url if self.url.startswith("sqlite:") else mask(self.url)

    def close(self) -> None:
        if self.lite is not None:
            self.lite.close()
        else:
            self.engine.dispose()

    def _bytewise(self, col):
        """``col`` compared byte by byte on every server (see :meth:`_path_order`)."""
        from sqlalchemy import collate

        return collate(col, "C") if self.dialect == "postgresql" else col

    # --- writing --------------------------------------------------------------------------
    def add_records(self, records: list[dict]) -> None:
        """Insert or replace run records (as :func:`record_of` makes them), with their paths."""
        from sqlalchemy import delete, insert, select

        if not records:
            return
        r, v = self.runs.c, self.values.c
        # copies of one run (same uid, several paths) in one batch: one run row, every path
        files = [rec["file"] for rec in records if rec.get("file")]
        records = list({rec["run"]["uid"]: rec for rec in records}.values())
        with self.engine.begin() as cx:
            uids = [rec["run"]["uid"] for rec in records]
            for chunk in _chunks(uids):
                cx.execute(delete(self.values).where(v.run.in_(select(r.id).where(r.uid.in_(chunk)))))
                cx.execute(delete(self.runs).where(r.uid.in_(chunk)))
            paths = [f["path"] for f in files]
            for chunk in _chunks(paths):
                cx.execute(delete(self.files).where(self.files.c.path.in_(chunk)))
            text_id = self._text_ids(cx, [rec["run"][k] for rec in records
                                          for k in ("sample", "settings", "units")])
            cx.execute(insert(self.runs), [_run_row(rec["run"], text_id) for rec in records])
            run_id = {}
            for chunk in _chunks(uids):
                run_id.update(cx.execute(select(r.uid, r.id).where(r.uid.in_(chunk))).all())
            vals = [{**{k: x for k, x in val.items() if k != "uid"}, "run": run_id[val["uid"]]}
                    for rec in records for val in rec["values"]]
            if vals:
                cx.execute(insert(self.values), vals)
            if files:
                cx.execute(insert(self.files), files)
            self._refresh_paths(cx, uids)
        if self.engine.dialect.name == "postgresql":
            # fresh statistics: without them the planner takes a few thousand new rows for a
            # handful and a query of three clauses took 3.6 s instead of tens of ms
            with self.engine.begin() as cx:
                for table in ("runs", "run_values", "run_files", "run_texts"):
                    cx.exec_driver_sql(f"ANALYZE {table}")

    def _text_ids(self, cx, texts: list[str]) -> dict[str, int]:
        """{text: id} in run_texts, the new texts added (found by their SHA-256: a text of any
        length has a short unique key on every server)."""
        import hashlib

        from sqlalchemy import select

        t = self.texts.c
        digest = {x: hashlib.sha256(x.encode()).hexdigest() for x in set(texts)}
        found: dict[str, int] = {}
        for chunk in _chunks(list(digest.values())):
            found.update(cx.execute(select(t.digest, t.id).where(t.digest.in_(chunk))).all())
        new = [{"digest": d, "text": x} for x, d in digest.items() if d not in found]
        if new:
            # another bench may add the same text meanwhile: its row is as good as ours
            cx.execute(_insert_new(self.dialect, self.texts), new)
            for chunk in _chunks([row["digest"] for row in new]):
                found.update(cx.execute(select(t.digest, t.id).where(t.digest.in_(chunk))).all())
        return {x: found[d] for x, d in digest.items()}

    def _refresh_paths(self, cx, uids: list[str]) -> None:
        """Each run's ``path``: its first file in byte order, or NULL when it has none."""
        from sqlalchemy import func, select, update

        f = self.files.c
        first = (select(func.min(self._bytewise(f.path))).where(f.uid == self.runs.c.uid)
                 .scalar_subquery())
        for chunk in _chunks(uids):
            cx.execute(update(self.runs).where(self.runs.c.uid.in_(chunk)).values(path=first))

    def index(self, folders: list[str | Path], recursive: bool = True) -> dict:
        """Index the ``*.h5`` of ``folders``: new or changed files are read, unchanged ones
        skipped, files gone from those folders dropped: {indexed, unchanged, removed, bad}."""
        from sqlalchemy import select

        stats = {"indexed": 0, "unchanged": 0, "removed": 0, "bad": []}
        for folder in folders:
            root = Path(folder).resolve()
            if not root.is_dir():
                raise ConfigError(f"{folder}: no such folder")
            found = sorted(root.rglob("*.h5") if recursive else root.glob("*.h5"))
            with self.engine.connect() as cx:
                known = {row.path: (row.size, row.mtime, row.uid) for row in cx.execute(
                    select(self.files.c.path, self.files.c.size, self.files.c.mtime,
                           self.files.c.uid))}
            self._index_files(found, known, stats)
            present = {str(p) for p in found}
            gone = [k for k in known if _under(k, root) and k not in present]
            self._forget(gone, {known[k][2] for k in gone})
            stats["removed"] += len(gone)
        return stats

    def _index_files(self, found: list[Path], known: dict, stats: dict) -> None:
        """Read the new or changed files of ``found`` and add them, 200 at a time."""
        from capillab.analysis.runfile import RunFileError

        now, batch = time.time(), []
        for p in found:
            st = p.stat()
            if known.get(str(p), ())[:2] == (st.st_size, st.st_mtime):
                stats["unchanged"] += 1
                continue
            try:
                rec = record_of(p)
            except RunFileError as exc:
                stats["bad"].append(str(exc))
                continue
            rec["file"] = {"path": str(p), "uid": rec["run"]["uid"], "size": st.st_size,
                           "mtime": st.st_mtime, "seen_at": now}
            batch.append(rec)
            if len(batch) >= 200:
                self.add_records(batch)
                stats["indexed"] += len(batch)
                batch = []
        self.add_records(batch)
        stats["indexed"] += len(batch)

    def _forget(self, paths: list[str], uids: set[str]) -> None:
        """Drop the rows of files no longer on disk; their runs' first paths follow."""
        from sqlalchemy import delete

        if not paths:
            return
        with self.engine.begin() as cx:
            for chunk in _chunks(paths):
                cx.execute(delete(self.files).where(self.files.c.path.in_(chunk)))
            self._refresh_paths(cx, sorted(uids))

    # --- reading --------------------------------------------------------------------------
    # Reads are SQL text with "?" parameters, run on the driver's own cursor (plain tuples):
    # the same statements on SQLite and PostgreSQL, and a read-only SQLite catalogue is read
    # with the sqlite3 module alone (importing SQLAlchemy costs a query process 0.4 s of CPU).
    def _fetch(self, sql: str, params=()) -> list[tuple]:
        """All rows of ``sql`` as the driver's tuples; a database error is one line."""
        try:
            if self.lite is not None:
                return self.lite.execute(sql, params).fetchall()
            with self.engine.connect() as cx:
                cur = cx.connection.cursor()
                lite = self.dialect == "sqlite"
                try:
                    if lite:
                        cur.execute("PRAGMA query_only = ON")
                    cur.execute(sql if lite else sql.replace("?", "%s"), tuple(params))
                    return list(cur.fetchall())
                finally:
                    if lite:
                        cur.execute("PRAGMA query_only = OFF")
                    cur.close()
        except ConfigError:
            raise
        except Exception as exc:     # a damaged file, a lost server: one line, masked
            raise ConfigError(f"catalog {self.shown_url}: cannot read "
                              f"({_scrub(' '.join(str(exc).split()), self.url)[:300]})") from None

    def _path_order(self, col: str) -> str:
        """``col`` compared byte by byte on every server (SQLite's default; PostgreSQL's
        default follows the database's locale), so that paths sort alike on both."""
        return f'{col} COLLATE "C"' if self.dialect == "postgresql" else col

    def paths_of(self, uid: str) -> list[str]:
        sql = (f"SELECT path FROM run_files WHERE uid = ? "
               f"ORDER BY {self._path_order('path')}")
        return [p for (p,) in self._fetch(sql, (uid,))]

    def result_keys(self) -> list[str]:
        """The keys of the results the catalogue holds, sorted."""
        return sorted(k for (k,) in self._fetch(
            "SELECT DISTINCT key FROM run_values WHERE kind = ?", ("result",)))

    def query(self, where: str = "", limit: int | None = None,
              columns: tuple[str, ...] | None = None) -> Answer:
        """The runs matching ``where`` (see the module doc), oldest first, as an
        :class:`Answer` of ``columns`` (default: uid, path, protocol, status, start_time and
        each result the query names, as ``result.KEY``).

        Only those columns are fetched, in one statement whose rows are the driver's tuples:
        no JSON is decoded, no object is made per row. A result column is a probe of the
        covering index (run, kind, key) per answered run."""
        clauses = parse_where(where)
        if columns is None:
            asked = [f"result.{key}" for kind, key, _op, _v in clauses if kind == "result"]
            columns = tuple(dict.fromkeys(TABLE_COLUMNS + tuple(asked)))
        units = {c: self._first_units("result", c[len("result."):])
                 for c in columns if c.startswith("result.")}
        shown, params = [], []
        for c in columns:
            sql, p = _column(c)
            shown.append(sql)
            params += p
        cond, more = self._where(clauses, paged=bool(limit))
        sql = f"SELECT {', '.join(shown)} FROM runs{cond} ORDER BY runs.start_epoch, runs.uid"
        sql, params = _limited(sql, params + more, limit)
        return Answer(tuple(columns), self._fetch(sql, params), units)

    def records(self, where: str = "", limit: int | None = None) -> list[dict]:
        """The runs matching ``where`` as whole records (every run column, sample, settings,
        results, units and all paths), for JSON and CSV output. Three statements: the runs,
        their distinct sample/settings/units texts (each decoded once and its dict shared by
        the runs that have it: read-only), their paths; the results of all runs are decoded
        in one ``json.loads``."""
        cond, params = self._where(parse_where(where), paged=bool(limit))
        cols = ", ".join(f"runs.{k}" for k in RUN_COLUMNS + ("sample_id", "settings_id",
                                                             "units_id", "results"))
        order = " ORDER BY runs.start_epoch, runs.uid"
        rows = self._fetch(*_limited(f"SELECT {cols} FROM runs{cond}{order}", params, limit))
        n = len(RUN_COLUMNS)
        wanted = sorted({row[n + i] for row in rows for i in range(3)} - {None})
        decoded = {}
        for chunk in _chunks(wanted):
            marks = ", ".join("?" * len(chunk))
            decoded.update((i, json.loads(x or "{}")) for i, x in self._fetch(
                f"SELECT id, text FROM run_texts WHERE id IN ({marks})", chunk))
        chosen, params = _limited(f"SELECT runs.uid FROM runs{cond}{order}", params, limit)
        paths: dict[str, list[str]] = {}
        for uid, path in self._fetch(
                f"SELECT f.uid, f.path FROM run_files f JOIN ({chosen}) c ON c.uid = f.uid "
                f"ORDER BY {self._path_order('f.path')}", params):
            paths.setdefault(uid, []).append(path)
        results = json.loads("[" + ",".join(row[-1] or "{}" for row in rows) + "]")
        out = []
        for row, res in zip(rows, results):
            rec: dict[str, Any] = dict(zip(RUN_COLUMNS, row))
            rec["simulated"] = bool(rec["simulated"]) if rec["simulated"] is not None else None
            rec.update(sample=decoded.get(row[n], {}), settings=decoded.get(row[n + 1], {}),
                       results=res, units=decoded.get(row[n + 2], {}),
                       paths=paths.get(rec["uid"], []))
            out.append(rec)
        return out

    def _first_units(self, kind: str, key: str) -> str:
        """The units the catalogue holds ``kind.key`` in (the first in byte order, when runs
        differ): one seek of the index (kind, key, units)."""
        (units,), = self._fetch("SELECT min(units) FROM run_values WHERE kind = ? AND key = ? "
                                "AND units > ''", (kind, key))
        return units or ""

    def _where(self, clauses, paged: bool) -> tuple[str, list]:
        """`` WHERE ...`` of the clauses (or an empty text) and its parameters."""
        parts, params = [], []
        for c in clauses:
            sql, p = self._condition(c, paged)
            parts.append(sql)
            params += p
        return (" WHERE " + " AND ".join(parts) if parts else ""), params

    def _condition(self, clause: tuple[str, str, str, str], paged: bool = False):
        """(SQL condition on ``runs``, parameters) of a clause. A value clause is a correlated
        EXISTS for a page (probed per run in start-time order, it stops after the page's rows)
        and an ``id IN (range scan of the covering index)`` for a whole answer (it reads only
        the matching values instead of probing every run)."""
        kind, key, op, text = clause
        if kind == "run":
            if key in TIME_COLUMNS:
                return _compare(f"runs.{TIME_COLUMNS[key]}", op, _epoch(text, key))
            if key in NUMERIC_COLUMNS:
                return _compare(f"runs.{key}", op, _number(text, "", key))
            if key == "simulated":
                return _compare("runs.simulated", op, text.lower() in ("true", "1", "yes"))
            return _compare(f"runs.{key}", op, text)
        number = _try_number(text)
        if number is None and re.match(r"^[+-]?(\d|\.\d)", text):
            # a number with units: to the catalogue's units for this key (a round trip only then)
            number = _number(text, self._first_units(kind, key), f"{kind}.{key}")
        if number is not None:
            test, p = _compare("v.num", op, number)
        elif op not in ("=", "!="):
            raise ConfigError(f"--where {kind}.{key} {op} {text!r}: only = and != compare text")
        else:
            test, p = "v.text = ?", [text]
        if paged:
            sql = ("EXISTS (SELECT 1 FROM run_values v WHERE v.run = runs.id AND v.kind = ? "
                   f"AND v.key = ? AND {test})")
        else:
            sql = f"runs.id IN (SELECT v.run FROM run_values v WHERE v.kind = ? AND v.key = ? AND {test})"
        return (f"NOT ({sql})" if number is None and op == "!=" else sql), [kind, key, *p]


def _column(name: str) -> tuple[str, list]:
    """(SQL, parameters) of an answer column: a run column, ``path`` or ``result.KEY``."""
    if name.startswith("result."):
        return ("(SELECT v.num FROM run_values v WHERE v.run = runs.id AND v.kind = 'result' "
                "AND v.key = ? LIMIT 1)"), [name[len("result."):]]
    if name in RUN_COLUMNS or name == "path":
        return f"runs.{name}", []
    raise ConfigError(f"catalog column {name!r}: one of {', '.join(RUN_COLUMNS)}, path "
                      "or result.KEY")


def _limited(sql: str, params: list, limit: int | None) -> tuple[str, list]:
    return (f"{sql} LIMIT ?", [*params, int(limit)]) if limit else (sql, list(params))


def _insert_new(dialect: str, table):
    """INSERT into ``table`` that skips rows whose unique key is already there."""
    if dialect == "postgresql":
        from sqlalchemy.dialects.postgresql import insert
    else:
        from sqlalchemy.dialects.sqlite import insert
    return insert(table).on_conflict_do_nothing()


def _chunks(items: list, size: int = 500):
    """``items`` in slices of ``size``: bound parameters per statement stay under every
    server's limit."""
    for i in range(0, len(items), size):
        yield items[i:i + size]


def _run_row(run: dict, text_id: dict[str, int]) -> dict:
    """A runs row of a record: its sample, settings and units texts as run_texts ids."""
    row = {k: x for k, x in run.items() if k not in ("sample", "settings", "units")}
    row.update(sample_id=text_id[run["sample"]], settings_id=text_id[run["settings"]],
               units_id=text_id[run["units"]], path=None)
    return row


def _under(path: str, root: Path) -> bool:
    try:
        Path(path).relative_to(root)
        return True
    except ValueError:
        return False


def _compare(col: str, op: str, value) -> tuple[str, list]:
    """(``col OP ?``, parameters); a float compared for equality within 1e-9 relative."""
    if isinstance(value, float) and op in ("=", "!="):
        # numbers come back from unit conversion within rounding (20 uN -> 1.9999999999999998e-05)
        tol = abs(value) * 1e-9
        inside = f"{col} BETWEEN ? AND ?"
        return (inside if op == "=" else f"NOT ({inside})"), [value - tol, value + tol]
    return f"{col} {op} ?", [value]


def _try_number(text: str) -> float | None:
    try:
        x = float(text)
    except ValueError:
        return None
    return x if math.isfinite(x) else None


def _number(text: str, unit: str, what: str) -> float:
    from capillab.quantities import QuantityError, parse_quantity

    try:
        return float(parse_quantity(text, unit or ""))
    except QuantityError as exc:
        have = f" (the catalogue holds it in {unit!r})" if unit else ""
        raise ConfigError(f"--where {what}: {exc}{have}") from None


def _epoch(text: str, what: str) -> float:
    try:
        t = _dt.datetime.fromisoformat(text.strip())
    except ValueError:
        raise ConfigError(f"--where {what}: {text!r} is not an ISO 8601 date or time") from None
    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.UTC)
    return t.timestamp()


_KINDS = {"sample": "sample", "settings": "setting", "setting": "setting", "result": "result",
          "results": "result"}


def parse_where(where: str) -> list[tuple[str, str, str, str]]:
    """``[(kind, key, op, value)]``: kind ``run``, ``sample``, ``setting`` or ``result``."""
    out = []
    if not where or not where.strip():
        return out
    for part in re.split(r"\s+and\s+", where.strip(), flags=re.I):
        m = _CLAUSE.match(part)
        if not m:
            raise ConfigError(f"--where: cannot read {part.strip()!r} (FIELD OP VALUE, OP one of "
                              f"{' '.join(OPS)}; clauses joined by 'and')")
        field, op, value = m["field"], m["op"], m["value"].strip().strip("'\"")
        op = "=" if op == "==" else op
        head, _, rest = field.partition(".")
        kind = _KINDS.get(head) if rest else None
        if kind is not None:
            key = rest
        elif rest and (near := difflib.get_close_matches(head, _KINDS, n=1, cutoff=0.75)):
            raise ConfigError(f"--where: unknown field {field!r}: did you mean {near[0]}.{rest}? "
                              "(sample.KEY, settings.KEY, result.KEY, a run column or a result's key)")
        elif field in RUN_COLUMNS:
            kind, key = "run", field
        else:                            # a result, a nested one dotted: evaporation.rate
            kind, key = "result", field
        out.append((kind, key, op, value))
    return out


# --- reading one file --------------------------------------------------------------------------
def _iso_epoch(text) -> float | None:
    try:
        t = _dt.datetime.fromisoformat(str(text))
    except (TypeError, ValueError):
        return None
    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.UTC)
    return t.timestamp()


def record_of(path: str | Path) -> dict:
    """{run: runs row, values: run_values rows} of one run file (RunFileError if unreadable)."""
    import h5py

    from capillab.analysis.runfile import _read, open_run_file
    from capillab.analysis.tables import flat_scalars, unit_of

    p = Path(path)
    with open_run_file(p, attrs_only=False) as (f, how):
        run = _read(f, p, how, attrs_only=True)
        results = None
        if how == "plain" and "results" in f and "json" in f["results"].attrs:
            raw = f["results"].attrs["json"]
            # h5py gives a variable-length string attribute as str, a fixed-length one as bytes
            results = json.loads(raw.decode() if isinstance(raw, bytes) else str(raw))
        # the analysis versions are the groups analyses/vNNN (analysis/versions.py)
        analyses = f.get("analyses") if how == "plain" else None
        versions = len(analyses) if isinstance(analyses, h5py.Group) else 0
        if not versions and results is not None:
            versions = 1           # a pre-1.2 file: its recorded results are version 0
    sample = run.meta("sample", {}) or {}
    settings = run.meta("settings", {}) or {}
    software = run.meta("software", {}) or {}
    sample_units, settings_units = run.sample_units(), run.settings_units()
    given_units = (results or {}).get("units")
    res_units: dict = given_units if isinstance(given_units, dict) else {}
    # a nested result (granular-evaporation's drying curve) under its dotted key, evaporation.rate
    flat = flat_scalars(results or {})
    numeric = {k: v for k, v in flat.items()
               if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)}
    uid = run.uid
    duration = run.attrs.get("duration")
    row = {
        "uid": uid, "protocol": run.protocol, "status": run.status,
        "reason": str(run.attrs.get("reason", "") or ""),
        "start_time": str(run.attrs.get("start_time", "") or ""),
        "start_epoch": _iso_epoch(run.attrs.get("start_time")),
        "end_time": str(run.attrs.get("end_time", "") or ""),
        "end_epoch": _iso_epoch(run.attrs.get("end_time")),
        "duration": float(duration) if isinstance(duration, (int, float)) else None,
        "operator": str(run.attrs.get("operator", "") or ""),
        "format_version": str(run.attrs.get("format_version", "") or ""),
        "capillab_version": str(run.attrs.get("capillab_version", "") or ""),
        "git_commit": str(software.get("git_commit", "") or "") if isinstance(software, dict) else "",
        "simulated": run.meta("simulated", False) is True,
        "analysis_versions": versions,
        "sample": json.dumps(sample, default=str), "settings": json.dumps(settings, default=str),
        "results": json.dumps(numeric),
        "units": json.dumps({"sample": sample_units, "settings": settings_units,
                             "results": {k: unit_of(k, res_units) for k in numeric}}),
        "indexed_at": time.time(),
    }
    values = []
    for kind, table, units in (("sample", sample, sample_units), ("setting", settings, settings_units)):
        if isinstance(table, dict):
            for k, v in table.items():
                values.append(_value(uid, kind, k, v, units.get(k, "")))
    for k, v in flat.items():
        values.append(_value(uid, "result", k, v, unit_of(k, res_units)))
    return {"run": row, "values": [v for v in values if v is not None]}


def _value(uid, kind, key, value, units) -> dict | None:
    row = {"uid": uid, "kind": kind, "key": str(key)[:128], "num": None, "text": None,
           "units": str(units or "")[:64]}
    if isinstance(value, bool):
        row["text"] = "true" if value else "false"
    elif isinstance(value, (int, float)):
        if not math.isfinite(value):
            return None
        row["num"] = float(value)
    elif isinstance(value, str):
        row["text"] = value[:256]
    else:
        return None
    return row
