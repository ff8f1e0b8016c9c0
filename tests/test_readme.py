"""The README's quick-start commands are the ones CI runs on a clean clone."""
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]


def quick_start_commands():
    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    return [line.split("#", 1)[0].strip() for line in block.strip().splitlines()]


def test_ci_runs_the_readme_install_and_test_commands():
    commands = quick_start_commands()
    assert commands[0] == 'pip install -e ".[test]"'
    assert commands[-1] == "pytest"
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert commands[0] in ci and commands[-1] in ci


def test_every_scene_file_loads_and_is_documented():
    from treesph.config import load_scene

    text = (ROOT / "README.md").read_text()
    for path in sorted((ROOT / "runs").glob("*.toml")):
        scene = load_scene(path)          # raises SceneError on any bad key or value
        assert scene["scene"]["dimension"] in (1, 2, 3)
        assert f"runs/{path.name}" in text, f"{path.name} is not in the README"
