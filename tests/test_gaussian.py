"""The doctor's normal CDF against scipy's."""

from __future__ import annotations

import numpy as np
from scipy.stats import norm

from estimators.doctor.gaussian import normal_cdf

CDF_TOL = 1e-15  # absolute: erf in double precision


def test_normal_cdf_is_scipys() -> None:
    z = np.linspace(-8.0, 8.0, 3201)
    ours = np.array([normal_cdf(float(x)) for x in z])
    np.testing.assert_allclose(ours, norm.cdf(z), rtol=0, atol=CDF_TOL)
    assert abs(normal_cdf(1.959963984540054) - 0.975) < CDF_TOL  # the two-sided 95 % point
