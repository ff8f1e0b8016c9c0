"""The cold stream through pericentre (runs/stream_2d.toml; the stability bench's `stream` case,
treesph/stability/stream.py): the entropy each viscosity scheme adds to a flow whose exact
entropy is constant, and how far it fans the orbits out, at two resolutions.

    python analysis/stream.py [--n-across 12 24] [--docs]

Per method and resolution, at the pericentre passage of the stream's centre and at the end (back
out at r = 10 q0): the mass-weighted mean and the largest relative entropy gain against each
particle's own at the start (exact: 0), the rms spread of the specific orbital energy (in G M /
q0; 0 for ballistic orbits, 3e-4 from pressure alone in the no-viscosity row) and of the
pericentre distances (the stream's width in orbit space; 0.0288 q0 at the start, widened by the
free edges' expansion in every run, the inviscid one included); wall time on one core.  --docs writes docs/validation/stream.md.
"""
import argparse
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from treesph.stability import stream  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n-across", type=int, nargs="+", default=[12, 24])
    ap.add_argument("--docs", action="store_true")
    args = ap.parse_args()
    rows, first = [], None
    for n in args.n_across:
        for method in stream.METHODS:
            r = stream.stream_run(method, n)
            rows.append({"method": method, "n_across": n, "particles": r["n"], "wall": r["wall"],
                         "outcome": r["outcome"], "end_time": r["end_time"],
                         **{f"{k}_passage": v for k, v in r["passage"].items()}, **r["end"]})
            print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in rows[-1].items()}, flush=True)
            if first is None or n == args.n_across[0]:
                first = first or {"histories": {}, "passage_time": r["passage_time"], "n_across": n}
                first["histories"][method] = r["history"]
    if not args.docs:
        return
    from report import PAGES, table, write_page

    stream.chart(first, PAGES)
    formats = {k: ".3g" for k in rows[0] if k not in ("method", "n_across", "particles", "outcome")}
    formats["wall"] = ".1f"
    body = f"""`runs/stream_2d.toml`: a Mach-100 gas stream (γ = 5/3, Wendland C4) on confocal parabolas about
a point mass (G M = 1, pericentres 0.95–1.05 q0, no self-gravity, the Kepler split), falling in from
r = 10 q0 and back out to r = 10 q0 (pericentre passage of its centre at t = {first['passage_time']:.2f}),
n_across parabolas across.  The exact flow is adiabatic (coaxial confocal parabolas never cross):
any entropy gain is numerical.  After Nixon, Coughlin et al. (2026), who find that viscosity
switches and Riemann solvers heat such a stream and fan its debris out.  Columns: the mean and
largest relative entropy gain, the rms spread of orbital energy (G M / q0) and of pericentres (q0;
0.0288 at the start) at the centre's pericentre passage ("peri") and at the end; wall time, one
core, one run after another.  "end" is the last measurement of a run that stopped early (its
outcome says when and why).  The stability bench runs the same case (`treesph stability stream`).

{table(rows, [("method", "method"), ("n_across", "n_across"), ("particles", "N"),
              ("entropy_gain_passage", "ΔA/A peri"), ("entropy_gain", "ΔA/A end"),
              ("entropy_gain_max", "max ΔA/A end"), ("energy_spread_passage", "σ(ε) peri"),
              ("energy_spread", "σ(ε) end"), ("q_spread", "σ(q) end"), ("wall", "wall [s]"),
              ("outcome", "outcome")], formats)}
![entropy gain and orbit spread against time](stability_stream.png)
"""
    write_page("stream", "Cold stream through pericentre: numerical heating", body)


if __name__ == "__main__":
    main()
