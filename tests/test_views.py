"""The field views: the VTU reader against the writer, the self-contained pages, the static
figures' layout, and the webgui scenes rendered in a real headless browser with the network
off (Chromium of the distribution, driven by playwright; skipped, saying why, where there is
none)."""
import json
import os
import shutil

import ngsolve as ngs
import numpy as np
import pytest

from ngvpf import config as cfgio
from ngvpf import fields, plots, views
from ngvpf.cli import main
from ngvpf.runner import run
from ngvpf.studies import preset


# ---------------------------------------------------------------------------------------------
# without a browser
# ---------------------------------------------------------------------------------------------
def test_read_vtu_gives_back_what_was_written(square_mesh, tmp_path):
    """Points, triangles and point data of a VTU written by NGSolve, read back: the P1 field
    x + 2y at every vertex of every triangle, the vector field with its three components."""
    f = fields.write_vtk(square_mesh, {"s": ngs.x + 2 * ngs.y, "u": ngs.CF((ngs.x, -ngs.y, 0)),
                                       "_hidden": ngs.x}, tmp_path / "snap")
    g = views.read_vtu(f)
    p, cells = g["points"], g["cells"]
    assert cells.shape == (square_mesh.ne, 3)
    assert set(g["fields"]) == {"s", "u"}
    # single precision in the file: agreement to float32 round-off
    np.testing.assert_allclose(g["fields"]["s"], p[:, 0] + 2 * p[:, 1], atol=1e-6)
    np.testing.assert_allclose(g["fields"]["u"], np.c_[p[:, 0], -p[:, 1], 0 * p[:, 0]],
                               atol=1e-6)
    e1, e2 = p[cells[:, 1]] - p[cells[:, 0]], p[cells[:, 2]] - p[cells[:, 0]]
    areas = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert areas.sum() == pytest.approx(1.0, rel=1e-6)


def test_read_vtu_refuses_other_files(tmp_path):
    bad = tmp_path / "x.vtu"
    bad.write_text("<VTKFile/>")
    with pytest.raises(views.ViewError, match="x.vtu: not a VTU file"):
        views.read_vtu(bad)


def test_a_page_carries_its_script_and_loads_nothing(square_mesh):
    gf = ngs.GridFunction(ngs.H1(square_mesh, order=1))
    gf.Set(ngs.x)
    text = views.page([("a", views.scene_data(gf, square_mesh, "x")),
                       ("b", views.scene_data(gf, square_mesh, "x"))], title="t")
    script = views.webgui_script().replace("</script", "<\\/script")
    assert script in text                       # the script, inlined
    outside = text.replace(script, "")
    assert "<script src" not in outside and "http" not in outside
    assert text.count("new webgui.Scene()") == 2
    # nothing in the inlined script closes its element early
    body = text.split("<script>", 1)[1]
    assert body.count("</script>") == 2


def _two_fields(square_mesh):
    V = ngs.H1(square_mesh, order=1)
    f, g = ngs.GridFunction(V), ngs.GridFunction(V)
    f.Set(ngs.x)
    g.Set(ngs.y * ngs.y)
    return [("x", views.scene_data(f, square_mesh, "x")),
            ("y^2", views.scene_data(g, square_mesh, "y^2"))]


def test_scenes_of_one_mesh_share_their_points(square_mesh):
    """The second field on the same mesh keeps only its values; the positions of the first
    and these values give back its arrays exactly."""
    import base64
    scenes = _two_fields(square_mesh)
    seen = {}
    first, js0 = views._share_positions(scenes[0][1], 0, seen)
    second, js1 = views._share_positions(scenes[1][1], 1, seen)
    assert first == scenes[0][1] and js0 == ""
    dec = (lambda t: np.frombuffer(base64.b64decode(t), dtype=np.float32))
    for key in views._POINT_KEYS:
        for n, text in enumerate(scenes[1][1][key]):
            full = dec(text).reshape(-1, 4)
            np.testing.assert_array_equal(dec(second[key][n]), full[:, 3])
            np.testing.assert_array_equal(dec(first[key][n]).reshape(-1, 4)[:, :3], full[:, :3])
            assert f"D1[{json.dumps(key)}][{n}] = ngvpfMerge(D0" in js1
    # the second scene adds less than half its own data to the page
    added = len(views.page(scenes)) - len(views.page(scenes[:1]))
    assert added < 0.5 * len(json.dumps(scenes[1][1]))


def test_view_says_what_is_missing(tmp_path, capsys):
    assert main(["view", str(tmp_path)]) == 2
    assert "no field snapshots" in capsys.readouterr().err


def test_a_bar_page_plots_its_profiles(tmp_path):
    """The page of a bar snapshot: the profiles as an inline plot, no webgui scene; a field
    that is not in the snapshot is refused by name."""
    cfg = preset("bar_relaxation", quick=True)
    assert run(cfg, tmp_path / "bar", threads=1).summary["status"] == "ok"
    (f,) = views.write_views(tmp_path / "bar", fields=["d", "P"])
    text = f.read_text()
    assert f.name == "final.html" and "<svg" in text and "webgui.Scene" not in text
    assert "nominal stress P" in text
    with pytest.raises(views.ViewError, match="fields: psi_hat not in the snapshot"):
        views.write_views(tmp_path / "bar", fields=["psi_hat"])


def test_colour_bars_cover_no_labels():
    """The tip-field figure: no colour bar (with its tick labels) overlaps a neighbouring
    panel (with its tick labels), and a field zero to round-off gets no panel."""
    x, y = np.meshgrid(np.linspace(30, 40, 11), np.linspace(35, 60, 26))
    x, y = x.ravel(), y.ravel()
    import matplotlib.tri as mtri
    tri = mtri.Triangulation(x, y).triangles
    data = {"x": x, "y": y, "tri": tri, "d": np.exp(-(40 - x)), "udot": y,
            "P_eq": 1e3 * x, "P_neq": 1e-13 * x}
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    fig = plots.membrane_fields(data, a=50.0, half_width=40.0)
    r = FigureCanvasAgg(fig).get_renderer()
    fig.draw(r)
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    bars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(axes) == len(bars) == 3            # P_neq: no panel
    for bar, right in zip(bars, axes[1:]):
        assert not bar.get_tightbbox(r).overlaps(right.get_tightbbox(r))


# ---------------------------------------------------------------------------------------------
# in a browser
# ---------------------------------------------------------------------------------------------
def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


@pytest.fixture(scope="module")
def browser():
    path = os.environ.get("NGVPF_CHROMIUM") or _chromium()
    if path is None:
        pytest.skip("no Chromium here (.ci/run installs the distribution's chromium package; "
                    "or set NGVPF_CHROMIUM)")
    sync = pytest.importorskip("playwright.sync_api",
                               reason="playwright is not installed (pip install -e '.[test]')")
    with sync.sync_playwright() as p:
        # software WebGL: no GPU on a CI machine
        b = p.chromium.launch(executable_path=path, args=[
            "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
        yield b
        b.close()


def _render(browser, url, selector, width=900, height=700):
    """Screenshots (RGB arrays) of the elements ``selector`` of the page at ``url``, opened
    with the network off; also returns every URL the page asked for and its errors."""
    import io

    import matplotlib.image as mpimg
    ctx = browser.new_context(offline=True, viewport={"width": width, "height": height})
    page = ctx.new_page()
    asked, errors = [], []
    page.on("request", lambda r: asked.append(r.url))
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    for frame in page.frames:            # the page and the documents of its iframes
        if frame is not page.main_frame or "iframe" not in selector:
            frame.wait_for_selector("canvas", state="attached", timeout=30_000)
    shots = []
    for el in page.locator(selector).all():
        el.scroll_into_view_if_needed()
        page.wait_for_timeout(500)
        shots.append(mpimg.imread(io.BytesIO(el.screenshot()), format="png")[:, :, :3])
    ctx.close()
    return shots, asked, errors


def _top_colour(img):
    """Pixels of the top colour of webgui's scale (red, darkened by the lighting)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 0.35) & (r > 2.5 * np.maximum(g, b))


def _bottom_colour(img):
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (b > 0.35) & (b > 2.5 * np.maximum(r, g))


def _coloured(img):
    """Pixels of a colour of the scale (not white, grey or black: text, axes, controls)."""
    return (img.max(axis=2) - img.min(axis=2)) > 0.25


def _extent(mask):
    """The bounding box ``(x0, x1, y0, y1)`` of the rows and columns that hold a fifth of the
    longest one's pixels of ``mask`` (the membrane, not the thin lines of the axes glyph)."""
    rows, cols = mask.sum(axis=1), mask.sum(axis=0)
    r, c = np.nonzero(rows > 0.2 * rows.max())[0], np.nonzero(cols > 0.2 * cols.max())[0]
    return c.min(), c.max(), r.min(), r.max()


def _damaged(img):
    """Pixels of the upper part of the scale (d above about 0.3: cyan to red)."""
    return _coloured(img) & ~_bottom_colour(img) & (img.max(axis=2) > 0.35)


def _check_damage_scene(img, deformed: bool, crack=_top_colour):
    """Not blank, the colour scale drawn (both ends of it in the top strip), and the crack as
    a region of the top colour (or of what ``crack`` selects) along the symmetry edge (the
    right side of the membrane) reaching down to the bottom edge (y = 0, the cut)."""
    strip, scene = img[:80], img[80:]
    assert _top_colour(strip).sum() > 50 and _bottom_colour(strip).sum() > 50, "no colour bar"
    coloured = _coloured(scene)
    assert coloured.mean() > 0.05, "blank scene"
    x0, x1, y0, y1 = _extent(coloured)
    red = crack(scene)
    red[:, :x0] = False
    rr, rc = np.nonzero(red)
    assert rr.size > 100, "no crack in the top colour"
    assert np.median(rc) > x0 + 0.75 * (x1 - x0)          # on the right, the symmetry edge
    assert rc.max() >= x1 - 3                              # touching it
    assert rr.max() >= y1 - 3                              # down to the bottom edge
    if not deformed:      # on the reference membrane: a narrow band up to the tip
        assert np.percentile(rc, 5) > x0 + 0.9 * (x1 - x0)
        assert rr.max() - rr.min() > 0.2 * (y1 - y0)


def test_a_page_puts_the_shared_points_back_in_the_browser(square_mesh, browser, tmp_path):
    """In the browser, the second scene's arrays after the page's merge are the ones webgui
    computed for it."""
    scenes = _two_fields(square_mesh)
    f = tmp_path / "two.html"
    f.write_text(views.page(scenes, title="two"))
    ctx = browser.new_context(offline=True)
    page = ctx.new_page()
    page.goto(f.as_uri())
    page.wait_for_selector("#scene1 canvas", state="attached", timeout=30_000)
    for key in views._POINT_KEYS:
        assert page.evaluate(f"D1[{json.dumps(key)}]") == scenes[1][1][key]
    ctx.close()


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """A finished quick viscous cutting run (crack grown from 5 to 9)."""
    out = tmp_path_factory.mktemp("views") / "run"
    cfg = cfgio.changed(preset("cutting", quick=True, tau=0.1), [("loading.a_stop", 9.0)])
    assert run(cfg, out, threads=1).summary["status"] == "ok"
    return out


@pytest.mark.slow
def test_ngvpf_view_pages_render_offline(quick_run, browser, capsys):
    """``ngvpf view`` on a finished run writes a page that renders with the network off: one
    scene per field, the damage with its colour scale and the crack along the symmetry edge,
    on the reference and on the deformed membrane."""
    assert main(["view", str(quick_run), "--list"]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("final\tt = ")
    assert main(["view", str(quick_run), "--snapshot", "all"]) == 0
    page = quick_run / "views" / "final.html"
    assert page.exists()
    shots, asked, errors = _render(browser, page.as_uri(), ".scene")
    assert not errors
    assert all(u.startswith(("file:", "data:", "blob:")) for u in asked), asked
    text = page.read_text()
    # d, stretch, P, P_eq, P_neq, psi_neq, udot and the deformed membrane
    assert len(shots) == 8 and "damage d" in text
    _check_damage_scene(shots[0], deformed=False)
    _check_damage_scene(shots[-1], deformed=True)
    for img in shots[1:-1]:
        assert _coloured(img[80:]).mean() > 0.05, "a blank field scene"
    # the scenes hold the snapshot's data: the damage scene's colour range is that of d
    grid = views.read_vtu(quick_run / "fields" / "final.vtu")
    first = text.split("const D0 = ", 1)[1]
    data = json.JSONDecoder().raw_decode(first)[0]
    assert data["funcmin"] == pytest.approx(float(grid["fields"]["d"].min()), abs=1e-6)
    assert data["funcmax"] == pytest.approx(float(grid["fields"]["d"].max()), abs=1e-6)


@pytest.mark.slow
def test_the_notebooks_webgui_cells_render_offline(tmp_path, browser):
    """The webgui cells of ``notebooks/cutting.ipynb``, executed, give views that render
    from the local script with the network off."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    root = os.path.join(os.path.dirname(__file__), "..", "notebooks")
    nb = nbformat.read(os.path.join(root, "cutting.ipynb"), as_version=4)
    nbclient.NotebookClient(nb, timeout=900, resources={"metadata": {"path": root}}).execute()
    frames = [o["data"]["text/html"] for c in nb.cells if c.cell_type == "code"
              for o in c.get("outputs", []) if "text/html" in o.get("data", {})
              and "<iframe" in o["data"]["text/html"]]
    assert len(frames) == 2                     # Draw(d) and Draw(u, deformation=True)
    f = tmp_path / "cells.html"
    f.write_text("<!DOCTYPE html><html><body>" + "".join(
        f'<div class="cell">{h}</div>' for h in frames) + "</body></html>")
    shots, asked, errors = _render(browser, f.as_uri(), ".cell iframe")
    assert not errors and len(shots) == 2
    assert all(u.startswith(("file:", "data:", "blob:", "about:")) for u in asked), asked
    # drawn at the notebook's size, the band is a few pixels wide: its colours, not only red
    _check_damage_scene(shots[0], deformed=False, crack=_damaged)
    assert _coloured(shots[1][80:]).mean() > 0.05
