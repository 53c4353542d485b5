"""Known answers of the ensemble helpers in tools/tissue_plots.py. pooled_alpha2: pooling copies
of one run returns its own alpha2; pooling two Gaussian runs (alpha2 0) of MSD 1 and 4 gives a
mixture of diffusivities, alpha2 = <D^2> / <D>^2 - 1 = 8.5 / 6.25 - 1 = 0.36; runs with
different lags are refused. window_beta: ensemble MSDs that are exact powers t^0.7 and t^0.1 give
those exponents over any window, and a window with fewer than two lags gives None.
shape_frames: a run of 1e4 active time units at dt 0.0005 keeps exactly the frames at active
times 5000-10000 (whatever the passive stage's length), one that stops short keeps every frame.
Exits non-zero on a mismatch.
"""
import math
import sys
import tempfile
from pathlib import Path

import polars as pl

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import json  # noqa: E402

from tissue_plots import pooled_alpha2, shape_frames, window_beta  # noqa: E402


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
with tempfile.TemporaryDirectory() as d:
    sweep = Path(d)
    for name in ("points", "points_msd"):
        (sweep / name).mkdir()
    pl.DataFrame({"point": [0, 1]}).write_parquet(sweep / "points" / "part-000000.parquet")
    t = [5.0 * k for k in range(1, 200)]
    pl.DataFrame({"point": [0] * len(t) + [1] * len(t), "lag_time": t + t,
                  "msd": [0.3 * x ** 0.7 for x in t] + [2.0 * x ** 0.1 for x in t]}
                 ).write_parquet(sweep / "points_msd" / "part-000000.parquet")
    for lo, hi in [(50, 500), (5, 995)]:
        b = window_beta(sweep, lo, hi)
        assert math.isclose(b[0], 0.7, rel_tol=1e-9) and math.isclose(b[1], 0.1, rel_tol=1e-9), b
    assert window_beta(sweep, 6, 9) == [None, None]
with tempfile.TemporaryDirectory() as d:
    for active, expect in [(20_000_000, 1001), (19_000_000, None)]:
        m = {"params": {"dt": 0.0005},
             "stages": [{"kind": "passive", "first_step": 1, "last_step": 100_000},
                        {"kind": "active", "first_step": 100_001, "last_step": 100_000 + active}]}
        (Path(d) / "manifest.json").write_text(json.dumps(m))
        steps = list(range(100_000 + 200_000, 100_000 + active + 1, 10_000))
        tissue = pl.DataFrame({"step": steps, "mean_shape_index": [1.0] * len(steps)})
        rows, label = shape_frames(d, tissue)
        if expect is None:
            assert label == "t0-end" and rows.height == tissue.height, (label, rows.height)
        else:
            times = ((rows["step"] - 100_000) * 0.0005).to_list()
            assert label == "5000-10000" and rows.height == expect, (label, rows.height)
            assert min(times) == 5000.0 and max(times) == 10000.0, (min(times), max(times))
print("ok")
