"""The measured data of the KLP studies in ``validation/`` (the tables of the full-size
studies, each the study's own CSV), and what docs/materials.md says of them: its tables are
the data, its statements follow from them."""
from pathlib import Path

import pytest

from ngvpf import results

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "materials.md").read_text()
NAMES = {"klp": "VHB 4910", "neohooke": "neo-Hookean"}


def _cutting_line(r) -> str:
    return (f"| {r['lambda_pre']:g} | {NAMES[r['material']]} | {r['steady_speed']:#.4g} | "
            f"{r['speed_mm_s']:#.3g} | {r['tearing_energy']:.2f} "
            f"({r['tearing_energy_J_m2']:.0f} J/m^2) | {r['tearing_energy_viscous']:.2f} + "
            f"{r['tearing_energy_fracture']:.2f} | {r['tearing_energy_analytic']:.2f} "
            f"({100 * r['tearing_energy_error']:+.2f} %) | "
            f"{100 * r['energy_balance_error']:.2f} % | {int(r['steps'])} |")


def test_the_cutting_table_of_the_docs_is_the_data():
    """`ngvpf study cutting_klp --jobs 2` (validation/klp_cutting.csv): every run ok, each
    material's tearing energy its own pure-shear release within 1 % (the accuracy of eq. (25)
    for the paper's material; measured 0.44-0.80 %), the energy balance within 1.5 %; the VHB
    crack slower than the neo-Hookean one at 2.5 and faster at 3.5, with less energy
    released at every pre-stretch, as the docs say."""
    rows = results.read_csv(ROOT / "validation" / "klp_cutting.csv")
    assert {(r["material"], r["lambda_pre"]) for r in rows} == {
        (m, lam) for m in NAMES for lam in (2.5, 3.0, 3.5)}
    for r in rows:
        assert _cutting_line(r) in DOC, r["case"]
        assert r["status"] == "ok" and r["arrested"] in (False, "False")
        assert abs(r["tearing_energy_error"]) < 0.01 and r["energy_balance_error"] < 0.015
        assert r["tearing_energy"] == pytest.approx(
            r["tearing_energy_viscous"] + r["tearing_energy_fracture"], rel=0.01)
    by = {(r["material"], r["lambda_pre"]): r for r in rows}
    ratio = {lam: by["klp", lam]["steady_speed"] / by["neohooke", lam]["steady_speed"]
             for lam in (2.5, 3.0, 3.5)}
    assert ratio[2.5] < 0.95 and abs(ratio[3.0] - 1) < 0.01 and ratio[3.5] > 1.03
    assert all(by["klp", lam]["tearing_energy_analytic"]
               < 0.95 * by["neohooke", lam]["tearing_energy_analytic"] for lam in ratio)
    # "releases 5.6-6.5 % less", "1.6 times as much in the bulk and a third less at the crack"
    less = [1 - by["klp", lam]["tearing_energy_analytic"]
            / by["neohooke", lam]["tearing_energy_analytic"] for lam in ratio]
    assert f"{100 * min(less):.1f}-{100 * max(less):.1f} % less" in DOC
    for lam in ratio:
        k, n = by["klp", lam], by["neohooke", lam]
        assert k["tearing_energy_viscous"] / n["tearing_energy_viscous"] == pytest.approx(
            1.6, abs=0.05)
        assert k["tearing_energy_fracture"] / n["tearing_energy_fracture"] == pytest.approx(
            2 / 3, abs=0.05)
    for lam, word in ((2.5, f"{100 * (1 - ratio[2.5]):.0f} % slower at 2.5"),
                      (3.5, f"{100 * (ratio[3.5] - 1):.1f} % faster at"),
                      (3.0, f"(+{100 * (ratio[3.0] - 1):.1f} %)")):
        assert word in DOC, lam


def _convergence_line(r) -> str:
    return (f"| {NAMES[r['material']]} | {r['sequence']} | {r['value']:.4g} | "
            f"{r['cell_across']:.3f} x {r['cell_along']:.3f} | {r['dd_target']:g} | "
            f"{r['window_speed']:.4f} | {int(r['steps'])} |")


def _judgement(material, seq, j) -> str:
    head = f"{NAMES[material]}, {seq}:"
    if j.get("limit") is None:
        return f"{head} no limit ({j['why']})"
    return (f"{head} limit {j['limit']:.4f}, observed order {j['order']:.2f}, the default "
            f"{100 * (j['default'] / j['limit'] - 1):+.2f} %")


def klp_convergence_judgements(rows) -> dict:
    """The judgement of each sequence of validation/klp_convergence.csv, as the study makes
    it (:func:`ngvpf.studies.cutting_klp_convergence.sequence`), with the default's speed."""
    from ngvpf.studies.cutting_klp_convergence import sequence
    out = {}
    for m in NAMES:
        for q in ("step", "mesh"):
            j = sequence(rows, m, q)
            j["default"] = next(r["window_speed"] for r in rows if r["material"] == m
                                and r["sequence"] == q and r["case"] in (
                                    "klp_lam2.5", "neohooke_lam2.5"))
            out[m, q] = j
    return out


def test_the_convergence_tables_of_the_docs_are_the_data():
    """`ngvpf study cutting_klp_convergence --jobs 2` (validation/klp_convergence.csv): every
    run ok; the docs' table of the runs and its judgement of each sequence are the data's."""
    rows = results.read_csv(ROOT / "validation" / "klp_convergence.csv")
    assert len(rows) == 12 and all(r["status"] == "ok" for r in rows)
    for r in rows:
        assert _convergence_line(r) in DOC, r["case"]
    for (m, q), j in klp_convergence_judgements(rows).items():
        assert _judgement(m, q, j) in DOC, (m, q)


def _prenotched_line(r) -> str:
    def f(v, fmt):
        return "-" if v in (None, "") else format(v, fmt)
    return (f"| {r['lambdadot']:g} | {r['lambdadot_per_s']:.3g} | {NAMES[r['material']]} | "
            f"{f(r['onset_stretch'], '.3f')} | {f(r['onset_stress_kPa'], '.2f')} | "
            f"{f(r['peak_stretch'], '.3f')} | {f(r['peak_stress_kPa'], '.2f')} | "
            f"{100 * r['energy_balance_error']:.2f} % | {int(r['steps'])} |")


def test_the_prenotched_table_of_the_docs_is_the_data():
    """`ngvpf study prenotched_klp --jobs 2` (validation/klp_prenotched.csv): every run ok
    and past its peak, the energy balance within 1 %; the docs' table is the data."""
    rows = results.read_csv(ROOT / "validation" / "klp_prenotched.csv")
    assert {(r["material"], r["lambdadot"]) for r in rows} == {
        (m, v) for m in NAMES for v in (0.001, 0.01, 0.1)}
    for r in rows:
        assert r["status"] == "ok" and r["past_peak"] in (True, "True")
        assert r["energy_balance_error"] < 0.01
        assert _prenotched_line(r) in DOC, r["case"]


def test_what_the_docs_say_of_the_convergence_follows_from_the_data():
    """The figures of docs/materials.md section 9: the changes of the VHB and neo-Hookean
    speeds over the mesh, Roache's error bar of the VHB limit, the speed ratios, the range of
    the tearing energies."""
    from ngvpf.studies.cutting_klp_convergence import speed_ratio
    rows = results.read_csv(ROOT / "validation" / "klp_convergence.csv")
    mesh = {m: [r["window_speed"] for r in sorted(
        (r for r in rows if r["material"] == m and r["sequence"] == "mesh"),
        key=lambda r: -r["value"])] for m in NAMES}
    k, n = mesh["klp"], mesh["neohooke"]
    assert f"by {100 * (k[1] / k[0] - 1):.1f} % and then {100 * (k[2] / k[1] - 1):.1f} %" in DOC
    assert f"({100 * (n[1] / n[0] - 1):.1f} % then {100 * (n[2] / n[1] - 1):.1f} %)" in DOC
    assert f"moves by {100 * (1 - n[2] / n[0]):.1f} % over the same cells" in DOC
    j = klp_convergence_judgements(rows)["klp", "mesh"]
    sizes = sorted({r["value"] for r in rows if r["sequence"] == "mesh"}, reverse=True)
    bar = 1.25 * abs(k[2] - k[1]) / ((sizes[1] / sizes[2]) ** j["order"] - 1)
    assert f"error bar of such a limit is {bar:.1f} ({100 * bar / j['limit']:.0f} %)" in DOC
    ratios = [v for _, v in speed_ratio(rows, "mesh")]
    assert f"is {ratios[0]:.3f}, {ratios[1]:.3f}\n  and {ratios[2]:.3f}" in DOC
    for m in NAMES:
        g = [r["tearing_energy"] for r in rows if r["material"] == m]
        assert f"{min(g):.2f}-{max(g):.2f}" in DOC and max(g) / min(g) - 1 < 0.0015
