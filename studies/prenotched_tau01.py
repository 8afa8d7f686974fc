"""Pre-notched membrane stretched at several rates, tau = 0.1 (Fig. 17).

The same as ``ngvpf study prenotched_tau01``; ``--help`` lists the options (``--quick``,
``--out DIR``, ``--jobs N``, the study's grid axes).  The study itself is in
:mod:`ngvpf.studies`.
"""
import sys

from ngvpf.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "prenotched_tau01", *sys.argv[1:]]))
