"""Length units of a skeleton, told from its proportions: a human leg (hip to ankle) is about 0.85 m."""

from __future__ import annotations

import numpy as np

# metres per file unit. CMU ASF units: lengths x (1/0.45) inches, x 2.54/100 m per inch (CMU's FAQ).
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}
_TYPICAL_LEG_M = 0.85


def leg_length(joints: np.ndarray) -> float:
    """Median over frames of the mean of the two legs' hip-knee-ankle lengths, in the joints' units."""
    legs = []
    for hip, knee, ankle in ((1, 4, 7), (2, 5, 8)):
        legs.append(np.linalg.norm(joints[:, knee] - joints[:, hip], axis=-1)
                    + np.linalg.norm(joints[:, ankle] - joints[:, knee], axis=-1))
    return float(np.median(np.mean(legs, axis=0)))


def detect_unit(joints: np.ndarray) -> tuple[str, float]:
    """(name, metres per unit) of the unit that makes the leg closest to a typical human's (on a log scale)."""
    leg = leg_length(joints)
    if not np.isfinite(leg) or leg <= 0:
        raise ValueError("the skeleton has no measurable leg")
    name = min(UNITS, key=lambda unit: abs(np.log(leg * UNITS[unit] / _TYPICAL_LEG_M)))
    return name, UNITS[name]
