"""Robustness analysis, general: uncertainty block structures, LFTs, mu bounds, frequency sweeps,
gain, phase, delay and disk margins, robust stability margins.

Nothing here knows about spacecraft; :mod:`flexsat.robustness` builds the spacecraft study on it.
"""

from __future__ import annotations

from flexsat.robust.blocks import Block, BlockStructure, BlockStructureError, block_structure
from flexsat.robust.lft import (
    LFTError,
    ParameterTerm,
    RealParameter,
    SecondOrderLFT,
    closed_loop_matrix,
    dynamic_lower_lft,
    lower_lft,
    second_order_lft,
    static_lower_lft,
    static_upper_lft,
    upper_lft,
    weighted_uncertainty,
)
from flexsat.robust.margin import MarginError, StabilityMargin, robust_stability_margin
from flexsat.robust.margins import (
    ChannelMargins,
    ClassicalMargins,
    DiskMargin,
    DiskMargins,
    Margins,
    WorstMargins,
    classical_margins,
    disk_margins,
    margins,
)
from flexsat.robust.mu import MuBounds, mu
from flexsat.robust.sweep import MuResponse, critical_eigenvalue, frequency_response, mu_response

__all__ = [
    "Block",
    "BlockStructure",
    "BlockStructureError",
    "ChannelMargins",
    "ClassicalMargins",
    "DiskMargin",
    "DiskMargins",
    "LFTError",
    "MarginError",
    "Margins",
    "MuBounds",
    "MuResponse",
    "ParameterTerm",
    "RealParameter",
    "SecondOrderLFT",
    "StabilityMargin",
    "WorstMargins",
    "block_structure",
    "classical_margins",
    "closed_loop_matrix",
    "critical_eigenvalue",
    "disk_margins",
    "dynamic_lower_lft",
    "frequency_response",
    "lower_lft",
    "margins",
    "mu",
    "mu_response",
    "robust_stability_margin",
    "second_order_lft",
    "static_lower_lft",
    "static_upper_lft",
    "upper_lft",
    "weighted_uncertainty",
]
