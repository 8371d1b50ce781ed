"""The reports' one mean and spread (sags_brax.stats) against hand-computed values."""

import math

from sags_brax.stats import mean_std


def test_mean_and_sample_std_by_hand():
    # 1, 2, 6: mean 3, squares 4 + 1 + 9 = 14 over n - 1 = 2: std sqrt(7)
    assert mean_std([1, 2, 6]) == (3.0, math.sqrt(7.0))
    assert mean_std([2.5]) == (2.5, 0.0)
    assert mean_std([1.0, None, float("nan"), 3.0]) == (2.0, math.sqrt(2.0))
    m, s = mean_std([None])
    assert math.isnan(m) and math.isnan(s)
