"""The studies run end to end from their scripts and from ``ngvpf study``, and write what they
promise; the study helpers."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from ngvpf import results
from ngvpf.studies import PAPER_STUDIES, STUDIES, cutting

ROOT = Path(__file__).resolve().parents[1]


def run_script(name, out, *extra, quick=True):
    cmd = [sys.executable, str(ROOT / "studies" / f"{name}.py"), *(["--quick"] if quick else []),
           "--quiet", "--out", str(out), *extra]
    subprocess.run(cmd, check=True, cwd=ROOT, timeout=900)
    return json.loads((out / "summary.json").read_text())


#: the smallest setting of each study: one or two cases, the cracks stopped after a short
#: growth (a_stop = 6 on the reduced specimen, whose crack starts at 5, or t_max 4 for the slow
#: viscous cases, which take t = 69 to get there at tau = 1), the pre-notched stretch ended at
#: 1.1, the bar stopped at damage onset at the fastest rate; what is checked is that the study
#: starts, runs its cases through its command and writes its report
SMALLEST = {
    "bar_relaxation": ["--levels", "2"],
    "bar_rupture": ["--rates", "10", "--set", "loading.stop=onset"],
    "cutting": ["--a-stop", "6"],
    "cutting_tau_beta": ["--betas", "5", "--taus", "0.3", "--set", "loading.a_stop=6",
                         "--set", "loading.t_max=4"],
    "cutting_prestretch": ["--pairs", "5:0.1", "--lambdas", "2", "--set", "loading.a_stop=6"],
    "cutting_fields": ["--set", "loading.a_stop=6", "--set", "loading.t_max=4"],
    "cutting_convergence": ["--only", "quick_lam2_beta5_tau0", "--set", "loading.a_stop=6"],
    "prenotched_tau01": ["--rates", "0.1", "--set", "loading.lambda_max=1.1"],
    "prenotched_tau100": ["--rates", "0.1", "--set", "loading.lambda_max=1.1"],
    "klp_homogeneous": ["--levels", "3"],
    "cutting_klp": ["--set", "loading.a_stop=5.5"],
    "cutting_klp_convergence": ["--only", "quick_klp_lam2.5_struct", "--set",
                                "loading.a_stop=5.5"],
    "prenotched_klp": ["--set", "loading.lambda_max=1.1"],
}
#: the report files of each study
REPORTS = {
    "bar_relaxation": ["fig4_relaxation.png", "relaxation.csv"],
    "bar_rupture": ["fig5_rupture.png", "damage_profiles.csv"],
    "cutting": ["fig6_speed.png", "crack.csv", "fields/fields.pvd"],
    "cutting_tau_beta": ["fig7_speed_tau.png", "fig12_tearing.png", "speed_tau_beta.csv"],
    "cutting_prestretch": ["fig13_speed_prestretch.png", "speed_prestretch.csv"],
    "cutting_fields": ["fig8_9_tau.png"],
    "cutting_convergence": ["convergence.csv"],
    "prenotched_tau01": ["stress_stretch_tau0.1.png", "powers_tau0.1.png", "prenotched.csv"],
    "prenotched_tau100": ["stress_stretch_tau100.png", "prenotched.csv"],
    "klp_homogeneous": ["klp_homogeneous.png", "convergence.csv"],
    "cutting_klp": ["klp_speed_prestretch.png", "speed_klp.csv"],
    "cutting_klp_convergence": ["convergence_klp.csv"],
    "prenotched_klp": ["klp_stress_stretch.png", "prenotched_klp.csv"],
}


def test_every_study_has_a_smallest_setting_and_a_script():
    assert set(SMALLEST) == set(STUDIES) == set(REPORTS)
    assert {p.stem for p in (ROOT / "studies").glob("*.py")} == set(STUDIES)


@pytest.mark.parametrize("name", sorted(SMALLEST))
def test_each_study_command_runs_end_to_end(name, tmp_path):
    out = tmp_path / "out"
    extra = list(SMALLEST[name])
    if STUDIES[name].shared_cases:
        extra += ["--cases", str(tmp_path / "cases")]
    s = run_script(name, out, *extra)
    for f in REPORTS[name]:
        assert (out / f).stat().st_size > 0, f
    if STUDIES[name].single:
        assert s["status"] == "ok"
    else:
        assert s["study"] == name and s["quick"] is True
        info = json.loads((out / "study.json").read_text())
        assert info["study"] == name and all(v is not None for v in info["cases"].values())


def test_study_all_runs_every_study_in_order(monkeypatch, tmp_path):
    """``ngvpf study all`` runs each study of the paper once, into OUT/<study>, with the
    options given."""
    from ngvpf import cli
    calls = []
    monkeypatch.setattr(cli, "_one_study",
                        lambda study, args, out, axes, options: calls.append(
                            (study.name, Path(out), args.quick, args.jobs)) or 0)
    assert cli.main(["study", "all", "--quick", "--jobs", "2", "--out", str(tmp_path)]) == 0
    assert calls == [(n, tmp_path / n, True, 2) for n in PAPER_STUDIES]
    # every study of the paper, and those beyond it by name only
    assert set(STUDIES) - set(PAPER_STUDIES) == {"klp_homogeneous", "cutting_klp",
                                                 "cutting_klp_convergence", "prenotched_klp"}


def test_bar_relaxation_quick(tmp_path):
    s = run_script("bar_relaxation", tmp_path)
    assert s["levels"] == [1.5, 2.0, 3.0, 4.0]
    for k in ("stress_at_hold", "apparent_time"):
        assert len(s[k]) == 4
    # the apparent relaxation time falls with the level (Fig. 4), and stays below tau_v
    ta = s["apparent_time"]
    assert all(a > b for a, b in zip(ta, ta[1:])) and ta[0] < 1.0
    # the ramp is fast (1e-3 tau_v): the stress at hold is the instantaneous
    # (1 + beta)(l - l^-2) within 0.2 %
    for lev, p in zip(s["levels"], s["stress_at_hold"]):
        assert p == pytest.approx(2 * (lev - lev ** -2), rel=2e-3)
    assert (tmp_path / "fig4_relaxation.png").stat().st_size > 10_000
    # each run writes its profiles as a ParaView series
    assert (tmp_path / "level_2" / "fields" / "fields.pvd").exists()
    # a second call reuses the finished cases instead of refusing or recomputing
    s2 = run_script("bar_relaxation", tmp_path)
    assert s2["apparent_time"] == s["apparent_time"]


@pytest.mark.slow
def test_bar_rupture_quick(tmp_path):
    s = run_script("bar_rupture", tmp_path)
    assert s["rate_tau_v"] == [0.1, 1.0, 10.0]
    for k in ("onset_stretch", "onset_stress", "peak_stress", "peak_stretch",
              "energy_balance_error"):
        assert len(s[k]) == 3 and all(v is not None for v in s[k])
    # faster loading: damage starts at a lower stretch and a higher stress (Fig. 5b)
    assert s["onset_stretch"][0] > s["onset_stretch"][1] > s["onset_stretch"][2]
    assert s["onset_stress"][0] < s["onset_stress"][1] < s["onset_stress"][2]
    assert max(s["energy_balance_error"]) < 0.01
    assert (tmp_path / "fig5_rupture.png").stat().st_size > 10_000


def test_finished_run_ignores_only_the_stop_length(tmp_path):
    """A study collecting its cases takes the finished run of the same case that got furthest,
    whatever crack length ended it, and nothing of another case or of a failed run."""
    from ngvpf.sweep import collect_cases, finished_run

    def fake(name, cfg, status="ok", a_final=None):
        d = tmp_path / name
        d.mkdir()
        results.write_json(d / "config.json", cfg.to_dict())
        results.write_json(d / "summary.json", {"status": status, "a_final": a_final})

    base = cutting(tau=0.1, quick=True)
    at = lambda a: base.replace(loading=base.loading.replace(a_stop=a))
    fake("short", at(12.0), a_final=12.0)
    fake("long", at(18.0), a_final=18.0)
    fake("failed", at(20.0), status="failed", a_final=19.0)
    fake("other", cutting(tau=0.3, quick=True), a_final=20.0)
    assert finished_run(tmp_path, base).name == "long"
    assert finished_run(tmp_path, cutting(tau=1.0, quick=True)) is None
    got = collect_cases({"a": base, "b": cutting(tau=1.0, quick=True)}, tmp_path)
    assert list(got) == ["a"] and got["a"]["run_dir"].endswith("long")


def test_a_run_that_reached_a_stop_does_not_depend_on_t_max(tmp_path):
    """A study reuses a finished case stored with another time limit only if that limit did not
    end it (the crack reached a_stop); a run cut short by t_max is run again; other output
    settings are the same run."""
    from ngvpf.sweep import finished_same_run

    cfg = cutting(tau=0.1, quick=True)
    old = cfg.replace(loading=cfg.loading.replace(t_max=100.0))
    for name, reached in (("reached", True), ("cut", False)):
        d = tmp_path / name
        d.mkdir()
        results.write_json(d / "config.json", old.to_dict())
        results.write_json(d / "summary.json", {"status": "ok", "reached_a_stop": reached})
    assert finished_same_run(tmp_path / "reached", cfg)
    assert not finished_same_run(tmp_path / "cut", cfg)
    assert finished_same_run(tmp_path / "cut", old)
    assert finished_same_run(tmp_path / "cut", old.replace(output=old.output.replace(every=7)))
    # any other change is another run
    assert not finished_same_run(tmp_path / "reached", cutting(tau=0.3, quick=True))


@pytest.mark.slow
def test_cutting_fields_collects_a_shortened_run(tmp_path):
    """``cutting_fields --collect`` plots the snapshot of a case run elsewhere and stopped early
    (here the quick beta = 5, tau = 0.3 case run to a = 16, past the snapshot at a = 15), and
    leaves a missing case (tau = 1) as an empty panel without running it."""
    cases = tmp_path / "cases"
    cmd = [sys.executable, str(ROOT / "studies" / "cutting.py"), "--quick", "--quiet",
           "--tau", "0.3", "--a-stop", "16", "--out", str(cases / "lam2_beta5_tau0.3_a16")]
    subprocess.run(cmd, check=True, cwd=ROOT, timeout=900)
    s = run_script("cutting_fields", tmp_path / "fields", "--collect", "--cases", str(cases))
    snaps = {r["case"]: r["snapshot"] for r in s["fig8_9_tau"]}
    assert snaps["quick_lam2_beta5_tau1"] is None
    assert snaps["quick_lam2_beta5_tau0.3"].endswith("lam2_beta5_tau0.3_a16/fields/fields.pvd")
    assert (cases / "lam2_beta5_tau0.3_a16" / "fields" / "a15.vtu").exists()
    assert (tmp_path / "fields" / "fig8_9_tau.png").stat().st_size > 10_000
    assert not (cases / "quick_lam2_beta5_tau1").exists()


def test_structured_limit_extrapolates_only_an_asymptotic_sequence():
    """The convergence study extrapolates the structured band sequence from its finest three
    sizes only where they converge, and otherwise gives the finest speed as a lower estimate
    of the limit if the sequence rises at every refinement: the stored elastic speeds (steps
    0.356, 0.101, 0.136) give no limit; a sequence q0 - C h^2 gives q0 back."""
    from ngvpf.studies.cutting_convergence import STRUCTURED_H, structured_limit

    def rows(q):
        return [{"sequence": "structured", "band_h": h, "window_speed": v}
                for h, v in zip(STRUCTURED_H, q)]
    table = results.read_csv(ROOT / "validation" / "cutting_speeds.csv")
    seq = {r["band_h"]: r["speed"] for r in table if r["tau"] == 0.0 and r["a_to"] == 65.0
           and r["band_diagonal"] == "alternating"}
    stored = [seq[h] for h in STRUCTURED_H]
    out = structured_limit(rows(stored))
    assert out["limit"] is None and "does not converge" in out["why"]
    assert out["lower_estimate"] == stored[-1] == 5.1619
    out = structured_limit(rows([5.3 - 2.0 * h ** 2 for h in STRUCTURED_H]))
    assert out["limit"] == pytest.approx(5.3, abs=2e-3)     # sizes only nearly in ratio sqrt 2
    assert out["order"] == pytest.approx(2.0, abs=0.05)
    assert out["lower_estimate"] == pytest.approx(5.3 - 2.0 * 0.088 ** 2)
    out = structured_limit(rows([4.5, 4.9, 4.8, 4.85]))      # not monotone
    assert out["limit"] is None and out["lower_estimate"] is None
    assert structured_limit(rows(stored)[:3])["why"].startswith("not every band h")


def test_cell_fit_of_the_study_is_the_plane_of_the_stored_table():
    """The convergence study's plane through its runs and the limit of the stored table are
    the same fit (:func:`~ngvpf.studies.cutting_convergence.cell_plane`): rows made from the
    elastic table give its limit and use exactly its runs in range; a missing window speed
    (NaN) drops a row; rows that do not determine the plane give ``None`` and why."""
    from ngvpf.geometry import band_cell_sizes
    from ngvpf.params import MembraneGeometry
    from ngvpf.studies.cutting_convergence import cell_fit, table_limits

    table = results.read_csv(ROOT / "validation" / "cutting_speeds.csv")
    ref = table_limits(table, 0.0)["cell_fit"]
    rows = []
    for r in table:
        if not (r["tau"] == 0.0 and r["a_to"] == 45.0 and r["band_diagonal"] == "alternating"
                and r["order_u"] == 1):
            continue
        hx = r["band_h_across"] if r["band_h_across"] != "" else None
        cx, cy = band_cell_sizes(MembraneGeometry(band_h=r["band_h"], band_h_across=hx,
                                                  band_mesh="structured"))
        rows.append({"case": f"{r['band_h']}x{hx}", "sequence": "cells", "cell_across": cx,
                     "cell_along": cy, "cell_window_speed": r["speed"]})
    rows.append({"case": "unfinished", "sequence": "cells", "cell_across": 0.1,
                 "cell_along": 0.1, "cell_window_speed": math.nan})
    rows.append({"case": "netgen", "sequence": "free", "cell_across": 0.1,
                 "cell_along": 0.1, "cell_window_speed": 9.0})
    out = cell_fit(rows)
    assert out["limit"] == ref["limit"] and out["max_residual"] == ref["max_residual"]
    assert out["cases"] == [f"{r[0]}x{r[1]}" for r in ref["runs"]]
    assert "0.25x0.0625" not in out["cases"]            # aspect 4: outside the range
    squares = [r for r in rows if r["case"].endswith("None")][1:]    # near-squares only
    out = cell_fit(squares)
    assert out["limit"] is None and "aspect" in out["why"] and len(out["cases"]) == 3


def test_klp_convergence_sequences_and_speed_ratio():
    """The KLP convergence study's report: a sequence ``7 + 2 h`` (steps 0.2, 0.1, 0.05)
    extrapolates to 7 at order 1; one without a window speed gives no limit and says why; the
    speed ratio pairs the materials' runs of equal value, coarse to fine."""
    from ngvpf.studies.cutting_klp_convergence import members, sequence, speed_ratio
    rows = [{"material": m, "sequence": "step", "value": h, "window_speed": f * (7 + 2 * h)}
            for m, f in (("klp", 1.0), ("neohooke", 1.25)) for h in (0.05, 0.2, 0.1)]
    rows += [{"material": "klp", "sequence": "mesh", "value": h, "window_speed": v}
             for h, v in ((0.27, 7.0), (0.2, math.nan), (0.14, 7.2))]
    out = sequence(rows, "klp", "step")
    assert out["sizes"] == [0.2, 0.1, 0.05]
    assert out["limit"] == pytest.approx(7.0) and out["order"] == pytest.approx(1.0)
    assert sequence(rows, "klp", "mesh")["limit"] is None
    assert "window speed" in sequence(rows, "klp", "mesh")["why"]
    assert speed_ratio(rows, "step") == [[h, pytest.approx(0.8)] for h in (0.2, 0.1, 0.05)]
    assert speed_ratio(rows, "mesh") == []
    # the default run is in both sequences of each material, under the name of its case in
    # the study cutting_klp
    names = [m[0] for m in members() if m[0] == "klp_lam2.5"]
    assert len(names) == 2 and len({m[0] for m in members()}) == 10


def test_convergence_reports_skip_cases_an_interruption_never_started(tmp_path):
    """A study stopped before some of its cases started reports the rest: the KLP
    convergence study with only its default run (a crack at speed 2 through the window) and
    the paper's with none."""
    from ngvpf.studies.cutting_klp_convergence import STUDY, members
    run_dir = tmp_path / "quick_klp_lam2.5_struct"
    run_dir.mkdir()
    results.write_columns(run_dir / "history.csv", phase=["propagation"] * 20,
                          t=[0.5 * i for i in range(20)], a=[5.0 + i for i in range(20)])
    cases = {m[0]: m[4] for m in members(quick=True)}
    summaries = {n: {"status": "interrupted", "reason": "not started",
                     "run_dir": str(tmp_path / n)} for n in cases}
    summaries[run_dir.name] = {"status": "ok", "run_dir": str(run_dir), "steps": 20}
    s = STUDY.report(tmp_path, tmp_path, cases, summaries, True)
    assert [(r["sequence"], r["window_speed"]) for r in s["runs"]] == [("step", 2.0),
                                                                        ("mesh", 2.0)]
    assert all(q["limit"] is None for q in s["sequences"])
    paper = STUDIES["cutting_convergence"]
    names = paper.cases(True, {})
    s = paper.report(tmp_path, tmp_path, names, {n: {"status": "interrupted",
                                                     "run_dir": str(tmp_path / n)}
                                                 for n in names}, True)
    assert s["runs"] == []
