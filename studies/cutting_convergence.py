"""Convergence of the steady crack speed in the time step and the mesh (elastic case).

The same as ``ngvpf study cutting_convergence``; ``--help`` lists the options (``--quick``,
``--out DIR``, ``--jobs N``, the study's grid axes).  The study itself is in
:mod:`ngvpf.studies`.
"""
import sys

from ngvpf.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "cutting_convergence", *sys.argv[1:]]))
