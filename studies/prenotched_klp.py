"""VHB 4910 (the Kumar-Lopez-Pamies material) pre-notched and stretched at several rates, in
physical units, beside the neo-Hookean material of the same linearisation (not of the paper;
docs/materials.md).

The same as ``ngvpf study prenotched_klp``; ``--help`` lists the options (``--quick``,
``--out DIR``, ``--jobs N``, ``--rates``, ``--G-c``, ``--l-f``, ``--tau-d``).  The study
itself is in :mod:`ngvpf.studies`.
"""
import sys

from ngvpf.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "prenotched_klp", *sys.argv[1:]]))
