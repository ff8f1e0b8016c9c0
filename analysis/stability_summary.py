"""The stability bench's summary tables from the JSON the cases wrote.

    treesph stability --out analysis/out          # every case, full versions (or one: treesph stability NAME)
    python analysis/stability_summary.py [--out analysis/out] [--condensed] [--docs]

Prints the case x method table (measure, value, threshold, verdict, wall time) and the
Toro-test error table (L1 / L2 / Linf of rho, v, P per scheme); --docs writes the condensed
table, the full one and the Toro table to docs/validation/stability.md.
"""
import argparse
import json
import pathlib

from treesph import stability
from treesph.stability import riemann

ROOT = pathlib.Path(__file__).resolve().parents[1]


def condensed(results):
    """The condensed table: one row per case and method (negative stress: per series, the
    largest mismatch over its waves; Riemann: per scheme, the largest L1 over tests 1-5)."""
    lines = ["| case | method | measure | value | verdict | wall [s] |", "|---|---|---|---|---|---|"]
    for name, result in results.items():
        groups = {}
        for row in result["rows"]:
            key = (row.get("series") or (row.get("scheme") and f"{row['scheme']}, tests 1-5")
                   or (name == "pairing" and f"{row['kernel']}, N_ngb 60-400") or row["method"])
            groups.setdefault(key, []).append(row)
        for key, rows in groups.items():
            finite = [r for r in rows if r["value"] == r["value"]] or rows      # NaN: a stopped run
            worst = max(finite, key=lambda r: abs(r["value"]))
            verdicts = sorted({r["verdict"] for r in rows})
            verdict = "; ".join(verdicts) if len(verdicts) <= 2 else f"{len(verdicts)} verdicts"
            if name == "negative_stress":
                kinds = sorted({r["verdict"].split(",")[0] for r in rows})
                verdict = ("/".join(kinds) + (", all match" if all(r["verdict"].endswith("matches") for r in rows)
                                              else ", MISMATCH"))
            if name == "pairing":
                paired = [r["neighbours"] for r in rows if r["verdict"] == "pairs"]
                verdict = (f"pairs at N_ngb = {', '.join(map(str, paired))}" if paired else "stable at every N_ngb")
            if name == "riemann":
                stopped = sum(r["verdict"].startswith("stopped") for r in rows)
                verdict = ("pass" if all(r["verdict"] == "pass" for r in rows) else
                           f"{sum(r['verdict'] == 'pass' for r in rows)} pass, {sum(r['verdict'] == 'fail' for r in rows)}"
                           f" fail" + (f", {stopped} stopped (kernel outgrew the tube)" if stopped else ""))
            measure = ("max " if len(rows) > 1 else "") + worst["measure"]
            lines.append(f"| {name} | {key} | {measure} | {worst['value']:.3g} | {verdict} | "
                         f"{sum(r['wall'] for r in rows):.1f} |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "analysis" / "out"))
    ap.add_argument("--condensed", action="store_true", help="one row per case and method")
    ap.add_argument("--docs", action="store_true", help="write the tables to docs/validation/stability.md")
    args = ap.parse_args()
    results = {}
    for name in stability.CASES:
        path = pathlib.Path(args.out) / f"stability_{name}.json"
        if path.exists():
            results[name] = json.loads(path.read_text())
        else:
            print(f"(no {path.name}: run treesph stability {name})")
    print(condensed(results) if args.condensed else stability.summary_table(results))
    for name, result in results.items():
        print(f"{name}: {'PASS' if result['verdict'] else 'FAIL'}")
    if "riemann" in results:
        print()
        print(riemann.error_table(results["riemann"]))
    if args.docs:
        from report import write_page

        walls = sum(r["wall"] for result in results.values() for r in result["rows"])
        sections = {"Summary": ("One row per case and method: the largest value of its measure over the runs of "
                                f"that row (full versions, one core, {walls / 60:.0f} minutes of runs).\n\n"
                                + condensed(results)),
                    "Every run": stability.summary_table(results)}
        if "riemann" in results:
            sections["Toro's tests: L1, L2, L∞ per scheme"] = riemann.error_table(results["riemann"])
        write_page("stability", "Stability bench", (
            "SPH's failure modes and treesph's remedies, measured by `treesph stability` (cases and method: "
            "[stability bench](../stability.md)); the tables are formatted from the cases' JSON by "
            "`analysis/stability_summary.py`."), sections)


if __name__ == "__main__":
    main()
