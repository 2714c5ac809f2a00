"""Meso scale: a plane-strain continuum model of the tow cross-section (FiPy mesh,
finite volumes with exact-for-linear face gradients) whose material is the fitted law,
and the check of that law against micro results it was not fitted on."""
from .material import Material
from .mesh import MeshError, polygon_mesh, quarter_outline, triangle_mesh
from .solve import Boundary, compress, solve_static
from .fv import build_operator

__all__ = ["Material", "MeshError", "polygon_mesh", "quarter_outline", "triangle_mesh",
           "Boundary", "compress", "solve_static", "build_operator"]
