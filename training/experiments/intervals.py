"""Confidence intervals of rates reported by the experiments."""

from __future__ import annotations

from scipy.stats import binomtest


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (SciPy's ``binomtest``); (nan, nan) for n = 0."""
    if trials == 0:
        return float("nan"), float("nan")
    interval = binomtest(int(successes), int(trials)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(interval.low), float(interval.high)


def rate_cell(successes: int, trials: int, confidence: float = 0.95) -> str:
    """A rate as a table cell in percent: ``"1.90% [1.06, 3.37] (11 / 580)"``."""
    if trials == 0:
        return "- (0 / 0)"
    low, high = wilson_interval(successes, trials, confidence)
    return f"{100 * successes / trials:.2f}% [{100 * low:.2f}, {100 * high:.2f}] ({successes} / {trials})"
