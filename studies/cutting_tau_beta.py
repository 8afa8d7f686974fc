"""Crack speed and tearing energy against tau for several beta (Figs. 7, 12).

The same as ``ngvpf study cutting_tau_beta``; ``--help`` lists the options (``--quick``,
``--out DIR``, ``--jobs N``, the study's grid axes).  The study itself is in
:mod:`ngvpf.studies`.
"""
import sys

from ngvpf.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "cutting_tau_beta", *sys.argv[1:]]))
