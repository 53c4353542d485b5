"""Reads a tissue-ecs sweep with polars' hive partitioning: every run's analysis/tissue rows with
the swept parameter and the repeat as columns, and the summary table.

Usage: check_sweep.py SWEEP_DIR RUNS VALUES...   (VALUES: the swept p_tilde values)
"""
import sys
from pathlib import Path

import polars as pl

out = Path(sys.argv[1])
runs = int(sys.argv[2])
values = sorted(float(v) for v in sys.argv[3:])

t = pl.scan_parquet(str(out / "**" / "analysis" / "tissue" / "*.parquet"), hive_partitioning=True).collect()
assert "p_tilde" in t.columns and "repeat" in t.columns, t.columns
assert sorted(t["p_tilde"].unique().to_list()) == values, t["p_tilde"].unique()
assert t.select(pl.struct("p_tilde", "repeat").n_unique()).item() == runs
# Higher pressure, higher bulk area fraction.
m = t.group_by("p_tilde").agg(pl.col("bulk_area_fraction").mean()).sort("p_tilde")
assert m["bulk_area_fraction"].is_sorted(), m
s = pl.read_parquet(out / "summary" / "*.parquet")
assert s.height == runs and (s["status"] == "completed").all(), s
assert sorted(s["p_tilde"].unique().to_list()) == values
print("ok", t.height, "rows")
