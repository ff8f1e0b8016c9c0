"""The scene files that ship with treesph (the repository's `runs/`), found wherever treesph is
installed: in a source checkout (an editable install) next to the package, in a normal install
or a wheel under `<prefix>/share/treesph/runs` (setup.py's data files).

`treesph run NAME` and `treesph list` use this, and so does code that runs a shipped scene itself
(the stability bench's ring), so a `pip install .` works without the source tree.
"""
import pathlib
import site
import sys

#: where setup.py installs runs/*.toml, relative to an installation prefix
SHARE = pathlib.Path("share", "treesph", "runs")


def directories():
    """Candidate directories of the shipped scenes, first match wins (the checkout first, so an
    editable install uses the files being edited)."""
    here = pathlib.Path(__file__).resolve()
    found = [here.parents[2] / "runs"]
    prefixes = [sys.prefix, sys.base_prefix, getattr(site, "USER_BASE", None) or ""]
    found += [pathlib.Path(p) / SHARE for p in prefixes if p]
    return [d for d in found if d.is_dir()]


def scenes():
    """{name: path} of every shipped scene (runs/NAME.toml)."""
    out = {}
    for directory in directories():
        for path in sorted(directory.glob("*.toml")):
            out.setdefault(path.stem, path)
    return out


def find(name):
    """The path of shipped scene `name` ("tde" or "tde.toml"), or None."""
    stem = name[:-5] if name.endswith(".toml") else name
    if "/" in stem or "\\" in stem:
        return None
    return scenes().get(stem)


def path_of(name):
    """Like find, but a missing shipped scene is an error naming where treesph looked."""
    path = find(name)
    if path is None:
        where = ", ".join(str(d) for d in directories()) or "no scene directory found"
        raise FileNotFoundError(f"shipped scene {name!r} not found (looked in: {where})")
    return path
