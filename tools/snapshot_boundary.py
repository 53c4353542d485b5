"""A boundary search's tables as the CSVs committed under docs/validation/.

    python3 tools/snapshot_boundary.py OUT NAME CELLS ACTIVE_STEPS DT

reads OUT/boundary/{crossings,runs,rounds} and writes docs/validation/NAME.csv (one row per
crossing, with the tissue's size, active steps and dt added, and the status of a search still
going as "running"), NAME_runs.csv (every run without its directory) and NAME_rounds.csv.
"""

import sys

import polars as pl


def main() -> None:
    if len(sys.argv) != 6:
        sys.exit(__doc__)
    out, name = sys.argv[1], sys.argv[2]
    cells, steps, dt = int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])
    crossings = pl.read_parquet(f"{out}/boundary/crossings/*.parquet").with_columns(
        pl.col("status").fill_null("running"),
        pl.lit(cells).alias("cells"),
        pl.lit(steps).alias("active_steps"),
        pl.lit(dt).alias("dt"),
    )
    crossings.write_csv(f"docs/validation/{name}.csv")
    runs = pl.read_parquet(f"{out}/boundary/runs/*.parquet").drop("dir")
    runs.write_csv(f"docs/validation/{name}_runs.csv")
    rounds = pl.read_parquet(f"{out}/boundary/rounds/*.parquet")
    rounds.write_csv(f"docs/validation/{name}_rounds.csv")
    print(crossings)


if __name__ == "__main__":
    main()
