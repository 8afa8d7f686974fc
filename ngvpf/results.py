"""The results directory of a run, written so that no file is ever left half written.

Layout::

    DIR/config.json        parameters of the run (written before the first step)
    DIR/history.csv        one row per accepted step, appended and flushed step by step
    DIR/summary.json       measured quantities and the run status (ok | failed)
    DIR/checkpoint.npz     state to resume from (ngvpf.checkpoint: mesh, fields, Cv, time,
                           counters, history; data only)
    DIR/*.csv, *.png, ...  study outputs

JSON, checkpoints and figures go to a temporary file in the same directory and are renamed over
the target (``os.replace`` is atomic on POSIX).  The history is appended line by line; on
resume it is cut back to the steps held by the checkpoint.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating,)):
        v = float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


class WriteError(OSError):
    """A results file could not be written (a read-only or full disk); the file it would have
    replaced is left as it was."""


def atomic_write_bytes(path: Path, data: bytes, mode: int | None = None) -> None:
    """Write ``data`` to a temporary file beside ``path`` and rename it over ``path``; on
    failure the old ``path`` is intact and :class:`WriteError` names the file.  ``mode``: the
    file's permission bits (e.g. ``0o755`` for a script), set before the rename."""
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
            if mode is not None:
                os.fchmod(f.fileno(), mode)
        os.replace(tmp, path)
    except OSError as err:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        raise WriteError(err.errno, f"cannot write {path}: {err.strerror or err}") from err
    except BaseException:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def write_json(path: Path, data: dict) -> None:
    atomic_write_text(path, json.dumps(_jsonable(data), indent=2) + "\n")


def read_json(path: Path) -> dict:
    with open(path) as f:
        return json.load(f)


def write_csv(path: Path, rows: list[dict], columns: list[str] | None = None) -> None:
    """Write rows (dicts) as CSV atomically."""
    columns = columns or (list(rows[0].keys()) if rows else [])
    buf = io.StringIO()
    w = csv.DictWriter(buf, columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _fmt(r.get(k, "")) for k in columns})
    atomic_write_text(path, buf.getvalue())


def write_columns(path: Path, **cols) -> None:
    """Write equally long arrays as CSV columns."""
    names = list(cols)
    n = len(next(iter(cols.values()))) if cols else 0
    write_csv(path, [{k: cols[k][i] for k in names} for i in range(n)], names)


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, np.integer):
        return int(v)
    return v


def read_csv(path: Path) -> list[dict]:
    """Rows of a CSV with numbers converted to float (other values kept as strings)."""
    out = []
    with open(path) as f:
        if not f.read(1):
            return out
        f.seek(0)
        for r in csv.DictReader(f):
            row = {}
            for k, v in r.items():
                try:
                    row[k] = float(v)
                except (TypeError, ValueError):
                    row[k] = v
            out.append(row)
    return out


def save_figure(fig, path: Path, dpi=150) -> None:
    """Save a matplotlib figure atomically."""
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", dpi=dpi,
                bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())


class HistoryWriter:
    """Appends history rows to ``history.csv``, one complete line per write, flushed."""

    def __init__(self, path: Path, columns: list[str] | None = None):
        self.path = Path(path)
        self.columns = columns
        self._f = None
        self.path.touch()          # exists from the start, even if no step completes

    def _open(self, row: dict):
        new = not self.path.exists() or self.path.stat().st_size == 0
        if self.columns is None:
            if not new:
                with open(self.path) as f:
                    self.columns = next(csv.reader(f))
                added = [k for k in row if k not in self.columns]
                if added:
                    self._widen(added)
            else:
                self.columns = list(row.keys())
        self._f = open(self.path, "a", buffering=1)
        if new:
            self._f.write(",".join(self.columns) + "\n")
            self._f.flush()

    def append(self, row: dict) -> None:
        if self._f is None:
            self._open(row)
        buf = io.StringIO()
        csv.DictWriter(buf, self.columns, extrasaction="ignore", lineterminator="\n").writerow(
            {k: _fmt(row.get(k, "")) for k in self.columns})
        try:
            self._f.write(buf.getvalue())
            self._f.flush()
            os.fsync(self._f.fileno())
        except OSError as err:
            raise WriteError(err.errno, f"cannot write {self.path}: {err.strerror or err}") \
                from err

    def _widen(self, added: list[str]):
        """A history continued by a newer version (resume) with columns its header lacks:
        the header gains them and the earlier rows get empty fields there, rewritten
        atomically, so that the new columns are kept instead of being dropped."""
        with open(self.path, newline="") as f:
            rows = list(csv.reader(f))
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        self.columns = self.columns + added
        w.writerow(self.columns)
        for r in rows[1:]:
            w.writerow(r + [""] * (len(self.columns) - len(r)))
        atomic_write_text(self.path, buf.getvalue())

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None

    def restore(self, rows: list[dict]) -> None:
        """Write the file anew from ``rows``, the history a checkpoint holds (resume).

        The checkpoint is the record: after a crash the file may hold rows past it, and when a
        stopped process's last rows never reached the disk it may lack rows the checkpoint
        has; either way the resumed file is the checkpoint's history, then what follows.  The
        file's column order is kept (with the rows' new keys after it), written atomically."""
        columns = []
        if self.path.exists() and self.path.stat().st_size > 0:
            with open(self.path, newline="") as f:
                columns = next(csv.reader(f), [])
        columns = list(dict.fromkeys(columns + [k for r in rows for k in r]))
        if not columns:
            return
        buf = io.StringIO()
        w = csv.DictWriter(buf, columns, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k, "")) for k in columns})
        atomic_write_text(self.path, buf.getvalue())
