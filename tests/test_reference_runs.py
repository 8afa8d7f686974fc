"""The reference speeds of :data:`ngvpf.problems.membrane.BAND_SPEEDS`, recomputed from the runs
that measured them.

A reference run takes hours (the viscous h 0.088 band: 8071 s on one thread), and ``results/``
is not kept, so each run that a table entry rests on keeps its ``config.json``,
``summary.json`` and ``crack.csv`` (t, a of the propagation phase) in
``tests/data/reference_runs/<run>/``.  The table's number must be the mean speed over
a in [31, 65] of that history, for the configuration that produced it.
"""
import json
from pathlib import Path

import pytest

from ngvpf import results
from ngvpf.measure import speed_over
from ngvpf.params import run_from_dict
from ngvpf.problems.membrane import BAND_SPEEDS

RUNS = sorted(p for p in (Path(__file__).parent / "data" / "reference_runs").iterdir()
              if p.is_dir())


def test_reference_runs_are_stored():
    # at least the viscous reference (structured h 0.088); an empty store would make the test
    # below vacuous
    assert any(p.name == "lam2_beta5_tau0.1_h0.088_struct_a65" for p in RUNS)


@pytest.mark.parametrize("run", RUNS, ids=lambda p: p.name)
def test_band_speed_is_the_stored_runs(run):
    cfg = run_from_dict(json.loads((run / "config.json").read_text()))
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["a_final"] >= 65.0
    g = cfg.geometry
    assert g.band_h_across in (None, g.band_h)          # the table holds square cells only
    key = (g.band_mesh, g.band_diagonal if g.band_mesh == "structured" else None, g.band_h)
    rows = results.read_csv(run / "crack.csv")
    v = speed_over([r["t"] for r in rows], [r["a"] for r in rows], 31.0, 65.0)
    # the table gives 4 decimals
    assert BAND_SPEEDS[cfg.material.tau][key] == pytest.approx(v, abs=5e-5)
