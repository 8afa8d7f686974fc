"""Shared plumbing of the study scripts: command line, one results directory per case,
skipping finished cases, and the study summary.

A study is a set of named run configurations; ``run_cases`` runs each into ``OUT/<name>``
with :func:`ngvpf.runner.run` (so every case has its config, history, summary and
checkpoint) and returns their summaries.  A case whose ``summary.json`` already says ``ok``
for the same configuration is not run again, so rerunning a study after an interruption
continues where it stopped.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from . import results
from .params import describes
from .runner import RESUME_FREE, TIME_LIMIT, OutputDirError, run


def study_parser(name: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"studies/{name}.py", description=description)
    p.add_argument("--quick", action="store_true",
                   help="reduced resolution for a fast check (not the converged settings)")
    p.add_argument("--out", type=Path, default=Path("results") / name,
                   help="output directory (default: results/%(prog)s)")
    p.add_argument("--overwrite", action="store_true", help="replace existing results")
    p.add_argument("--resume", action="store_true",
                   help="continue interrupted cases from their checkpoints")
    p.add_argument("--threads", type=int, default=None,
                   help="NGSolve threads (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--checkpoint-every", type=int, default=200, metavar="N",
                   help="write a checkpoint every N steps (and every 5 minutes)")
    return p


def same_config(path: Path, config, free=()) -> bool:
    f = path / "config.json"
    return f.exists() and describes(results.read_json(f), config, free)


def finished_same_run(path: Path, config) -> bool:
    """``path`` holds a finished run (status ``ok``) of ``config``: the same configuration, or
    one that differs only in ``t_max`` and ended before either time limit (at ``a_stop``, or
    with the crack arrested)."""
    f, c = path / "summary.json", path / "config.json"
    if not (f.exists() and c.exists()):
        return False
    s = results.read_json(f)
    if s.get("status") != "ok":
        return False
    stored = results.read_json(c)
    if describes(stored, config):
        return True
    ended = s.get("reached_a_stop") or s.get("arrested")     # not by the time limit
    return bool(ended) and describes(stored, config, TIME_LIMIT)


def progress_printer(name: str, every: int = 50):
    t0 = time.perf_counter()

    def log(row):
        if row["step"] % every == 0:
            print(f"  [{name}] step {row['step']:6d}  t = {row['t']:.5g}  dt = {row['dt']:.2e}  "
                  f"stagger {row['staggered']:3d}  ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    return log


def run_cases(cases: dict, out: Path, args) -> dict:
    """Run every ``name -> config`` of ``cases`` into ``out/name``; returns the summaries."""
    summaries = {}
    for name, cfg in cases.items():
        d = out / name
        done = d / "summary.json"
        if not args.overwrite and finished_same_run(d, cfg):
            print(f"[{name}] already done, reusing {done}")
            summaries[name] = results.read_json(done)
            continue
        resume = bool(args.resume and (d / "checkpoint.pkl").exists()
                      and same_config(d, cfg, RESUME_FREE))
        print(f"[{name}] running{' (resumed)' if resume else ''} -> {d}", flush=True)
        log = None if args.quiet else progress_printer(name)
        res = run(cfg, d, overwrite=args.overwrite, resume=resume, log=log,
                  threads=args.threads, checkpoint_every=args.checkpoint_every)
        summaries[name] = res.summary
        print(f"[{name}] {res.summary['status']}: {res.summary['steps']} steps, "
              f"{res.summary['wall_time_s']:.1f} s", flush=True)
    return summaries


def finished_run(root: Path, config, free=(("loading", "a_stop"),) + TIME_LIMIT):
    """The finished run (``summary.json`` status ``ok``) under ``root`` that describes
    ``config`` up to the fields ``free`` (``(section, field)`` pairs; by default the crack length
    and the time that end a cutting run), the one that got furthest (``a_final``) if several
    do; ``None`` if there is none.  Lets a study plot the cases that have been run, full or
    shortened."""
    best, best_a = None, -math.inf
    if not root.is_dir():
        return None
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        f, c = d / "summary.json", d / "config.json"
        if not (f.exists() and c.exists() and describes(results.read_json(c), config, free)):
            continue
        s = results.read_json(f)
        a = s.get("a_final") or 0.0
        if s.get("status") == "ok" and a > best_a:
            best, best_a = d, a
    return best


def collect_cases(cases: dict, root: Path) -> dict:
    """``name -> summary`` of the cases of ``cases`` that have a finished run under ``root``
    (:func:`finished_run`); the summary gains ``run_dir``.  Missing cases are listed."""
    out = {}
    for name, cfg in cases.items():
        d = finished_run(root, cfg)
        if d is None:
            print(f"[{name}] no finished run under {root}: left out")
            continue
        out[name] = {**results.read_json(d / "summary.json"), "run_dir": str(d)}
        print(f"[{name}] from {d}")
    return out


def write_study_summary(out: Path, summary: dict):
    results.write_json(out / "summary.json", summary)
    print(f"summary -> {out / 'summary.json'}")


def main_guard(fn):
    """Run a study's main; turn configuration and output-directory errors into a clean exit."""
    try:
        fn()
    except (OutputDirError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
