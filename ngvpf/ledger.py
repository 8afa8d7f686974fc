"""Energy ledger: stored energy, fracture energy, dissipation, external work and the balance.

Per accepted step (time-discrete, first order like the scheme itself):

* stored ``E = int m g(d) (psi_eq + psi_neq)`` and fracture energy ``E_f = int w(d)`` of the new
  state;
* viscous dissipation ``D_v += int m g(d) [psi_neq(C, Cv_n) - psi_neq(C, Cv)]``;
* damage-viscous dissipation ``D_d += 3 chi/(2 dt) int (d - d_n)^2``;
* external work ``W += (R_n + R_{n+1})/2 (ubar_{n+1} - ubar_n)`` (trapezoid of the reaction
  ``R`` conjugate to the prescribed displacement ``ubar``);
* energy released by instabilities ``D_snap``: in a step whose coupled solve left a point of
  negative curvature (:class:`ngvpf.solvers.ProjectedNewton`), the displacement jumps to a
  state of lower energy at (nearly) fixed damage and viscous strain; the quasi-static model has
  no term for the energy it releases (it would go to inertia and be damped), so the step's
  balance residual, if positive, is booked here instead of counting as an error;
* energy released by the opening of the crack's lips ``D_lips``: in a step that releases the
  symmetry condition where the crack is fully broken (``discretisation.crack_lips = "open"``),
  the broken column next to the lips gives up the energy it stored in carrying the opening,
  at fixed damage; booked like ``D_snap``;
* balance residual ``W - (E - E_0) - (E_f - E_f0) - D_v - D_d - D_snap - D_lips``.

The residual vanishes as ``dt -> 0``; its size measures the time-discretisation error.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields


@dataclass
class Ledger:
    W_ext: float = 0.0
    D_v: float = 0.0
    D_d: float = 0.0
    D_snap: float = 0.0
    D_lips: float = 0.0
    E0: float = 0.0
    Ef0: float = 0.0
    E: float = 0.0
    Ef: float = 0.0

    def start(self, E: float, Ef: float) -> None:
        """(Re)start the books at the current state."""
        self.W_ext = self.D_v = self.D_d = self.D_snap = self.D_lips = 0.0
        self.E0 = self.E = E
        self.Ef0 = self.Ef = Ef

    def book(self, E: float, Ef: float, D_v: float, D_d: float, dW: float,
             D_snap: float = 0.0, D_lips: float = 0.0) -> None:
        self.E, self.Ef = E, Ef
        self.D_v += D_v
        self.D_d += D_d
        self.D_snap += D_snap
        self.D_lips += D_lips
        self.W_ext += dW

    @property
    def dissipated(self) -> float:
        """Everything that left the stored energy: fracture energy growth and dissipation."""
        return (self.Ef - self.Ef0) + self.D_v + self.D_d + self.D_snap + self.D_lips

    @property
    def residual(self) -> float:
        return self.W_ext - (self.E - self.E0) - self.dissipated

    def row(self) -> dict:
        return {"W_ext": self.W_ext, "D_v": self.D_v, "D_d": self.D_d, "D_snap": self.D_snap,
                "D_lips": self.D_lips, "W_frac": self.Ef - self.Ef0, "balance": self.residual}

    def state(self) -> dict:
        """The books as a plain dict (checkpoints)."""
        return asdict(self)

    def restore(self, state: dict) -> None:
        """Reset the books to a dict written by :meth:`state`."""
        for f in fields(self):
            setattr(self, f.name, float(state[f.name]))
