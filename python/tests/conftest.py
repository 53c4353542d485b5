"""Shared scenes and helpers of the package's tests. `TISSUE_ECS_BIN` names the engine's
binary (the Rust test that runs this suite sets it) for the comparisons with the CLI."""
import os
from pathlib import Path

import polars as pl
import pytest

# A tissue small enough for a test: 9 cells of 16 beads, passive then active.
SMALL = """Scene(
    seed: 3,
    box: Periodic(side: 7.0),
    cells: Random(count: 9, beads: 16, radius: 0.6),
    params: (p_tilde: 0.3),
    stages: [Passive(steps: 300), Active(steps: 700)],
    analysis: (),
    output: (frames: (trigger: Periodic(period: 50)), observables: Periodic(period: 50),
             checkpoint: Periodic(period: 200)),
)"""


@pytest.fixture
def small():
    return SMALL


@pytest.fixture
def binary():
    b = os.environ.get("TISSUE_ECS_BIN")
    if not b:
        pytest.skip("TISSUE_ECS_BIN is not set (the Rust test python_package sets it)")
    return b


def table(run: Path, name: str) -> pl.DataFrame:
    return pl.read_parquet(sorted(str(p) for p in (Path(run) / name).glob("part-*.parquet")))
