"""Parameters: validation with messages that name the configuration key, JSON round trip,
physical constants."""
import json
import math

import pytest

from ngvpf.params import (
    BarGeometry,
    BarLoading,
    BarRun,
    CuttingRun,
    Discretisation,
    Material,
    ParameterError,
    Physical,
    Scheme,
    Solver,
    StepControl,
    Tolerances,
    run_from_dict,
)


@pytest.mark.parametrize("kw,msg", [
    (dict(beta=-1.0), r"material.beta = -1.0 is out of range; allowed range \[0.0, inf\)"),
    (dict(beta=math.nan), r"material.beta = nan is not finite"),
    (dict(beta=math.inf), r"material.beta = inf is not finite"),
    (dict(chi=0.0), r"material.chi = 0.0 is out of range; allowed range \(0.0, inf\]"),
    (dict(chi=-3), r"material.chi = -3 is out of range"),
    (dict(tau=-0.1), r"material.tau = -0.1 is out of range; allowed range \[0.0, inf\]"),
    (dict(tau="1"), r"material.tau must be a real number in \[0.0, inf\], got '1' \(type str\)"),
    (dict(beta=True), r"material.beta must be a real number in \[0.0, inf\), got True"),
    (dict(residual=0.5), r"material.residual = 0.5 is out of range; allowed range \[0.0, 0.01\]"),
])
def test_material_rejects_bad_values(kw, msg):
    with pytest.raises(ParameterError, match=msg) as err:
        Material(**kw)
    assert err.value.key == f"material.{next(iter(kw))}"


def test_other_parameters_reject_bad_values():
    cases = [
        (lambda: Discretisation(order_u=0), r"discretisation.order_u = 0 is out of range"),
        (lambda: Discretisation(order_u=1.5), r"discretisation.order_u must be an integer"),
        (lambda: StepControl(dt_cut=1.5), r"solver.steps.dt_cut = 1.5 is out of range"),
        (lambda: Scheme(pattern_rings=-1), r"solver.scheme.pattern_rings = -1 is out of range"),
        (lambda: Scheme(predictor_d_max=1.5),
         r"solver.scheme.predictor_d_max = 1.5 is out of range; allowed range \[0.0, 1.0\]"),
        (lambda: Scheme(predictor_d_order=3),
         r"solver.scheme.predictor_d_order = 3 is out of range; allowed range \[1, 2\]"),
        (lambda: Scheme(local_radius=-0.5),
         r"solver.scheme.local_radius = -0.5 is out of range; allowed range \[0.0, 100.0\]"),
        (lambda: Scheme(hessian_radius=-1.0),
         r"solver.scheme.hessian_radius = -1.0 is out of range; allowed range \[0.0, 100.0\]"),
        (lambda: Scheme(hessian_refresh=0),
         r"solver.scheme.hessian_refresh = 0 is out of range; allowed range \[1, 10000\]"),
        (lambda: Tolerances(local_tol_factor=0.5),
         r"solver.tolerances.local_tol_factor = 0.5 is out of range; allowed range "
         r"\[1.0, 1000000.0\]"),
        (lambda: StepControl(snap_after_cuts=-1),
         r"solver.steps.snap_after_cuts = -1 is out of range"),
        (lambda: StepControl(dt0=1.0, dt_max=0.5),
         r"solver.steps.dt0 = 1.0 is out of range; allowed range \[1e-08, 0.5\]"),
        (lambda: Scheme(coupling="coupld"),
         r"solver.scheme.coupling = 'coupld' is not one of \['coupled', 'staggered'\] "
         r"\(did you mean 'coupled'\?\)"),
        (lambda: BarLoading(rate=-0.1), r"loading.rate = -0.1 is out of range"),
        (lambda: BarLoading(kind="relaxation", stretch=0.5),
         r"loading.stretch = 0.5 is out of range"),
        (lambda: BarLoading(kind="creep"), r"loading.kind = 'creep' is not one of"),
        (lambda: BarGeometry(h_fine=0.0), r"geometry.h_fine = 0.0 is out of range"),
        (lambda: Physical(l_f=0.0), r"physical.l_f = 0.0 is out of range"),
    ]
    for make, msg in cases:
        with pytest.raises(ParameterError, match=msg):
            make()


def test_json_round_trip_and_unknown_keys():
    cfg = BarRun(material=Material(beta=1.0, chi=math.inf, tau=0.0))
    text = json.dumps(cfg.to_dict())
    back = run_from_dict(json.loads(text))
    assert back == cfg
    bad = cfg.to_dict()
    bad["material"]["betta"] = 1.0
    with pytest.raises(ParameterError, match=r"unknown key 'material.betta' \(did you mean "
                                             r"'beta'\?\)") as err:
        run_from_dict(bad)
    assert err.value.key == "material.betta"
    bad = cfg.to_dict()
    bad["solver"]["steps"]["dtmax"] = 1.0
    with pytest.raises(ParameterError, match=r"unknown key 'solver.steps.dtmax' \(did you mean "
                                             r"'dt_max'\?\)"):
        run_from_dict(bad)
    bad = cfg.to_dict()
    bad["solver"]["tolerances"] = 3
    with pytest.raises(ParameterError, match=r"\[solver.tolerances\] must be a table"):
        run_from_dict(bad)
    with pytest.raises(ParameterError, match=r"kind = 'tear' is not one of"):
        run_from_dict({"kind": "tear"})
    with pytest.raises(ParameterError, match=r"kind = 'cuting' .* \(did you mean 'cutting'\?\)"):
        run_from_dict({"kind": "cuting"})


def test_solver_groups_and_changes():
    s = Solver()
    assert s.scheme.coupling == "coupled" and s.scheme.time == "bdf2"
    t = s.changed(steps={"dt_max": 0.1}, scheme={"local_radius": 0.0})
    assert t.steps.dt_max == 0.1 and t.scheme.local_radius == 0.0
    assert t.tolerances == s.tolerances and s.steps.dt_max == 0.2      # s itself unchanged
    with pytest.raises(ParameterError, match="unknown key 'solver.steps.dt_maxx'"):
        s.changed(steps={"dt_maxx": 0.1})


def test_physical_constants_give_the_material():
    p = Physical(mu_eq=0.5e6, mu_neq=2.5e6, G_c=3e3, l_f=4e-4, tau_v=2.0, tau_d=0.2)
    mat = p.material()
    assert mat.beta == pytest.approx(5.0)
    assert mat.chi == pytest.approx(3e3 / (4e-4 * 0.5e6))
    assert mat.tau == pytest.approx(10.0)
    assert p.scale("speed") == pytest.approx(4e-4 / 0.2)
    assert p.scale("energy_per_area") == pytest.approx(0.5e6 * 4e-4)
    cfg = CuttingRun(material=mat, physical=p)
    assert run_from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ParameterError, match=r"material.tau = 1.0 contradicts the physical "
                                             r"constants, which give 10"):
        CuttingRun(material=mat.replace(tau=1.0), physical=p)
    # two representable constants whose product is not: refused, naming them
    with pytest.raises(ParameterError, match=r"physical.l_f \* physical.mu_eq .* underflows"):
        Physical(mu_eq=1e-296, l_f=1e-296).material()
