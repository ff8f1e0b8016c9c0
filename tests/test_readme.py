"""The README's quick-start commands are the ones CI runs on a clean clone; the README stays a door."""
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


def test_readme_is_short_and_its_links_exist():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    for link in [part.split(")", 1)[0] for part in text.split("](")[1:]]:
        assert (ROOT / link.split("#", 1)[0]).exists(), link
