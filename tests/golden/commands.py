"""Every command on the shipped sample logs, run in one process, for the golden-output test.

``run_commands(root)`` copies sample_logs/ into ``root``, runs each command there with relative
paths (so no output names the machine's folders), and returns per command its exit status, its
standard output and error, and the sha256 of every file it wrote.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_logs"

S = "sample_logs"
CSV_LOGS = (
    "matched_ks1000",
    "under_ks2000_ksn1000",
    "over_ks500_ksn2000",
    "sponge_contact_ks500",
    "hetero_ks3000_to_300",
    "contact_ks6000_ksn3000",
)
ALL = ("-e", "coba", "-e", "coba-window", "-e", "asba", "-e", "rls", "-e", "rls-joint")
SIM = ("--ks", "1500", "--ksn", "1000", "--seed", "4", "--duration", "0.6", "--noise-std", "0.04")

COMMANDS: tuple[tuple[str, ...], ...] = (
    *(("estimate", f"{S}/{n}.csv", "-o", f"est/{n}") for n in CSV_LOGS),
    ("estimate", f"{S}/sponge_contact_ks500.csv", *ALL, "-o", "est/sponge_all"),
    ("estimate", f"{S}/hetero_ks3000_to_300.csv", *ALL, "--no-plots", "-o", "est/hetero_all"),
    ("estimate", f"{S}/sponge_contact_ks500.mcap", "-e", "coba", "-e", "asba", "-v", "-o", "est/mcap"),
    ("estimate", f"{S}/sponge_contact_ks500.mcap", "--axis", "x,z", "-e", "coba-window", "-o", "est/mcap_xz"),
    ("estimate", f"{S}/sponge_contact_ks500.mcap", "--axis", "x,z", "-e", "rls", "-e", "rls-joint", "-o", "est/xz"),
    ("estimate", f"{S}/sponge_contact_ks500.bag", "-e", "rls", "-o", "est/bag"),
    ("estimate", f"{S}/sponge_contact_ks500_ros2", "-e", "coba-window", "-e", "rls-joint", "-o", "est/ros2"),
    ("estimate", f"{S}/matched_ks1000.csv", f"{S}/over_ks500_ksn2000.csv", "-q", "-o", "est/two"),
    ("estimate", f"{S}/under_ks2000_ksn1000.csv", "--resample", "--signal", "force=force", "-o", "est/resampled"),
    ("inspect", f"{S}/sponge_contact_ks500.csv"),
    ("inspect", f"{S}/sponge_contact_ks500.mcap"),
    ("inspect", f"{S}/sponge_contact_ks500.bag", "--json"),
    ("inspect", f"{S}/sponge_contact_ks500_ros2"),
    ("inspect", f"{S}/sponge_contact_ks500.mcap", "--axis", "x", "--json"),
    ("compare", S, "-e", "coba", "-e", "coba-window", "-e", "asba", "--baseline", "rls", "-o", "cmp"),
    (
        "compare",
        f"{S}/sponge_contact_ks500.mcap",
        f"{S}/hetero_ks3000_to_300.csv",
        "-e",
        "rls-joint",
        "--no-plots",
        "--jobs",
        "2",
        "-o",
        "cmp_jobs",
    ),
    ("compare", f"{S}/sponge_contact_ks500.mcap", "--axis", "x,z", "-e", "coba", "-o", "cmp_axes"),
    ("simulate", "sim/step.csv", "--scenario", "step", *SIM),
    ("simulate", "sim/sine.csv", "--scenario", "sine", *SIM),
    ("simulate", "sim/teleop.csv", "--scenario", "teleop", *SIM),
    ("simulate", "sim/contact.csv", "--scenario", "contact", "--surface-gap", "0.002", *SIM),
    ("simulate", "sim/hetero.csv", "--scenario", "hetero", "--noise-std", "0.04", "--seed", "3"),
    ("simulate", "sim/run.mcap", "--format", "mcap", *SIM),
    ("simulate", "sim/bag/run.bag", "--format", "bag", "--axis", "x", *SIM),
    ("simulate", "sim/run_ros2", "--format", "rosbag2", *SIM),
    ("simulate", "sim/run_ros2_mcap", "--format", "rosbag2", "--storage", "mcap", *SIM),
    ("simulate", "sim/adapt_coba.csv", "--scenario", "hetero", "--ksn", "500", "--adapt", "coba", "--seed", "2"),
    ("simulate", "sim/adapt_asba.csv", "--scenario", "step", "--ks", "2000", "--ksn", "1000", "--adapt", "asba"),
    ("simulate", "suite", "--suite", "anne-train", "--seed", "1"),
    ("train-anne", "suite/train", "-o", "anne.pt", "--hidden", "3", "--max-epochs", "3", "--seed", "2"),
    ("estimate", f"{S}/matched_ks1000.csv", "-e", "anne", "--model", "anne.pt", "-o", "est/anne"),
    ("compare", "suite/test", "-e", "anne", "-e", "coba", "--model", "anne.pt", "--no-plots", "-o", "cmp_anne"),
    ("simulate", "sim/adapt_anne.csv", "--scenario", "step", "--adapt", "anne", "--model", "anne.pt"),
    ("estimate", "missing.csv"),
    ("estimate", f"{S}/matched_ks1000.csv", "-o", "est/matched_ks1000"),
    ("estimate", f"{S}/sponge_contact_ks500.csv", "-e", "anne"),
    ("estimate", f"{S}/sponge_contact_ks500.bag", "--signal", "force=/nope.data"),
    ("compare", "nothing_here/"),
    ("inspect", "sim/step.toml"),
)


def file_digest(path: Path) -> str:
    """sha256 of a file's bytes; of a results-store part, of its rows without the columns that name
    the run (its id and time differ from run to run by design)."""
    if path.suffix != ".parquet":
        return hashlib.sha256(path.read_bytes()).hexdigest()
    import json

    import pyarrow.parquet as pq

    rows = pq.read_table(path).drop_columns(["run_id", "run_time"]).to_pylist()
    return hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest()


def _digest(root: Path, skip: set[Path]) -> dict[str, str]:
    return {
        p.relative_to(root).as_posix(): file_digest(p)
        for p in sorted(root.rglob("*"))
        if p.is_file() and not any(p.is_relative_to(s) for s in skip)
    }


def run_commands(root: Path) -> list[dict[str, Any]]:
    """Run COMMANDS in ``root`` (in order: later ones read what earlier ones wrote)."""
    import os
    import warnings

    from click.testing import CliRunner

    from stiffcli.cli import main

    warnings.simplefilter("ignore")  # a library's warning names its own file and line, not ours

    shutil.copytree(SAMPLES, root / S)
    skip = {root / S}
    before: dict[str, str] = {}
    results = []
    old = Path.cwd()
    os.chdir(root)
    try:
        for args in COMMANDS:
            res = CliRunner().invoke(main, list(args))
            after = _digest(root, skip)
            written = {k: v for k, v in after.items() if before.get(k) != v}
            before = after
            results.append(
                {
                    "args": list(args),
                    "exit": res.exit_code,
                    "stdout": res.stdout,
                    "stderr": res.stderr,
                    "files": written,
                }
            )
    finally:
        os.chdir(old)
    return results


def _versions() -> dict[str, str]:
    from importlib import metadata

    return {pkg: metadata.version(pkg) for pkg in ("matplotlib", "numpy", "pyarrow", "pandas")}


if __name__ == "__main__":  # python tests/golden/commands.py OUT.json: run every command, write what it did
    import json
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out = {"versions": _versions(), "commands": run_commands(Path(tmp))}
    Path(sys.argv[1]).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
