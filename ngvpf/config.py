"""Run configurations as files: TOML and JSON in, commented TOML out, ``--set`` overrides and
physical units.

A TOML configuration holds ``kind`` and the sections of :mod:`ngvpf.params`::

    kind = "cutting"
    [material]
    beta = 5.0
    [solver.steps]
    dt_max = 0.2

Missing keys take their defaults; unknown keys, wrong types and values out of range are
refused with a message that names the key and its allowed range (and the nearest known key
for a misspelt one).  With a ``[physical]`` section (moduli, toughness, ``l_f``, times, as
``"0.1 MPa"``-like strings or SI numbers) the material's ``beta, chi, tau`` follow from it, and
every length, time, rate or stress of the other sections may be given with a unit, e.g.
``half_width = "40 mm"``; they are converted to the model's units (``l_f``, ``tau_d``,
``mu_eq``) here, once.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
import math
import textwrap
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import units
from .params import RUNS, ParameterError, Physical, field_docs, run_from_dict

if TYPE_CHECKING:
    from .params import BarRun, CuttingRun, PrenotchedRun


# ---------------------------------------------------------------------------------------------
# keys
# ---------------------------------------------------------------------------------------------
def section_classes(run_cls) -> dict:
    """``dotted section -> dataclass`` of a run class (``"solver.steps" -> StepControl``)."""
    out = {}

    def walk(cls, prefix):
        for name, sub in cls.nested().items():
            key = f"{prefix}{name}"
            out[key] = sub
            walk(sub, key + ".")
    walk(run_cls, "")
    return out


def all_keys(run_cls) -> list[str]:
    """Every dotted key of a run class, e.g. ``"solver.steps.dt_max"``."""
    keys = []
    sections = section_classes(run_cls)
    for f in dataclasses.fields(run_cls):
        if f.name not in sections:
            keys.append(f.name)
    for sec, cls in sections.items():
        nested = cls.nested()
        keys += [f"{sec}.{f.name}" for f in dataclasses.fields(cls) if f.name not in nested]
    return keys


def check_key(run_cls, key: str) -> None:
    """Refuse a dotted key that the run class does not have, suggesting the nearest."""
    keys = all_keys(run_cls)
    if key in keys:
        return
    close = difflib.get_close_matches(key, keys, n=1, cutoff=0.6)
    if not close:       # the right name in the wrong section
        last = key.rsplit(".", 1)[-1]
        close = [k for k in keys if k.rsplit(".", 1)[-1] == last][:1]
    hint = f"; did you mean {close[0]!r}?" if close else ""
    sections = sorted({k.rsplit(".", 1)[0] for k in keys if "." in k})
    raise ParameterError(f"unknown key {key!r} for a {run_cls().kind} run{hint} (sections: "
                         f"{', '.join(sections)})", key)


# ---------------------------------------------------------------------------------------------
# values on the command line
# ---------------------------------------------------------------------------------------------
def parse_value(text: str) -> Any:
    """A command-line value as TOML (``0.1``, ``true``, ``[20, 50]``, ``"x"``, ``inf``); a bare
    word that is not TOML is a string (``structured``, ``"40 mm"`` without the quotes); an
    empty value is ``None``, the "not set" of an optional key (``--set loading.a_stop=``)."""
    if not text.strip():
        return None
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"section.key=value"`` -> ``(key, value)``."""
    if "=" not in text:
        raise ParameterError(f"--set {text!r}: expected section.key=value")
    key, value = text.split("=", 1)
    return key.strip(), parse_value(value)


def split_list(text: str) -> list[str]:
    """Split ``"a,b,[c,d]"`` at the commas outside brackets and quotes."""
    out, depth, cur, quote = [], 0, "", None
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur)
            cur = ""
            continue
        cur += ch
    out.append(cur)
    return [s.strip() for s in out if s.strip()]


def parse_grid(text: str) -> tuple[str, list]:
    """``"section.key=v1,v2,..."`` -> ``(key, [v1, v2, ...])``."""
    if "=" not in text:
        raise ParameterError(f"--grid {text!r}: expected section.key=v1,v2,...")
    key, values = text.split("=", 1)
    vals = [parse_value(v) for v in split_list(values)]
    if not vals:
        raise ParameterError(f"--grid {text!r}: no values")
    return key.strip(), vals


def set_key(data: dict, key: str, value) -> dict:
    """A copy of the nested ``data`` with the dotted ``key`` set to ``value``."""
    head, _, rest = key.partition(".")
    out = dict(data)
    if rest:
        sub = out.get(head)
        out[head] = set_key(sub if isinstance(sub, Mapping) else {}, rest, value)
    else:
        out[head] = value
    return out


def get_key(data: Mapping, key: str) -> Any:
    for part in key.split("."):
        data = data[part]
    return data


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------
def read_file(path: Path) -> dict:
    """The mapping of a TOML or JSON configuration file (a run directory: its
    ``config.json``)."""
    path = Path(path)
    if path.is_dir():
        path = path / "config.json"
    if not path.is_file():
        raise ParameterError(f"no configuration file {path}")
    text = path.read_text()
    try:
        if path.suffix == ".json":
            data = json.loads(text)
        else:
            data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as err:
        raise ParameterError(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'TOML'}"
                             f" ({err})") from None
    if not isinstance(data, dict):
        raise ParameterError(f"{path}: a configuration is a table of sections")
    return data


def from_mapping(data: Mapping, overrides: Iterable[tuple[str, Any]] = ()
                 ) -> BarRun | CuttingRun | PrenotchedRun:
    """The run configuration of ``data`` (a TOML/JSON mapping) with ``overrides``
    (``(dotted key, value)``), physical units converted; validated."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"a configuration is a table of sections, got "
                             f"{type(data).__name__}")
    kind = data.get("kind")
    for key, value in overrides:
        if key == "kind":
            kind = value
    if not isinstance(kind, str) or kind not in RUNS:
        raise ParameterError(f"kind = {kind!r} is not one of {sorted(RUNS)}", "kind")
    run_cls = RUNS[kind]
    data = dict(data)
    for key, value in overrides:
        check_key(run_cls, key)
        data = set_key(data, key, value)
    data = convert_units(run_cls, data)
    return run_from_dict(data)


def convert_units(run_cls, data: dict) -> dict:
    """``data`` with the quantities given with a unit converted to the model's units and the
    material derived from ``[physical]`` where it does not give ``beta, chi, tau``; a
    ``[klp]`` material gives ``[physical]``'s ``mu_eq, mu_neq, tau_v`` where it does not."""
    phys = data.get("physical")
    if isinstance(data.get("klp"), Mapping) and isinstance(phys, Mapping):
        from .materials.klp import KLPSection
        phys = {**KLPSection.from_dict(data["klp"]).physical_scales(), **phys}
        data = {**data, "physical": phys}
    scales = None
    if isinstance(phys, Mapping):
        conv = {}
        for k, v in phys.items():
            dim = Physical.UNITS.get(k)
            try:
                conv[k] = (units.to_si(v, dim, f"physical.{k}")
                           if isinstance(v, str) and dim and v not in ("inf", "-inf") else v)
            except units.UnitError as err:
                raise ParameterError(str(err), f"physical.{k}") from None
        data = {**data, "physical": conv}
        scales = Physical.from_dict(conv)
        mat = data.get("material", {})
        if isinstance(mat, Mapping):
            derived = scales.material()
            data["material"] = {**{k: getattr(derived, k) for k in ("beta", "chi", "tau")},
                                **mat}
    for sec, cls in section_classes(run_cls).items():
        if sec == "physical" or not cls.UNITS:
            continue
        try:
            table = get_key(data, sec)
        except (KeyError, TypeError):
            continue
        if not isinstance(table, Mapping):
            continue
        new = dict(table)
        for k, dim in cls.UNITS.items():
            v = table.get(k)
            key = f"{sec}.{k}"
            if isinstance(v, str) and v not in ("inf", "-inf"):
                new[k] = _to_model(v, dim, key, scales)
            elif isinstance(v, list):
                new[k] = [_to_model(x, dim, key, scales) if isinstance(x, str) else x for x in v]
        data = set_key(data, sec, new)
    return data


def _to_model(text: str, dim: str, key: str, scales: Physical | None) -> float:
    if scales is None:
        raise ParameterError(f"{key} = {text!r} has a unit, which needs the physical constants "
                             f"of a [physical] section (mu_eq, l_f, tau_d, ...); without them "
                             f"give the value in {units.MODEL_UNITS[dim]}", key)
    try:
        return units.to_si(text, dim, key) / scales.scale(dim)
    except units.UnitError as err:
        raise ParameterError(str(err), key) from None


def load(path: Path,
         overrides: Iterable[tuple[str, Any]] = ()) -> BarRun | CuttingRun | PrenotchedRun:
    """The run configuration of a TOML or JSON file (or a run directory) with ``overrides``;
    an error of the file names the file."""
    data = read_file(path)
    try:
        cfg = from_mapping(data)
    except ParameterError as err:
        raise ParameterError(f"{path}: {err}", err.key) from None
    return changed(cfg, overrides)


def changed(config, overrides: Iterable[tuple[str, Any]]) -> BarRun | CuttingRun | PrenotchedRun:
    """``config`` with ``overrides`` (``(dotted key, value)``), validated again.  A change of a
    physical constant derives the material's ``beta, chi, tau`` anew (unless the overrides set
    them too); a change of the ``[klp]`` material derives ``mu_eq, mu_neq, tau_v`` anew as
    well."""
    overrides = list(overrides)
    if not overrides:
        return config
    data = config.to_dict()
    keys = {k for k, _ in overrides}
    if isinstance(data.get("klp"), dict) and any(k.startswith("klp.") for k in keys):
        # the scales that the material gives follow its change
        data["physical"] = {k: v for k, v in data["physical"].items()
                            if k not in ("mu_eq", "mu_neq", "tau_v") or f"physical.{k}" in keys}
    if isinstance(data.get("physical"), dict) and any(k.startswith(("physical.", "klp."))
                                                      for k in keys):
        data["material"] = {k: v for k, v in data["material"].items()
                            if k not in ("beta", "chi", "tau") or f"material.{k}" in keys}
    return from_mapping(data, overrides)


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------
def toml_value(v) -> str:
    """A Python value as a TOML value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if math.isnan(v):
            return "nan"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {v!r}")


def _comment(text: str, width: int = 95) -> list[str]:
    text = text.replace("``", "`")
    return ["# " + ln for ln in textwrap.wrap(text, width - 2)] or ["#"]


def to_toml(config, header: str = "") -> str:
    """The complete configuration as TOML: every parameter, with its meaning and unit as a
    comment; ``header`` opens the file as a comment."""
    lines = []
    for h in header.splitlines():
        lines += _comment(h) if h.strip() else ["#"]
    if header:
        lines.append("")
    lines.append(f"kind = {toml_value(config.kind)}")
    sections = section_classes(type(config))
    for sec, cls in sections.items():
        value = config
        for part in sec.split("."):
            value = getattr(value, part)
        if value is None:
            if sec == "physical":
                lines += ["", *_comment(
                    "[physical]: optional. Give the material as physical constants instead of "
                    "beta, chi and tau (mu_eq, mu_neq in Pa or e.g. \"0.1 MPa\"; G_c in J/m^2; "
                    "l_f in m or \"1 mm\"; tau_v, tau_d in s): then every length, time, rate "
                    "or stress below may be given with a unit (\"40 mm\", \"0.01 1/s\"), and "
                    "the summary reports the results in SI units too.")]
            elif sec == "klp":
                lines += ["", *_comment(
                    "[klp]: optional. The Kumar-Lopez-Pamies material (non-Gaussian energies, "
                    "shear-thinning viscosity; docs/materials.md) in place of the Gaussian "
                    "one: mu1, alpha1, mu2, alpha2, m1, a1, m2, a2, eta0, etainf, beta1, beta2, "
                    "K1, K2 and their unit (VHB 4910 by default, so [klp] alone is VHB). It "
                    "needs [physical] (G_c, l_f, tau_d); mu_eq, mu_neq and tau_v follow from "
                    "it.")]
            continue
        if cls.nested() and not [f for f in dataclasses.fields(cls) if f.name not in
                                 cls.nested()]:
            continue            # a group of groups (solver): its groups follow
        lines += ["", f"[{sec}]"]
        doc = (cls.__doc__ or "").strip().split("\n\n")[0]
        lines += _comment(" ".join(doc.split()))
        docs = field_docs(cls)
        for f in dataclasses.fields(cls):
            if f.name in cls.nested():
                continue
            v = getattr(value, f.name)
            dim = cls.UNITS.get(f.name)
            unit = ""
            if dim:
                unit = (f" [{units.SI_UNITS[dim]}]" if sec == "physical"
                        else f" [{units.MODEL_UNITS[dim]}]")
            lines += _comment(docs.get(f.name, "") + unit)
            if v is None:
                lines.append(f"# {f.name} = (not set)")
            else:
                lines.append(f"{f.name} = {toml_value(v)}")
    return "\n".join(lines) + "\n"


def summary_physical(summary: Mapping, summary_units: Mapping[str, str],
                     physical: Physical) -> dict:
    """The ``physical`` block of a summary: each quantity of ``summary_units`` (key ->
    dimension) that the summary holds as a number, in SI with its unit named."""
    out = {"scales": {"length_m": physical.l_f, "time_s": physical.tau_d,
                      "stress_Pa": physical.mu_eq}}
    for key, dim in summary_units.items():
        v = summary.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            out[key] = {"value": v * physical.scale(dim), "unit": units.SI_UNITS[dim]}
    return out
