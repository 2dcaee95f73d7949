"""Length units of a skeleton, told from its proportions: a human leg (hip to ankle) is about 0.85 m."""

from __future__ import annotations

import numpy as np

from momo_tools.motion.features import Joint

# metres per file unit. CMU ASF units: lengths x (1/0.45) inches, x 2.54/100 m per inch (CMU's FAQ).
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}
_TYPICAL_LEG_M = 0.85


def leg_length(joints: np.ndarray) -> float:
    """Median over frames of the mean of the two legs' hip-knee-ankle lengths of SMPL-22 joints [F, 22, 3], in
    the joints' units (the one measure of body size: unit detection and retargeting both use it)."""
    legs = []
    for hip, knee, ankle in (
        (Joint.LEFT_HIP, Joint.LEFT_KNEE, Joint.LEFT_ANKLE),
        (Joint.RIGHT_HIP, Joint.RIGHT_KNEE, Joint.RIGHT_ANKLE),
    ):
        legs.append(
            np.linalg.norm(joints[:, knee] - joints[:, hip], axis=-1)
            + np.linalg.norm(joints[:, ankle] - joints[:, knee], axis=-1)
        )
    return float(np.median(np.mean(legs, axis=0)))


def detect_unit(joints: np.ndarray) -> tuple[str, float]:
    """(name, metres per unit) of the unit that makes the leg closest to a typical human's (on a log scale)."""
    leg = leg_length(joints)
    if not np.isfinite(leg) or leg <= 0:
        raise ValueError("the skeleton has no measurable leg")
    name = min(UNITS, key=lambda unit: abs(np.log(leg * UNITS[unit] / _TYPICAL_LEG_M)))
    return name, UNITS[name]
