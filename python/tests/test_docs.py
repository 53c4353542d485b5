"""The Python examples of README.md and docs/python.md run as printed."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def package_blocks(doc):
    """The examples that use the package and make their own runs."""
    return [b for b in blocks(ROOT / doc) if "import tissue_ecs" in b and "te.Simulation(" in b]


@pytest.mark.parametrize("doc, index", [("README.md", 0), ("docs/python.md", 0),
                                        ("docs/python.md", 1)])
def test_the_documented_example_runs(tmp_path, monkeypatch, doc, index):
    code = package_blocks(doc)[index]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{doc} example {index}", "exec"), {"__name__": "__doc_example__"})
    assert (tmp_path / "runs").is_dir()
