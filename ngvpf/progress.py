"""Progress of a run: a progress bar on a terminal and log lines in ``DIR/run.log``.

The bar (``tqdm``) shows the phase, how far the run is (the crack length against its target
for a cutting run, the stretch for a pre-notched one, the time otherwise), the simulated time,
the crack speed where there is a crack, the step size and an estimate of the time left.  Log
lines carry the same at most every :attr:`RunProgress.log_seconds` seconds; they go through
the ``ngvpf`` logger, which :func:`log_to_file` also writes to a file.
"""
from __future__ import annotations

import logging
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterator

LOG = logging.getLogger("ngvpf")


@contextmanager
def log_to_file(path: Path | None) -> Iterator[None]:
    """Copy the ``ngvpf`` log (INFO and above) into ``path`` for the duration."""
    if path is None:
        yield
        return
    handler = logging.FileHandler(path, mode="a", encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s",
                                           "%Y-%m-%d %H:%M:%S"))
    handler.setLevel(logging.INFO)
    before = LOG.level
    LOG.addHandler(handler)
    if LOG.level == logging.NOTSET or LOG.level > logging.INFO:
        LOG.setLevel(logging.INFO)
    try:
        yield
    finally:
        LOG.removeHandler(handler)
        LOG.setLevel(before)
        handler.close()


class _Stderr(logging.StreamHandler):
    """A handler that writes to whatever ``sys.stderr`` is at the time of the message."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def console_logging(quiet: bool = False) -> None:
    """Log lines of the ``ngvpf`` logger on stderr (warnings only with ``quiet``)."""
    if not any(isinstance(h, _Stderr) for h in LOG.handlers):
        h = _Stderr()
        h.setFormatter(logging.Formatter("%(message)s"))
        LOG.addHandler(h)
    for h in LOG.handlers:
        if isinstance(h, _Stderr):
            h.setLevel(logging.WARNING if quiet else logging.INFO)
    if LOG.level == logging.NOTSET or LOG.level > logging.INFO:
        LOG.setLevel(logging.INFO)


def _duration(s: float) -> str:
    s = max(s, 0.0)
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


class RunProgress:
    """Progress of one run (:meth:`update` after every accepted step).

    ``bar``: draw a ``tqdm`` bar (on a terminal only); log lines go to the ``ngvpf`` logger
    either way."""

    log_seconds = 30.0

    def __init__(self, case, name: str = "", bar: bool = True):
        self.case = case
        self.name = name
        self.bar = None
        self.phase = None
        self.t0 = time.perf_counter()
        self.phase_t0 = self.t0
        self.phase_done0 = 0.0
        self._last_log = -float("inf")
        self._rows: list[tuple[float, float]] = []     # (t, a) of recent steps
        self._want_bar = bar and sys.stderr.isatty()

    def _speed(self, row) -> float | None:
        a = self.case.crack_length(row)
        if a is None:
            self._rows = []
            return None
        self._rows = (self._rows + [(row["t"], a)])[-20:]
        (t0, a0), (t1, a1) = self._rows[0], self._rows[-1]
        return (a1 - a0) / (t1 - t0) if t1 > t0 else None

    def update(self, row: dict) -> None:
        done, total, what = self.case.progress(row)
        now = time.perf_counter()
        if row["phase"] != self.phase:
            self.phase, self.phase_t0, self.phase_done0 = row["phase"], now, done
            if self.bar is not None:
                self.bar.close()
                self.bar = None
            if self._want_bar:
                from tqdm import tqdm
                self.bar = tqdm(total=max(total, 1e-12), desc=f"{self.name} {row['phase']}",
                                unit="", leave=False, dynamic_ncols=True,
                                bar_format="{desc} {percentage:3.0f}%|{bar}| {postfix} "
                                           "[{elapsed}<{remaining}]")
        speed = self._speed(row)
        frac = (done - self.phase_done0) / max(total - self.phase_done0, 1e-300)
        elapsed = now - self.phase_t0
        eta = elapsed * (1 - frac) / frac if frac > 1e-6 else float("nan")
        text = ((f"{what} " if what else "") + f"t={row['t']:.4g}"
                + (f" v={speed:.3g}" if speed is not None else "") + f" dt={row['dt']:.2g}")
        if self.bar is not None:
            self.bar.n = min(max(done, 0.0), self.bar.total)
            self.bar.set_postfix_str(text, refresh=False)
            self.bar.refresh()
        if now - self._last_log >= self.log_seconds:
            self._last_log = now
            LOG.info(f"{self.name + ': ' if self.name else ''}step {row['step']} "
                     f"{row['phase']} {text} ({_duration(now - self.t0)}"
                     + (f", about {_duration(eta)} left in this phase" if eta == eta else "")
                     + ")")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
