"""Speed of two checkouts side by side: bench_sph and bench_tree, alternated in one run.

    git worktree add /tmp/old <commit>   # then build it in place: python setup.py build_ext --inplace
    python analysis/compare_checkouts.py --old /tmp/old --new . [--repeat 3]

Each repeat runs each checkout's own `analysis/bench_sph.py --skip-pysph` (3D Sedov,
46^3, individual steps: particle updates per second) and `analysis/bench_tree.py
--sizes 1e5 --peer-max-n 0` (a 1e5 Plummer sphere: build, the Barnes-Hut and
Salmon-Warren sweeps; 1e6 neighbour lists), old and new alternately so the shared
machine's load falls on both alike, with PYTHONPATH pointing at the checkout.  It
prints the median of every figure and the ratio new/old (a ratio of times: < 1 is
faster; of rates: > 1 is faster).
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

import numpy as np


def run(checkout, script, args, out):
    env = dict(os.environ, PYTHONPATH=str(checkout), OMP_NUM_THREADS="1")
    cmd = [sys.executable, str(pathlib.Path(checkout) / "analysis" / script), *args, "--out", str(out)]
    subprocess.run(cmd, check=True, env=env, cwd=checkout, stdout=subprocess.DEVNULL)
    return json.loads((pathlib.Path(out) / script.replace(".py", ".json")).read_text())


def figures(checkout, tmp):
    sph = run(checkout, "bench_sph.py", ["--skip-pysph"], tmp)["sedov"]
    tree = run(checkout, "bench_tree.py", ["--sizes", "1e5", "--peer-max-n", "0"], tmp)
    row = tree["gravity"][0]
    return {"sph updates/s": sph["updates_per_s"],
            "sph density s": sph["split_s"]["density"], "sph forces s": sph["split_s"]["forces"],
            "sph neighbour search s": sph["split_s"]["neighbour search"],
            "tree build s": row["build_s"],
            "tree bh sweep s": sum(p["time_s"] for p in row["treesph_bh"]),
            "tree sw sweep s": sum(p["time_s"] for p in row["treesph_sw"]),
            "neighbours 1e6 s": tree["neighbors"][0]["treesph_s"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", required=True)
    ap.add_argument("--new", default=".")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="write the medians here")
    args = ap.parse_args()
    old, new = pathlib.Path(args.old).resolve(), pathlib.Path(args.new).resolve()
    samples = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            for label, checkout in (("old", old), ("new", new)) if k % 2 == 0 else (("new", new), ("old", old)):
                samples[label].append(figures(checkout, tmp))
                print(f"repeat {k + 1}, {label}: {samples[label][-1]}", flush=True)
    medians = {label: {key: float(np.median([s[key] for s in rows])) for key in rows[0]}
               for label, rows in samples.items()}
    print(f"\n{'figure':>24} {'old':>10} {'new':>10} {'new/old':>8}   (medians of {args.repeat})")
    for key in medians["old"]:
        a, b = medians["old"][key], medians["new"][key]
        print(f"{key:>24} {a:10.4g} {b:10.4g} {b / a:8.3f}")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps({"old": str(old), "new": str(new), "medians": medians,
                                                       "samples": samples}, indent=1))


if __name__ == "__main__":
    main()
