"""Two real ``stiffcli estimate`` processes started together into one new ``-o`` folder: never both
succeed without ``--force`` (the loser says so in one line), and the folder always holds exactly
one run's complete output, the same bytes as that run gives alone; with ``--force`` too."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TRIALS = 2  # each trial is a race of two real processes; the barrier-timed races are in tests/io


def _start(*args: object, cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    return subprocess.Popen(
        [sys.executable, "-m", "stiffcli", *map(str, args)],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _finish(procs: list[subprocess.Popen]) -> list[tuple[int, str]]:
    out = []
    for proc in procs:
        _, err = proc.communicate(timeout=300)
        out.append((proc.returncode, err))
    return out


def _tree(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))}


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, dict[str, str]]]:
    """Two short logs that give different outputs, and each one's output made alone."""
    folder = tmp_path_factory.mktemp("race")
    procs = [
        _start("simulate", f"{name}.csv", "--duration", 2, "--ks", ks, "--ksn", 1000, cwd=folder)
        for name, ks in (("a", 2000), ("b", 3000))
    ]
    assert [code for code, _ in _finish(procs)] == [0, 0]
    alone = _finish([_start("estimate", f"{name}.csv", "-o", f"alone-{name}", cwd=folder) for name in "ab"])
    assert [code for code, _ in alone] == [0, 0], alone
    return folder, {name: _tree(folder / f"alone-{name}") for name in "ab"}


@pytest.mark.parametrize("force", [False, True], ids=["plain", "force"])
def test_two_estimates_into_one_new_folder(runs, force):
    folder, alone = runs
    for trial in range(TRIALS):
        out = folder / f"out-{force}-{trial}"
        flags = ["--force"] if force else []
        results = _finish([_start("estimate", f"{name}.csv", "-o", out, *flags, cwd=folder) for name in "ab"])
        codes = [code for code, _ in results]
        if force:
            assert codes == [0, 0], results
        else:
            assert sorted(codes) == [0, 1], results  # never both
            (line,) = results[codes.index(1)][1].splitlines()
            assert line.startswith(f"Error: output folder {out} ") and (
                "was written by another run meanwhile" in line or "is not empty" in line
            ), line
        assert _tree(out) in (alone["a"], alone["b"])  # one run's whole output, never a mix
        if not force:
            assert _tree(out) == alone["ab"[codes.index(0)]]  # the winner's
        assert not [p.name for p in folder.iterdir() if p.name.startswith(".")]
