"""Every command on the sample logs writes the same bytes and prints the same text as when
outputs.json was recorded (before the package was reorganised; see docs/architecture.md).

outputs.json is made by ``python tests/golden/commands.py tests/golden/outputs.json`` and is
renewed only on purpose, when a change is meant to alter an output. Pictures (and report.html,
which embeds them) depend on matplotlib's rasteriser, so their hashes are compared only under the
matplotlib version they were recorded with.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
RECORDED = json.loads((HERE / "outputs.json").read_text())


def _drawn(name: str) -> bool:
    return name.endswith((".png", "report.html"))


@pytest.fixture(scope="module")
def now(tmp_path_factory: pytest.TempPathFactory) -> dict:
    tmp = tmp_path_factory.mktemp("golden")
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp / "cache"), "MPLBACKEND": "Agg", "TZ": "UTC"}
    subprocess.run([sys.executable, str(HERE / "commands.py"), str(tmp / "now.json")], check=True, env=env)
    return json.loads((tmp / "now.json").read_text())


def test_the_same_commands_were_run(now: dict) -> None:
    assert [c["args"] for c in now["commands"]] == [c["args"] for c in RECORDED["commands"]]


@pytest.mark.parametrize("i", range(len(RECORDED["commands"])), ids=lambda i: " ".join(RECORDED["commands"][i]["args"]))
def test_command_output_is_unchanged(now: dict, i: int) -> None:
    was, got = RECORDED["commands"][i], now["commands"][i]
    assert got["exit"] == was["exit"]
    assert got["stdout"] == was["stdout"]
    assert got["stderr"] == was["stderr"]
    same_raster = now["versions"]["matplotlib"] == RECORDED["versions"]["matplotlib"]
    for name in sorted(set(was["files"]) | set(got["files"])):
        if _drawn(name) and not same_raster:
            assert name in got["files"], f"{name} was not written"
            continue
        assert got["files"].get(name) == was["files"].get(name), f"{name} differs"
