"""Relaxed-sample cutting: one run, Fig. 6 (crack speed) and the tearing energy.

The same as ``ngvpf study cutting``; ``--help`` lists the options (``--quick``,
``--out DIR``, ``--jobs N``, the study's grid axes).  The study itself is in
:mod:`ngvpf.studies`.
"""
import sys

from ngvpf.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "cutting", *sys.argv[1:]]))
