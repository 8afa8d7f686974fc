"""Fig. 17 of the paper: pre-notched membrane stretched at several rates, tau = 0.1.

chi = 15, beta = 5, tau = 0.1; lambdadot in {0.001, 0.003, 0.01, 0.03, 0.1}: nominal stress
Pbar = F/(h w) vs stretch, onset, peak, powers.

    python studies/prenotched_tau01.py [--quick] [--out DIR] [--rates 0.01,0.1]

Writes one run per rate, ``DIR/prenotched.csv``, ``DIR/stress_stretch_tau0.1.png``,
``DIR/powers_tau0.1.png`` and ``DIR/summary.json`` (``lambdadot``, ``onset_stretch``,
``peak_stress``, ``peak_stretch``, powers at onset and peak).
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _prenotched import main  # noqa: E402
from ngvpf.study import main_guard  # noqa: E402

if __name__ == "__main__":
    main_guard(lambda: main("prenotched_tau01", __doc__, 0.1,
                            rates=(0.001, 0.003, 0.01, 0.03, 0.1), quick_rates=(0.03, 0.1),
                            profile_rates=(0.001, 0.1)))
