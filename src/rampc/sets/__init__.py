"""Sets: H-/V-polytopes, zonotopes, support functions, Pontryagin differences, the mRPI set Z."""

from rampc.sets.mrpi import MRPIResult, certify, mrpi_outer
from rampc.sets.polytope import HPolytope, VPolytope
from rampc.sets.zonotope import Zonotope

__all__ = ["HPolytope", "MRPIResult", "VPolytope", "Zonotope", "certify", "mrpi_outer"]
