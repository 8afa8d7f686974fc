"""Materials beyond the Gaussian one of :mod:`ngvpf.energies`, and material-point drivers.

* :mod:`ngvpf.materials.klp`: the Kumar & Lopez-Pamies (2016) model (two-term Lopez-Pamies
  equilibrium and non-equilibrium energies, deformation-enhanced shear-thinning viscosity);
* :mod:`ngvpf.materials.point`: homogeneous histories (uniaxial tension, pure shear,
  equibiaxial tension) of either material under any stretch history.

A run with a ``[klp]`` section (:class:`~ngvpf.materials.klp.KLPSection`) uses the KLP
energies and viscosity in the phase-field model (docs/materials.md).
"""
from .klp import KLPMaterial, KLPSection
from .point import LOADINGS, PointHistory, homogeneous, triangle

__all__ = ["KLPMaterial", "KLPSection", "LOADINGS", "PointHistory", "homogeneous", "triangle"]
