"""Parameters: validation with clear messages, JSON round trip, physical units."""
import json
import math

import pytest

from ngvpf.params import (BarGeometry, BarLoading, BarRun, Discretisation, Material,
                          ParameterError, Solver, run_from_dict)


@pytest.mark.parametrize("kw,msg", [
    (dict(beta=-1.0), r"Material.beta = -1.0 is out of range; allowed range \[0.0, inf\)"),
    (dict(beta=math.nan), r"Material.beta = nan is not finite"),
    (dict(beta=math.inf), r"Material.beta = inf is not finite"),
    (dict(chi=0.0), r"Material.chi = 0.0 is out of range; allowed range \(0.0, inf\)"),
    (dict(chi=-3), r"Material.chi = -3 is out of range"),
    (dict(tau=-0.1), r"Material.tau = -0.1 is out of range; allowed range \[0.0, inf\)"),
    (dict(tau="1"), r"Material.tau must be a real number, got '1' \(type str\)"),
    (dict(beta=True), r"Material.beta must be a real number, got True"),
    (dict(residual=0.5), r"Material.residual = 0.5 is out of range; allowed range \[0.0, 0.01\]"),
])
def test_material_rejects_bad_values(kw, msg):
    with pytest.raises(ParameterError, match=msg):
        Material(**kw)


def test_other_parameters_reject_bad_values():
    with pytest.raises(ParameterError, match=r"Discretisation.order_u = 0 is out of range"):
        Discretisation(order_u=0)
    with pytest.raises(ParameterError, match=r"Discretisation.order_u must be an integer"):
        Discretisation(order_u=1.5)
    with pytest.raises(ParameterError, match=r"Solver.dt_cut = 1.5 is out of range"):
        Solver(dt_cut=1.5)
    with pytest.raises(ParameterError, match=r"Solver.pattern_rings = -1 is out of range"):
        Solver(pattern_rings=-1)
    with pytest.raises(ParameterError,
                       match=r"Solver.predictor_d_max = 1.5 is out of range; allowed range "
                             r"\[0.0, 1.0\]"):
        Solver(predictor_d_max=1.5)
    with pytest.raises(ParameterError,
                       match=r"Solver.predictor_d_order = 3 is out of range; allowed range "
                             r"\[1, 2\]"):
        Solver(predictor_d_order=3)
    with pytest.raises(ParameterError,
                       match=r"Solver.local_radius = -0.5 is out of range; allowed range "
                             r"\[0.0, 100.0\]"):
        Solver(local_radius=-0.5)
    with pytest.raises(ParameterError,
                       match=r"Solver.local_tol_factor = 0.5 is out of range; allowed range "
                             r"\[1.0, 1000000.0\]"):
        Solver(local_tol_factor=0.5)
    with pytest.raises(ParameterError, match=r"Solver.snap_after_cuts = -1 is out of range"):
        Solver(snap_after_cuts=-1)
    with pytest.raises(ParameterError, match=r"BarLoading.rate = -0.1 is out of range"):
        BarLoading(rate=-0.1)
    with pytest.raises(ParameterError, match=r"BarLoading.stretch = 0.5 is out of range"):
        BarLoading(kind="relaxation", stretch=0.5)
    with pytest.raises(ParameterError, match=r"BarLoading.kind = 'creep' is not one of"):
        BarLoading(kind="creep")
    with pytest.raises(ParameterError, match=r"BarGeometry.h_fine = 0.0 is out of range"):
        BarGeometry(h_fine=0.0)


def test_json_round_trip_and_unknown_keys():
    cfg = BarRun(material=Material(beta=1.0, chi=math.inf, tau=0.0))
    text = json.dumps(cfg.to_dict())
    back = run_from_dict(json.loads(text))
    assert back == cfg
    bad = cfg.to_dict()
    bad["material"]["betta"] = 1.0
    with pytest.raises(ParameterError, match=r"unknown key\(s\) for Material: \['betta'\]"):
        run_from_dict(bad)
    with pytest.raises(ParameterError, match=r"run kind 'tear' is not one of"):
        run_from_dict({"kind": "tear"})


def test_physical_units_conversion():
    mat, sc = Material.from_physical(mu_eq=0.5e6, mu_neq=2.5e6, G_c=3e3, l_f=4e-4,
                                     tau_v=2.0, tau_d=0.2)
    assert mat.beta == pytest.approx(5.0)
    assert mat.chi == pytest.approx(3e3 / (4e-4 * 0.5e6))
    assert mat.tau == pytest.approx(10.0)
    assert sc.speed == pytest.approx(4e-4 / 0.2)
    with pytest.raises(ParameterError, match=r"Material.from_physical.l_f = 0.0 is out of range"):
        Material.from_physical(1, 1, 1, 0.0, 1, 1)
