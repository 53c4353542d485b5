"""Between-run intervals for the tools' tables (`MODEL.md` 5, "Errors" and "Phase").

A point's error over its runs is a Student-t 95% interval, mean ± t(0.975, n-1) sd / sqrt(n),
with the number of runs n stated beside it: two runs give one degree of freedom and a half-width
of 12.71 standard errors, three 4.30, five 2.78. One run has no interval. A point whose interval
contains the phase threshold has no phase: "on the line".
"""
import math

# t(0.975, df) for df = 1..30 (scipy.stats.t.ppf, to 4 decimals).
_T975 = [12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281,
         2.2010, 2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860,
         2.0796, 2.0739, 2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423]


def t975(df):
    """The 97.5% quantile of Student's t with `df` degrees of freedom (beyond 30 by the
    Cornish-Fisher expansion about the normal's 1.95996, within 1e-5 there)."""
    if df < 1:
        raise ValueError("t975: needs at least one degree of freedom (two runs)")
    if df <= 30:
        return _T975[df - 1]
    z = 1.959964
    return (z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
            + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3))


def t_interval(values):
    """n, mean, sample sd and the 95% t-interval (low, high) of a list of per-run values (None
    entries dropped). sd, low and high are None below two values."""
    v = [x for x in values if x is not None and not (isinstance(x, float) and math.isnan(x))]
    n = len(v)
    if n == 0:
        return 0, None, None, None, None
    m = sum(v) / n
    if n < 2:
        return n, m, None, None, None
    sd = math.sqrt(sum((x - m) ** 2 for x in v) / (n - 1))
    h = t975(n - 1) * sd / math.sqrt(n)
    return n, m, sd, m - h, m + h


def from_se(mean, se, n):
    """The 95% t-interval (low, high) from a mean, its standard error over n runs and n (None
    where n < 2 or the error is missing)."""
    if mean is None or se is None or n is None or n < 2:
        return None, None
    h = t975(int(n) - 1) * se
    return mean - h, mean + h


def phase(low, high, threshold=1e-3):
    """`fluid` if the whole interval lies above the threshold, `solid` if below it, else
    `on the line`; None without an interval."""
    if low is None or high is None:
        return None
    if low > threshold:
        return "fluid"
    if high < threshold:
        return "solid"
    return "on the line"
