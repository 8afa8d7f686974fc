"""Convergence of the steady crack speed of VHB 4910 (the Kumar-Lopez-Pamies material) in the
cutting test, in the time step and the mesh, beside the neo-Hookean material of the same
linearisation (not of the paper; docs/materials.md).

The same as ``ngvpf study cutting_klp_convergence``; ``--help`` lists the options
(``--quick``, ``--cases DIR``, ``--out DIR``, ``--jobs N``, ``--only``).  The study itself is
in :mod:`ngvpf.studies`.
"""
import sys

from ngvpf.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "cutting_klp_convergence", *sys.argv[1:]]))
