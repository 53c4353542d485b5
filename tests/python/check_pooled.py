"""Known answers of tools/tissue_plots.pooled_alpha2: pooling copies of one run returns its own
alpha2; pooling two Gaussian runs (alpha2 0) of MSD 1 and 4 gives a mixture of diffusivities,
alpha2 = <D^2> / <D>^2 - 1 = 8.5 / 6.25 - 1 = 0.36; runs with different lags are refused.
Exits non-zero on a mismatch.
"""
import math
import sys
from pathlib import Path

import polars as pl

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from tissue_plots import pooled_alpha2  # noqa: E402


def run(msd, alpha2, lags=(1000, 2000)):
    n = len(lags)
    return pl.DataFrame({"lag_steps": list(lags), "msd_t0": [msd] * n, "alpha2_t0": [alpha2] * n,
                         "msd": [msd] * n, "alpha2": [alpha2] * n})


lags, a2 = pooled_alpha2([run(2.5, 0.7), run(2.5, 0.7), run(2.5, 0.7)])
assert lags == [1000, 2000], lags
assert all(math.isclose(v, 0.7, rel_tol=1e-12) for v in a2), a2
_, a2 = pooled_alpha2([run(1.0, 0.0), run(4.0, 0.0)], suffix="")
assert all(math.isclose(v, 0.36, rel_tol=1e-12) for v in a2), a2
try:
    pooled_alpha2([run(1.0, 0.0), run(1.0, 0.0, lags=(1000, 3000))])
    sys.exit("different lags were pooled")
except ValueError:
    pass
print("ok")
