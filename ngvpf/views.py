"""Interactive field views that need no internet: NGSolve's webgui with its script read from
the installed ``webgui_jupyter_widgets`` package instead of a CDN.

* :func:`Draw`, for notebooks: takes what ``ngsolve.webgui.Draw`` takes and shows the scene as
  a self-contained page in an ``<iframe>``, so that it appears offline, in JupyterLab, VS Code
  and an exported notebook alike (rotate, zoom and the control panel work; ``Redraw`` does not);
* :func:`page`: a self-contained HTML page of one or more scenes, the script inlined;
* :func:`write_views` (``ngvpf view DIR``): one page per snapshot of a run, read back from its
  ParaView files ``DIR/fields/*.vtu`` (:func:`read_vtu`): every field that is not zero to
  round-off, on the deformed membrane; the bar's profiles as a plot.

A page holds the script (0.8 MB) and the render data, so it opens in any browser without a
server or a network and can be sent to a colleague as one file.
"""
from __future__ import annotations

import html
import io
import json
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

import numpy as np

from . import results
from .params import ParameterError

#: fields drawn by :func:`write_views` when present and not zero to round-off, in this order
VIEW_FIELDS = ("d", "stretch", "P", "P_eq", "P_neq", "psi_neq", "udot")

#: what each field is, for the headings of a page
FIELD_TITLES = {
    "d": "damage d", "stretch": "largest principal stretch", "udot": "|du/dt|",
    "P": "nominal stress P (xx)", "P_eq": "equilibrium stress P_eq (xx)",
    "P_neq": "non-equilibrium stress P_neq (xx)", "psi": "energy density psi",
    "psi_neq": "non-equilibrium energy density psi_neq", "Cv_trace": "tr Cv (3 at rest)",
    "C_Cvinv": "C : Cv^-1 (3 when relaxed)", "psi_neq_hat": "psi_neq / psi_pre",
    "P_neq_hat": "P_neq / P_pre",
}

_VTK_TYPES = {"Float32": "<f4", "Float64": "<f8", "Int8": "i1", "UInt8": "u1", "Int32": "<i4",
              "UInt32": "<u4", "Int64": "<i8", "UInt64": "<u8"}


class ViewError(ParameterError):
    """A run directory or file that cannot be viewed; the message names it."""


# ---------------------------------------------------------------------------------------------
# the webgui script and pages
# ---------------------------------------------------------------------------------------------
def webgui_script() -> str:
    """The webgui JavaScript of the installed ``webgui_jupyter_widgets`` package (the library
    that ``ngsolve.webgui`` otherwise loads from a CDN)."""
    try:
        return (resources.files("webgui_jupyter_widgets") / "js" / "webgui.js").read_text()
    except (ModuleNotFoundError, FileNotFoundError) as err:
        raise RuntimeError("the offline views need the package webgui_jupyter_widgets "
                           "(pip install webgui_jupyter_widgets)") from err


def scene_data(obj, *args, **kwargs) -> dict:
    """The webgui render data of ``ngsolve.webgui.Draw(obj, *args, **kwargs)``, drawn
    nowhere."""
    from ngsolve import webgui
    return webgui.Draw(obj, *args, show=False, **kwargs).GetData()


def page(scenes, title: str = "ngvpf", height: str = "100vh", note: str = "") -> str:
    """A self-contained HTML page: ``scenes`` is a list of ``(heading, render data)``, each
    shown in a box of ``height`` under its heading (a single scene without a heading fills
    the page); the webgui script is inlined once."""
    scenes = list(scenes)
    alone = len(scenes) == 1 and not scenes[0][0]
    boxes, defs, inits, seen = [], [], [], {}
    for i, (heading, data) in enumerate(scenes):
        h = "" if alone else f"<h2>{html.escape(heading)}</h2>\n"
        boxes.append(f'<section>{h}<div class="scene" id="scene{i}"></div></section>')
        data, merges = _share_positions(data, i, seen)
        defs.append(f"const D{i} = {json.dumps(data)};\n{merges}")
        inits.append(f"new webgui.Scene().init(document.getElementById('scene{i}'), D{i}, "
                     "{preserveDrawingBuffer: true});")
    inits = defs + inits           # every scene's data complete before any scene reads its own
    style = ("body{margin:0;font-family:sans-serif}"
             + (f".scene{{width:100%;height:{height}}}" if alone else
                "h1{font-size:1.2em;margin:0.5em}h2{font-size:1em;margin:0.8em 0.5em 0.2em}"
                f".scene{{width:100%;height:{height};position:relative}}"
                "p{margin:0.2em 0.5em}"))
    head = "" if alone else f"<h1>{html.escape(title)}</h1>\n" + (
        f"<p>{html.escape(note)}</p>\n" if note else "")
    # the script must not close its own <script> element early
    script = webgui_script().replace("</script", "<\\/script")
    return (f"<!DOCTYPE html>\n<html>\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{style}</style>\n</head>\n<body>\n"
            f"{head}{chr(10).join(boxes)}\n<script>{script}</script>\n"
            f"<script>\n{_MERGE_JS}{chr(10).join(inits)}\n</script>\n</body>\n</html>\n")


#: the page's decoder of :func:`_share_positions`: the points of scene ``j`` with the values of
#: this scene put into their fourth components, as the base64 float32 array webgui reads
_MERGE_JS = """function ngvpfMerge(points, values) {
  const dec = (s) => { const b = atob(s), u = new Uint8Array(b.length);
    for (let i = 0; i < b.length; i++) u[i] = b.charCodeAt(i);
    return new Float32Array(u.buffer); };
  const out = dec(points), v = dec(values);
  for (let i = 0; i < v.length; i++) out[4 * i + 3] = v[i];
  const u = new Uint8Array(out.buffer); let s = "";
  for (let i = 0; i < u.length; i += 32768)
    s += String.fromCharCode.apply(null, u.subarray(i, i + 32768));
  return btoa(s);
}
"""

#: the parts of webgui's render data that hold points (x, y, z, value) as float32 quadruples
_POINT_KEYS = ("Bezier_points", "Bezier_trig_points")


def _share_positions(data: dict, i: int, seen: dict) -> tuple[dict, str]:
    """``data`` of scene ``i`` with every point array whose positions an earlier scene already
    holds (the same mesh and configuration, another field) reduced to its values, and the
    JavaScript that puts the positions back (:data:`_MERGE_JS`); ``seen`` maps the positions
    of the arrays met so far to their place.  A page of several fields on one membrane is
    about a third of its size so."""
    import base64
    data, merges = dict(data), []
    for key in _POINT_KEYS:
        arrays = data.get(key)
        if not isinstance(arrays, list):
            continue
        arrays = list(arrays)
        for n, text in enumerate(arrays):
            a = np.frombuffer(base64.b64decode(text), dtype=np.float32)
            if a.size % 4:
                continue
            a = a.reshape(-1, 4)
            where = seen.setdefault(a[:, :3].tobytes(), (i, key, n))
            if where[0] == i:
                continue
            arrays[n] = base64.b64encode(np.ascontiguousarray(a[:, 3]).tobytes()).decode()
            j, k, m = where
            merges.append(f"D{i}[{json.dumps(key)}][{n}] = ngvpfMerge("
                          f"D{j}[{json.dumps(k)}][{m}], D{i}[{json.dumps(key)}][{n}]);\n")
        data[key] = arrays
    return data, "".join(merges)


class View:
    """A webgui scene as a self-contained page (``html``); :meth:`save` writes it."""

    def __init__(self, html_text: str, height: str):
        self.html = html_text
        self.height = height

    def iframe(self) -> str:
        """The page in an ``<iframe srcdoc=...>``, for a notebook's output."""
        return (f'<iframe srcdoc="{html.escape(self.html, quote=True)}" '
                f'style="width:100%;height:{self.height};border:0"></iframe>')

    def save(self, path) -> Path:
        """Write the page to ``path`` (atomically)."""
        results.atomic_write_text(Path(path), self.html)
        return Path(path)

    def __repr__(self) -> str:
        return f"<ngvpf view, {len(self.html) / 1e6:.1f} MB>"


def Draw(obj, *args, height: str = "50vh", show: bool = True, **kwargs) -> View:
    """``ngsolve.webgui.Draw(obj, *args, **kwargs)`` that works offline: the scene is a
    self-contained page (:func:`page`) shown in an ``<iframe>`` of ``height`` when ``show``
    and IPython is running; returns the :class:`View`."""
    view = View(page([("", scene_data(obj, *args, **kwargs))], height="100vh"), height)
    if show:
        try:
            from IPython import get_ipython
            from IPython.display import HTML, display
        except ImportError:
            return view
        if get_ipython() is not None:
            display(HTML(view.iframe()))
    return view


# ---------------------------------------------------------------------------------------------
# reading the ParaView files of a run
# ---------------------------------------------------------------------------------------------
def read_vtu(path) -> dict:
    """The unstructured grid of a VTU file with raw appended data (what ``ngsolve.VTKOutput``
    writes): ``points`` (n, 3), ``cells`` (m, k) vertex numbers (one cell type), ``fields``
    {name: (n,) or (n, c) array}."""
    path = Path(path)
    raw = path.read_bytes()
    at = raw.find(b'<AppendedData encoding="raw">')
    if at < 0:
        raise ViewError(f"{path}: not a VTU file with raw appended data")
    try:
        root = ET.fromstring(raw[:at] + b"</VTKFile>")
    except ET.ParseError as err:
        raise ViewError(f"{path}: not a VTU file ({err})") from None
    if root.get("byte_order", "LittleEndian") != "LittleEndian":
        raise ViewError(f"{path}: big-endian VTU files are not read")
    header = np.dtype(_VTK_TYPES[root.get("header_type", "UInt32")])
    start = raw.index(b"_", at) + 1

    def array(el):
        off = start + int(el.get("offset"))
        n = int(np.frombuffer(raw, header, 1, off)[0])
        dtype = np.dtype(_VTK_TYPES[el.get("type")])
        a = np.frombuffer(raw, dtype, n // dtype.itemsize, off + header.itemsize)
        c = int(el.get("NumberOfComponents", 1))
        return a.reshape(-1, c) if c > 1 else a

    piece = root.find("UnstructuredGrid/Piece")
    if piece is None:
        raise ViewError(f"{path}: no UnstructuredGrid piece")
    points = array(piece.find("Points/DataArray"))
    cells = {el.get("Name"): array(el) for el in piece.findall("Cells/DataArray")}
    sizes = np.diff(np.concatenate([[0], cells["offsets"]]))
    if sizes.size and np.any(sizes != sizes[0]):
        raise ViewError(f"{path}: cells of several kinds")
    k = int(sizes[0]) if sizes.size else 0
    fields = {el.get("Name"): array(el) for el in piece.findall("PointData/DataArray")}
    return {"points": points.astype(float), "cells": cells["connectivity"].reshape(-1, k),
            "fields": fields}


def snapshots(run_dir) -> list[tuple[str, float]]:
    """The field snapshots of a run, ``(name, t)`` in the order of time, from
    ``DIR/fields/fields.pvd``."""
    pvd = Path(run_dir) / "fields" / "fields.pvd"
    if not pvd.exists():
        raise ViewError(f"{run_dir}: no field snapshots ({pvd} is missing; the run's "
                        f"output.vtk was off or it wrote none)")
    root = ET.parse(pvd).getroot()
    out = [(Path(e.get("file")).stem, float(e.get("timestep"))) for e in root.iter("DataSet")]
    return sorted(out, key=lambda s: s[1])


def _round_off(values) -> bool:
    from .plots import _round_off
    return _round_off(values)


def _membrane_scenes(grid: dict, names) -> list[tuple[str, dict]]:
    """The webgui scenes of a membrane snapshot: each field on the reference membrane (as the
    paper draws them), then the deformed membrane coloured by the damage."""
    import netgen.meshing as nm
    import ngsolve as ngs
    m = nm.Mesh(dim=2)
    m.AddPoints(np.ascontiguousarray(grid["points"][:, :2]))
    m.Add(nm.FaceDescriptor(surfnr=1, domin=1, bc=1))
    m.SetMaterial(1, "membrane")
    m.AddElements(dim=2, index=1, data=np.ascontiguousarray(grid["cells"], dtype=np.int32),
                  base=0)
    mesh = ngs.Mesh(m)
    space = ngs.H1(mesh, order=1)

    def gf(values):
        g = ngs.GridFunction(space)
        g.vec.FV().NumPy()[:] = values
        return g

    quiet = {"Objects": {"Wireframe": False}}
    scenes = [(FIELD_TITLES.get(n, n), scene_data(gf(grid["fields"][n]), mesh, n, order=1,
                                                  settings=quiet)) for n in names]
    u = grid["fields"].get("u")
    if u is not None and "d" in grid["fields"]:
        deform = ngs.CF((gf(u[:, 0]), gf(u[:, 1]), 0))
        scenes.append(("the deformed membrane, coloured by the damage",
                       scene_data(gf(grid["fields"]["d"]), mesh, "d", order=1,
                                  deformation=deform, settings=quiet)))
    return scenes


def _bar_plot(grid: dict, names) -> str:
    """The profiles of a bar snapshot against x, as an inline SVG."""
    from matplotlib.figure import Figure
    x = grid["points"][:, 0]
    order = np.argsort(x, kind="stable")
    fig = Figure(figsize=(7, 1.9 * len(names)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(names), 1, sharex=True))
    for ax, n in zip(axes, names):
        ax.plot(x[order], grid["fields"][n][order], lw=1.2)
        ax.set_ylabel(n)
        ax.set_title(FIELD_TITLES.get(n, n), fontsize=9, loc="left")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("x")
    buf = io.StringIO()
    fig.savefig(buf, format="svg")
    svg = buf.getvalue()
    return svg[svg.index("<svg"):]


def snapshot_page(run_dir, name: str, fields=None) -> str:
    """The page of the snapshot ``name`` of a run (:func:`write_views`)."""
    run_dir = Path(run_dir)
    times = dict(snapshots(run_dir))
    if name not in times:
        raise ViewError(f"{run_dir}: no snapshot {name!r}; there are "
                        f"{', '.join(times) or 'none'}")
    grid = read_vtu(run_dir / "fields" / f"{name}.vtu")
    chosen = [n for n in (fields or VIEW_FIELDS) if n in grid["fields"]]
    unknown = [n for n in (fields or ()) if n not in grid["fields"]]
    if unknown:
        raise ViewError(f"fields: {', '.join(unknown)} not in the snapshot; it has "
                        f"{', '.join(grid['fields'])}")
    zero = [n for n in chosen if _round_off(grid["fields"][n])]
    chosen = [n for n in chosen if n not in zero]
    if not chosen:
        raise ViewError(f"{run_dir / 'fields' / name}.vtu: every chosen field is zero")
    title = f"{run_dir.name}: snapshot {name}, t = {times[name]:.6g}"
    note = ("Zero to round-off, not drawn: " + ", ".join(zero) + ".") if zero else ""
    if grid["cells"].shape[1] == 2:       # the bar: segments
        body = _bar_plot(grid, chosen)
        style = "body{margin:1em;font-family:sans-serif}h1{font-size:1.2em}"
        return (f"<!DOCTYPE html>\n<html>\n<head>\n<meta charset=\"utf-8\">\n"
                f"<title>{html.escape(title)}</title>\n<style>{style}</style>\n</head>\n"
                f"<body>\n<h1>{html.escape(title)}</h1>\n"
                + (f"<p>{html.escape(note)}</p>\n" if note else "")
                + f"{body}\n</body>\n</html>\n")
    return page(_membrane_scenes(grid, chosen), title=title, height="80vh",
                note=(note + " " if note else "")
                + "Drag to rotate, scroll to zoom, right-drag to move; the controls (top "
                  "right) set the colour range, the deformation and the mesh lines.")


def write_views(run_dir, names=None, fields=None, out=None) -> list[Path]:
    """Write one self-contained page per snapshot of a run into ``out`` (default
    ``DIR/views``): ``names`` the snapshots (default: the last; ``"all"``: every one),
    ``fields`` the fields (default :data:`VIEW_FIELDS` where present).  Returns the files."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ViewError(f"{run_dir}: no such run directory")
    available = [n for n, _ in snapshots(run_dir)]
    if not available:
        raise ViewError(f"{run_dir}: no field snapshots in fields/fields.pvd")
    if names is None:
        names = available[-1:]
    elif names == "all" or list(names) == ["all"]:
        names = available
    out = Path(out) if out is not None else run_dir / "views"
    written = []
    for name in names:
        text = snapshot_page(run_dir, name, fields)
        target = out / f"{name}.html"
        target.parent.mkdir(parents=True, exist_ok=True)
        results.atomic_write_text(target, text)
        written.append(target)
    return written
