"""The standard normal distribution, for the doctor's confidences."""

from __future__ import annotations

from math import erf, sqrt


def normal_cdf(z: float) -> float:
    """``Phi(z) = (1 + erf(z / sqrt(2))) / 2``: the probability that a standard normal variable
    is below ``z``."""
    return 0.5 * (1.0 + erf(z / sqrt(2.0)))
