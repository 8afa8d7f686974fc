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
    for lam, word in ((2.5, f"{100 * (1 - ratio[2.5]):.0f} % slower at 2.5"),
                      (3.5, f"{100 * (ratio[3.5] - 1):.1f} % faster at"),
                      (3.0, f"(+{100 * (ratio[3.0] - 1):.1f} %)")):
        assert word in DOC, lam
