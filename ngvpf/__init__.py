"""ngvpf: the finite viscoelastic phase-field model of Ciambella, Lancioni and Stortini on
NGSolve.

Parameters are frozen dataclasses (:mod:`ngvpf.params`), specimens come from the specs in
``geometries/`` (:func:`ngvpf.geometry.geometry_spec`), and one runner
(:func:`ngvpf.runner.run`) turns a run configuration into a results directory.  Importing the
package imports nothing else: the modules are imported where they are used.
"""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ngvpf")
except PackageNotFoundError:        # a checkout on sys.path without an install
    __version__ = "unknown"
