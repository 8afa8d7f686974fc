"""The reference speeds of :data:`ngvpf.problems.membrane.BAND_SPEEDS`,
:data:`~ngvpf.problems.membrane.CELL_SPEEDS` and :data:`~ngvpf.problems.membrane.ORDER_SPEEDS`,
recomputed from the runs that measured them.

A reference run takes hours (the viscous h 0.088 band: 8071 s on one thread), and ``results/``
is not kept, so each run that a table entry rests on keeps its ``config.json``,
``summary.json`` and ``crack.csv`` (t, a of the propagation phase) in
``tests/data/reference_runs/<run>/``.  A table's number must be the mean speed over its window
(a in [31, 65], or [31, 45] for the squares and rectangles of the cell fit and for the
higher-order displacements) of that history,
for the configuration that produced it, and every stored run must be in a table.
"""
import json
from pathlib import Path

import pytest

from ngvpf import results
from ngvpf.measure import speed_over
from ngvpf.params import run_from_dict
from ngvpf.problems.membrane import BAND_SPEEDS, CELL_SPEEDS, CELL_WINDOW, ORDER_SPEEDS

RUNS = sorted(p for p in (Path(__file__).parent / "data" / "reference_runs").iterdir()
              if p.is_dir())


def test_reference_runs_are_stored():
    # at least the viscous reference (structured h 0.088); an empty store would make the test
    # below vacuous
    assert any(p.name == "lam2_beta5_tau0.1_h0.088_struct_a65" for p in RUNS)


@pytest.mark.parametrize("run", RUNS, ids=lambda p: p.name)
def test_table_speeds_are_the_stored_runs(run):
    cfg = run_from_dict(json.loads((run / "config.json").read_text()))
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "ok"
    g = cfg.geometry
    rows = results.read_csv(run / "crack.csv")
    t, a = [r["t"] for r in rows], [r["a"] for r in rows]
    across = g.band_h_across if g.band_h_across not in (None, g.band_h) else None
    checked = 0
    order = cfg.discretisation.order_u
    diag = g.band_diagonal if g.band_mesh == "structured" else None
    if order > 1:                 # the other tables are P1
        assert ORDER_SPEEDS[cfg.material.tau][(g.band_mesh, diag, g.band_h, order)] == \
            pytest.approx(speed_over(t, a, *CELL_WINDOW), abs=5e-5)
        return
    # the tables give 4 decimals
    if across is None and summary["a_final"] >= 65.0:
        key = (g.band_mesh, diag, g.band_h)
        assert BAND_SPEEDS[cfg.material.tau][key] == pytest.approx(
            speed_over(t, a, 31.0, 65.0), abs=5e-5)
        checked += 1
    cells = CELL_SPEEDS.get(cfg.material.tau, {})
    if g.band_mesh == "structured" and (g.band_h, across) in cells:
        assert cells[(g.band_h, across)] == pytest.approx(
            speed_over(t, a, *CELL_WINDOW), abs=5e-5)
        checked += 1
    assert checked, f"{run.name} is in no table"
