"""Fields around the running crack tip (Figs. 8-11, 14, 16).

The same as ``ngvpf study cutting_fields``; ``--help`` lists the options (``--quick``,
``--out DIR``, ``--jobs N``, the study's grid axes).  The study itself is in
:mod:`ngvpf.studies`.
"""
import sys

from ngvpf.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "cutting_fields", *sys.argv[1:]]))
