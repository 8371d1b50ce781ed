"""The one mean and spread over seeds that every report gives (``compare``, ``sweep``,
``reproduce``): the mean and the sample standard deviation (``n - 1`` in the
denominator), the reports' "±"."""

from __future__ import annotations

import math

STD_NAME = "sample std (n - 1)"  # how the reports name the spread


def mean_std(values) -> tuple[float, float]:
    """``(mean, sample std)`` of the finite values among ``values`` (``None`` and NaN
    left out): std 0 for one value, ``(nan, nan)`` for none."""
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    if not v:
        return float("nan"), float("nan")
    mean = sum(v) / len(v)
    if len(v) == 1:
        return mean, 0.0
    return mean, math.sqrt(sum((x - mean) ** 2 for x in v) / (len(v) - 1))
