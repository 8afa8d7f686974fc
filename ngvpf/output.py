"""Field snapshots of a run at the cadence of its :class:`~ngvpf.params.Output` settings.

Each snapshot is a VTU file in ``DIR/fields/`` listed with its time in ``DIR/fields/fields.pvd``
(a ParaView time series, :class:`~ngvpf.fields.TimeSeries`).  A snapshot at a crack length
(``output.at_crack_lengths``) also writes ``DIR/fields/a<length>.npz`` (vertex values, what the
tip-field figures read) and ``DIR/fields/a<length>.png`` (the fields around the tip).
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from . import fields, results


class FieldOutput:
    """Writes the snapshots of one run into ``out/fields``."""

    def __init__(self, case, out: Path, output):
        self.case = case
        self.output = output
        self.folder = Path(out) / "fields"
        self.series = None
        self.written: list[str] = []

    def _series(self):
        if self.series is None:
            self.series = fields.TimeSeries(self.folder, self.case.problem.mesh)
        return self.series

    def due(self, row: dict, prev: dict | None) -> tuple[list[str], list[float]]:
        """The snapshot names due after the accepted step ``row`` (``prev``: the step before,
        ``None`` for the first), and the crack lengths among them."""
        o, names, lengths = self.output, [], []
        if o.every and row["step"] % o.every == 0:
            names.append(f"step{row['step']:06d}")
        t_old = prev["t"] if prev is not None else -np.inf
        names += [f"t{t:g}" for t in o.at_times if t_old < t <= row["t"]]
        a = self.case.crack_length(row)
        if a is not None and o.at_crack_lengths:
            a_old = self.case.crack_length(prev) if prev is not None else None
            if a_old is None:
                a_old = self.case.config.geometry.crack_length
            lengths = [lv for lv in o.at_crack_lengths if a_old < lv <= a]
        return names, lengths

    def after_step(self, row: dict, prev: dict | None, u_prev, dt: float) -> None:
        names, lengths = self.due(row, prev)
        if names or lengths:
            self.write(row, names + [f"a{lv:g}" for lv in lengths], u_prev, dt,
                       tip=bool(lengths))

    def at_end(self, row: dict | None, u_prev, dt: float) -> None:
        if self.output.at_end and row is not None:
            self.write(row, ["final"], u_prev, dt, tip=False)

    def write(self, row: dict, names: list[str], u_prev, dt: float, tip: bool) -> None:
        """Snapshot the current state under ``names``; with ``tip`` also the vertex values and
        the figure around the tip (under the last name)."""
        case = self.case
        p = case.problem
        f = fields.field_functions(p.model, u_prev, dt, case.lambda_pre(), full=True)
        if self.output.vtk:
            for name in names:
                self._series().write(name, row["t"], f)
        if tip and p.model.kin.dim == 2:
            from . import plots
            name = names[-1]
            data = fields.vertex_values(p.mesh, f)
            buf = io.BytesIO()
            np.savez_compressed(buf, **data, a=row["a"], t=row["t"])
            results.atomic_write_bytes(self.folder / f"{name}.npz", buf.getvalue())
            fig = plots.membrane_fields(data, row["a"], case.config.geometry.half_width,
                                        title=f"a = {row['a']:.2f}, t = {row['t']:.3f}")
            plots.save(fig, self.folder / f"{name}.png")
        self.written += names
