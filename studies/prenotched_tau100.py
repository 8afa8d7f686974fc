"""Figs. 18-19 of the paper: pre-notched membrane stretched at several rates, tau = 100.

chi = 15, beta = 5, tau = 100; lambdadot in {0.001, 0.002, 0.004, 0.01, 0.03, 0.1}, spanning
the three regimes (slow < 0.002 < intermediate < 0.01 < fast): nominal stress vs stretch, the
elastic power, viscous and fracture dissipation rates at onset (and at the peak) normalised by
the external power, and the stress profiles P, P_eq, P_neq ahead of the tip at the peak for
lambdadot = 0.002, 0.004 and 0.1.

    python studies/prenotched_tau100.py [--quick] [--out DIR] [--rates 0.004,0.1]

Writes one run per rate, ``DIR/prenotched.csv``, ``DIR/stress_stretch_tau100.png``,
``DIR/powers_tau100.png``, ``DIR/profiles_tau100.png`` and ``DIR/summary.json``.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _prenotched import main  # noqa: E402
from ngvpf.study import main_guard  # noqa: E402

if __name__ == "__main__":
    main_guard(lambda: main("prenotched_tau100", __doc__, 100.0,
                            rates=(0.001, 0.002, 0.004, 0.01, 0.03, 0.1),
                            quick_rates=(0.01, 0.1), profile_rates=(0.002, 0.004, 0.1),
                            regimes=(0.002, 0.01)))
