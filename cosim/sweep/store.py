"""The sweep's results file: one row per (point, set, scenario), written as rows arrive, resumable.

Two formats, chosen by the file's suffix:

* ``.parquet`` -- columnar (pyarrow). A Parquet file is only readable once closed, so rows first go to a journal
  beside it (``<file>.journal``, JSON lines, flushed per row) and the Parquet file is rewritten from all rows
  (atomically: temporary file, then rename) every ``flush_every`` seconds (less often when a rewrite takes more
  than 5 % of that) and at the end. A sweep killed at any
  moment leaves the Parquet file of the last flush plus the journal; the next run merges both.
* ``.csv`` -- one text file, appended and flushed per row. Its first line is a ``#`` comment holding the sweep's
  metadata; a last line cut short by a kill is ignored.

Both carry the same metadata: a format tag, the format version, the column list and the engine settings. A file
without them is not a sweep's and is refused (never overwritten); a sweep's file with other settings is refused
too (its rows would not be comparable). Rows are keyed (point_id, set, scenario); a later row replaces an earlier
one with the same key (a rerun of a lost point).
"""
from __future__ import annotations

import csv
import fcntl
import io
import json
import math
import os
import time
from pathlib import Path
from typing import Iterable, Mapping

from cosim.master.errors import CosimError
from cosim.master.outputs import atomic_file
from cosim.study.metrics import SUMMARY_KEYS
from cosim.sweep.grid import SPREAD_PARAMETERS
from cosim.sweep.tasks import STATUS_FAILED, STATUS_OK

FORMAT_TAG = "upfc-cosim-sweep"
FORMAT_VERSION = 1

INPUT_COLUMNS = ("point_id", "P", "Q", "Vt", *(f"scale_{n}" for n in SPREAD_PARAMETERS), "set", "scenario")
RESULT_COLUMNS = (*SUMMARY_KEYS, "status", "error", "elapsed_s", "worker")
COLUMNS = INPUT_COLUMNS + RESULT_COLUMNS
"""Every column, in file order: inputs (pu; scale_* are multipliers of the nominal value), the indices of
summary.json, the outcome (ok / failed / lost / error), the error text, the seconds the point took, and who ran it."""

STRING_COLUMNS = ("point_id", "set", "scenario", "status", "error", "worker")
BOOL_COLUMNS = ("stable",)
FLOAT_COLUMNS = tuple(c for c in COLUMNS if c not in STRING_COLUMNS + BOOL_COLUMNS)

FORMATS = {".parquet": "parquet", ".pq": "parquet", ".csv": "csv"}


def key_of(row: Mapping) -> tuple[str, str, str]:
    return (row["point_id"], row["set"], row["scenario"])


def _metadata(settings: Mapping) -> dict:
    return {"format": FORMAT_TAG, "version": FORMAT_VERSION, "columns": list(COLUMNS), "settings": dict(settings)}


def _check_metadata(meta, path: Path, settings: Mapping | None) -> None:
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_TAG:
        raise CosimError(f"{path} is not an upfc-cosim sweep's results file; give another --out "
                         f"(an existing file is never overwritten)")
    if meta.get("version") != FORMAT_VERSION or meta.get("columns") != list(COLUMNS):
        raise CosimError(f"{path} was written by another version of upfc-cosim sweep (format "
                         f"{meta.get('version')}); give another --out")
    old = dict(meta.get("settings") or {})
    if settings is not None and "kind" in settings and "kind" not in old:
        # written before the FMU kind was recorded: a monolithic sweep's rows have no kind; a co-simulated one's
        # kind is unknown (the default was native or python depending on the machine), so it is not guessed
        if old.get("engine") == "cosim":
            raise CosimError(f"{path} holds a co-simulation sweep written before sweeps recorded the FMU kind "
                             f"(--kind): which kind its rows ran is unknown, so it cannot be resumed; give another "
                             f"--out")
        old["kind"] = None
    if settings is not None and old != dict(settings):
        diff = ", ".join(f"{k}={old.get(k)!r} (now {settings.get(k)!r})" for k in settings
                         if old.get(k) != settings.get(k))
        raise CosimError(f"{path} holds a sweep run with other settings: {diff}; "
                         f"rerun with those settings or give another --out")


def _format_of(path: Path) -> str:
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise CosimError(f"--out {path}: expected a .parquet or .csv file name")
    return fmt


def read_results(path: str | Path) -> tuple[dict, list[dict]]:
    """(metadata, rows) of a sweep's results file (and its journal); a foreign file is a one-line error."""
    path = Path(path)
    fmt = _format_of(path)
    if not path.exists() and not _journal(path).exists():
        raise CosimError(f"{path}: no such results file")
    meta, rows = (_read_parquet if fmt == "parquet" else _read_csv)(path, None)
    return meta, list(_latest(rows).values())


def check_name(path: str | Path) -> str:
    """The format (``parquet`` or ``csv``) ``--out`` names by its suffix; a wrong suffix or a folder is a
    one-line error. Reads nothing but the name and whether it is a folder: the command's first check."""
    path = Path(path)
    fmt = _format_of(path)
    if path.is_dir():
        raise CosimError(f"--out {path} is a directory; expected a .parquet or .csv file name")
    return fmt


def check_output(path: str | Path, settings: Mapping) -> set:
    """Raise the one-line error :class:`ResultStore` would raise for ``path`` (foreign file, other settings,
    wrong suffix) without opening it for writing, so ``--out`` is checked before a cluster starts; returns the
    keys a run would skip (empty for a new file)."""
    path = Path(path)
    fmt = check_name(path)
    rows = []
    if fmt == "parquet" and (path.exists() or _journal(path).exists()):
        rows = _read_parquet(path, dict(settings))[1]
    elif fmt == "csv" and path.exists():
        rows = _read_csv(path, dict(settings))[1]
    return {k for k, r in _latest(rows).items() if r["status"] in (STATUS_OK, STATUS_FAILED)}


def _latest(rows: Iterable[dict]) -> dict:
    out: dict = {}
    for row in rows:
        out[key_of(row)] = row
    return out


# ---------------------------------------------------------------------------------------------------------------
# value conversion
# ---------------------------------------------------------------------------------------------------------------

def normalise(row: Mapping) -> dict:
    """A row with exactly :data:`COLUMNS`, floats as float or None (never NaN), stable as bool or None."""
    out = {}
    for c in COLUMNS:
        v = row.get(c)
        if c in FLOAT_COLUMNS:
            v = None if v is None or (isinstance(v, float) and not math.isfinite(v)) else float(v)
        elif c in BOOL_COLUMNS:
            v = None if v is None else bool(v)
        else:
            v = None if v is None else str(v)
        out[c] = v
    return out


def _to_text(c: str, v) -> str:
    if v is None:
        return ""
    if c in BOOL_COLUMNS:
        return "true" if v else "false"
    if c in FLOAT_COLUMNS:
        return repr(float(v))
    return str(v)


def _from_text(c: str, s: str):
    if s == "":
        return None
    if c in BOOL_COLUMNS:
        if s not in ("true", "false"):
            raise ValueError(f"column {c}: {s!r} is not true/false")
        return s == "true"
    if c in FLOAT_COLUMNS:
        return float(s)
    return s


# ---------------------------------------------------------------------------------------------------------------
# readers
# ---------------------------------------------------------------------------------------------------------------

def _journal(path: Path) -> Path:
    return path.with_name(path.name + ".journal")


def _read_journal(path: Path, settings) -> tuple[dict | None, list[dict]]:
    jpath = _journal(path)
    if not jpath.exists():
        return None, []
    rows, meta = [], None
    with open(jpath, "r", encoding="utf-8") as fh:
        lines = fh.read().split("\n")
    # the last element is "" after a complete last line, or a line cut short by a kill: either way dropped
    for i, line in enumerate(lines[:-1]):
        try:
            obj = json.loads(line)
        except ValueError:
            if i == 0:
                raise CosimError(f"{jpath} is not an upfc-cosim sweep journal; remove it or give another --out")
            continue
        if i == 0:
            _check_metadata(obj, jpath, settings)
            meta = obj
        else:
            rows.append(normalise(obj))
    return meta, rows


def _read_parquet(path: Path, settings) -> tuple[dict, list[dict]]:
    meta, rows = None, []
    if path.exists():
        import pyarrow.parquet as pq

        try:
            schema = pq.read_schema(path)
        except Exception:
            raise CosimError(f"{path} is not an upfc-cosim sweep's results file (not Parquet); give another --out "
                             f"(an existing file is never overwritten)") from None
        raw = (schema.metadata or {}).get(FORMAT_TAG.encode())
        try:
            meta = json.loads(raw) if raw else None
        except ValueError:
            meta = None
        _check_metadata(meta, path, settings)
        rows = [normalise(r) for r in pq.read_table(path).to_pylist()]
    jmeta, jrows = _read_journal(path, settings)
    if meta is None and jmeta is None:
        raise CosimError(f"{path}: no such results file")
    return meta or jmeta, rows + jrows


def _read_csv(path: Path, settings) -> tuple[dict, list[dict]]:
    try:
        with open(path, "r", encoding="utf-8", newline="") as fh:
            text = fh.read()
    except UnicodeDecodeError:
        text = ""
    first, _, rest = text.partition("\n")
    prefix = f"# {FORMAT_TAG} "
    meta = None
    if first.startswith(prefix):
        try:
            meta = json.loads(first[len(prefix):])
        except ValueError:
            meta = None
    _check_metadata(meta, path, settings)
    lines = rest.split("\n")
    complete = lines[:-1]          # the last piece is "" (complete file) or a row cut short by a kill
    reader = csv.reader(complete)
    header = next(reader, None)
    if header != list(COLUMNS):
        raise CosimError(f"{path}: the header does not match an upfc-cosim sweep's columns; give another --out")
    rows = []
    for fields in reader:
        if len(fields) != len(COLUMNS):
            continue
        try:
            rows.append({c: _from_text(c, s) for c, s in zip(COLUMNS, fields)})
        except ValueError:
            continue
    return meta, rows


# ---------------------------------------------------------------------------------------------------------------
# the writer
# ---------------------------------------------------------------------------------------------------------------

class ResultStore:
    """The results file of one sweep run, opened for resuming and appending; use as a context manager.

    ``rows`` maps (point_id, set, scenario) to the latest row; ``done`` holds the keys a rerun skips (status ok or
    failed; a lost or error row is retried). Only one process may write a file at a time (an advisory lock says so).
    """

    def __init__(self, path: str | Path, settings: Mapping, flush_every: float = 5.0):
        self.path = Path(path)
        self.format = _format_of(self.path)
        self.settings = dict(settings)
        self.flush_every = flush_every
        self.rows: dict = {}
        self._fh = None
        self._last_flush = time.monotonic()
        self._flush_cost = 0.0
        self._dirty = False
        if self.path.is_dir():
            raise CosimError(f"--out {self.path} is a directory; expected a .parquet or .csv file name")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.format == "parquet":
            self._open_parquet()
        else:
            self._open_csv()

    # -- opening ------------------------------------------------------------------------------------------------
    def _lock(self, fh, label: Path) -> None:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise CosimError(f"{label} is being written by another sweep; wait for it or give another --out") from None

    def _open_parquet(self) -> None:
        jpath = _journal(self.path)
        self._dirty = jpath.exists()          # rows left in a journal by a killed run go into the Parquet file
        if self.path.exists() or jpath.exists():
            _, rows = _read_parquet(self.path, self.settings)
            self.rows = _latest(rows)
        self._fh = open(jpath, "a+", encoding="utf-8")
        self._lock(self._fh, self.path)
        self._fh.seek(0)
        if not self._fh.read(1):
            self._fh.write(json.dumps(_metadata(self.settings)) + "\n")
            self._fh.flush()
        elif not self._fh_ends_with_newline():
            self._fh.write("\n")         # close off a row cut short by a kill (it is then ignored)
            self._fh.flush()

    def _fh_ends_with_newline(self) -> bool:
        self._fh.seek(0, os.SEEK_END)
        size = self._fh.tell()
        if size == 0:
            return True
        with open(self._fh.name, "rb") as raw:
            raw.seek(size - 1)
            return raw.read(1) == b"\n"

    def _open_csv(self) -> None:
        if self.path.exists():
            _, rows = _read_csv(self.path, self.settings)
            self.rows = _latest(rows)
            self._fh = open(self.path, "a", encoding="utf-8", newline="")
            self._lock(self._fh, self.path)
            if not self._fh_ends_with_newline():
                self._fh.write("\n")      # close off a row cut short by a kill (it is then ignored)
        else:
            self._fh = open(self.path, "x", encoding="utf-8", newline="")
            self._lock(self._fh, self.path)
            self._fh.write(f"# {FORMAT_TAG} {json.dumps(_metadata(self.settings))}\n")
            self._fh.write(_csv_line(COLUMNS))
        self._fh.flush()

    # -- state ----------------------------------------------------------------------------------------------------
    @property
    def done(self) -> set:
        return {k for k, r in self.rows.items() if r["status"] in (STATUS_OK, STATUS_FAILED)}

    # -- writing --------------------------------------------------------------------------------------------------
    def write(self, row: Mapping) -> None:
        """Record one row now (flushed to disk before returning)."""
        row = normalise(row)
        self.rows[key_of(row)] = row
        if self.format == "parquet":
            self._fh.write(json.dumps(row) + "\n")
            self._fh.flush()
            self._dirty = True
            if time.monotonic() - self._last_flush >= max(self.flush_every, 20 * self._flush_cost):
                self.flush()
        else:
            self._fh.write(_csv_line(_to_text(c, row[c]) for c in COLUMNS))
            self._fh.flush()

    def flush(self) -> None:
        """Parquet: rewrite the file from every row (atomically) and empty the journal. CSV: nothing to do."""
        if self.format != "parquet" or not self._dirty:
            return
        start = time.monotonic()
        _write_parquet(self.path, list(self.rows.values()), self.settings)
        self._flush_cost = time.monotonic() - start     # big files are rewritten less often (<= 5 % of the time)
        self._fh.seek(0)
        self._fh.truncate()
        self._fh.write(json.dumps(_metadata(self.settings)) + "\n")
        self._fh.flush()
        self._dirty = False
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if self._fh is None:
            return
        if self.format == "parquet":
            self.flush()
            self._fh.close()
            _journal(self.path).unlink(missing_ok=True)
        else:
            self._fh.close()
            if sum(1 for _ in _read_csv(self.path, None)[1]) != len(self.rows):
                _write_csv(self.path, list(self.rows.values()), self.settings)   # compact replaced rows
        self._fh = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _csv_line(fields) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(list(fields))
    return buf.getvalue()


def _write_csv(path: Path, rows, settings) -> None:
    with atomic_file(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(f"# {FORMAT_TAG} {json.dumps(_metadata(settings))}\n")
        fh.write(_csv_line(COLUMNS))
        for row in rows:
            fh.write(_csv_line(_to_text(c, row[c]) for c in COLUMNS))


def _schema(settings):
    import pyarrow as pa

    def typ(c):
        return pa.string() if c in STRING_COLUMNS else pa.bool_() if c in BOOL_COLUMNS else pa.float64()

    meta = {FORMAT_TAG: json.dumps(_metadata(settings))}
    return pa.schema([pa.field(c, typ(c)) for c in COLUMNS], metadata=meta)


def _write_parquet(path: Path, rows, settings) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(list(rows), schema=_schema(settings))
    with atomic_file(path) as tmp:
        pq.write_table(table, tmp)
