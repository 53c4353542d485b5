"""Recomputes a sweep's `points` table from its runs' own tables, independently of the Rust
code: the MSD averaged over each point's repeats, D_eff as the mean of MSD / (4 D0 t) over the
runs' fit window, the standard error over repeats of the runs' d_eff, the one-origin MSD averaged
over repeats, and the paper's estimator (a slope over lags 5000-9900 time units, which these
short runs do not reach, so null and the phase decided by the ratio). Exits non-zero on a
mismatch.

Usage: check_points.py SWEEP_DIR REPEATS
"""
import math
import sys
from pathlib import Path

import polars as pl

sweep, repeats = Path(sys.argv[1]), int(sys.argv[2])
pts = pl.read_parquet(str(sweep / "points" / "*.parquet"))
summary = pl.read_parquet(str(sweep / "summary" / "*.parquet"))
assert pts.height * repeats == summary.height, (pts.height, summary.height)
for p in pts.iter_rows(named=True):
    assert p["repeats"] == repeats, p
    k = p["point"]
    runs = summary.filter(pl.col("run") // repeats == k)["dir"].to_list()
    msds = [pl.read_parquet(str(sweep / r / "analysis" / "msd" / "*.parquet")) for r in runs]
    diff = [pl.read_parquet(str(sweep / r / "analysis" / "diffusivity" / "*.parquet")) for r in runs]
    w0, w1, d0 = diff[0]["window_from_time"][0], diff[0]["window_to_time"][0], diff[0]["d0"][0]
    lag = msds[0]["lag_time"].to_list()
    mean = [sum(m["msd"][i] for m in msds) / len(msds) for i in range(len(lag))]
    ratios = [m / (4 * d0 * t) for t, m in zip(lag, mean) if w0 <= t <= w1 and t > 0]
    d_eff = sum(ratios) / len(ratios)
    assert math.isclose(p["d_eff"], d_eff, rel_tol=1e-9), (k, p["d_eff"], d_eff)
    own = [d["d_eff"][0] for d in diff]
    m = sum(own) / len(own)
    se = math.sqrt(sum((v - m) ** 2 for v in own) / (len(own) - 1) / len(own))
    assert math.isclose(p["d_eff_se"], se, rel_tol=1e-9), (k, p["d_eff_se"], se)
    phase = "fluid" if d_eff > diff[0]["fluid_threshold"][0] else "solid"
    assert p["phase"] == phase, (k, p["phase"], phase)
    assert lag[-1] < 9900 and p["d_eff_paper"] is None, (k, p["d_eff_paper"])
    assert all(d["d_eff_paper"][0] is None for d in diff)
    assert p["phase_rule"] == "paper" and p["phase_estimator"] == "ratio", p
    curve = pl.read_parquet(str(sweep / "points_msd" / "*.parquet")).filter(pl.col("point") == k)
    assert curve.height == len(lag), (curve.height, len(lag))
    assert all(math.isclose(a, b, rel_tol=1e-12) for a, b in zip(curve["msd"], mean))
    mean_t0 = [sum(m["msd_t0"][i] for m in msds) / len(msds) for i in range(len(lag))]
    assert all(math.isclose(a, b, rel_tol=1e-12) for a, b in zip(curve["msd_t0"], mean_t0))
print("ok:", pts.height, "points")
