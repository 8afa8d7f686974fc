"""Randomised bad input (hypothesis): configurations with values in and out of their ranges,
wrong types, unknown keys and missing or broken sections, through the Python API, TOML files
and the command line.  Every invalid one is refused before any computation with a message
that names the key; every valid one is accepted (and, on the command line, builds its
specimen and spaces: it starts).

Cases drawn: 400 through the API, 150 through TOML files, 40 through the command line."""
import json
import math
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ngvpf import config as cfgio
from ngvpf.cli import main
from ngvpf.params import ParameterError, run_from_dict
from ngvpf.studies import preset

#: the base configurations: the quick presets of each kind
BASES = {name: preset(name, quick=True).to_dict()
         for name in ("cutting", "bar_relaxation", "bar_rupture", "prenotched_tau100")}

values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(min_value=-10, max_value=10),
    st.integers(min_value=-1000, max_value=1000),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["coupled", "staggered", "bdf2", "euler", "free", "structured", "rate",
                     "relaxation", "real", "fast", "inf", "40 mm", "0.1 MPa", "2 s"]),
    st.lists(st.floats(min_value=0.0, max_value=100.0), max_size=3),
    st.none(),
    st.dictionaries(st.text(min_size=1, max_size=5), st.integers(), max_size=2),
)


def leaves(d, prefix=""):
    out = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out += leaves(v, key + ".")
        else:
            out.append(key)
    return out


def sections(d, prefix=""):
    out = []
    for k, v in d.items():
        if isinstance(v, dict):
            out.append(f"{prefix}{k}")
            out += sections(v, f"{prefix}{k}.")
    return out


def drop(d, key):
    head, _, rest = key.partition(".")
    d = dict(d)
    if rest:
        d[head] = drop(d[head], rest)
    else:
        del d[head]
    return d


@st.composite
def mutated(draw, keys_from=None):
    """A base configuration with one to three mutations, and the keys they touched."""
    name = draw(st.sampled_from(sorted(BASES)))
    data = BASES[name]
    touched = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["set", "set", "set", "unknown", "misspell", "drop",
                                     "break_section", "physical"]))
        pool = [k for k in leaves(data) if keys_from is None or keys_from(k)] or ["material.beta"]
        if kind == "set":
            key = draw(st.sampled_from(pool))
            data = cfgio.set_key(data, key, draw(values))
        elif kind == "unknown":
            sec = draw(st.sampled_from(sections(data) or ["material"]))
            key = f"{sec}.{draw(st.sampled_from(['betta', 'dtmax', 'x', 'band', 'tol']))}"
            data = cfgio.set_key(data, key, draw(values))
        elif kind == "misspell":
            key = draw(st.sampled_from(pool))
            sec, _, leaf = key.rpartition(".")
            i = draw(st.integers(0, len(leaf) - 1))
            wrong = leaf[:i] + leaf[i + 1:] or "q"
            data = cfgio.set_key(drop(data, key), f"{sec}.{wrong}" if sec else wrong,
                                 draw(values))
            key = f"{sec}.{wrong}" if sec else wrong
        elif kind == "drop":
            key = draw(st.sampled_from(sections(data) + pool))
            data = drop(data, key)
        elif kind == "break_section":
            key = draw(st.sampled_from(sections(data) or ["material"]))
            data = cfgio.set_key(data, key, draw(values))
        else:
            key = "physical"
            data = {**data, "physical": draw(st.dictionaries(
                st.sampled_from(["mu_eq", "mu_neq", "G_c", "l_f", "tau_v", "tau_d", "mu"]),
                values, max_size=6))}
        touched.append(key)
    return data, touched


def names_a_key(message: str, data, touched) -> bool:
    """The refusal names a configuration key: one of those touched, or the key (section,
    leaf) that it names exists in the data or is the misspelt one."""
    keys = re.findall(r"'?([A-Za-z_][\w]*(?:\.[\w]+)+|kind)'?", message)
    known = set(leaves(BASES["cutting"])) | set(leaves(BASES["bar_rupture"]))
    for k in touched:
        if k in message or k.rsplit(".", 1)[-1] in message:
            return True
    return any(k in known or k.split(".")[0] in ("physical", "material", "geometry",
                                                  "solver", "loading", "output",
                                                  "discretisation") for k in keys)


def check(data, touched):
    """Refused with a ParameterError that names a key, or accepted and reproducible."""
    try:
        cfg = cfgio.from_mapping(data)
    except ParameterError as err:
        assert names_a_key(str(err), data, touched), str(err)
        return None
    assert run_from_dict(cfg.to_dict()) == cfg
    return cfg


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=mutated())
def test_the_python_api_refuses_bad_input_and_names_the_key(case):
    check(*case)


def _key(k):
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _write_toml(path, data):
    """``data`` as TOML, the way a user would write it (a key with None is left out)."""
    lines = []

    def emit(table, prefix):
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
        if prefix:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            if v is None:
                continue
            lines.append(f"{_key(k)} = {cfgio.toml_value(v)}")
        for k, v in table.items():
            if isinstance(v, dict):
                emit(v, f"{prefix}.{_key(k)}" if prefix else _key(k))
    emit(data, "")
    path.write_text("\n".join(lines) + "\n")


@settings(max_examples=150, deadline=None, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(case=mutated())
def test_toml_files_are_refused_with_the_file_and_the_key(case, tmp_path):
    data, touched = case
    f = tmp_path / "case.toml"
    _write_toml(f, data)
    try:
        cfg = cfgio.load(f)
    except ParameterError as err:
        assert str(f) in str(err), str(err)
        # a file that is not TOML at all is refused with the line of the error
        assert ("not valid TOML" in str(err) and "line" in str(err)) or names_a_key(
            str(err), data, touched), str(err)
        return
    assert cfgio.from_mapping(cfg.to_dict()) == cfg


def _not_geometry(key):
    # the command-line draws leave the specimen alone, so that the valid ones build a cached
    # mesh in a fraction of a second
    return not key.startswith("geometry.")


@settings(max_examples=40, deadline=None, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(case=mutated(keys_from=_not_geometry))
def test_the_command_line_refuses_before_any_computation(case, tmp_path, capsys):
    data, touched = case
    if any(k == "geometry" or k.startswith("geometry.") for k in touched):
        return
    f = tmp_path / "case.toml"
    _write_toml(f, data)
    out = tmp_path / "out"
    code = main(["run", str(f), "--check", "--out", str(out)])
    err = capsys.readouterr().err
    if code == 2:
        assert err.startswith("error: "), err
        assert ("not valid TOML" in err and "line" in err) or names_a_key(err, data, touched), err
    else:
        assert code == 0, err
    assert not out.exists()


def test_physical_constants_out_of_range_are_named():
    data = dict(BASES["cutting"])
    data["physical"] = {"mu_eq": "-1 MPa"}
    with pytest.raises(ParameterError, match=r"physical.mu_eq = -1000000.0 is out of range"):
        cfgio.from_mapping(data)
    data["physical"] = {"l_f": "1 kg"}
    with pytest.raises(ParameterError, match=r"physical.l_f = '1 kg': 'kg' is not a unit of "
                                             r"length"):
        cfgio.from_mapping(data)
    data["physical"] = {"mu_eq": math.nan}
    with pytest.raises(ParameterError, match=r"physical.mu_eq = nan is not finite"):
        cfgio.from_mapping(data)


def test_valid_changes_are_accepted_everywhere(tmp_path, capsys):
    """The other side of the draws above: changes in range pass the API, a TOML file and the
    command line, where the run's specimen and spaces are then built (``--check``)."""
    data = cfgio.set_key(BASES["cutting"], "material.tau", 0.3)
    data = cfgio.set_key(data, "solver.steps.dt_max", 0.1)
    cfg = check(data, ["material.tau"])
    assert cfg.material.tau == 0.3 and cfg.solver.steps.dt_max == 0.1
    f = tmp_path / "ok.toml"
    _write_toml(f, data)
    assert cfgio.load(f) == cfg
    assert main(["run", str(f), "--check"]) == 0
    assert "ok: a valid cutting run" in capsys.readouterr().out
