"""Validation pages written by the scripts that measure them (docs/validation/NAME.md).

Every benchmark and validation script of analysis/ ends by calling
`write_page(name, title, body)`: the page carries the script's tables, stamped
with the commit (and whether the tree had uncommitted changes), the machine,
the date and the command, so a figure in the docs always says what produced
it.  Nobody edits these pages by hand; re-run the script.
"""
import datetime
import os
import pathlib
import platform
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = ROOT / "docs" / "validation"


def _git(*args):
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def machine():
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    # a shared machine: the load at writing time says whether the wall times are upper bounds
    return f"{cpu}, {os.cpu_count()} cores, load average {load:.1f}, Python {platform.python_version()}"


def stamp():
    commit = _git("rev-parse", "--short", "HEAD") or "unknown"
    # the validation pages themselves do not count: a run of several scripts rewrites them in turn
    dirty = _git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)docs/validation")
    command = "python " + " ".join([os.path.relpath(sys.argv[0], ROOT)] + sys.argv[1:])
    return (f"*Written by `{command}` at commit `{commit}`{' (with uncommitted changes)' if dirty else ''}, "
            f"{datetime.date.today().isoformat()}, on {machine()}.  Do not edit: re-run the command.*")


def table(rows, columns, formats=None):
    """A Markdown table of dicts `rows` with `columns` (keys; a (key, header) pair renames one)."""
    formats = formats or {}
    keys = [c if isinstance(c, str) else c[0] for c in columns]
    heads = [c if isinstance(c, str) else c[1] for c in columns]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for row in rows:
        cells = []
        for key in keys:
            value = row.get(key, "")
            fmt = formats.get(key)
            if value is None or value == "":
                cells.append("—")
            elif fmt and isinstance(value, (int, float)):
                cells.append(format(value, fmt))
            elif isinstance(value, float):
                cells.append(f"{value:.3g}")
            else:
                cells.append(str(value))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_page(name, title, body, sections=None):
    """Write docs/validation/NAME.md; `sections` ({heading: markdown}) replace only those parts of
    an existing page (so a script run in several modes keeps the others' tables)."""
    PAGES.mkdir(parents=True, exist_ok=True)
    path = PAGES / f"{name}.md"
    parts = {}
    if sections and path.exists():
        heading = None
        for line in path.read_text().splitlines(keepends=True):
            if line.startswith("## "):
                heading = line[3:].strip()
                parts[heading] = ""
            elif heading is not None:
                parts[heading] += line
    for heading, text in (sections or {}).items():
        parts[heading] = f"\n{text.strip()}\n\n{stamp()}\n\n"
    text = f"# {title}\n\n{body.strip()}\n\n"
    if not sections:
        text += f"{stamp()}\n"
    for heading, part in parts.items():
        text += f"## {heading}\n{part}"
    path.write_text(text)
    print(f"wrote {path}")
    return path


def cost_chart(rows, error, ylabel, title, path):
    """Error against wall time, one line per row["scheme"], each point labelled with row["n"] (the
    resolution): the speed-against-accuracy chart of the hydro validation pages."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for name in dict.fromkeys(r["scheme"] for r in rows):
        mine = [r for r in rows if r["scheme"] == name]
        ax.loglog([r["wall"] for r in mine], [max(r[error], 1e-6) for r in mine], "o-", label=name)
        for r in mine:
            ax.annotate(str(r["n"]), (r["wall"], max(r[error], 1e-6)), fontsize=7, xytext=(3, 3),
                        textcoords="offset points")
    ax.set_xlabel("wall time of the run [s] (one core)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
