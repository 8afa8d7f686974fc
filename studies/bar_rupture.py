"""Rupture of the viscoelastic bar at several stretch rates (Fig. 5).

The same as ``ngvpf study bar_rupture``; ``--help`` lists the options (``--quick``,
``--out DIR``, ``--jobs N``, the study's grid axes).  The study itself is in
:mod:`ngvpf.studies`.
"""
import sys

from ngvpf.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "bar_rupture", *sys.argv[1:]]))
