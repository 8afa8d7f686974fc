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


@pytest.mark.parametrize("dim", [1, 2])
def test_snapshot_writer_gives_vtkoutputs_values(square_mesh, tmp_path, dim):
    """write_vtk evaluates the fields at every element's vertices itself: the same points,
    cells and values as ngsolve.VTKOutput without subdivision, on segments (the bar) and
    triangles, for a field continuous across elements, one that is not (the gradient of a P2
    field) and a vector of two components.  On segments VTKOutput writes inf for the
    gradient: there it is checked against the gradient evaluated just inside each element."""
    from ngsolve.meshes import Make1DMesh

    from ngvpf import views
    mesh = square_mesh if dim == 2 else Make1DMesh(7)
    q = ngs.GridFunction(ngs.H1(mesh, order=2))
    q.Set(ngs.sin(3 * ngs.x) + (ngs.x * ngs.y if dim == 2 else 0.0))
    vec = ngs.CF((ngs.x, 2 * ngs.y)) if dim == 2 else ngs.CF((ngs.x, -ngs.x))
    f = {"s": ngs.x + 2 * (ngs.y if dim == 2 else 0.0), "jump": ngs.Grad(q)[0], "v": vec,
         "_hidden": ngs.x}
    ours = views.read_vtu(fields.write_vtk(mesh, f, tmp_path / "ours"))
    names = [k for k in f if not k.startswith("_")]
    ref = views.read_vtu(fields._write_vtk_ngsolve(mesh, f, names, tmp_path / "ref"))
    assert ours["cells"].shape == ref["cells"].shape == (mesh.ne, dim + 1)
    assert set(ours["fields"]) == set(ref["fields"]) == set(names)

    def per_cell(g):
        """Each cell's (points, values), cells ordered by centroid, vertices by position."""
        pts = g["points"][g["cells"]]
        order = np.lexsort(pts.mean(axis=1).T[::-1])
        pts = pts[order]
        inner = np.lexsort(pts.transpose(2, 0, 1)[::-1], axis=-1)
        rows = np.arange(len(order))[:, None]
        vals = {k: np.asarray(v).reshape(len(g["points"]), -1)[g["cells"]][order][rows, inner]
                for k, v in g["fields"].items()}
        return pts[rows, inner], vals

    (p1, v1), (p2, v2) = per_cell(ours), per_cell(ref)
    np.testing.assert_allclose(p1, p2, atol=1e-6)
    # single precision in both files
    for k in names if dim == 2 else ("s", "v"):
        np.testing.assert_allclose(v1[k], v2[k], atol=1e-6 * max(np.abs(v2[k]).max(), 1.0))
    if dim == 1:
        assert np.all(np.isinf(v2["jump"]))
        x = p1[:, :, 0]
        inside = x + 1e-7 * np.array([1.0, -1.0])
        exact = np.array([[f["jump"](mesh(float(t))) for t in row] for row in inside])
        np.testing.assert_allclose(v1["jump"][:, :, 0], exact, atol=1e-5)
        # each cell has its own value at a shared vertex: the gradient jumps there
        assert np.max(np.abs(v1["jump"][1:, 0, 0] - v1["jump"][:-1, 1, 0])) > 1e-3
