"""Probes written in Python: zero-copy views, their table, resume, and failures."""
import time

import numpy as np
import polars as pl
import pytest

import tissue_ecs as te
from conftest import table


def centres(state):
    """Per cell: the centre and the polarity, as the engine's `cells` table has them."""
    return {"cell": np.arange(state.x.shape[0]), "cx": state.x.mean(axis=1),
            "cy": state.y.mean(axis=1), "theta": state.polarity}


def test_a_probe_sees_the_engine_arrays_without_copy_and_writes_a_table(tmp_path, small):
    sim = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "r")
    seen = {}

    def look(state):
        seen.setdefault("steps", []).append(state.step)
        seen["writeable"] = state.x.flags.writeable
        seen["owns"] = state.x.base is not None and not state.x.flags.owndata
        return {"n_beads": state.x.size, "mean_x": float(state.x.mean())}

    sim.add_probe(look, every=250)
    sim.add_probe(centres, every=50)
    assert sim.probe_seconds == 0.0
    t0 = time.perf_counter()
    sim.run(progress=False)
    # The probes' own time is counted, and is part of the run's.
    assert 0.0 < sim.probe_seconds < time.perf_counter() - t0
    assert seen["steps"] == [0, 250, 500, 750, 1000]
    assert seen["writeable"] is False and seen["owns"] is True
    look_t = table(tmp_path / "r", "analysis/look")
    assert look_t["step"].to_list() == [0, 250, 500, 750, 1000]
    assert (look_t["n_beads"] == 144).all() and look_t.columns[:3] == ["step", "stage", "time"]
    # The probe's centres are the engine's own cell centres and polarities.
    mine = table(tmp_path / "r", "analysis/centres")
    cells = table(tmp_path / "r", "cells")
    joined = mine.join(cells, on=["step", "cell"])
    assert joined.height == mine.height == cells.height
    for a, b in [("cx", "x"), ("cy", "y")]:
        assert (joined[a] - joined[b]).abs().max() < 1e-12, (a, b)
    assert "analysis/centres" in te.open_run(tmp_path / "r").tables()


def test_probe_tables_resume_like_the_engines(tmp_path, small):
    whole = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "whole")
    whole.add_probe(centres, every=50)
    whole.run(progress=False)
    part = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "part")
    part.add_probe(centres, every=50)
    part.run(steps=530, progress=False)   # past the checkpoint at 400: rows 450-500 are cut back
    part.close()                          # as if killed: status running
    again = te.Simulation.resume(tmp_path / "part")
    assert again.step == 400
    again.add_probe(centres, every=50)
    again.run(progress=False)
    for name in ["analysis/centres", "cells", "frames"]:
        assert table(tmp_path / "whole", name).equals(table(tmp_path / "part", name)), name
    # An analysis of the run leaves the probe's table alone.
    te.analyze(tmp_path / "part")
    assert table(tmp_path / "part", "analysis/centres").equals(table(tmp_path / "whole", "analysis/centres"))


def test_a_probe_that_raises_stops_the_run_with_its_traceback(tmp_path, small):
    sim = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "r")

    def fragile(state):
        if state.step >= 300:
            return {"ratio": 1 / 0}
        return {"ratio": 1.0}

    sim.add_probe(fragile, every=100)
    with pytest.raises(te.RunError) as e:
        sim.run(progress=False)
    msg = str(e.value)
    assert "probe `fragile`" in msg and "ZeroDivisionError" in msg and "1 / 0" in msg, msg
    assert "step 300" in msg
    assert te.open_run(tmp_path / "r").status == "failed"
    assert table(tmp_path / "r", "analysis/fragile")["step"].to_list() == [0, 100, 200]
    assert table(tmp_path / "r", "frames")["step"].max() == 300


@pytest.mark.parametrize("bad, words", [
    (lambda s: {"a": [1, 2], "b": [1.0]}, "equal lengths"),
    (lambda s: [1, 2, 3], "returns a dict"),
    (lambda s: {"step": 1}, "added by the engine"),
    (lambda s: {"a": np.zeros((2, 2))}, "one value per row"),
    (lambda s: {"a": [1.0, None, "x"]}, "mixes types"),
    (lambda s: {"a": [object()]}, "other than int, float, str or bool"),
])
def test_a_probe_returning_the_wrong_shape_is_a_run_error(tmp_path, small, bad, words):
    sim = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "r")
    sim.add_probe(bad, every=100, name="bad")
    with pytest.raises(te.RunError, match=words):
        sim.run(progress=False)


def test_rows_that_change_their_columns_are_refused(tmp_path, small):
    sim = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "r")
    sim.add_probe(lambda s: {"a": 1.0} if s.step < 200 else {"b": 1.0}, every=100, name="shifty")
    with pytest.raises(te.RunError, match="schema"):
        sim.run(progress=False)


def test_probe_names_are_checked(tmp_path, small):
    sim = te.Simulation(te.Scene.from_ron(small), write=False)
    for name in ["msd", "a/b", ""]:
        with pytest.raises(ValueError):
            sim.add_probe(centres, every=10, name=name)
    with pytest.raises(ValueError):
        sim.add_probe(centres, every=0)


def test_unnamed_probes_get_free_default_names(tmp_path, small):
    """A lambda has no name a table can take: it becomes `probe`, the next `probe_2`."""
    sim = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "r")
    sim.add_probe(lambda s: {"a": 1.0}, every=500)
    sim.add_probe(lambda s: {"b": 2.0}, every=500)
    sim.run(progress=False)
    assert table(tmp_path / "r", "analysis/probe")["a"].to_list() == [1.0, 1.0, 1.0]
    assert table(tmp_path / "r", "analysis/probe_2")["b"].to_list() == [2.0, 2.0, 2.0]
