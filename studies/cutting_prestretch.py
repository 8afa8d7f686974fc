"""Crack speed against pre-stretch and tearing energy (Figs. 13, 15).

The same as ``ngvpf study cutting_prestretch``; ``--help`` lists the options (``--quick``,
``--out DIR``, ``--jobs N``, the study's grid axes).  The study itself is in
:mod:`ngvpf.studies`.
"""
import sys

from ngvpf.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "cutting_prestretch", *sys.argv[1:]]))
