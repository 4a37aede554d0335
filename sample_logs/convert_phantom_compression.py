"""Convert compression tests of the Tissue Phantom Material Database into stiffcli CSV logs.

    python sample_logs/convert_phantom_compression.py SRC.csv [SRC.csv ...] -o OUT_DIR

Each source file is one uniaxial compression test of a silicone (Ecoflex) cylinder on an Instron
5900: seven lines of test metadata, then ``Time (s),Compression (mm),Load (N)`` and four stress and
strain columns derived from them, at 10 Hz. The log written for it keeps the measured columns only:

- ``t`` [s]: the time column as recorded;
- ``force`` [N]: the load cell's reading, positive in compression;
- ``position`` [m]: the crosshead's compression, converted from mm (exactly, digit for digit),
  positive into the specimen.

The test metadata, the source and its licence are kept as ``#`` comment lines before the header
(stiffcli skips them). The numbers are copied as decimal text, so a conversion is reproducible byte
for byte. Source: https://github.com/abubakardawood/tissue-phantom-material-database, data under
CC BY 4.0 (Dawood et al., 2026); see sample_logs/README.md.
"""

from __future__ import annotations

import argparse
import sys
from decimal import Decimal
from pathlib import Path

SOURCE = "https://github.com/abubakardawood/tissue-phantom-material-database"
CITATION = (
    "Dawood, Zhang, Suulker, Osman, Abdulali, Angelmahr, Althoefer (2026), Hyperelastic Characterisation "
    "of Silicone Tissue Phantoms: A Parametric Database with Model Selection and Inverse Design Framework"
)
LICENCE = "CC BY 4.0 (https://creativecommons.org/licenses/by/4.0/)"
HEADER = "Time (s),Compression (mm),Load (N)"


def _mm_to_m(text: str) -> str:
    """A decimal length in mm as text in m, exactly: '19.996530' -> '0.019996530'."""
    value = Decimal(text).scaleb(-3)
    return format(value, "f")


def convert(source: Path) -> str:
    """The stiffcli CSV text of one source file. Raises ValueError naming what is not as expected."""
    lines = source.read_text(encoding="utf-8").splitlines()
    at = next((i for i, line in enumerate(lines) if line.startswith(HEADER)), None)
    if at is None:
        raise ValueError(f"{source}: no header line starting with {HEADER!r}")
    meta = [line.rstrip(";").strip() for line in lines[:at] if line.strip()]
    out = [f"# {line}" for line in meta]
    out += [
        f"# source: {SOURCE}, data/{source.parent.name}/{source.name}",
        f"# data licence: {LICENCE}; {CITATION}",
        "# changed: derived stress and strain columns dropped, compression converted from mm to m, columns renamed",
        "t,force,position",
    ]
    for n, line in enumerate(lines[at + 1 :], start=at + 2):
        if not line.strip():
            continue
        fields = line.split(",")
        if len(fields) < 3:
            raise ValueError(f"{source}: line {n} has {len(fields)} field(s), expected at least 3")
        t, compression, load = (f.strip() for f in fields[:3])
        out.append(f"{t},{load},{_mm_to_m(compression)}")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sources", nargs="+", type=Path, help="compression test CSV files of the database")
    parser.add_argument("-o", "--output", type=Path, required=True, help="folder for the converted logs")
    parser.add_argument("--force", action="store_true", help="overwrite converted logs that exist")
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    for source in args.sources:
        target = args.output / (source.stem.lower() + ".csv")
        if target.exists() and not args.force:
            print(f"Error: {target} exists; pass --force to overwrite it", file=sys.stderr)
            return 1
        try:
            text = convert(source)
        except (OSError, ValueError, ArithmeticError) as exc:
            print(f"Error: {exc}", file=sys.stderr)
            return 1
        target.write_text(text, encoding="utf-8")
        print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
