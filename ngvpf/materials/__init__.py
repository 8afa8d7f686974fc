"""Materials beyond the Gaussian one of :mod:`ngvpf.energies`, and material-point drivers.

* :mod:`ngvpf.materials.klp`: the Kumar & Lopez-Pamies (2016) model (two-term Lopez-Pamies
  equilibrium and non-equilibrium energies, deformation-enhanced shear-thinning viscosity);
* :mod:`ngvpf.materials.point`: homogeneous histories (uniaxial tension, pure shear,
  equibiaxial tension) of either material under any stretch history.

The phase-field model does not use these yet (docs/materials.md).
"""
from .klp import KLPMaterial
from .point import LOADINGS, PointHistory, homogeneous, triangle

__all__ = ["KLPMaterial", "LOADINGS", "PointHistory", "homogeneous", "triangle"]
