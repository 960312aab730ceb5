"""Sets: H-/V-polytopes, zonotopes, support functions, Pontryagin differences, the mRPI set Z, the invariant
set for tracking."""

from rampc.sets.mrpi import MRPIResult, certify, hausdorff_inf_outer, invariance_tolerance, mrpi_outer
from rampc.sets.polytope import HPolytope, VPolytope
from rampc.sets.tracking import TrackingSet, certify_tracking_set, steady_state_basis, tracking_invariant_set
from rampc.sets.zonotope import Zonotope

__all__ = ["HPolytope", "MRPIResult", "TrackingSet", "VPolytope", "Zonotope", "certify", "certify_tracking_set",
           "hausdorff_inf_outer", "invariance_tolerance", "mrpi_outer", "steady_state_basis",
           "tracking_invariant_set"]
