"""Boundary searches from Python: the same runs and answer as the binary's, as polars frames."""
import json
import subprocess

import polars as pl

import tissue_ecs as te

TINY = """Scene(seed: 7, box: Periodic(side: 9.0), cells: Random(count: 25, beads: 16, radius: 0.6),
  params: (k_adh: 1.0, p_tilde: 0.3), stages: [Passive(steps: 1000), Active(steps: 30000)],
  output: (frames: (trigger: Periodic(period: 100))), analysis: (from: 0))"""


def test_a_search_from_python_returns_its_tables_and_matches_the_binary(tmp_path, binary):
    scene = te.Scene.from_ron(TINY, str(tmp_path / "tiny.ron"))
    b = te.boundary(scene, out=tmp_path / "py", threads=2, axis="params.k_adh",
                    bracket=(0.01, 100.0), max_runs=4, batch=2, threshold=0.2)
    assert isinstance(b.runs, pl.DataFrame) and isinstance(b.crossings, pl.DataFrame)
    assert len(b.runs) == 4 and b.runs["seed"].n_unique() == 4
    assert b.crossings["status"][0] in {"converged", "budget", "failed"}
    assert any("round 0" in line for line in b.news)
    # The binary, on the same scene with the same section, makes the same runs.
    f = tmp_path / "tiny.ron"
    f.write_text(TINY[:-1] + ", boundary: (axis: \"params.k_adh\", bracket: (0.01, 100.0),"
                 " max_runs: 4, batch: 2, threshold: 0.2))")
    subprocess.run([binary, "scene", str(f), "--out", str(tmp_path / "bin"), "--threads", "2"],
                   check=True, capture_output=True)
    ours = json.loads((tmp_path / "py/boundary/state.json").read_text())["runs"]
    theirs = json.loads((tmp_path / "bin/boundary/state.json").read_text())["runs"]
    assert [(r["x"], r["seed"]) for r in ours] == [(r["x"], r["seed"]) for r in theirs]
    # Called again, it has nothing left to do and gives the same answer.
    again = te.boundary(scene, out=tmp_path / "py", threads=2, axis="params.k_adh",
                        bracket=(0.01, 100.0), max_runs=4, batch=2, threshold=0.2)
    assert again.crossings.equals(b.crossings)
    # Another search may begin from this one's runs: they are taken as they are (same values and
    # seeds, nothing run again) and the new search adds runs of its own seeds.
    more = te.boundary(scene, out=tmp_path / "more", threads=2, seed_from=[tmp_path / "bin"],
                       axis="params.k_adh", bracket=(0.01, 100.0), max_runs=6, batch=2,
                       threshold=0.2)
    assert any("4 run(s) taken" in line for line in more.news), more.news
    taken = more.runs.filter(pl.col("round") == 0)
    assert sorted(zip(taken["k_adh"], taken["seed"])) == sorted(
        (r["x"], str(r["seed"])) for r in theirs)
    assert len(more.runs) == 6 and more.runs["seed"].n_unique() == 6
