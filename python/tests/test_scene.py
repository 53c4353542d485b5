"""Scenes: loading, `set` with Python values, and errors that name the file and field."""
import pytest

import tissue_ecs as te


def test_a_shipped_scene_loads_by_name_and_from_its_text():
    assert "quickstart" in te.shipped_scenes()
    s = te.Scene.load("quickstart")
    assert s.file.endswith("quickstart.ron") and s.steps > 0 and not s.is_sweep
    again = te.Scene.from_ron(s.text, "copy.ron")
    assert again.text == s.text and again.file == "copy.ron"


def test_from_file(tmp_path, small):
    f = tmp_path / "small.ron"
    f.write_text(small)
    s = te.Scene.from_file(f)
    assert s.steps == 1000 and s.file == str(f)


def test_set_takes_python_values_as_the_command_line_does(small):
    s = te.Scene.from_ron(small)
    s.set("params.k_adh_tilde", 0.25)
    s.set("stages[1].steps", 1200)
    s.set("box", "Periodic(side: 8.0)")
    assert s.steps == 1500
    assert s.sets == ["params.k_adh_tilde=0.25", "stages[1].steps=1200", "box=Periodic(side: 8.0)"]
    assert "k_adh_tilde: 0.25" in s.text and "side: 8.0" in s.text
    # An int where a float goes is written as RON accepts it.
    s.set("params.p_tilde", 1)
    assert "p_tilde: 1" in s.text


@pytest.mark.parametrize("dim, tilde, dim_value, tilde_value", [
    ("pressure", "p_tilde", 25.0, 0.25),
    ("k_adh", "k_adh_tilde", 6.0, 0.05),
    ("f_mot", "v0_tilde", 0.2, 0.01),
    ("d_r", "d_r_tilde", 0.125, 0.001),
])
def test_set_of_one_spelling_replaces_the_other(dim, tilde, dim_value, tilde_value):
    """A scene that writes one spelling of a parameter takes a `set` of the other."""
    base = ("Scene(seed: 1, box: Periodic(side: 20.0), cells: Random(count: 4, beads: 50), "
            "params: (PARAM), stages: [Passive(steps: 10), Active(steps: 20)])")
    s = te.Scene.from_ron(base.replace("PARAM", f"{dim}: {dim_value}"))
    s.set(f"params.{tilde}", tilde_value)
    assert f"{tilde}: {tilde_value}" in s.text and f"{dim}:" not in s.text
    s = te.Scene.from_ron(base.replace("PARAM", f"{tilde}: {tilde_value}"))
    s.set(f"params.{dim}", dim_value)
    assert f"{dim}: {dim_value}" in s.text and f"{tilde}:" not in s.text


def test_a_wrong_type_in_set_is_a_scene_error_naming_the_field(small):
    s = te.Scene.from_ron(small, "small.ron")
    with pytest.raises(te.SceneError) as e:
        s.set("stages[1].steps", 2.5)
    assert e.value.file == "small.ron" and e.value.field == "stages[1].steps", vars(e.value)
    assert e.value.line is not None and e.value.column is not None
    assert "small.ron" in str(e.value)
    # The failed edit is not kept.
    assert s.sets == [] and s.steps == 1000
    with pytest.raises(te.SceneError) as e:
        s.set("params.no_such_field", 1.0)
    assert "no_such_field" in str(e.value)
    with pytest.raises(TypeError):
        s.set("params.k_adh", {"a": 1})
    with pytest.raises(ValueError):
        s.set("params.k_adh", float("nan"))


def test_invalid_text_and_missing_scenes():
    with pytest.raises(te.SceneError) as e:
        te.Scene.from_ron("Scene(seed: 1, box: Periodic(side: 5.0), cells: Random(count: -1, beads: 10), stages: [])", "bad.ron")
    assert e.value.file == "bad.ron" and e.value.line == 1 and e.value.field
    assert e.value.errors and all("message" in x for x in e.value.errors)
    with pytest.raises(te.SceneError) as e:
        te.Scene.load("no_such_scene_anywhere")
    assert "quickstart" in str(e.value)  # names the shipped scenes


def test_check_reports_like_the_cli_and_refuses_an_unstable_step(small, binary):
    import subprocess

    s = te.Scene.from_ron(small, "small.ron")
    report = s.check()
    assert "dimensionless groups" in report and "stability of the explicit Euler step" in report
    s.set("params.dt", 0.01)
    with pytest.raises(te.SceneError) as e:
        s.check()
    assert "ERROR" in e.value.report
    with pytest.raises(te.SceneError):
        te.Simulation(s, write=False)
    # The same report as `tissue-ecs check` prints.
    q = te.Scene.load("quickstart")
    cli = subprocess.run([binary, "check", "quickstart"], capture_output=True, text=True)
    assert cli.stdout.startswith(q.check()), (cli.stdout, q.check())
