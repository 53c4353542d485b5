"""Python probes: the state a probe sees, and its rows as the engine writes them."""

from __future__ import annotations

import numpy as np
import polars as pl

RESERVED = ("step", "stage", "time")


class ProbeState:
    """What a probe sees at one step.

    - `step`, `time` (in the current stage), `stage`.
    - `x`, `y`: the bead coordinates (unwrapped), cells x beads (beads in cell order when the
      cells differ in bead count), read-only numpy views of the engine's own arrays: no copy.
      They are valid only during the call; keep `np.array(state.x)` to hold on to them.
    - `positions`: cells x beads x 2, a copy.
    - `polarity`: the cells' polarity angles (a copy, one float per cell).
    """

    __slots__ = ("step", "time", "stage", "x", "y", "polarity")

    def __init__(self, step, time, stage, x, y, polarity, shape):
        self.step, self.time, self.stage = step, time, stage
        self.x = np.asarray(x).reshape(shape)
        self.y = np.asarray(y).reshape(shape)
        self.polarity = np.frombuffer(polarity, dtype="<f8")

    @property
    def positions(self) -> np.ndarray:
        return np.stack((self.x, self.y), axis=-1)


def rows(out) -> dict | None:
    """A probe's return value as a dict of equal-length lists (None: no rows).

    A dict of scalars is one row; a dict of sequences (lists, numpy arrays) one row per element;
    a polars or pandas DataFrame its rows."""
    if out is None:
        return None
    if isinstance(out, pl.DataFrame):
        cols = out.to_dict(as_series=False)
    elif hasattr(out, "columns") and hasattr(out, "to_dict") and not isinstance(out, dict):
        cols = {str(c): np.asarray(out[c]).tolist() for c in out.columns}
    elif isinstance(out, dict):
        cols = {}
        for k, v in out.items():
            if not isinstance(k, str):
                raise TypeError(f"a probe's column names are str, not {type(k).__name__}")
            a = np.asarray(v)
            if a.ndim > 1:
                raise ValueError(f"column `{k}` has shape {a.shape}: a column is one value per row")
            cols[k] = [a.item()] if a.ndim == 0 else a.tolist()
    else:
        raise TypeError("a probe returns a dict of columns, a polars or pandas DataFrame, or None, "
                        f"not {type(out).__name__}")
    taken = [k for k in cols if k in RESERVED]
    if taken:
        raise ValueError(f"columns {taken} are added by the engine (step, stage, time)")
    lengths = {k: len(v) for k, v in cols.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"a probe's columns must have equal lengths, got {lengths}")
    return cols


def invoke(fn, shape, step, time, stage, x, y, polarity):
    """Called by the engine at the probe's steps."""
    return rows(fn(ProbeState(step, time, stage, x, y, polarity, shape)))
