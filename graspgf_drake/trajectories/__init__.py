"""Human-like wrist-movement patterns and per-episode wrist trajectory sampling.

``patterns``: synthesised normalised human reaching patterns (stand-in for HandoverSim) and the
rotation-change distribution, stored as a :class:`PatternSet`. ``sampling``: the paper's per-episode
trajectory construction. ``plot``: figure and statistics (imports matplotlib, so not re-exported).
"""

from .patterns import (
    DEFAULT_PATTERN_FILE,
    FORMAT_VERSION,
    NUM_TICKS,
    POLICY_DT,
    PatternSet,
    generate_patterns,
    load_default_patterns,
    pattern_statistics,
)
from .sampling import fit_rotation_gamma, lift_trajectory, sample_wrist_trajectory

__all__ = [
    "DEFAULT_PATTERN_FILE",
    "FORMAT_VERSION",
    "NUM_TICKS",
    "POLICY_DT",
    "PatternSet",
    "generate_patterns",
    "lift_trajectory",
    "load_default_patterns",
    "pattern_statistics",
    "fit_rotation_gamma",
    "sample_wrist_trajectory",
]
