"""Reads a tissue-ecs run directory with polars and with pandas and checks the documented schema.

Usage: check_output.py RUN_DIR FRAMES CELLS BEADS OBSERVABLE_ROWS
Exits non-zero (with a message) on any mismatch.
"""
import json
import sys
from pathlib import Path

import pandas as pd
import polars as pl

run = Path(sys.argv[1])
frames, cells, beads, obs_rows = (int(v) for v in sys.argv[2:6])

manifest = json.loads((run / "manifest.json").read_text())
assert manifest["status"] == "completed", manifest["status"]
assert manifest["cells"] == cells and manifest["beads"] == beads

expected = {
    "frames": {
        "step": (pl.Int64, "int64"), "stage": (pl.Int32, "int32"), "time": (pl.Float64, "float64"),
        "cell": (pl.Int32, "int32"), "bead": (pl.Int32, "int32"),
        "x": (pl.Float64, "float64"), "y": (pl.Float64, "float64"),
    },
    "cells": {
        "step": (pl.Int64, "int64"), "stage": (pl.Int32, "int32"), "time": (pl.Float64, "float64"),
        "cell": (pl.Int32, "int32"), "x": (pl.Float64, "float64"), "y": (pl.Float64, "float64"),
        "polarity": (pl.Float64, "float64"), "area": (pl.Float64, "float64"),
        "perimeter": (pl.Float64, "float64"), "shape_index": (pl.Float64, "float64"),
    },
    "observables": {
        "step": (pl.Int64, "int64"), "stage": (pl.Int32, "int32"), "time": (pl.Float64, "float64"),
        "area_fraction": (pl.Float64, "float64"), "mean_shape_index": (pl.Float64, "float64"),
        "mean_tension": (pl.Float64, "float64"), "max_bead_step": (pl.Float64, "float64"),
        "list_builds": (pl.Int64, "int64"),
    },
}
rows = {"frames": frames * beads, "cells": frames * cells, "observables": obs_rows}

for table, cols in expected.items():
    lf = pl.scan_parquet(str(run / table / "*.parquet"))
    df = lf.collect()
    assert list(df.columns) == list(cols), (table, df.columns)
    for name, (pl_type, _) in cols.items():
        assert df.schema[name] == pl_type, (table, name, df.schema[name])
    assert df.height == rows[table], (table, df.height, rows[table])

    pdf = pd.read_parquet(run / table)  # a directory of parts, as pyarrow datasets read it
    assert list(pdf.columns) == list(cols), (table, list(pdf.columns))
    for name, (_, pd_type) in cols.items():
        assert str(pdf[name].dtype) == pd_type, (table, name, pdf[name].dtype)
    assert len(pdf) == rows[table], (table, len(pdf))

f = pl.scan_parquet(str(run / "frames" / "*.parquet")).collect()
assert f.select(pl.col("step").n_unique()).item() == frames
per_frame = f.group_by("step").agg(pl.len()).get_column("len").unique().to_list()
assert per_frame == [beads], per_frame
assert f.select(pl.col("bead").max()).item() >= 2
o = pd.read_parquet(run / "observables").sort_values("step")
assert (o["area_fraction"] > 0).all() and (o["mean_shape_index"] > 3.5).all()
print("ok:", {t: rows[t] for t in rows})
