"""Field output: fields that read Cv are projected with Cv's own quadrature rule."""
import ngsolve as ngs
import numpy as np
import pytest

from ngvpf import energies, fields
from ngvpf.kinematics import MembraneKinematics
from ngvpf.model import PhaseFieldModel
from ngvpf.params import Discretisation, Material, staggered_solver


def test_projection_of_a_quadrature_point_field(square_mesh):
    m = PhaseFieldModel(square_mesh, MembraneKinematics, Material(beta=5.0, chi=15.0, tau=1.0),
                        Discretisation(order_u=2), staggered_solver(), u_dirichlet={})
    m.u.Set((0.3 * ngs.x * ngs.y, -0.2 * ngs.x))
    cvcf = ngs.CoefficientFunction((1 + 0.2 * ngs.x, 0.05 * ngs.y, 1 / (1 + 0.2 * ngs.x)))
    m.cv.gf.Interpolate(cvcf)
    C = m.kin.right_cauchy_green(m.kin.deformation(m.u))
    cf = energies.psi_neq(C, m.cv.tensor(), 5.0)
    exact = energies.psi_neq(C, m.kin.viscous_tensor(cvcf), 5.0)
    g = fields.project(m, cf)             # order 1 (IRS order 2 - 1)
    err = ngs.Integrate((g - exact) ** 2, square_mesh) ** 0.5
    ref = ngs.Integrate(exact ** 2, square_mesh) ** 0.5
    assert err < 0.02 * ref
    # the projection preserves the integral computed with Cv's own rule
    assert ngs.Integrate(g, square_mesh) == pytest.approx(m.integrate(cf), rel=1e-10)
    # evaluating the raw quadrature-point field elsewhere is meaningless (NaN here)
    assert not np.isfinite(cf(square_mesh(0.3, 0.4)))


def test_tip_window_keeps_a_coarse_triangle_over_its_corner():
    """The crop of the field panels: a triangle with all its vertices outside the window but
    covering its top-left corner is drawn (it left a blank corner before); one wholly outside
    is not."""
    from ngvpf.plots import _tip_window
    # window: x in [30, 40], y in [35, 60] (a = 50, crop 10 x 25, tip at 60 % of the height)
    x = np.array([25.0, 32.0, 25.0, 20.0, 24.0, 20.0, 38.0, 40.0, 40.0])
    y = np.array([55.0, 70.0, 70.0, 40.0, 40.0, 45.0, 50.0, 50.0, 52.0])
    tri = np.array([[0, 1, 2],          # covers the corner (30, 60), no vertex inside
                    [3, 4, 5],          # left of the window
                    [6, 7, 8]])         # inside
    data = {"x": x, "y": y, "tri": tri}
    tr, x0, y0, h = _tip_window(data, 50.0, 40.0, (10.0, 25.0))
    assert (x0, y0, h) == (30.0, 35.0, 25.0)
    assert sorted(map(tuple, tr.triangles.tolist())) == [(0, 1, 2), (6, 7, 8)]
