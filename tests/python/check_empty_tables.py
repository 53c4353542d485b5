"""Every table directory of a run (and of its `analyze` output) holds at least one Parquet part
that polars and pandas read, with the same columns; prints `NAME: ROWS rows` per table.

Usage: check_empty_tables.py RUN_DIR
"""
import sys
from pathlib import Path

import pandas as pd
import polars as pl

run = Path(sys.argv[1])
tables = sorted(
    p for p in run.rglob("*")
    if p.is_dir() and p.name not in ("checkpoints",) and not any(c.is_dir() for c in p.iterdir())
)
assert tables, "no tables"
seen = {}
for t in tables:
    parts = sorted(t.glob("*.parquet"))
    assert parts, f"{t}: an announced table without a Parquet part"
    df = pl.read_parquet(str(t / "*.parquet"))
    pdf = pd.read_parquet(t)
    assert list(df.columns) == list(pdf.columns), (t, df.columns, list(pdf.columns))
    assert df.height == len(pdf), (t, df.height, len(pdf))
    assert len(df.columns) > 0, t
    seen[t.relative_to(run)] = df.height
for name, rows in seen.items():
    print(f"{name.name}: {rows} rows  ({name})")
empty = [n for n, r in seen.items() if r == 0]
assert any(n.name == "t1_events" for n in empty), ("expected an empty t1_events table", seen)
