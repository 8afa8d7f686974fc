"""What the studies share: the study protocol, its grid axes, and running a study's cases
through the sweep machinery (:func:`ngvpf.sweep.run_many`)."""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import config as cfgio
from .. import results
from ..progress import LOG
from ..sweep import collect_cases, run_many

#: where the cutting studies keep their runs, so that a case is computed once for all of them
CUTTING_CASES = Path("results") / "cutting_cases"


@dataclass(frozen=True)
class Axis:
    """A grid axis of a study: the command-line option ``--<name>`` (comma-separated values),
    with its defaults at full size and in the quick form."""

    name: str
    help: str
    full: tuple
    quick: tuple
    kind: Callable = float

    def parse(self, text: str) -> tuple:
        """The values of ``--<name> text`` (comma-separated; pairs as ``a:b``)."""
        vals = []
        for part in cfgio.split_list(text):
            try:
                vals.append(self.kind(part))
            except (TypeError, ValueError) as err:
                raise ValueError(f"--{self.name.replace('_', '-')} {text!r}: {part!r} is not "
                                 f"a valid value ({err})") from None
        if not vals:
            raise ValueError(f"--{self.name.replace('_', '-')}: no values")
        return tuple(vals)


def pair(text: str) -> tuple[float, float]:
    """``"5:0.1"`` -> ``(5.0, 0.1)`` (a (beta, tau) pair)."""
    a, sep, b = str(text).partition(":")
    if not sep:
        raise ValueError("expected beta:tau")
    return float(a), float(b)


def positive(text: str) -> float:
    v = float(text)
    if not v > 0:
        raise ValueError("must be positive")
    return v


class Study:
    """A study of the paper: its cases (named run configurations) for given values of its
    axes, and its report (tables, figures and the study's ``summary.json``) from their
    summaries.

    ``shared_cases``: the cases live in a case store shared with other studies (``--cases``,
    default :data:`CUTTING_CASES`), the report in ``out``.  ``single``: one run, into ``out``
    itself (the report adds its figures beside the run's files)."""

    name = ""
    title = ""
    figures = ""
    axes: tuple = ()
    shared_cases = False
    single = False

    def axis_values(self, quick: bool, given: Mapping[str, Any] | None = None) -> dict:
        given = given or {}
        return {a.name: tuple(given[a.name]) if given.get(a.name) is not None
                else (a.quick if quick else a.full) for a in self.axes}

    def cases(self, quick: bool, options: Mapping[str, Any], **axes) -> dict:
        """``name -> run configuration`` for the axis values ``axes`` and the study's own
        ``options`` (:meth:`add_options`)."""
        raise NotImplementedError

    def report(self, out: Path, store: Path, cases: dict, summaries: dict, quick: bool,
               **axes) -> dict:
        """Tables and figures in ``out`` from the cases' summaries (each with ``run_dir``;
        ``store`` is the case store they were run in); returns the study summary."""
        raise NotImplementedError

    def add_options(self, parser) -> None:
        """Extra command-line options of the study (besides its axes); their values reach
        :meth:`cases` as ``options`` (by ``dest``)."""


def case_root(study: Study, out: Path, cases_dir: Path | None) -> Path:
    """Where the runs of ``study`` go."""
    if study.single:
        return Path(out)
    if study.shared_cases:
        return Path(cases_dir) if cases_dir is not None else CUTTING_CASES
    return Path(out)


def run_study(study: Study, out: Path, *, quick: bool = False, axes: Mapping | None = None,
              overrides=(), cases_dir: Path | None = None, collect: bool = False,
              options: Mapping[str, Any] | None = None, **run_options) -> dict:
    """Run ``study`` (its cases through :func:`ngvpf.sweep.run_many`, with ``run_options``
    such as ``jobs``), write its report into ``out`` and return the study summary (for a
    single-run study, the run's summary).  ``overrides``: ``(key, value)`` applied to every
    case; ``collect``: run nothing, report the finished runs found in the case store."""
    out = Path(out)
    ax = study.axis_values(quick, axes)
    cases = study.cases(quick, dict(options or {}), **ax)
    overrides = list(overrides)
    if overrides:
        cases = {n: cfgio.changed(c, overrides) for n, c in cases.items()}
    root = case_root(study, out, cases_dir)
    if study.single:
        (name, cfg), = cases.items()
        from ..sweep import execute_case
        s = execute_case(cfg, out, name=study.name, **{k: v for k, v in run_options.items()
                                                      if k in ("threads", "overwrite",
                                                               "progress", "checkpoint_every",
                                                               "checkpoint_seconds")})
        summaries = {name: s}
    elif collect:
        summaries = collect_cases(cases, root)
    else:
        summaries = run_many(cases, root, **run_options)
    for name, s in summaries.items():
        s.setdefault("run_dir", str(root / name))
    out.mkdir(parents=True, exist_ok=True)
    if not study.single:
        results.write_json(out / "study.json", {
            "study": study.name, "quick": quick, "axes": {k: list(v) for k, v in ax.items()},
            "cases_dir": str(root), "overrides": [[k, v] for k, v in overrides],
            "options": dict(options or {}),
            "cases": {n: summaries.get(n, {}).get("run_dir") for n in cases}})
    summary = study.report(out, root, cases, summaries, quick, **ax)
    if not study.single:
        stopped = [n for n, s in summaries.items() if s.get("status") == "interrupted"]
        summary = {**summary, "interrupted": stopped}
        results.write_json(out / "summary.json", {"study": study.name, "quick": quick,
                                                  **summary})
        LOG.info(f"{study.name}: summary -> {out / 'summary.json'}")
    return summary


def replot_study(study: Study, out: Path) -> dict:
    """The report of a study from the runs on disk (``out/study.json`` says which)."""
    info = results.read_json(Path(out) / "study.json")
    quick = info["quick"]
    ax = {k: tuple(v) for k, v in info["axes"].items()}
    cases = study.cases(quick, info.get("options", {}), **ax)
    if info.get("overrides"):
        cases = {n: cfgio.changed(c, [tuple(o) for o in info["overrides"]])
                 for n, c in cases.items()}
    summaries = collect_cases(cases, Path(info["cases_dir"]))
    return study.report(Path(out), Path(info["cases_dir"]), cases, summaries, quick, **ax)


def add_only_option(parser) -> None:
    """``--only NAME,...``: run some cases of a study (the others are read if present)."""
    parser.add_argument("--only", type=str, default=None,
                        help="comma-separated case names to run (the others are read if present)")


def only_cases(cases: dict, options: Mapping[str, Any]) -> dict:
    """The ``cases`` that ``--only`` names (all without it)."""
    pick = set(options["only"].split(",")) if options.get("only") else set(cases)
    return {k: v for k, v in cases.items() if k in pick}


def propagation_of(name: str, summaries: Mapping, store: Path) -> tuple[dict, list] | None:
    """``(summary, propagation rows of its history)`` of the cutting case ``name``: its
    summary from this study's ``summaries``, or, for a case not run now (``--only``), from the
    case ``store``; ``None`` where there is no such run or it never started (an interrupted
    study)."""
    s = summaries.get(name)
    if s is None:
        f = Path(store) / name
        if not (f / "summary.json").exists():
            return None
        s = {**results.read_json(f / "summary.json"), "run_dir": str(f)}
    hist = Path(s["run_dir"]) / "history.csv"
    if not hist.exists():
        return None
    return s, [r for r in results.read_csv(hist) if r["phase"] == "propagation"]


def summaries_rows(cases: dict, summaries: dict, keys, extra: Callable | None = None) -> list:
    """One row per case with a summary: ``case``, the ``keys`` of its summary and ``extra(cfg,
    summary)``."""
    rows = []
    for name, cfg in cases.items():
        s = summaries.get(name)
        if s is None:
            continue
        rows.append({"case": name, **(extra(cfg, s) if extra else {}),
                     **{k: s.get(k) for k in keys}})
    return rows


def replace_section(cfg, section: str, **changes):
    """``cfg`` with fields of one section changed."""
    return dataclasses.replace(cfg, **{section: getattr(cfg, section).replace(**changes)})
