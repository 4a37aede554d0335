"""The same input gives byte-identical output files, run after run.

Two separate processes run every command that writes files (estimate with its picture, compare
with its report, simulate in every format, train-anne), each in its own folder with the same
relative names, and every file they write is compared byte for byte. The processes differ in
what must not matter: the hash seed (set and dict order), the time zone, the wall clock,
compare's --jobs, and whether ASBA's curve bank is computed (first run) or read from its cache
(the second run warms its cache up first, into a folder left out of the comparison). The thread
count is the same in both; train-anne is also checked under two thread counts below.
"""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import time

import pytest

from tests.robustness.fuzzkit import SAMPLES, tree_digest

SIM = ["--scenario", "teleop", "--ks", "1500", "--seed", "4", "--duration", "0.6"]

# every command runs in one process, one after the other, as the console script would run it
DRIVER = """
import sys
from stiffcli.cli import main
for args in {commands!r}:
    try:
        main(args, prog_name="stiffcli")
    except SystemExit as end:
        if end.code:
            sys.exit(f"stiffcli {{' '.join(args)}} exited with {{end.code}}")
"""


WARMUP = "warm-up"


def _commands(jobs: int, warm_up: bool) -> list[list[str]]:
    logs = [str(SAMPLES / n) for n in ("under_ks2000_ksn1000.csv", "sponge_contact_ks500.mcap")]
    estimate = ["estimate", logs[0], "-e", "coba", "-e", "asba", "-e", "rls", "-q", "-o"]
    commands = [estimate + [WARMUP]] if warm_up else []
    commands += [
        estimate + ["estimate"],
        ["compare", *logs, "-e", "coba", "-e", "asba", "--baseline", "rls", "-o", "compare", "--jobs", str(jobs), "-q"],
        ["simulate", "sim/run.csv", *SIM, "--ksn", "1000"],
        ["simulate", "sim/run.mcap", "--format", "mcap", *SIM, "--ksn", "1000"],
        ["simulate", "sim/bag/run.bag", "--format", "bag", *SIM, "--ksn", "1000"],
        ["simulate", "sim/run_ros2", "--format", "rosbag2", *SIM, "--ksn", "1000"],
        ["simulate", "sim/run_ros2_mcap", "--format", "rosbag2", "--storage", "mcap", *SIM, "--ksn", "1000"],
    ]
    for ksn in (600, 1200, 2400):
        commands.append(["simulate", f"runs/k{ksn}.csv", *SIM, "--ksn", str(ksn)])
    commands.append(["train-anne", "runs", "-o", "anne.pt", "--seed", "5", "--max-epochs", "4", "--hidden", "4", "-q"])
    return commands


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproducible")
    procs, outs = [], []
    for i, (hash_seed, tz, jobs) in enumerate([("1", "UTC", 1), ("2", "Asia/Kolkata", 2)]):
        cwd = root / f"run{i}"
        cwd.mkdir()
        env = {
            **os.environ,
            "PYTHONHASHSEED": hash_seed,
            "OMP_NUM_THREADS": "2",  # the same in both: see test_train_anne_does_not_depend_on_the_thread_count
            "TZ": tz,
            "XDG_CACHE_HOME": str(root / f"cache{i}"),
            "MPLBACKEND": "Agg",
        }
        env.pop("SOURCE_DATE_EPOCH", None)
        code = DRIVER.format(commands=_commands(jobs, warm_up=i == 1))
        # side by side; the warm-up puts the second run's outputs seconds after the first's
        procs.append(
            subprocess.Popen([sys.executable, "-c", code], cwd=cwd, env=env, stderr=subprocess.PIPE, text=True)
        )
        outs.append(cwd)
    for proc in procs:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err[-3000:]
    return outs


def test_every_output_file_is_byte_identical(two_runs):
    a, b = (tree_digest(p) for p in two_runs)
    b = {k: v for k, v in b.items() if not k.startswith(WARMUP)}
    assert a.keys() == b.keys()
    differ = sorted(name for name in a if a[name] != b[name])
    assert not differ, f"differ between runs: {differ}"


@pytest.mark.parametrize(
    "name",
    [
        "estimate/estimates.csv",
        "estimate/summary.json",
        "estimate/stiffness.png",
        "compare/metrics.csv",
        "compare/summary.json",
        "compare/report.html",
        "compare/report.md",
        "sim/run.csv",
        "sim/run.toml",
        "sim/run.mcap",
        "sim/bag/run.bag",
        "sim/run_ros2/metadata.yaml",
        "sim/run_ros2_mcap/metadata.yaml",
        "anne.pt",
    ],
)
def test_the_comparison_covers(two_runs, name):
    """The byte comparison is only as good as the files it sees: each command wrote its outputs."""
    assert (two_runs[0] / name).is_file()


def _png_text_chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    chunks, i = [], 8
    while i < len(data):
        (n,) = struct.unpack(">I", data[i : i + 4])
        chunks.append((data[i + 4 : i + 8], data[i + 8 : i + 8 + n]))
        i += 12 + n
    return chunks


def test_pictures_carry_no_time_stamp(two_runs):
    """A date at day resolution would pass the byte comparison today and fail tomorrow."""
    pngs = sorted(two_runs[0].rglob("*.png"))
    assert len(pngs) >= 4
    year = time.strftime("%Y").encode()
    for png in pngs:
        for kind, body in _png_text_chunks(png.read_bytes()):
            assert kind != b"tIME", png.name
            if kind in (b"tEXt", b"iTXt", b"zTXt"):
                assert b"Creation" not in body and year not in body, (png.name, body[:80])


def test_reports_carry_no_date(two_runs):
    today = [time.strftime(f) for f in ("%Y-%m-%d", "%d %b %Y", "%b %d, %Y")]
    for name in ("compare/report.md", "compare/summary.json", "estimate/summary.json"):
        text = (two_runs[0] / name).read_text()
        assert not any(d in text for d in today), name


def test_train_anne_does_not_depend_on_the_thread_count(tmp_path):
    commands = [c for c in _commands(1, warm_up=False) if c[0] == "simulate" and c[1].startswith("runs/")]
    commands.append(_commands(1, warm_up=False)[-1])
    digests = []
    for threads in ("1", "2"):
        cwd = tmp_path / f"threads{threads}"
        cwd.mkdir()
        env = {**os.environ, "OMP_NUM_THREADS": threads, "MPLBACKEND": "Agg"}
        proc = subprocess.run(
            [sys.executable, "-c", DRIVER.format(commands=commands)], cwd=cwd, env=env, capture_output=True, text=True
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
        digests.append(tree_digest(cwd)["anne.pt"])
    assert digests[0] == digests[1]
