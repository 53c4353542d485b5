"""Writes the last frame of a run as starting configurations, the way users make them: polars
and pandas, each with its default and its other compressions, and polars with 64-bit integers
and no `step` column. Prints the file names written.

Usage: write_configs.py RUN_DIR OUT_DIR
"""
import sys
from pathlib import Path

import pandas as pd
import polars as pl

run, out = Path(sys.argv[1]), Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
frames = pl.read_parquet(str(run / "frames" / "*.parquet"))
last = frames.filter(pl.col("step") == frames["step"].max()).sort(["cell", "bead"])
written = []

# polars: zstd is its default; ints widened to Int64 as a user's own table would have them.
wide = last.with_columns(pl.col("cell").cast(pl.Int64), pl.col("bead").cast(pl.Int64))
for comp in ["zstd", "snappy", "gzip", "lz4", "uncompressed"]:
    name = f"polars-{comp}.parquet"
    wide.write_parquet(out / name, compression=comp)
    written.append(name)
wide.select(["cell", "bead", "x", "y"]).write_parquet(out / "polars-nostep.parquet")
written.append("polars-nostep.parquet")

# pandas (pyarrow): snappy is its default.
pdf = last.to_pandas()
for comp in ["snappy", "gzip", "zstd", "lz4"]:
    name = f"pandas-{comp}.parquet"
    pdf.to_parquet(out / name, compression=comp)
    written.append(name)
print("\n".join(written))
