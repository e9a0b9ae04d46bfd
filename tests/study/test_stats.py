"""The one summary with intervals (stats.py) against closed forms."""

import math

import numpy as np
import pandas as pd
import pytest

from mjx_regrasp.study import stats


def test_wilson_and_t_intervals_match_closed_forms():
    k, n, z = 7, 20, 1.959963984540054
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / (1 + z**2 / n)
    lo, hi = stats.wilson_interval(k, n)
    assert lo == pytest.approx(centre - half, rel=1e-9) and hi == pytest.approx(centre + half, rel=1e-9)
    x = np.array([1.0, 2.0, 4.0, 7.0, 11.0])
    m, lo, hi = stats.mean_interval(x)
    t4 = 2.7764451051977987  # t_{0.975, 4}
    se = x.std(ddof=1) / math.sqrt(5)
    assert (m, lo, hi) == pytest.approx((x.mean(), x.mean() - t4 * se, x.mean() + t4 * se), rel=1e-9)


def test_summary_counts_drops_and_excludes_them_from_means():
    df = pd.DataFrame({"point": [0, 0, 0, 0], "episode": [0, 1, 2, 3], "seed": 0, "controller.kp_pos": 0.5,
                       "dropped": [False, False, True, False], "diverged": [False, False, False, True],
                       "meets_bounds": [True, False, False, False],
                       "position_error_max_m": [1e-4, 3e-4, 5.0, np.nan]})
    s = stats.summarize(df, by=["point"], carry=["controller.kp_pos"]).iloc[0]
    assert (s["n"], s["held"], s["dropped"], s["diverged"]) == (4, 2, 1, 1)
    assert s["position_error_max_m_mean"] == pytest.approx(2e-4)
    assert s["success_rate"] == pytest.approx(0.25)
    assert s["drop_rate"] == pytest.approx(0.25)
    assert (s["drop_ci_low"], s["drop_ci_high"]) == pytest.approx(stats.wilson_interval(1, 4), rel=1e-12)
