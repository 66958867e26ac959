"""The documentation that runs: the API reference builds from the docstrings (pdoc) with every
public name of each subpackage in it, the Python example of docs/sweeps.md runs as a plain script,
and the citation and license files say what pyproject.toml says."""

from __future__ import annotations

import importlib
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
SUBPACKAGES = ("model", "smm", "sim", "control", "logs", "viz", "experiments")


def _build_module():
    spec = importlib.util.spec_from_file_location("api_build", ROOT / "docs" / "api" / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_api_reference_builds_with_every_public_name(tmp_path):
    pytest.importorskip("pdoc")
    problems = _build_module().build(tmp_path)
    # a module that fails to import, a broken docstring: pdoc says so in a warning. Deprecation
    # notes of third-party imports (pyzmq's, via meshcat) are not ours.
    ours = [p for p in problems if "zmq.eventloop" not in p]
    assert ours == [], ours
    assert (tmp_path / "atrias_pin.html").is_file() and (tmp_path / "search.js").is_file()
    for name in SUBPACKAGES:
        module = importlib.import_module(f"atrias_pin.{name}")
        page = (tmp_path / "atrias_pin" / f"{name}.html").read_text(encoding="utf-8")
        # names (submodules are pages of their own, linked from this one)
        missing = [n for n in module.__all__ if f'id="{n}"' not in page
                   and not (inspect.ismodule(getattr(module, n)) and f"{name}/{n}.html" in page)]
        assert not missing, (name, missing)
    gait = (tmp_path / "atrias_pin" / "logs" / "gait.html").read_text(encoding="utf-8")
    assert "min_apex_above_ground" in gait  # a docstring's content made it in


def _python_blocks(markdown: str, after: str) -> list[str]:
    tail = markdown[markdown.index(after):]
    return re.findall(r"```python\n(.*?)```", tail, flags=re.S)


def test_the_sweeps_doc_example_runs_as_a_script(tmp_path):
    """docs/sweeps.md's Python example, written to a file and run with `python file.py` in a fresh
    directory, as a reader would (it needs its __main__ guard: the workers are spawned)."""
    text = (ROOT / "docs" / "sweeps.md").read_text(encoding="utf-8")
    script = _python_blocks(text, "From Python, as a script")[0]
    assert 'if __name__ == "__main__":' in script
    path = tmp_path / "sweep_demo.py"
    path.write_text(script)
    done = subprocess.run([sys.executable, str(path)], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Traceback" not in done.stderr
    lines = done.stdout.splitlines()
    assert lines[0] == "4 points"
    assert sum(" completed " in line or line.rstrip().endswith("completed") for line in lines) >= 1
    assert (tmp_path / "sweeps" / "demo" / "results.parquet").is_file()
    assert any(line.startswith("completed 0.5") for line in lines), done.stdout
    assert "apex_height_mean" in done.stdout  # the run_metrics dict


def test_citation_and_license_match_pyproject():
    yaml = pytest.importorskip("yaml")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0"
    assert citation["license"] == project["license"] == "BSD-3-Clause"
    assert citation["version"] == project["version"]
    paper = citation["preferred-citation"]
    assert paper["title"] == "Robust Spring Mass Model Running for a Physical Bipedal Robot"
    assert [a["family-names"] for a in paper["authors"]] == ["Martin", "Wu", "Geyer"]
    license_text = (ROOT / "LICENSE").read_text()
    assert license_text.startswith("BSD 3-Clause License")
    assert "Neither the name of the copyright holder" in license_text


def test_the_extending_doc_lists_every_preset_table_and_its_controller_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    preset = (ROOT / "atrias_pin" / "presets" / "paper.toml").read_text()
    tables = re.findall(r"^\[([^\]]+)\]", preset, flags=re.M)
    generic = [t for t in tables if not t.startswith("actuators.torque_limits.")]
    missing = [t for t in generic if f"`[{t}]`" not in text]
    assert not missing, missing
    assert "`[actuators.torque_limits.<name>]`" in text
    example = next(b for b in _python_blocks(text, "## A controller") if "register_controller" in b)
    monkeypatch.chdir(tmp_path)
    from atrias_pin import resolve

    try:
        exec(compile(example, "docs/extending.md", "exec"), {"__name__": "extending_example"})
    finally:
        resolve.CONTROLLERS.pop("hold-pose", None)
    from atrias_pin.logs import read_run

    run = read_run(tmp_path / "runs" / "hold")
    assert run.status == "completed" and "ctrl.max_error" in run.log.columns
    assert read_run(tmp_path / "runs" / "hold-sea").metadata["controller"] == "hold-pose"
