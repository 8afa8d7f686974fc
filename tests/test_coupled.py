"""The coupled projected Newton solver (ngvpf.solvers.ProjectedNewton) on a step of crack growth:
its chord steps save assemblies without changing the solution."""
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "studies"))


def _one_step(chord_steps):
    """The quick cutting specimen pre-stretched to 2.2 with the cut inserted (d = 1 on the crack
    segment, Cv = C), then one damage step of dt = 0.05 from d = 0 elsewhere: damage starts at
    the tip (max d 0.03), the active set changes, Newton needs three iterations without
    chords."""
    from cutting import cutting_config
    from ngvpf.problems.membrane import MembraneProblem

    cfg = cutting_config(tau=0.0, quick=True)
    p = MembraneProblem(cfg.material, cfg.geometry, cfg.discretisation, cfg.solver)
    m = p.model
    c = m._coupled
    c.chord_steps = chord_steps
    p.set_load(cfg.geometry.half_width * (2.2 - 1.0))
    p.set_d_boundary(1.0)
    m.set_viscous_mode("evolve", 0.05)
    m.prepare_step(0.05)
    info = m.staggered_step(0.05)
    return m, c, info


def test_chord_steps_save_assemblies_not_accuracy():
    m0, c0, i0 = _one_step(0)
    m3, c3, i3 = _one_step(3)
    assert c0.chords == 0 and c3.chords > 0
    assert i3.newton < i0.newton                  # assemblies of the Hessian
    # both stop at a squared Newton decrement below newton_tol * max(|E|, 1): the iterates
    # differ by the size of the last correction (measured: 2e-8 in d, 1e-7 in u, for a step
    # that moves d by 0.03 and u by ~1); 1e-6 is well above that and far below the change
    dd = np.max(np.abs(m0.d.vec.FV().NumPy() - m3.d.vec.FV().NumPy()))
    du = np.max(np.abs(m0.u.vec.FV().NumPy() - m3.u.vec.FV().NumPy()))
    assert dd < 1e-6 and du < 1e-6
    assert np.max(m3.d.vec.FV().NumPy()[m3.free_d]) > 0.01     # the step did grow damage


def test_one_gradient_per_iteration(monkeypatch):
    """The gradient at the end of an iteration is the one the next iteration starts from: each
    Newton iteration evaluates it once (plus the start point), not twice."""
    from ngvpf.forms import SplitEnergyForm

    calls = {"apply": 0}
    original = SplitEnergyForm.Apply

    def counting(self, x, r):
        calls["apply"] += 1
        return original(self, x, r)

    monkeypatch.setattr(SplitEnergyForm, "Apply", counting)
    m, c, info = _one_step(0)
    assert info.newton >= 3                      # the step needs several iterations
    # (two per iteration before: 6 for these three iterations)
    assert calls["apply"] <= info.newton + 1
