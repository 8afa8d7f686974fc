"""Homogeneous histories of the Kumar-Lopez-Pamies material against the UMAT's reference data.

Uniaxial tension, pure shear and equibiaxial tension of the VHB 4910 material
(:class:`ngvpf.materials.KLPMaterial` defaults), the stretch going 1 -> 3 -> 1 over 80 s, at
the steps ``dt0/2^k`` (``k = 0 .. levels-1``), against the histories of the UMAT's Abaqus
examples (``--data DIR``, default ``$NGVPF_KLP_DATA`` or ``shared/data/klp-exact`` beside the
checkout; the data are not part of this repository).
Writes ``summary.json`` (``max_rel_error`` per loading: the largest of the Cauchy stress, psiE
and psiNE errors, each relative to its peak in the data; the observed order of convergence in
the step), ``curves_<loading>.csv`` (our finest history), ``compare_<loading>.csv`` (ours and
the data at the data's times), ``convergence.csv`` (per step: the difference to the next
finer step and the order from it and the one after) and the figures ``klp_homogeneous.png``
(our curves over the data) and ``klp_convergence.png``.  ``--set material.KEY=VALUE`` changes a
parameter of the material.  No phase-field runs: the study computes material points only (about
a minute; ``--quick``, four steps, a few seconds).
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .. import results
from ..materials import KLPMaterial, homogeneous, triangle
from ..progress import LOG
from ._common import Study, positive

#: loading -> (data file, the data's column of our loaded stress sigma11, of our sigma22 (the
#: constraint stress of pure shear) or None, the data's loaded logarithmic strain)
DATA = {
    "uniaxial": ("uniaxial_kappa10000.csv", "S33", None, "LE33"),
    "pure_shear": ("pure_shear_kappa10000.csv", "S22", "S33", "LE22"),
    "equibiaxial": ("equibiaxial_kappa10000.csv", "S11", None, "LE11"),
}
#: the bulk modulus of the data's slightly compressible runs (kappa/mu = 10000), in MPa
DATA_KAPPA = 146.2
#: the compared quantities: ours (a column of PointHistory.columns) and the data's column
QUANTITIES = ("stress", "psiE", "psiNE")


def default_data_dir() -> Path:
    """``$NGVPF_KLP_DATA``, else ``../shared/data/klp-exact`` beside the checkout of ngvpf (the
    directory that holds ``ngvpf/``)."""
    if "NGVPF_KLP_DATA" in os.environ:
        return Path(os.environ["NGVPF_KLP_DATA"])
    return Path(__file__).resolve().parents[2].parent / "shared" / "data" / "klp-exact"


def read_data(directory: Path, loading: str) -> dict | None:
    """The data of ``loading`` as ``column -> array``, or None when the file is missing."""
    path = Path(directory) / DATA[loading][0]
    if not path.exists():
        return None
    rows = results.read_csv(path)
    return {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0]}


def _ours(s: dict, loading: str) -> dict:
    return {"stress": s["sigma11"], "psiE": s["psi_eq"], "psiNE": s["psi_neq"],
            "lateral": s["sigma22"]}


def _theirs(d: dict, loading: str) -> dict:
    _, col, lateral, _ = DATA[loading]
    out = {"stress": d[col], "psiE": d["psiE"], "psiNE": d["psiNE"]}
    if lateral:
        out["lateral"] = d[lateral]
    return out


def _rel(a, b, peak) -> float:
    return float(np.max(np.abs(a - b)) / peak)


def data_equilibrium_check(d: dict, mat: KLPMaterial) -> float:
    """Largest difference, relative to its peak, between the data's psiE and the compressible
    form of the equilibrium energy at the data's own strains, ``(psi_eq(J^-2/3 I1) +
    kappa/2 (J - 1)^2) / J`` (per deformed volume): how well the data's equilibrium part is
    the model's once their compressibility is included."""
    from ..kinematics import Sym3
    from ..materials import klp
    lam2 = [np.exp(2.0 * d[f"LE{i}{i}"]) for i in (1, 2, 3)]
    J = np.sqrt(lam2[0] * lam2[1] * lam2[2])
    cb = [x * J ** (-2.0 / 3.0) for x in lam2]
    psi = (klp.psi_eq(Sym3(cb[0], 0.0, cb[1], cb[2]), mat)
           + 0.5 * DATA_KAPPA * (J - 1.0) ** 2) / J
    return _rel(psi, d["psiE"], np.max(np.abs(d["psiE"])))


def compare(material: KLPMaterial, data_dir: Path | None, dt0: float = 0.2, levels: int = 8,
            loadings=tuple(DATA)) -> dict:
    """Run every loading at the steps ``dt0/2^k`` and compare with the data (if any).

    Returns ``loading -> {dts, steps, times (s), histories (the finest), sampled (per level,
    at the comparison times), t, data, differences, orders, errors, errors_limit}``:
    ``differences[q][k] = max |y_k - y_k+1| / peak`` (successive levels), ``orders[q][k] =
    log2(differences[k]/differences[k+1])``; ``errors[q]`` of the finest level against the
    data, ``errors_limit[q]`` of the Richardson extrapolation ``2 y_K - y_K-1`` (first order).
    """
    lam = triangle(3.0, 40.0)
    out = {}
    for loading in loadings:
        d = read_data(data_dir, loading) if data_dir is not None else None
        t_cmp = d["t"] if d is not None else np.linspace(0.0, 80.0, 401)
        dts = [dt0 / 2 ** k for k in range(levels)]
        sampled, steps, times, finest = [], [], [], None
        for dt in dts:
            t0 = time.perf_counter()
            h = homogeneous(material, loading, lam, dt=dt, t_end=80.0)
            times.append(time.perf_counter() - t0)
            steps.append(h.t.size - 1)
            sampled.append(_ours(h.sample(t_cmp), loading))
            finest = h
        ref = _theirs(d, loading) if d is not None else sampled[-1]
        peaks = {q: float(np.max(np.abs(ref[q]))) for q in ref}
        diffs = {q: [_rel(a[q], b[q], peaks[q]) for a, b in zip(sampled[:-1], sampled[1:])]
                 for q in ("stress", "psiNE")}
        orders = {q: [math.log2(a / b) if b > 0 and a > 0 else None
                      for a, b in zip(v[:-1], v[1:])] for q, v in diffs.items()}
        entry = {"dts": dts, "steps": steps, "times": times, "history": finest,
                 "sampled": sampled, "t": t_cmp, "data": d, "differences": diffs,
                 "orders": orders, "peaks": peaks}
        if d is not None:
            fine, prev = sampled[-1], sampled[-2] if levels > 1 else sampled[-1]
            entry["errors"] = {q: _rel(fine[q], ref[q], peaks[q]) for q in ref}
            entry["errors_limit"] = {q: _rel(2 * fine[q] - prev[q], ref[q], peaks[q])
                                     for q in ref}
            entry["psiE_data_check"] = data_equilibrium_check(d, material)
            entry["data_stretch_deviation"] = float(np.max(np.abs(
                np.exp(d[DATA[loading][3]]) - lam(d["t"]))))
        out[loading] = entry
    return out


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------
def plot_curves(res: dict, path=None) -> Figure:
    """Our finest curves (lines) over the data (markers): the Cauchy stress against the
    stretch, and psiE, psiNE against time, for each loading."""
    n = len(res)
    fig = Figure(figsize=(4.2 * n, 7.5))
    axes = fig.subplots(2, n, squeeze=False)
    for j, (loading, e) in enumerate(res.items()):
        c = e["history"].columns()
        a1, a2 = axes[0, j], axes[1, j]
        a1.plot(c["lambda1"], c["sigma11"], "C0-", label="ngvpf, loaded")
        if loading == "pure_shear":
            a1.plot(c["lambda1"], c["sigma22"], "C1-", label="ngvpf, constraint")
        a2.plot(c["t"], c["psi_eq"], "C0-", label="ngvpf psi_eq")
        a2.plot(c["t"], c["psi_neq"], "C2-", label="ngvpf psi_neq")
        d = e["data"]
        if d is not None:
            th = _theirs(d, loading)
            lam = np.exp(d[DATA[loading][3]])
            sl = slice(None, None, 8)
            a1.plot(lam[sl], th["stress"][sl], "ko", ms=3, mfc="none", label="UMAT data")
            if "lateral" in th:
                a1.plot(lam[sl], th["lateral"][sl], "ks", ms=3, mfc="none")
            a2.plot(d["t"][sl], th["psiE"][sl], "ko", ms=3, mfc="none", label="data psiE")
            a2.plot(d["t"][sl], th["psiNE"][sl], "k^", ms=3, mfc="none", label="data psiNE")
        a1.set(title=loading.replace("_", " "), xlabel="stretch", ylabel="Cauchy stress (MPa)")
        a2.set(xlabel="t (s)", ylabel="energy per volume (MPa)")
        a1.legend(fontsize=8)
        a2.legend(fontsize=8)
    fig.tight_layout()
    if path is not None:
        results.save_figure(fig, Path(path))
    return fig


def plot_convergence(res: dict, path=None) -> Figure:
    """The difference between successive steps (relative to the peak) against the step: slope
    one for a first-order method."""
    fig = Figure(figsize=(5.5, 4.2))
    ax = fig.subplots()
    for j, (loading, e) in enumerate(res.items()):
        dts = np.array(e["dts"][:-1])
        for q, style in (("stress", "-o"), ("psiNE", "--s")):
            ax.loglog(dts, e["differences"][q], f"C{j}{style}", ms=4,
                      label=f"{loading.replace('_', ' ')}, {q}")
    if res:
        e = next(iter(res.values()))
        dts = np.array(e["dts"][:-1])
        ax.loglog(dts, e["differences"]["stress"][0] * dts / dts[0], "k:", label="slope 1")
    ax.set(xlabel="dt (s)", ylabel="max |y(dt) - y(dt/2)| / peak")
    ax.legend(fontsize=7)
    fig.tight_layout()
    if path is not None:
        results.save_figure(fig, Path(path))
    return fig


# ---------------------------------------------------------------------------------------------
# the study
# ---------------------------------------------------------------------------------------------
class KLPHomogeneous(Study):
    """Material-point histories of the KLP material, no phase-field runs: ``cases()`` is
    empty and :meth:`report` computes (its options are read back from ``study.json``)."""

    name = "klp_homogeneous"
    title = "KLP material: homogeneous histories against the UMAT's data, step convergence"
    figures = "klp_homogeneous.png, klp_convergence.png"

    def add_options(self, parser) -> None:
        parser.add_argument("--data", type=Path, default=None,
                            help="directory of the reference histories (default "
                                 "$NGVPF_KLP_DATA or ../shared/data/klp-exact beside the "
                                 "checkout)")
        parser.add_argument("--dt", type=positive, default=0.2,
                            help="the coarsest step, s (a divisor of the data's 0.2 s)")
        parser.add_argument("--levels", type=int, default=None,
                            help="steps dt/2^k, k < LEVELS (default 8; quick 4)")

    def cases(self, quick: bool, options, **axes) -> dict:
        return {}

    def report(self, out: Path, store: Path, cases: dict, summaries: dict, quick: bool,
               **axes) -> dict:
        info = results.read_json(Path(out) / "study.json")
        opts = info.get("options", {})
        changes = {}
        for key, value in info.get("overrides", []):
            if not key.startswith("material."):
                from ..params import ParameterError
                raise ParameterError(f"--set {key}: the study {self.name} takes material.KEY "
                                     f"only (a KLPMaterial parameter)", key)
            changes[key.removeprefix("material.")] = value
        data_dir = Path(opts.get("data") or default_data_dir())
        levels = int(opts.get("levels") or (4 if quick else 8))
        dt0 = float(opts.get("dt") or 0.2)
        if levels < 3:
            from ..params import ParameterError
            raise ParameterError(f"--levels {levels}: the observed order needs at least 3")
        have = data_dir.is_dir()
        if not have:
            LOG.warning(f"{self.name}: no reference data in {data_dir} (--data DIR or "
                        f"$NGVPF_KLP_DATA): our curves and the step convergence only")
        t0 = time.perf_counter()
        mat = KLPMaterial.from_dict(changes)
        res = compare(mat, data_dir if have else None, dt0, levels)
        wall = time.perf_counter() - t0
        rows = []
        for loading, e in res.items():
            for k, dt in enumerate(e["dts"]):
                row = {"loading": loading, "dt": dt, "steps": e["steps"][k],
                       "time_s": e["times"][k]}
                for q in ("stress", "psiNE"):
                    row[f"diff_{q}"] = e["differences"][q][k] if k < levels - 1 else ""
                    row[f"order_{q}"] = (e["orders"][q][k] if k < levels - 2
                                         and e["orders"][q][k] is not None else "")
                rows.append(row)
            cols = e["history"].columns()
            results.write_columns(Path(out) / f"curves_{loading}.csv", **cols)
            if e["data"] is not None:
                s = e["sampled"][-1]
                th = _theirs(e["data"], loading)
                results.write_columns(
                    Path(out) / f"compare_{loading}.csv", t=e["t"],
                    **{f"ngvpf_{q}": s[q] for q in th}, **{f"data_{q}": th[q] for q in th})
        results.write_csv(Path(out) / "convergence.csv", rows)
        plot_curves(res, Path(out) / "klp_homogeneous.png")
        plot_convergence(res, Path(out) / "klp_convergence.png")
        summary = {
            "material": mat.to_dict(), "data": str(data_dir) if have else None,
            "loading": "stretch 1 -> 3 -> 1, linear, over 80 s",
            "dts": res[next(iter(res))]["dts"],
            "max_rel_error": ({ld: max(e["errors"][q] for q in QUANTITIES)
                               for ld, e in res.items()} if have else None),
            "rel_error": ({ld: e["errors"] for ld, e in res.items()} if have else None),
            "rel_error_extrapolated": ({ld: e["errors_limit"] for ld, e in res.items()}
                                       if have else None),
            "observed_order": {ld: {q: e["orders"][q][-1] for q in e["orders"]}
                               for ld, e in res.items()},
            "observed_orders": {ld: e["orders"] for ld, e in res.items()},
            "step_error_finest": {ld: {q: e["differences"][q][-1] for q in e["differences"]}
                                  for ld, e in res.items()},
            "psiE_data_check": ({ld: e["psiE_data_check"] for ld, e in res.items()}
                                if have else None),
            "data_stretch_deviation": ({ld: e["data_stretch_deviation"]
                                        for ld, e in res.items()} if have else None),
            "wall_time_s": wall,
        }
        if have:
            for ld, e in res.items():
                LOG.info(f"{self.name}: {ld}: error to the data "
                         + ", ".join(f"{q} {100 * v:.3f} %" for q, v in e["errors"].items())
                         + f"; order {summary['observed_order'][ld]['stress']:.3f} (stress)")
        return summary


STUDY = KLPHomogeneous()
