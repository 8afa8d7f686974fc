"""One runner for every study: a run configuration in, a results directory out.

``run(config, out)`` builds the case named by ``config.kind`` (its problem and loading
phases), steps through the phases, appends every accepted step to ``history.csv``, writes
checkpoints periodically and at the end, and finishes with ``summary.json`` (status ``ok``), or,
when a step cannot be completed, with the last good state as checkpoint and ``summary.json``
with status ``failed`` and the reason (and re-raises the error).

``run(config, out, resume=True)`` continues from ``out/checkpoint.npz`` (:mod:`ngvpf.checkpoint`)
as if the run had not stopped, also with a later time limit ``t_max``, crack length ``a_stop``
or other output settings (:data:`~ngvpf.params.RESUME_FREE`); without a checkpoint it starts
the run over and says so.  An output directory that holds a different run is refused unless
``overwrite``.

SIGTERM and SIGINT (or a file ``out/STOP``) end a run cleanly: after the current step it
writes a checkpoint and a summary with status ``interrupted`` and the reason, and
:func:`run` raises :class:`Interrupted`; a second signal stops the process at once.

Field snapshots go to ``out/fields/`` (:mod:`ngvpf.output`), the log to ``out/run.log``;
the summary records where the numbers came from (ngvpf, NGSolve and Python versions, git
revision, command line) and, for a run with physical constants, the results in SI units.
"""
from __future__ import annotations

import contextlib
import os
import platform
import resource
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import ngsolve as ngs
import numpy as np

from . import checkpoint, results
from .config import summary_physical
from .output import FieldOutput
from .params import RESUME_FREE, ParameterError, config_diff, describes
from .progress import LOG, RunProgress, log_to_file
from .stepper import StepFailure, Stepper

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from .problems.bar import BarCase
    from .problems.membrane import CuttingCase, PrenotchedCase

#: summary keys that depend on the machine, its load or the session, not on the computation;
#: runs are compared without them (reproducibility, resume)
MACHINE_KEYS = ("wall_time_s", "performance", "provenance")


class OutputDirError(ValueError):
    """The output directory cannot be used for this run."""


def case_for(config, mesh=None) -> BarCase | CuttingCase | PrenotchedCase:
    """The case (:class:`~ngvpf.problems.base.Case`) of a run configuration."""
    if config.kind == "bar":
        from .problems.bar import BarCase
        return BarCase(config, mesh=mesh)
    if config.kind == "cutting":
        from .problems.membrane import CuttingCase
        return CuttingCase(config, mesh=mesh)
    if config.kind == "prenotched":
        from .problems.membrane import PrenotchedCase
        return PrenotchedCase(config, mesh=mesh)
    raise ParameterError(f"no case for run kind {config.kind!r}", "kind")


def git_revision() -> str | None:
    """The git revision of the ngvpf source (``+dirty`` with local changes), when it is a
    clone and git is there; else ``None``."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=here, capture_output=True, text=True, timeout=5)
        return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def provenance(started: str | None = None) -> dict:
    """Where a run's numbers come from: versions, revision, machine, command line and when
    this session of the run started."""
    from . import __version__
    return {"ngvpf": __version__, "git": git_revision(), "ngsolve": ngs.__version__,
            "python": platform.python_version(), "numpy": np.__version__,
            "platform": platform.platform(), "host": platform.node(),
            "command": [Path(sys.argv[0]).name, *sys.argv[1:]] if sys.argv else [],
            "started": started or time.strftime("%Y-%m-%dT%H:%M:%S%z")}


#: the checkpoint of a run directory
CHECKPOINT = "checkpoint.npz"
#: a file whose presence ends a run after its current step (what a sweep writes on a signal)
STOP_FILE = "STOP"
#: the files of a run directory that a new run over it replaces
RUN_FILES = ("history.csv", "summary.json", CHECKPOINT, "config.json", "run.log", STOP_FILE)


class Interrupted(RuntimeError):
    """The run was ended by a signal or a stop file, after a checkpoint and a summary with
    status ``interrupted``."""


def _clear(out: Path) -> None:
    for name in RUN_FILES:
        p = out / name
        if p.exists():
            p.unlink()


def _prepare_dir(out: Path, config, overwrite: bool, resume: bool) -> bool:
    """Make ``out`` ready for ``config``; returns whether the run resumes from a checkpoint
    (``resume`` and one is there)."""
    cfg = config.to_dict()
    probe = out / ".write_test"
    stop = out / STOP_FILE
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe.write_text("x")
        probe.unlink()
    except OSError as err:
        raise OutputDirError(f"output directory {out} is not writable: {err}") from err
    cfg_file = out / "config.json"
    old = None
    if cfg_file.exists():
        try:
            old = results.read_json(cfg_file)
        except ValueError:          # a config.json that is not JSON describes no run
            old = None
    if resume:
        # a run may be continued with a later time limit (t_max), crack length (a_stop) or
        # other output settings, nothing else changed
        if old is not None and not describes(old, config, RESUME_FREE):
            diff = "; ".join(config_diff(old, cfg, RESUME_FREE)) or "unreadable"
            raise OutputDirError(f"cannot resume: {cfg_file} describes a different run ({diff})")
        if (out / CHECKPOINT).exists():
            stop.unlink(missing_ok=True)    # the stop that ended the previous session
            return True     # config.json is rewritten once the checkpoint has been checked
        LOG.warning(f"{out} holds no checkpoint to resume from: starting the run over")
        _clear(out)
    elif cfg_file.exists() or (out / "history.csv").exists():
        same = old is not None and describes(old, config)
        if not overwrite:
            what = "the same run" if same else "a different run"
            raise OutputDirError(f"output directory {out} already holds {what}; pass "
                                 f"overwrite=True (--overwrite) to replace it"
                                 + (" or resume=True (--resume) to continue it" if same else ""))
        _clear(out)
    stop.unlink(missing_ok=True)
    results.write_json(cfg_file, cfg)
    return False


class Run:
    """State of one run: the case, the stepper and the output files."""

    def __init__(self, config, out: Path | None, checkpoint_every: int = 200,
                 checkpoint_seconds: float = 60.0, log=None, progress: bool = False,
                 name: str = "", stop_files=()):
        self.config = config
        self.out = Path(out) if out is not None else None
        #: files whose presence ends the run after the current step
        self.stop_files = ([self.out / STOP_FILE] if self.out is not None else []) + [
            Path(f) for f in stop_files]
        self.checkpoint_every = checkpoint_every
        self.checkpoint_seconds = checkpoint_seconds
        self.log = log
        self.name = name
        self.show_bar = progress
        self.phase_index = 0
        self.phase_started = False
        self.wall0 = time.perf_counter()
        self.started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self.wall_before = 0.0       # wall time of earlier sessions of a resumed run
        self._last_ckpt = time.perf_counter()
        self.history_file = None
        self.case = None
        self.stepper = None
        self.fields = None
        self.progress = None
        self.checkpoint_time = 0.0   # wall time spent writing checkpoints (this session)
        self.checkpoints = 0         # and how many
        self.checkpoint_bytes = 0    # size of the last one
        self.stop_reason = None      # set by a signal or a stop file: end after this step

    # -- checkpoints -------------------------------------------------------------------------
    def checkpoint(self) -> None:
        """Write the state of the last accepted step to ``out/checkpoint.npz``."""
        if self.out is None:
            return
        t0 = time.perf_counter()
        st, prob = self.stepper, self.case.problem
        state = {
            "config": self.config.to_dict(),
            "phase_index": self.phase_index,
            "phase_started": self.phase_started,
            "stepper": st.state(),
            "problem": prob.state(),
            "case": self.case.state(),
            "fields": prob.model.field_arrays(),
            "wall_time": self.wall_before + time.perf_counter() - self.wall0,
        }
        self.checkpoint_bytes = checkpoint.save(self.out / CHECKPOINT, state, prob.mesh)
        self._last_ckpt = time.perf_counter()
        self.checkpoints += 1
        self.checkpoint_time += self._last_ckpt - t0

    def _on_step(self, row):
        if self.history_file is not None:
            self.history_file.append(row)
        st = self.stepper
        self.case.on_step(row, st)
        if self.fields is not None:
            prev = st.history[-2] if len(st.history) > 1 else None
            self.fields.after_step(row, prev, self.case.problem._u_prev, row["dt"])
        if self.progress is not None:
            self.progress.update(row)
        if self.log is not None:
            self.log(row)
        due = (st.step % self.checkpoint_every == 0
               or time.perf_counter() - self._last_ckpt > self.checkpoint_seconds)
        if due:
            self.checkpoint()
        if self.stop_reason is None:
            f = next((f for f in self.stop_files if f.exists()), None)
            if f is not None:
                self.stop_reason = f"{f} appeared"
        if self.stop_reason is not None:
            raise Interrupted(self.stop_reason)

    # -- the run -----------------------------------------------------------------------------
    def start(self, resume: bool) -> None:
        state = mesh = None
        if resume:
            f = self.out / CHECKPOINT
            try:
                state, mesh = checkpoint.load(f)
            except checkpoint.CheckpointError as err:
                raise OutputDirError(f"cannot resume: {err}") from None
            # a run may be continued with a later t_max or a_stop, nothing else changed
            if not describes(state["config"], self.config, RESUME_FREE):
                diff = "; ".join(config_diff(state["config"], self.config.to_dict(),
                                             RESUME_FREE))
                raise OutputDirError(f"cannot resume: {f} belongs to another configuration "
                                     f"({diff})")
            results.write_json(self.out / "config.json", self.config.to_dict())
        self.case = case_for(self.config, mesh=mesh)
        self.stepper = Stepper(self.case.problem, self.config.solver, on_step=self._on_step,
                               t0=self.case.t_start, extra_measure=self.case.measure_extra)
        if state is not None:
            self.stepper.restore(state["stepper"])
            self.case.problem.set_state(state["problem"])
            self.case.set_state(state["case"])
            self.case.problem.model.set_field_arrays(state["fields"])
            self.phase_index = state["phase_index"]
            self.phase_started = state["phase_started"]
            self.wall_before = state.get("wall_time", 0.0)
            self._reopen_last_phase()
        if self.out is not None:
            self.history_file = results.HistoryWriter(self.out / "history.csv")
            if state is not None:
                self.history_file.restore(self.stepper.history)
            self.fields = FieldOutput(self.case, self.out, self.config.output)
        self.progress = RunProgress(self.case, self.name, bar=self.show_bar)

    def _reopen_last_phase(self):
        """A finished run resumed with a later limit: if its last phase ended at its old
        ``t_end``, or by a stop condition that no longer holds (``a_stop`` moved further), and the
        new ``t_end`` lies further, continue it."""
        phases = self.case.phases()
        if self.phase_index < len(phases) or not self.stepper.history:
            return
        last, st = phases[-1], self.stepper
        if st.t >= last.t_end * (1 - 1e-14) - 1e-14:
            return
        if last.stop is not None and last.stop(st.history[-1], st):
            return
        self.phase_index, self.phase_started = len(phases) - 1, True

    def execute(self) -> dict:
        phases = self.case.phases()
        try:
            while self.phase_index < len(phases):
                phase = phases[self.phase_index]
                fresh = not self.phase_started
                if fresh:
                    # the phase's viscous mode first: begin_phase may book energies in it
                    self.stepper.model.set_viscous_mode(phase.viscous, self.stepper.dt_next)
                    self.case.begin_phase(self.phase_index, self.stepper)
                    self.phase_started = True
                self.stepper.run_phase(phase, fresh=fresh)
                self.phase_index += 1
                self.phase_started = False
        except StepFailure as err:
            summary = self._summary("failed", reason=str(err))
            self.checkpoint()
            self._write_summary(summary)
            LOG.error(f"{self.name + ': ' if self.name else ''}run failed: {err}")
            raise
        except Interrupted as err:
            summary = self._summary("interrupted", reason=str(err))
            self.checkpoint()
            self._write_summary(summary)
            LOG.warning(f"{self.name + ': ' if self.name else ''}run interrupted ({err}) at "
                        f"step {self.stepper.step}, t = {self.stepper.t:.6g}: checkpoint and "
                        f"summary written; `ngvpf resume {self.out}` continues it")
            raise
        finally:
            if self.history_file is not None:
                self.history_file.close()
            self.progress.close()
        summary = self._summary("ok")
        self.checkpoint()
        if self.out is not None:
            h = self.stepper.history
            self.fields.at_end(h[-1] if h else None, self.case.problem._u_prev,
                               h[-1]["dt"] if h else 0.0)
            self.case.write_outputs(self.stepper, self.out)
        self._write_summary(summary)
        return summary

    def _summary(self, status: str, reason: str = "") -> dict:
        st = self.stepper
        h = st.history
        model = self.case.problem.model
        out = {"status": status, "reason": reason, "kind": self.config.kind,
               "steps": st.step, "t_end": st.t,
               "wall_time_s": self.wall_before + time.perf_counter() - self.wall0,
               "dofs": model.dofs(),
               "staggered_per_step": float(np.mean([r["staggered"] for r in h])) if h else 0.0,
               "newton_per_step": float(np.mean([r["newton"] for r in h])) if h else 0.0,
               "compile": model.compile_used,
               "performance": {**performance(h), "checkpoint_s": self.checkpoint_time,
                               "checkpoints": self.checkpoints,
                               "checkpoint_mb": self.checkpoint_bytes / 1e6}}
        try:
            out.update(self.case.summarize(st))
        except Exception as err:  # a failed run may not have what the summary needs
            if status == "ok":
                raise
            out["summary_error"] = repr(err)
        if self.config.physical is not None:
            out["physical"] = summary_physical(out, self.case.SUMMARY_UNITS,
                                               self.config.physical)
        out["provenance"] = provenance(self.started)
        return out

    def _write_summary(self, summary: dict):
        if self.out is not None:
            results.write_json(self.out / "summary.json", summary)


def performance(history) -> dict:
    """Machine-dependent figures of a run: wall time per step split into assembly,
    factorisation and solves, Cv update and damage step (summed over the history, so over the
    interrupted and resumed parts alike), per phase and in total, and the peak resident memory
    of this process (of the resumed process after a resume)."""
    keys = ("t_assembly", "t_factorisation", "t_cv_update", "t_damage", "t_wall")
    phases = {}
    for r in history:
        p = phases.setdefault(r["phase"], {"steps": 0, **{k: 0.0 for k in keys}})
        p["steps"] += 1
        for k in keys:
            p[k] += float(r.get(k, 0.0))
    total = {"steps": len(history), **{k: sum(p[k] for p in phases.values()) for k in keys}}
    return {"phases": phases, "total": total,
            "peak_memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def run(config, out=None, *, overwrite=False, resume=False, checkpoint_every=200,
        checkpoint_seconds=60.0, log=None, threads=None, progress=False,
        name="", stop_files=()) -> RunResult:
    """Run ``config`` (a run configuration from :mod:`ngvpf.params`) into ``out``.

    Returns a :class:`RunResult`; its summary is also written to ``out/summary.json``.  Raises
    :class:`~ngvpf.stepper.StepFailure` after writing a failed summary and a checkpoint, and
    :class:`Interrupted` after a signal (SIGTERM, SIGINT) or the appearance of ``out/STOP``
    or one of ``stop_files``, with a checkpoint and an ``interrupted`` summary.
    ``threads``: NGSolve task-manager threads (default: ``$NGVPF_THREADS`` or all cores; 1
    switches it off).  ``progress``: a progress bar on a terminal; ``log``: a callable that
    gets every history row.  Checkpoints are written every ``checkpoint_every`` steps and
    every ``checkpoint_seconds`` of wall time.
    """
    resumed = False
    if out is not None:
        resumed = _prepare_dir(Path(out), config, overwrite, resume)
    r = Run(config, out, checkpoint_every, checkpoint_seconds, log, progress, name, stop_files)
    with log_to_file(None if out is None else Path(out) / "run.log"), task_manager(threads), \
            stop_on_signals(r):
        LOG.info(f"{name + ': ' if name else ''}{'resuming' if resumed else 'starting'} a "
                 f"{config.kind} run" + (f" in {out}" if out is not None else ""))
        r.start(resumed)
        summary = r.execute()
        LOG.info(f"{name + ': ' if name else ''}{summary['status']}: {summary['steps']} steps, "
                 f"{summary['wall_time_s']:.1f} s")
    return RunResult(summary, r.stepper.history, r.case, r.stepper)


@contextlib.contextmanager
def on_signals(first: Callable[[str], None]) -> Iterator[None]:
    """While in the block, the first SIGTERM or SIGINT calls ``first(name)`` (which asks the
    work to end after its current step); a second one stops the process at once, as that
    signal's default would.  Only in the main thread (where Python delivers signals);
    elsewhere, e.g. in a Dask worker's thread, the stop files do the same."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signalled = []

    def handler(signum, frame):
        if signalled:                              # the second one: at once
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        signalled.append(signum)
        first(signal.Signals(signum).name)
    old = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def stop_on_signals(r: Run) -> contextlib.AbstractContextManager:
    """SIGTERM and SIGINT end the run ``r`` after its current step (``r.stop_reason``); a second
    one stops the process at once (:func:`on_signals`)."""
    def first(name):
        r.stop_reason = f"{name} received"
        LOG.warning(f"{name}: the run ends after its current step, with a checkpoint (a "
                    f"second {name} stops it at once)")
    return on_signals(first)


def ngsolve_threads() -> int:
    """The number of threads NGSolve's task manager starts with (``ngs.GetNumThreads()``
    says 1 outside a task manager, whatever that number is): all cores, ``$NGS_NUM_THREADS``
    or what ``ngs.SetNumThreads`` last set.  Enters a task manager for a moment (5 ms)."""
    with ngs.TaskManager():
        return ngs.GetNumThreads()


def task_manager(threads=None) -> contextlib.AbstractContextManager[None]:
    """NGSolve's task manager with ``threads`` threads (default: ``$NGVPF_THREADS`` or all
    cores), or no task manager for ``threads = 1``.

    Either way NGSolve's thread count is set to ``threads`` for the duration and restored
    after.  For one thread that matters: without a task manager, NGSolve's sparse Cholesky
    factorisation starts one of its own with the default count (all cores), and beside another
    busy process (a sweep with one run per core) its threads wait for each other
    (``bench/threads.py``; docs/performance.md)."""
    n = threads if threads is not None else int(os.environ.get("NGVPF_THREADS",
                                                               os.cpu_count() or 1))

    @contextlib.contextmanager
    def ctx():
        before = ngsolve_threads()
        ngs.SetNumThreads(max(int(n), 1))
        try:
            if n <= 1:
                yield
            else:
                with ngs.TaskManager():
                    yield
        finally:
            ngs.SetNumThreads(before)
    return ctx()


@dataclass
class RunResult:
    """What :func:`run` returns: the summary (as written to summary.json), the history rows,
    the case (problem, fields) and the stepper."""

    summary: dict
    history: list
    case: object
    stepper: object
