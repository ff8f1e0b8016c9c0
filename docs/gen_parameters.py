"""Write the parameter reference (docs/parameters/*.md) from the schema: python docs/gen_parameters.py"""
import pathlib

from treesph.reference import pages

if __name__ == "__main__":
    out = pathlib.Path(__file__).resolve().parent / "parameters"
    out.mkdir(exist_ok=True)
    for name, text in pages().items():
        (out / name).write_text(text)
        print(f"wrote {out / name}")
