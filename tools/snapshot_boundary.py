"""A boundary search's tables as the CSVs committed under docs/validation/.

    python3 tools/snapshot_boundary.py OUT NAME CELLS ACTIVE_STEPS DT

reads OUT/boundary/{crossings,runs,rounds} and writes docs/validation/NAME.csv (one row per
crossing, with the tissue's size, active steps and dt added, and the status of a search still
going as "running", with its last planned round's estimate where the row has none yet),
NAME_runs.csv (every run without its directory) and NAME_rounds.csv.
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
    rounds = pl.read_parquet(f"{out}/boundary/rounds/*.parquet")
    # A search resumed and still in its round has no estimate in its crossing row yet: the
    # estimate of its last planned round stands in, and the note says so.
    last = rounds.sort("round").group_by("crossing").last()
    crossings = crossings.join(
        last.select("crossing", "round", pl.col("estimate").alias("e"), pl.col("low").alias("l"),
                    pl.col("high").alias("h")), on="crossing", how="left")
    stand_in = (pl.col("status") == "running") & pl.col("estimate").is_null() & pl.col("e").is_not_null()
    crossings = crossings.with_columns(
        pl.when(stand_in).then(pl.col("e")).otherwise(pl.col("estimate").cast(pl.Float64)).alias("estimate"),
        pl.when(stand_in).then(pl.col("l")).otherwise(pl.col("low").cast(pl.Float64)).alias("low"),
        pl.when(stand_in).then(pl.col("h")).otherwise(pl.col("high").cast(pl.Float64)).alias("high"),
        pl.when(stand_in).then(pl.format("estimate and interval of round {}, the last planned", pl.col("round")))
        .otherwise(pl.col("note")).alias("note"),
    ).drop("e", "l", "h", "round")
    crossings.write_csv(f"docs/validation/{name}.csv")
    runs = pl.read_parquet(f"{out}/boundary/runs/*.parquet").drop("dir")
    runs.write_csv(f"docs/validation/{name}_runs.csv")
    rounds.write_csv(f"docs/validation/{name}_rounds.csv")
    print(crossings)


if __name__ == "__main__":
    main()
