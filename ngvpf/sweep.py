"""Many runs: a case store of run directories, per-run locks, and execution one after another
or in parallel on Dask.

A *case store* is a directory with one run directory per named case (``ROOT/<name>/``, each
with its ``config.json``, ``history.csv``, ``summary.json`` and checkpoint).  :func:`run_many`
runs a set of named configurations into it:

* a case whose directory holds a finished run of the same configuration (``summary.json``
  with status ``ok`` or ``failed``) is not run again, its summary is read;
* an interrupted one (a checkpoint of the same configuration and no final summary, or a
  summary with status ``interrupted``) is resumed; one killed before its first checkpoint
  starts over;
* each case holds an exclusive lock on ``ROOT/<name>/.lock`` (``fcntl.lockf``, which also
  works on NFS with a lock daemon) while it runs, so that two sweeps started on the same store
  never run a case twice: the second waits for the first and then reads its summary.

A signal (SIGTERM, SIGINT) to the process that runs the cases ends them cleanly after their
current step (each with a checkpoint and an ``interrupted`` summary) and starts no further
case; ``ROOT/STOP`` does the same from outside (e.g. a file written on another node).

With ``jobs = 1`` and no scheduler the cases run in this process, one after another.
Otherwise they are independent tasks on Dask (``distributed``): a local cluster of ``jobs``
single-threaded worker processes, an existing scheduler (``scheduler = "tcp://host:8786"``),
or workers submitted as batch jobs by ``dask-jobqueue`` (``cluster = "slurm"`` or ``"pbs"``);
the runs expected to take longest start first (:func:`expected_cost`).
:func:`sweep` is the grid version (``ngvpf sweep``): the product of value lists of
configuration keys, with every run's summary gathered into ``OUT/sweep.csv``.
"""
from __future__ import annotations

import fcntl
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Iterable, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import config as cfgio
from . import results
from .params import RESUME_FREE, TIME_LIMIT, describes, run_from_dict
from .progress import LOG

if TYPE_CHECKING:
    from collections.abc import Iterator

    from dask_jobqueue import JobQueueCluster
    from distributed import Client
    from distributed.deploy import Cluster


class SweepError(ValueError):
    """A sweep that cannot be run as asked (a key given twice, another sweep in the
    directory)."""


# ---------------------------------------------------------------------------------------------
# the case store
# ---------------------------------------------------------------------------------------------
def same_config(path: Path, config, free=()) -> bool:
    """``path/config.json`` describes ``config`` up to the fields ``free``."""
    f = Path(path) / "config.json"
    try:
        return f.exists() and describes(results.read_json(f), config, free)
    except ValueError:          # an unreadable file describes nothing
        return False


def finished_same_run(path: Path, config, statuses=("ok",)) -> bool:
    """``path`` holds a finished run (its status in ``statuses``) of ``config``: the same
    configuration up to the output settings, or one that also differs in ``t_max`` and ended
    before either time limit (at ``a_stop``, or with the crack arrested)."""
    path = Path(path)
    f, c = path / "summary.json", path / "config.json"
    if not (f.exists() and c.exists()):
        return False
    try:
        s, stored = results.read_json(f), results.read_json(c)
    except ValueError:
        return False
    if s.get("status") not in statuses:
        return False
    free = tuple(k for k in RESUME_FREE if k[0] == "output")
    if describes(stored, config, free):
        return True
    ended = s.get("reached_a_stop") or s.get("arrested")     # not by the time limit
    return bool(ended) and describes(stored, config, TIME_LIMIT + free)


def finished_run(root: Path, config, free=(("loading", "a_stop"),) + TIME_LIMIT) -> Path | None:
    """The finished run (status ``ok``) under ``root`` that describes ``config`` up to the
    fields ``free`` (by default the crack length and the time that end a cutting run), the one
    that got furthest (``a_final``) if several do; ``None`` if there is none.  Lets a study
    plot the cases that have been run, full or shortened."""
    best, best_a = None, -math.inf
    root = Path(root)
    if not root.is_dir():
        return None
    free = tuple(free) + tuple(k for k in RESUME_FREE if k[0] == "output")
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        f, c = d / "summary.json", d / "config.json"
        try:
            if not (f.exists() and c.exists() and describes(results.read_json(c), config, free)):
                continue
            s = results.read_json(f)
        except ValueError:
            continue
        a = s.get("a_final") or 0.0
        if s.get("status") == "ok" and a > best_a:
            best, best_a = d, a
    return best


def collect_cases(cases: Mapping[str, Any], root: Path) -> dict:
    """``name -> summary`` of the cases that have a finished run under ``root``
    (:func:`finished_run`); each summary gains ``run_dir``.  Missing cases are logged."""
    out = {}
    for name, cfg in cases.items():
        d = finished_run(root, cfg)
        if d is None:
            LOG.info(f"[{name}] no finished run under {root}: left out")
            continue
        out[name] = {**results.read_json(d / "summary.json"), "run_dir": str(d)}
        LOG.info(f"[{name}] from {d}")
    return out


@contextmanager
def run_lock(run_dir: Path) -> Iterator[None]:
    """Hold the exclusive lock of a run directory (waiting for another process that holds
    it)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    fd = os.open(run_dir / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            LOG.info(f"{run_dir} is being run by another process: waiting for it")
            fcntl.lockf(fd, fcntl.LOCK_EX)
        yield
    finally:
        try:
            fcntl.lockf(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)


def execute_case(config: Mapping | Any, run_dir: str | Path, threads: int | None = None,
                 overwrite: bool = False, progress: bool = False, name: str = "",
                 checkpoint_every: int = 200, checkpoint_seconds: float = 60.0,
                 stop_root: bool = False) -> dict:
    """Run one case into ``run_dir`` under its lock and return its summary (with ``run_dir``
    and ``reused``: whether a finished run was read instead).  ``config`` is a run
    configuration or its dict (what a Dask task carries).  A run that fails returns its
    summary with status ``failed``, an interrupted one ``interrupted``; a directory that
    cannot be used, status ``error``.  ``stop_root``: the case store's ``STOP`` file stops the
    run too, and keeps it from starting."""
    from .runner import CHECKPOINT, STOP_FILE, Interrupted, OutputDirError, run
    from .stepper import StepFailure
    cfg = run_from_dict(config) if isinstance(config, Mapping) else config
    run_dir = Path(run_dir)
    sweep_stop = run_dir.parent / STOP_FILE
    with run_lock(run_dir):
        if not overwrite and finished_same_run(run_dir, cfg, ("ok", "failed")):
            s = results.read_json(run_dir / "summary.json")
            return {**s, "run_dir": str(run_dir), "reused": True}
        if stop_root and sweep_stop.exists():
            return {"status": "interrupted", "reason": f"{sweep_stop}: not started",
                    "run_dir": str(run_dir), "reused": False}
        same = same_config(run_dir, cfg, RESUME_FREE)
        resume = same and not overwrite
        if same and not (run_dir / CHECKPOINT).exists():
            LOG.info(f"[{name}] {run_dir} holds an interrupted run without a checkpoint: "
                     f"starting it over")
        try:
            res = run(cfg, run_dir, overwrite=overwrite, resume=resume, threads=threads,
                      progress=progress, name=name, checkpoint_every=checkpoint_every,
                      checkpoint_seconds=checkpoint_seconds,
                      stop_files=[sweep_stop] if stop_root else [])
            summary = res.summary
        except (StepFailure, Interrupted):
            summary = results.read_json(run_dir / "summary.json")
        except OutputDirError as err:
            summary = {"status": "error", "reason": str(err)}
    return {**summary, "run_dir": str(run_dir), "reused": False}


def _task(config_dict: dict, run_dir: str, threads: int, overwrite: bool, name: str,
          checkpoint_every: int, checkpoint_seconds: float) -> dict:
    """A Dask task: one case on one worker (its own log lines, no progress bar)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    return execute_case(config_dict, run_dir, threads=threads, overwrite=overwrite, name=name,
                        checkpoint_every=checkpoint_every,
                        checkpoint_seconds=checkpoint_seconds, stop_root=True)


def _signals_stop(root: Path):
    """In the main thread: SIGTERM and SIGINT write ``root/STOP`` (the runs end after their
    current step, no further one starts); a second signal stops at once."""
    from .runner import STOP_FILE, on_signals
    stop = Path(root) / STOP_FILE

    def first(name):
        stop.parent.mkdir(parents=True, exist_ok=True)
        stop.write_text(f"{name}\n")
        LOG.warning(f"{name}: the runs end after their current step and no further one "
                    f"starts (a second {name} stops at once)")
    return on_signals(first)


# ---------------------------------------------------------------------------------------------
# Dask
# ---------------------------------------------------------------------------------------------
def make_client(jobs: int = 2, scheduler: str | None = None, cluster: str | None = None,
                cluster_options: Mapping[str, Any] | None = None) -> tuple[Client, Cluster | None]:
    """A ``distributed.Client`` and the cluster it owns (``None`` for an existing scheduler):
    a local cluster of ``jobs`` single-threaded worker processes, the scheduler at the address
    ``scheduler``, or ``jobs`` single-core batch jobs of ``dask-jobqueue`` (``cluster`` =
    ``"slurm"`` or ``"pbs"``, with ``cluster_options`` such as ``queue``, ``account``,
    ``walltime``, ``memory``, ``job_extra_directives``)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:       # pragma: no cover (a dependency)
        raise RuntimeError("parallel runs need dask's 'distributed' package: pip install "
                           "distributed") from err
    if scheduler:
        return Client(scheduler), None
    # every worker single-threaded, whatever starts it (a worker process inherits this)
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    os.environ["NGVPF_THREADS"] = "1"
    if cluster:
        c = jobqueue_cluster(cluster, cluster_options or {})
        c.scale(jobs=jobs)
        return Client(c), c
    c = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                     dashboard_address=None, silence_logs=40)
    return Client(c), c


def jobqueue_cluster(kind: str, options: Mapping[str, Any]) -> JobQueueCluster:
    """A ``dask_jobqueue`` cluster of single-core workers (one run each at a time) whose jobs
    start with one thread for BLAS and NGSolve and with this Python."""
    try:
        import dask_jobqueue
    except ImportError as err:
        raise RuntimeError("--cluster needs the dask-jobqueue package: pip install "
                           "'ngvpf[cluster]' (or dask-jobqueue)") from err
    classes = {"slurm": dask_jobqueue.SLURMCluster, "pbs": dask_jobqueue.PBSCluster}
    if kind not in classes:
        raise ValueError(f"--cluster {kind!r}: one of {sorted(classes)}")
    opts = {"cores": 1, "processes": 1, "memory": "4GB", "walltime": "04:00:00",
            "python": sys.executable,
            "job_script_prologue": ["export OPENBLAS_NUM_THREADS=1", "export NGVPF_THREADS=1"],
            **{k: v for k, v in options.items() if v is not None}}
    return classes[kind](**opts)


def expected_cost(config) -> float:
    """A rough ordering key for the time a run takes (larger: longer), by which the parallel
    runs of :func:`run_many` are started, longest first, so that a long run started last does
    not leave the other workers idle at the end.

    For a cutting run, ``tau (1 + beta)``: the time the material behind the tip takes to relax,
    in units of ``tau_d``; the slower crack of a large one needs more time steps, which are
    bounded by ``dt_max``.  Every other run: 0 (the given order is kept).
    """
    if getattr(config, "kind", None) == "cutting":
        m = config.material
        return m.tau * (1.0 + m.beta)
    return 0.0


def run_many(cases: Mapping[str, Any], root: Path, *, jobs: int = 1, client=None,
             scheduler: str | None = None, cluster: str | None = None,
             cluster_options: Mapping[str, Any] | None = None, threads: int | None = None,
             overwrite: bool = False, progress: bool = False, checkpoint_every: int = 200,
             checkpoint_seconds: float = 60.0) -> dict:
    """Run every ``name -> config`` of ``cases`` into ``root/name``; returns the summaries in
    the order of ``cases`` (see the module docstring).  ``threads``: NGSolve threads per run
    (default: all cores in this process, 1 on Dask workers)."""
    from .runner import STOP_FILE
    root = Path(root)
    names = list(cases)
    parallel = client is not None or scheduler is not None or cluster is not None or jobs > 1
    out = {}
    t0 = time.perf_counter()
    stop = root / STOP_FILE
    if stop.exists():               # a stop of an earlier session
        stop.unlink()

    def report(i, name, s):
        what = "reused" if s.get("reused") else f"{s.get('wall_time_s', 0.0):.0f} s"
        LOG.info(f"[{i}/{len(names)}] {name}: {s.get('status')} "
                 f"({what}, {s.get('steps', '-')} steps)"
                 + (f": {s.get('reason')}" if s.get("status") != "ok" else ""))
    if not parallel:
        for i, name in enumerate(names, 1):
            LOG.info(f"[{i}/{len(names)}] {name} -> {root / name}")
            out[name] = execute_case(cases[name], root / name, threads=threads,
                                     overwrite=overwrite, progress=progress, name=name,
                                     checkpoint_every=checkpoint_every,
                                     checkpoint_seconds=checkpoint_seconds, stop_root=True)
            report(i, name, out[name])
            if out[name].get("status") == "interrupted":
                for rest in names[i:]:
                    out[rest] = {"status": "interrupted", "reason": "not started",
                                 "run_dir": str(root / rest)}
                break
        return out
    from distributed import as_completed
    own = None
    if client is None:
        client, own = make_client(jobs, scheduler, cluster, cluster_options)
    try:
        with _signals_stop(root):
            # the longest runs first (Dask runs higher priorities first; stable among equals)
            order = sorted(names, key=lambda n: -expected_cost(cases[n]))
            futures = {client.submit(_task, cases[n].to_dict(), str(root / n), threads or 1,
                                     overwrite, n, checkpoint_every, checkpoint_seconds,
                                     key=f"ngvpf-{n}-{time.time_ns()}", pure=False,
                                     priority=len(order) - i): n
                       for i, n in enumerate(order)}
            workers = len(client.scheduler_info().get("workers", {}))
            LOG.info(f"{len(names)} runs on Dask, {workers} worker(s) now")
            for i, fut in enumerate(as_completed(futures), 1):
                n = futures[fut]
                try:
                    out[n] = fut.result()
                except Exception as err:     # a worker died: the run can be resumed later
                    out[n] = {"status": "error", "reason": f"{type(err).__name__}: {err}",
                              "run_dir": str(root / n)}
                report(i, n, out[n])
    finally:
        if own is not None:
            client.close()
            own.close()
    LOG.info(f"{len(names)} runs in {time.perf_counter() - t0:.0f} s")
    return {n: out[n] for n in names}


# ---------------------------------------------------------------------------------------------
# grids
# ---------------------------------------------------------------------------------------------
def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "-".join(_fmt(x) for x in v)
    return str(v)


def run_names(keys: list[str], combos: list[tuple]) -> list[str]:
    """Directory names of the grid points: ``<last part of key><value>`` joined by ``_``
    (the whole key, dots as ``-``, where two keys end alike)."""
    last = [k.rsplit(".", 1)[-1] for k in keys]
    short = [k.replace(".", "-") if last.count(s) > 1 else s for k, s in zip(keys, last)]
    return ["_".join(f"{s}{_fmt(v)}" for s, v in zip(short, combo)) or "run"
            for combo in combos]


def grid_configs(base, grid: Iterable[tuple[str, list]]) -> tuple[list[str], dict, list]:
    """``(keys, name -> config, combos)`` of the product of ``grid`` (``(key, values)``) over
    ``base``; every configuration is validated here, before any run."""
    grid = list(grid)
    keys = [k for k, _ in grid]
    if len(set(keys)) != len(keys):
        raise SweepError(f"--grid: a key is given twice: {keys}")
    combos = list(itertools.product(*[vals for _, vals in grid]))
    configs = {}
    for name, combo in zip(run_names(keys, combos), combos):
        configs[name] = cfgio.changed(base, list(zip(keys, combo)))
    return keys, configs, combos


def flat_summary(summary: Mapping) -> dict:
    """The scalar values of a summary (and of its ``physical`` block, as
    ``physical.<key> [unit]``) for one row of a table."""
    row = {}
    for k, v in summary.items():
        if isinstance(v, (bool, int, float, str)) or v is None:
            row[k] = v
    phys = summary.get("physical")
    if isinstance(phys, Mapping):
        for k, v in phys.items():
            if isinstance(v, Mapping) and "value" in v:
                row[f"physical.{k} [{v.get('unit', '')}]"] = v["value"]
    return row


def write_table(path: Path, keys: list[str], names: list[str], combos: list[tuple],
                summaries: Mapping[str, Mapping]) -> list[dict]:
    """``sweep.csv``: one row per run, its grid values first, then its summary's scalars."""
    rows = []
    for name, combo in zip(names, combos):
        s = summaries.get(name, {})
        rows.append({"run": name, **{k: _fmt(v) for k, v in zip(keys, combo)},
                     **{k: v for k, v in flat_summary(s).items() if k not in keys}})
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    results.write_csv(path, rows, cols)
    return rows


def sweep(base, grid: Iterable[tuple[str, list]], out: Path, **run_options) -> list[dict]:
    """Run the product of ``grid`` over the configuration ``base`` into ``out/<name>/`` and
    write ``out/sweep.csv`` and ``out/sweep.json``; ``run_options`` go to :func:`run_many`.
    Returns the rows of ``sweep.csv``."""
    out = Path(out)
    keys, configs, combos = grid_configs(base, grid)
    names = list(configs)
    spec = {"base": base.to_dict(), "keys": keys,
            "runs": {n: list(c) for n, c in zip(names, combos)}}
    old = out / "sweep.json"
    if old.exists() and not run_options.get("overwrite"):
        stored = results.read_json(old)
        if stored != json.loads(json.dumps(results._jsonable(spec))):
            raise SweepError(f"{out} holds another sweep (sweep.json: keys {stored.get('keys')}, "
                             f"{len(stored.get('runs', {}))} runs); choose another --out or "
                             f"pass --overwrite")
    out.mkdir(parents=True, exist_ok=True)
    results.write_json(old, spec)
    summaries = run_many(configs, out, **run_options)
    rows = write_table(out / "sweep.csv", keys, names, combos, summaries)
    LOG.info(f"{len(rows)} rows -> {out / 'sweep.csv'}")
    return rows
