"""The crack's lips on the symmetry edge: bonded (``u1 = 0`` on the whole edge, the paper's) or
open (``u1`` released where ``d = 1``), ``discretisation.crack_lips``."""
import json
from pathlib import Path

import numpy as np
import pytest

from ngvpf import results
from ngvpf.measure import speed_over
from ngvpf.params import CuttingLoading, Discretisation, ParameterError, run_from_dict
from ngvpf.runner import Run
from ngvpf.studies import cutting


def _config(lips: str, a_stop: float = 8.0):
    cfg = cutting(tau=0.0, quick=True, crack_lips=lips)
    return cfg.replace(loading=cfg.loading.replace(a_stop=a_stop))


def _run(lips: str) -> Run:
    r = Run(_config(lips), None)
    r.start(False)
    r.execute()
    return r


def _lips(r: Run):
    """The broken vertices of the symmetry edge, the first-column elements that touch them,
    and the x-displacements."""
    p = r.case.problem
    m = p.model
    dn = m.d_n.vec.FV().NumPy()
    broken = p.edge_vertices[dn[p.edge_vertices] >= 1.0]
    bset = set(broken.tolist())
    els = [el.nr for el in m.mesh.Elements() if bset & {v.nr for v in el.vertices}]
    ux = m.u.vec.FV().NumPy()[: m.V.ndof // 2]
    return broken, els, ux


@pytest.fixture(scope="module")
def bonded_and_open():
    return _run("bonded"), _run("open")


def test_open_lips_are_free_exactly_where_the_crack_is_broken(bonded_and_open):
    """With open lips, ``u1`` is free at the vertices of the symmetry edge that were broken
    when the last step began, and nowhere else on it: the lips there move with the clamp
    (``u1 < 0``, the clamp pulls to the left) and the symmetry condition holds ahead of them.
    The next step opens the vertices the last one broke.  The bonded run keeps ``u1 = 0`` on
    the whole edge."""
    bonded, opened = bonded_and_open
    for r, is_open in ((bonded, False), (opened, True)):
        p = r.case.problem
        m = p.model
        broken, _, ux = _lips(r)
        assert len(broken) > 20             # the cut (5 / 0.25) and the crack grown from it
        released = m.released_displacement_dofs
        shut = np.setdiff1d(p.edge_vertices, released)
        assert np.abs(ux[shut]).max() < 1e-12
        assert all(m.free_u[int(v)] for v in released)
        assert not any(m.free_u[int(v)] for v in shut)
        if not is_open:
            assert released.size == 0
            continue
        # P1: the released dofs are vertex numbers; those broken by the last step only are
        # a few vertices at the tip
        assert set(released) <= set(broken.tolist())
        assert 0 < len(released) and len(broken) - len(released) <= 3
        assert ux[released].max() < -1.0          # the opening: internal lengths
        p.restore()
        assert set(m.released_displacement_dofs) == set(broken.tolist())


def test_open_lips_unload_the_broken_column_and_book_what_it_releases(bonded_and_open):
    """Bonded, the broken elements next to the edge carry the whole opening (their area
    stretched 30-60 times on this specimen); open, the opening is the lips' and those elements
    are nearly undeformed (median ``det F`` 1.07 measured; asserted below 2, against above 20
    bonded).  The energy they give up as the lips open is booked as ``D_lips``, only in the
    steps that open the lips further, so that the balance still closes to 1 %."""
    bonded, opened = bonded_and_open
    m_b, m_o = bonded.case.problem.model, opened.case.problem.model
    _, els_b, _ = _lips(bonded)
    _, els_o, _ = _lips(opened)
    assert np.median(m_b.jacobians(m_b.u.vec)[els_b]) > 20.0
    assert np.median(m_o.jacobians(m_o.u.vec)[els_o]) < 2.0
    for r, is_open in ((bonded, False), (opened, True)):
        rows = [h for h in r.stepper.history if h["phase"] == "propagation"]
        led = r.stepper.ledger
        assert abs(led.residual) < 0.01 * (led.E0 - led.E)
        if not is_open:
            assert led.D_lips == 0.0 and all(h["D_lips"] == 0.0 for h in rows)
            continue
        assert led.D_lips > 0.0
        # D_lips grows in some steps and not in others: those that broke no edge vertex
        inc = np.diff([0.0] + [h["D_lips"] for h in rows])
        assert (inc > 0).sum() >= 3 and (inc == 0).sum() >= 3
        assert np.all(inc >= 0.0)
        # the inserted cut opened in its insertion (loading.insert_lips_at), outside the
        # propagation's ledger: what the lips release here is the crack's growth
        assert rows[0]["D_lips"] < 0.1 * led.D_lips


def _first_step(insert_lips_at: float) -> Run:
    cfg = _config("open")
    cfg = cfg.replace(loading=cfg.loading.replace(insert_lips_at=insert_lips_at,
                                                  t_max=cfg.solver.steps.dt0))
    r = Run(cfg, None)
    r.start(False)
    assert r.execute()["status"] == "ok"
    return r


def test_the_cut_opens_in_its_insertion_and_leaves_the_same_state():
    """With open lips the cut's lips open in the insertion's step that starts from ``d >=
    loading.insert_lips_at`` on the cut (0.9: its last one), and the insertion ends on a
    traction-free cut; with ``insert_lips_at = 1`` they open only in the first step of the
    propagation, which books what they release as ``D_lips``.  The insertion's steps hold
    ``Cv`` and ``d`` prescribed, so both paths reach one equilibrium: after the first
    propagation step (the same ``dt``) the stored energies agree to 1e-8 relative, the
    accuracy of the Newton solves that end each state (squared decrement below 1e-8 |E|;
    2.3e-10 measured)."""
    early, late = _first_step(0.9), _first_step(1.0)
    rows_e = [h for h in early.stepper.history if h["phase"] == "propagation"]
    rows_l = [h for h in late.stepper.history if h["phase"] == "propagation"]
    assert len(rows_e) == len(rows_l) == 1 and rows_e[0]["t"] == rows_l[0]["t"]
    e, ell = rows_e[0]["E_stored"], rows_l[0]["E_stored"]
    assert abs(e - ell) < 1e-8 * abs(ell)
    # the late run's first step opened the cut (30.7 measured), the early one's found it open
    assert rows_l[0]["D_lips"] > 10.0 and rows_e[0]["D_lips"] < 1e-3 * rows_l[0]["D_lips"]
    # the lips the insertion opened: the cut's vertices on the symmetry edge
    p = early.case.problem
    cut = np.intersect1d(p.edge_vertices, p.crack_dofs)
    assert set(cut.tolist()) <= set(p.model.released_displacement_dofs.tolist())


def test_the_cut_opens_before_its_insertion_ends_only_with_open_lips():
    """``insert_lips_at`` acts on open lips only: bonded, ``u1 = 0`` holds on the whole edge
    whatever the cut's ``d``."""
    from ngvpf.problems.membrane import CuttingCase
    for lips, opened in (("open", True), ("bonded", False)):
        case = CuttingCase(_config(lips))
        p = case.problem
        assert p.cut_lips_at == 0.9
        d = np.zeros(p.model.d.vec.size)
        d[p.crack_dofs] = 0.9 - 1e-12            # the insertion's d up to round-off
        p.open_lips(d)
        released = p.model.released_displacement_dofs
        if not opened:
            assert released.size == 0
            continue
        cut = np.intersect1d(p.edge_vertices, p.crack_dofs)
        assert set(cut.tolist()) <= set(released.tolist())
        # the ligament ahead of the cut stays shut below d = 1, the cut below the threshold
        ahead = np.setdiff1d(p.edge_vertices, p.crack_dofs)
        d[ahead] = 0.99
        p.open_lips(d)
        assert not set(ahead.tolist()) & set(p.model.released_displacement_dofs.tolist())
        d[p.crack_dofs] = 0.85
        p.open_lips(d)
        assert p.model.released_displacement_dofs.size == 0


@pytest.mark.slow
def test_quadratic_displacements_run_on_past_the_inserted_cut():
    """P2 on the paper's specimen and the default band, elastic: with bonded lips the broken
    column next to the inserted cut folds and the run stops at a = 10.15 (its step cut below
    1e-6, docs/validation.md); with the lips open (the default for order 2) it runs on.  The
    run stops at a = 10.6, past the place where the bonded one stops."""
    cfg = cutting(tau=0.0, order=2)
    assert cfg.discretisation.lips == "open"
    cfg = cfg.replace(loading=cfg.loading.replace(a_stop=10.6))
    r = Run(cfg, None)
    r.start(False)
    assert r.execute()["status"] == "ok"
    rows = [h for h in r.stepper.history if h["phase"] == "propagation"]
    assert rows[-1]["a"] >= 10.6
    # the inserted cut opened in the insertion (loading.insert_lips_at), not in this phase
    assert rows[0]["D_lips"] < 1.0


def test_crack_lips_must_be_bonded_or_open():
    with pytest.raises(ParameterError, match="crack_lips"):
        Discretisation(crack_lips="free")


@pytest.mark.parametrize("value", [0.0, -0.5, 1.5, float("nan")])
def test_the_cut_opens_at_a_value_of_d_in_0_1(value):
    with pytest.raises(ParameterError, match=r"loading\.insert_lips_at"):
        CuttingLoading(insert_lips_at=value)


def test_the_cutting_study_takes_the_lips_as_an_option(tmp_path):
    """``studies/cutting.py --crack-lips open`` runs with open lips: its configuration says so
    and its summary books what they released."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "out"
    subprocess.run([sys.executable, str(root / "studies" / "cutting.py"), "--quick", "--quiet",
                    "--out", str(out), "--a-stop", "7", "--crack-lips", "open",
                    "--threads", "1"], check=True, cwd=root, timeout=600)
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["discretisation"]["crack_lips"] == "open"
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["lips_energy"] > 0.0


# -- the measured runs of validation/crack_lips.csv ----------------------------------------
VALIDATION = Path(__file__).resolve().parents[1] / "validation"
LIPS_RUNS = sorted(p for p in (VALIDATION / "lips_runs").iterdir() if p.is_dir())


def _measured(run: Path) -> dict:
    """The row of ``validation/crack_lips.csv`` that the stored run ``run`` gives: speeds over
    a in [31, 45] and [31, 65], Gamma and the balance error of its summary, ``D_lips`` of the
    first propagation step (the inserted cut opening) and per unit crack length over [31, 65],
    the released energy and its parts per unit crack length over [31, 65] (fracture energy,
    damage viscosity, bulk viscosity), the Newton iterations per step and the steps redone by
    the alternation."""
    cfg = run_from_dict(json.loads((run / "config.json").read_text()))
    s = json.loads((run / "summary.json").read_text())
    st = results.read_csv(run / "steps.csv")
    t, a = np.array([r["t"] for r in st]), np.array([r["a"] for r in st])
    D = np.array([r["D_lips"] for r in st])
    i0, i1 = int(np.argmax(a >= 31.0)), int(np.argmax(a >= 65.0))

    def per_length(key):
        return (st[i1][key] - st[i0][key]) / (a[i1] - a[i0])

    return {"run": run.name, "tau": cfg.material.tau, "order_u": cfg.discretisation.order_u,
            "crack_lips": cfg.discretisation.lips,
            "speed_31_45": speed_over(t, a, 31.0, 45.0),
            "speed_31_65": speed_over(t, a, 31.0, 65.0),
            "tearing_energy": s["tearing_energy"],
            "energy_balance_error": s["energy_balance_error"],
            "lips_first_step": D[0], "lips_per_length": per_length("D_lips"),
            "released_per_length": -per_length("E_stored"),
            "fracture_per_length": per_length("E_frac"),
            "damage_viscosity_per_length": per_length("D_d"),
            "bulk_viscosity_per_length": per_length("D_v"),
            "snap_per_length": per_length("D_snap"),
            "newton_per_step": np.mean([r["newton"] for r in st]),
            "fallbacks": sum(r["coupled_fallback"] for r in st), "steps": len(st),
            "status": s["status"], "a_final": s["a_final"]}


LIPS_TABLE = results.read_csv(VALIDATION / "crack_lips.csv")


@pytest.mark.parametrize("run", LIPS_RUNS, ids=lambda p: p.name)
def test_lips_table_is_the_stored_runs(run):
    """Each row of ``validation/crack_lips.csv`` is what its stored run gives, to the digits
    the table keeps; every run reached a = 95."""
    m = _measured(run)
    assert m["status"] == "ok" and m["a_final"] >= 95.0
    row = next(r for r in LIPS_TABLE if r["run"] == run.name)
    for key, value in row.items():
        if key == "run" or key == "crack_lips":
            assert value == m[key]
        else:
            # the table rounds to 4, 3 or 2 decimals
            assert value == pytest.approx(m[key], abs=5e-3 if key in (
                "tearing_energy", "lips_first_step", "newton_per_step") else 5e-4), key


@pytest.mark.parametrize("run", LIPS_RUNS, ids=lambda p: p.name)
def test_the_released_energy_per_length_is_the_sum_of_its_parts(run):
    """Over a in [31, 65] the stored energy released per unit crack length (the grips are
    fixed: no external work) is the fracture energy, the damage and bulk viscosities, the
    lips' and the snaps' dissipation laid down per unit length, to 1 %: the energy balance
    of the whole run, which each summary states below 1 %, holds over the window."""
    m = _measured(run)
    parts = sum(m[k] for k in ("fracture_per_length", "damage_viscosity_per_length",
                               "bulk_viscosity_per_length", "lips_per_length",
                               "snap_per_length"))
    assert parts == pytest.approx(m["released_per_length"], rel=1e-2)


def test_lips_table_has_every_stored_run_and_the_docs_quote_it():
    assert {r["run"] for r in LIPS_TABLE} == {p.name for p in LIPS_RUNS}
    assert any(r["order_u"] == 2 for r in LIPS_TABLE) and any(r["order_u"] == 1
                                                              for r in LIPS_TABLE)
    text = (VALIDATION.parent / "docs" / "numerics.md").read_text()
    for r in LIPS_TABLE:
        for key, fmt in (("speed_31_45", "{:.3f}"), ("tearing_energy", "{:.2f}")):
            assert fmt.format(r[key]) in text, (r["run"], key)


def test_open_lips_leave_the_first_order_error_of_the_squares():
    """On the structured squares 0.25, 0.177, 0.125 (elastic, a in [31, 45]) the speeds with
    open lips (``validation/crack_lips_squares.csv``) are those of the bonded squares
    (``validation/cutting_speeds.csv``) to 0.7 %, and rise at every refinement like them: the
    error of the cell is not the bonded lips'.  ``docs/numerics.md`` quotes both."""
    opened = results.read_csv(VALIDATION / "crack_lips_squares.csv")
    assert [r["status"] for r in opened] == ["ok"] * 3
    bonded = {r["band_h"]: r["speed"] for r in results.read_csv(VALIDATION / "cutting_speeds.csv")
              if r["tau"] == 0.0 and r["band_mesh"] == "structured"
              and r["band_diagonal"] == "alternating" and r["band_h_across"] == ""
              and r["order_u"] == 1 and r["a_to"] == 45.0}
    pairs = [(r["window_speed"], bonded[h]) for r, h in zip(opened, (0.25, 0.177, 0.125))]
    text = (VALIDATION.parent / "docs" / "numerics.md").read_text()
    for o, b in pairs:
        assert abs(o / b - 1.0) < 7e-3
        assert f"{o:.3f}" in text and f"{b:.3f}" in text
    assert [o for o, _ in pairs] == sorted(o for o, _ in pairs)
