"""A study's cases run in parallel on Dask against the same cases one after another.

Runs ``ngvpf study STUDY`` twice, each in its own process and case store: with ``--jobs N``
(N single-threaded runs at a time on a local Dask cluster) and one case after another with
``--threads N`` (each run on N threads), and prints the wall time of each, the speed-up, and
the largest relative difference of the study's measured values between the two (the same
runs on other thread counts: round-off only).

    OPENBLAS_NUM_THREADS=1 python bench/sweep.py [--study cutting_tau_beta] [--jobs 2]
        [--order parallel,serial] [--out DIR] [--quick] [study options ...]

Study options after the known ones go to both runs (e.g. ``--betas 5 --taus 0.1,1``).  Writes
``DIR/bench_sweep.json`` (both wall times, per-case wall times and steps, the differences).
A shared machine is noisy: run it alone and quote the figures with the machine's load.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: the summary values compared between the two runs of the study
COMPARED = ("steady_speed", "tearing_energy", "peak_stress", "onset_stretch", "apparent_time")


def run_study(study: str, out: Path, extra: list[str], jobs: int | None,
              threads: int | None) -> float:
    """Wall time of ``ngvpf study`` into ``out`` (a fresh case store ``out/cases``)."""
    cmd = [sys.executable, "-m", "ngvpf.cli", "study", study, "--out", str(out), "--quiet",
           *extra]
    if jobs is not None:
        cmd += ["--jobs", str(jobs)]
    if threads is not None:
        cmd += ["--threads", str(threads)]
    if "--cases" not in extra:
        cmd += ["--cases", str(out / "cases")]
    print(" ".join(cmd), flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    return time.perf_counter() - t0


def case_rows(out: Path) -> dict:
    """``case -> summary`` of the cases of a study directory (``study.json``)."""
    info = json.loads((out / "study.json").read_text())
    rows = {}
    for name, run_dir in info["cases"].items():
        f = Path(run_dir) / "summary.json"
        if f.exists():
            rows[name] = json.loads(f.read_text())
    return rows


def compare(a: dict, b: dict) -> dict:
    """The largest relative difference of each compared value over the cases of both."""
    worst = {}
    for name in sorted(set(a) & set(b)):
        for k in COMPARED:
            x, y = a[name].get(k), b[name].get(k)
            if isinstance(x, float) and isinstance(y, float) and math.isfinite(x) and y:
                worst[k] = max(worst.get(k, 0.0), abs(x / y - 1.0))
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--study", default="cutting_tau_beta")
    ap.add_argument("--jobs", type=int, default=2,
                    help="parallel runs (and the threads of each serial run)")
    ap.add_argument("--order", default="parallel,serial",
                    help="which run goes first (the machine's state drifts)")
    ap.add_argument("--out", type=Path, default=Path("results") / "bench_sweep")
    ap.add_argument("--quick", action="store_true", help="the study's --quick form")
    a, extra = ap.parse_known_args(argv)
    if a.quick:
        extra = ["--quick", *extra]
    walls = {}
    for which in a.order.split(","):
        out = a.out / which
        if which == "parallel":
            walls[which] = run_study(a.study, out, extra, a.jobs, None)
        elif which == "serial":
            walls[which] = run_study(a.study, out, extra, None, a.jobs)
        else:
            ap.error(f"--order: parallel or serial, not {which!r}")
    rows = {w: case_rows(a.out / w) for w in walls}
    report = {"study": a.study, "jobs": a.jobs, "extra": extra, "wall_s": walls,
              "speedup": walls["serial"] / walls["parallel"] if len(walls) == 2 else None,
              "cases": {w: {n: {"wall_time_s": s.get("wall_time_s"), "steps": s.get("steps"),
                                "status": s.get("status")} for n, s in r.items()}
                        for w, r in rows.items()},
              "largest_relative_difference": (compare(rows["parallel"], rows["serial"])
                                              if len(rows) == 2 else None)}
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "bench_sweep.json").write_text(json.dumps(report, indent=2) + "\n")
    for w, t in walls.items():
        runs = rows[w]
        total = sum(s.get("wall_time_s") or 0.0 for s in runs.values())
        print(f"{w:8s} {t:8.0f} s wall for {len(runs)} runs (sum of the runs' own wall times "
              f"{total:.0f} s)")
    if report["speedup"]:
        print(f"speed-up of --jobs {a.jobs} over one after another on {a.jobs} threads: "
              f"x{report['speedup']:.2f}")
        print("largest relative difference of the measured values: "
              + ", ".join(f"{k} {v:.1e}" for k, v in report["largest_relative_difference"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
