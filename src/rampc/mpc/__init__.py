"""MPC: problem data → condensed QP (built once) → solver backend → solution; nominal and tube MPC."""

from rampc.mpc.core import LinearMPC, MPCSolution, StageConstraints
from rampc.mpc.nominal import NominalMPC
from rampc.mpc.qp import KKTReport, QPResult, StagedRows, VerifiedQP
from rampc.mpc.tube import TubeMarginBasis, TubeMPC, derive_tube_margin

__all__ = ["KKTReport", "LinearMPC", "MPCSolution", "NominalMPC", "QPResult", "StageConstraints", "StagedRows",
           "TubeMPC", "TubeMarginBasis", "VerifiedQP", "derive_tube_margin"]
