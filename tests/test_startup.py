"""What ``stiffcli estimate`` loads: at fleet scale the start-up of one log is paid per log, so a
command imports only the libraries its run needs (docs/performance.md, "CSV logs")."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from stiffcli.cli import COMMANDS, main
from tests.cli_helpers import invoke

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"

# loaded by other commands and formats, never by estimate -e coba --no-plots on a CSV log
HEAVY = ("pandas", "pyarrow", "matplotlib", "scipy", "numba", "torch", "mcap", "rosbags")
try:  # polars reads and writes plain-number CSV only where the compiled reader was not built
    import stiffcli.io._csvio  # noqa: F401

    HEAVY += ("polars",)
except ImportError:
    pass

_PROGRAM = """
import sys
from stiffcli.cli import main
try:
    main(sys.argv[1:], prog_name="stiffcli")
except SystemExit as end:
    if end.code:
        raise
print(" ".join(sorted(sys.modules)))
"""

# what only message logs and URLs need, never loaded to read a CSV log
MESSAGE_LOG_PARTS = (
    "stiffcli.io.mcap",
    "stiffcli.io.rosbag1",
    "stiffcli.io.rosbag2",
    "stiffcli.io.messages",
    "stiffcli.io.remote",
    "fsspec",
)
# stiffcli's own modules of other formats and commands, never loaded by estimate on a CSV log
OTHER_PARTS = (
    *MESSAGE_LOG_PARTS,
    "stiffcli.io.writers",
    "stiffcli.cli.compare",
    "stiffcli.cli.simulate",
    "stiffcli.cli.train",
    "stiffcli.cli.report",
    "stiffcli.cli.inspect",
    "stiffcli.app.compare",
    "stiffcli.app.simulate",
    "stiffcli.app.train",
    "stiffcli.app.inspect",
    "stiffcli.app.cluster",
    "stiffcli.app.normal",  # --axis normal
    "stiffcli.anne",
    "stiffcli.sim",
    "stiffcli.report.store",
    "stiffcli.report.plot",
)


def _within(loaded: set[str], parts: tuple[str, ...]) -> list[str]:
    """The modules of ``loaded`` that are one of ``parts`` or inside one."""
    return sorted(m for m in loaded if any(m == part or m.startswith(part + ".") for part in parts))


def _modules(*args: str, cwd: Path) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", _PROGRAM, *args], cwd=cwd, capture_output=True, text=True, check=True, timeout=300
    )
    return set(out.stdout.split())


def _imported(*args: str, cwd: Path) -> set[str]:
    return {name.split(".")[0] for name in _modules(*args, cwd=cwd)}


@pytest.mark.parametrize("log", ["matched_ks1000.csv", "sponge_contact_ks500.csv"])
def test_estimate_on_a_csv_log_without_plots_imports_no_heavy_library(tmp_path, log):
    loaded = _imported("estimate", "-e", "coba", str(SAMPLES / log), "-q", "--no-plots", "-o", "out", cwd=tmp_path)
    assert {"numpy", "click"} <= loaded  # the check sees the libraries that are loaded
    assert (tmp_path / "out" / "estimates.csv").is_file()
    assert sorted(loaded & set(HEAVY)) == []


def test_estimate_on_a_csv_log_loads_no_module_of_another_format_or_command(tmp_path):
    log = str(SAMPLES / "matched_ks1000.csv")
    loaded = _modules("estimate", "-e", "coba", log, "--no-plots", "-o", "out", cwd=tmp_path)
    assert {"stiffcli.cli.estimate", "stiffcli.io.csv", "stiffcli.estimators.coba"} <= loaded
    assert (tmp_path / "out" / "estimates.csv").is_file()
    assert _within(loaded, OTHER_PARTS) == []


def test_inspect_of_a_csv_log_loads_no_module_of_a_message_log(tmp_path):
    loaded = _modules("inspect", str(SAMPLES / "matched_ks1000.csv"), cwd=tmp_path)
    assert {"stiffcli.cli.inspect", "stiffcli.app.inspect", "stiffcli.io.csv"} <= loaded
    assert _within(loaded, MESSAGE_LOG_PARTS) == []


_LISTING = """
import sys
from stiffcli.cli import main
print(" ".join(main.commands), "|", " ".join(sorted(m for m in sys.modules if m.startswith("stiffcli.cli."))))
"""


def test_the_commands_are_listed_without_importing_their_modules():
    out = subprocess.run([sys.executable, "-c", _LISTING], capture_output=True, text=True, check=True, timeout=120)
    names, _, modules = out.stdout.partition("|")
    assert names.split() == list(COMMANDS)
    assert modules.split() == []


@pytest.mark.parametrize("name", list(COMMANDS))
def test_each_command_is_loaded_under_its_own_name(name):
    assert main.commands[name].name == name
    assert main.commands[name] is main.commands[name]  # imported once


def test_an_unknown_command_is_a_usage_error_with_the_closest_names():
    result = invoke("estimat", "run.csv")
    assert result.exit_code == 2
    assert "No such command 'estimat'" in result.stderr and "'estimate'" in result.stderr, result.stderr
    assert "Traceback" not in result.output


_COMPARE_AFTER_POLARS = """
import sys
from pathlib import Path
import numpy as np
from stiffcli.app.compare import compare_logs
from stiffcli.io import csv_text

csv_text(np.arange(3.0), {"force": np.ones(3)})  # polars' thread pool is running in this process
logs = [Path(sys.argv[1]), Path(sys.argv[2])]
result = compare_logs(logs, estimators=["coba"], baseline=None, jobs=2)
print(len(result.logs))
"""


def test_compare_jobs_after_polars_was_used_does_not_hang():
    """compare --jobs starts fresh worker processes: a fork of a process whose polars thread pool
    has started would hang at its first CSV log."""
    logs = [str(SAMPLES / "matched_ks1000.csv"), str(SAMPLES / "over_ks500_ksn2000.csv")]
    run = subprocess.run(
        [sys.executable, "-c", _COMPARE_AFTER_POLARS, *logs], capture_output=True, text=True, timeout=240
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["2"]
    assert "fork" not in run.stderr  # polars warns when a process that used it forks
