"""The docs: they build without warnings, the parameter pages are what the schema generates, the
shipped scenes are all documented, and the quick start's Python runs as written."""
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def test_parameter_pages_match_the_schema():
    from treesph.reference import pages

    for name, text in pages().items():
        committed = (DOCS / "parameters" / name).read_text()
        assert committed == text, f"docs/parameters/{name} is stale: run python docs/gen_parameters.py"


def test_every_schema_key_is_documented():
    from treesph.config import SCHEMA
    from treesph.scenes import GENERATORS

    missing = [f"{section}.{key}" for section, schema in SCHEMA.items() if schema
               for key, field in schema.items() if not field.doc]
    missing += [f"initial_conditions.{key} ({name})" for name, module in GENERATORS.items()
                for key, field in module.PARAMETERS.items() if not field.doc]
    assert not missing, missing


def test_every_scene_file_loads_and_is_documented():
    from treesph.config import load_scene

    text = (DOCS / "scenes.md").read_text()
    for path in sorted((ROOT / "runs").glob("*.toml")):
        scene = load_scene(path)          # raises SceneError on any bad key or value
        assert scene["scene"]["dimension"] in (1, 2, 3)
        assert f"runs/{path.name}" in text, f"{path.name} is not in docs/scenes.md"


def test_docs_build_without_warnings(tmp_path):
    pytest.importorskip("mkdocs")
    result = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                            cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "WARNING" not in result.stderr, result.stderr[-3000:]
    assert (tmp_path / "site" / "architecture" / "index.html").exists()


def test_quick_start_python_runs_as_written(tmp_path):
    text = (DOCS / "quickstart.md").read_text()
    code = text.split("## From Python", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    shutil.copytree(ROOT / "runs", tmp_path / "runs")
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "out" / "sod_m6" / "snapshot_0002.hdf5").exists()
