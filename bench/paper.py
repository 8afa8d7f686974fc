"""The whole paper, timed: every study as a user runs it, per study and in all.

Runs ``ngvpf study NAME --jobs N`` for each study (in the order of ``ngvpf study all``), each
in its own process, and reports per study the runs it computed and reused, their steps, the
study's wall time, the peak memory of its largest process and the sum of its runs' own wall
times, and the whole-paper total.  With several ``--variant`` the same studies run in each
configuration, study by study (the variants of one study one after another, so that a drift of
the machine's speed falls on both), each variant with its own case store; the report gives
each study's measured values (speeds, tearing energies, onset and peak values) in every
variant and their largest relative difference from the first variant.

    OPENBLAS_NUM_THREADS=1 python bench/paper.py [--studies all|NAME,...] [--jobs 2]
        [--variant NAME [STUDY_PATTERN:]KEY=VALUE ...] ... [--quick] [--out DIR]
        [study options ...]

A variant is a name and changes of configuration keys for the studies whose name matches the
pattern (``fnmatch``; no pattern: every study), e.g. the step bound of an older default for
the cutting studies only::

    python bench/paper.py --studies cutting_tau_beta \\
        --variant default --variant dtmax0.2 'cutting*:solver.steps.dt_max=0.2'

``env:NAME=VALUE`` sets an environment variable of the variant's processes, e.g.
``--variant no-cache env:NGVPF_COMPILE_CACHE=0`` (every run compiles its forms anew).
Without ``--variant``: one variant ``default``.  Study options after the known ones go to
every study (e.g. ``--set loading.a_stop=30``).  Writes ``DIR/bench_paper.json`` (rewritten
after every study, so an interrupted benchmark keeps what it measured) and prints the table.
A shared machine is noisy: run it alone, and quote the figures with the machine's load.
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: the summary values of a run compared between variants
COMPARED = ("steady_speed", "tearing_energy", "peak_stress", "peak_stretch", "onset_stretch",
            "apparent_time")


def parse_variant(items: list[str]) -> tuple[str, list[tuple[str, str]]]:
    """``["dtmax0.2", "cutting*:solver.steps.dt_max=0.2"]`` -> ``("dtmax0.2", [("cutting*",
    "solver.steps.dt_max=0.2")])``; an environment variable of the studies' processes is
    given as ``env:NAME=VALUE`` (pattern ``"env"``)."""
    name, *changes = items
    out = []
    for c in changes:
        if "=" not in c:
            raise SystemExit(f"--variant {name}: {c!r} is not [STUDY_PATTERN:]KEY=VALUE or "
                             f"env:NAME=VALUE")
        head, _, _ = c.partition("=")
        pattern, sep, _ = head.rpartition(":")
        out.append((pattern if sep else "*", c[len(pattern) + 1:] if sep else c))
    return name, out


def study_names(text: str) -> list[str]:
    from ngvpf.studies import PAPER_STUDIES, STUDIES
    if text == "all":
        return list(PAPER_STUDIES)
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in STUDIES]
    if bad:
        raise SystemExit(f"--studies: no study {bad}; the studies are {list(STUDIES)}")
    return names


def run_summaries(out: Path) -> dict:
    """``case -> summary`` of the runs of a study directory (``study.json``; a single-run
    study is its own run)."""
    if not (out / "study.json").exists():
        f = out / "summary.json"
        return ({out.name: {**json.loads(f.read_text()), "_mtime": f.stat().st_mtime}}
                if f.exists() else {})
    info = json.loads((out / "study.json").read_text())
    rows = {}
    for name, run_dir in info["cases"].items():
        f = Path(run_dir) / "summary.json" if run_dir else None
        if f is not None and f.exists():
            rows[name] = {**json.loads(f.read_text()), "_mtime": f.stat().st_mtime}
    return rows


def time_study(name: str, out: Path, cases: Path, jobs: int, sets: list[str],
               extra: list[str], env: dict | None = None) -> dict:
    """Run one study in its own process: wall time, exit code and the peak resident memory
    of the largest process of its tree (``wait4``: the study process, its Dask workers)."""
    from ngvpf.studies import STUDIES
    study = STUDIES[name]
    cmd = [sys.executable, "-m", "ngvpf.cli", "study", name, "--out", str(out), "--quiet",
           *extra, *[a for s in sets for a in ("--set", s)]]
    if not study.single:
        cmd += ["--jobs", str(jobs)]
    else:
        cmd += ["--threads", str(jobs)]
    if study.shared_cases:
        cmd += ["--cases", str(cases)]
    print(" ".join(cmd), flush=True)
    t0 = time.time()
    p = subprocess.Popen(cmd, env={**os.environ, "OPENBLAS_NUM_THREADS": "1", **(env or {})})
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    wall = time.time() - t0
    runs = run_summaries(out)
    new = {n: s for n, s in runs.items() if s.get("_mtime", t0) >= t0 - 1.0}
    return {
        "exit_code": p.returncode, "wall_s": wall,
        "process_peak_mb": usage.ru_maxrss / 1024,
        "runs": len(runs), "runs_computed": len(new), "runs_reused": len(runs) - len(new),
        "steps": sum(int(s.get("steps") or 0) for s in new.values()),
        "runs_wall_s": sum(float(s.get("wall_time_s") or 0.0) for s in new.values()),
        "run_peak_mb": max((float((s.get("performance") or {}).get("peak_memory_mb") or 0.0)
                            for s in new.values()), default=None),
        "failed": sorted(n for n, s in runs.items() if s.get("status") not in ("ok", None)),
        "values": {n: {k: s[k] for k in COMPARED if isinstance(s.get(k), (int, float))}
                   for n, s in runs.items()},
    }


def differences(rows: dict, first: str) -> dict:
    """Per variant, the largest relative difference of each compared value from ``first``
    over the runs both have."""
    base = rows[first]["values"]
    out = {}
    for v, r in rows.items():
        if v == first:
            continue
        worst = {}
        for case in set(base) & set(r["values"]):
            for k, y in base[case].items():
                x = r["values"][case].get(k)
                if x is not None and y and math.isfinite(x) and math.isfinite(y):
                    worst[k] = max(worst.get(k, 0.0), abs(x / y - 1.0))
        out[v] = worst
    return out


def table(report: dict) -> str:
    lines = [f"{'study':22s} {'variant':12s} {'runs':>9s} {'steps':>7s} {'wall s':>8s} "
             f"{'runs s':>8s} {'peak MB':>8s}  moved (largest relative difference)"]
    for name, rows in report["studies"].items():
        moved = report["moved"].get(name, {})
        for v, r in rows.items():
            dv = ", ".join(f"{k} {x:.2%}" for k, x in moved.get(v, {}).items())
            peak = max(r["process_peak_mb"], r["run_peak_mb"] or 0.0)
            lines.append(f"{name:22s} {v:12s} {r['runs_computed']:>4d}+{r['runs_reused']:<4d} "
                         f"{r['steps']:>7d} {r['wall_s']:>8.0f} {r['runs_wall_s']:>8.0f} "
                         f"{peak:>8.0f}  {dv}" + (f"  FAILED {r['failed']}" if r["failed"]
                                                   else ""))
    for v, t in report["total_wall_s"].items():
        lines.append(f"{'whole paper':22s} {v:12s} {'':9s} {'':7s} {t:>8.0f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--studies", default="all", help="'all' or comma-separated study names")
    ap.add_argument("--jobs", type=int, default=2,
                    help="parallel runs of a study (threads of a single-run study)")
    ap.add_argument("--variant", nargs="+", action="append", default=None,
                    metavar=("NAME", "CHANGE"),
                    help="a configuration to time: a name and its changes, each "
                         "[STUDY_PATTERN:]KEY=VALUE or env:NAME=VALUE (repeatable)")
    ap.add_argument("--out", type=Path, default=Path("results") / "bench_paper",
                    help="where the studies and bench_paper.json go (default: %(default)s)")
    ap.add_argument("--quick", action="store_true", help="every study's --quick form")
    a, extra = ap.parse_known_args(argv)
    if a.quick:
        extra = ["--quick", *extra]
    variants = dict(parse_variant(v) for v in (a.variant or [["default"]]))
    names = study_names(a.studies)
    report = {"jobs": a.jobs, "quick": a.quick, "extra": extra,
              "variants": {v: [f"{p}:{c}" for p, c in ch] for v, ch in variants.items()},
              "machine": {"cpus": os.cpu_count(), "load_at_start": os.getloadavg()},
              "studies": {}, "moved": {}, "total_wall_s": {}}
    a.out.mkdir(parents=True, exist_ok=True)
    from ngvpf.results import write_json
    for name in names:
        rows = {}
        for v, changes in variants.items():
            sets = [c for p, c in changes if p != "env" and fnmatch.fnmatch(name, p)]
            env = dict(c.split("=", 1) for p, c in changes if p == "env")
            rows[v] = time_study(name, a.out / v / name, a.out / v / "cutting_cases", a.jobs,
                                 sets, extra, env)
            rows[v].update(sets=sets, env=env)
        report["studies"][name] = rows
        report["moved"][name] = differences(rows, next(iter(variants)))
        report["total_wall_s"] = {v: sum(r[v]["wall_s"] for r in report["studies"].values())
                                  for v in variants}
        write_json(a.out / "bench_paper.json", report)
    print(table(report))
    failed = [(n, v) for n, rows in report["studies"].items() for v, r in rows.items()
              if r["exit_code"] != 0]
    if failed:
        print(f"studies that did not finish: {failed}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
