"""Homogeneous histories of the Kumar-Lopez-Pamies material against the UMAT's data, with the
convergence in the time step.

The same as ``ngvpf study klp_homogeneous``; ``--help`` lists the options (``--quick``,
``--out DIR``, ``--data DIR``, ``--dt``, ``--levels``).  The study itself is in
:mod:`ngvpf.studies.klp_homogeneous`.
"""
import sys

from ngvpf.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "klp_homogeneous", *sys.argv[1:]]))
