"""Truncated and bit-flipped MCAP files and ROS bags never crash ``stiffcli estimate``: it succeeds
with finite outputs or prints one ``Error: ...`` line with exit status 1 and leaves nothing behind."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import event, given, settings
from hypothesis import strategies as st

from tests.cli_helpers import invoke
from tests.robustness.fuzzkit import ROBUST_FILES, SAMPLES

FEW = settings(ROBUST_FILES, max_examples=15)  # each example reads a whole recording


@st.composite
def damage(draw, data: bytes) -> bytes:
    out = bytearray(data)
    if draw(st.booleans()):
        out = out[: draw(st.integers(0, len(out) - 1))]
    else:
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, len(out) - 1))
            out[i] ^= 1 << draw(st.integers(0, 7))
    return bytes(out)


def _estimate_and_check(log: Path, outdir: Path) -> None:
    result = invoke("estimate", str(log), "-e", "coba", "-o", str(outdir), "--no-plots")
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert "Traceback" not in result.output
    if result.exit_code == 0:
        event("exit status 0")
        assert np.isfinite(pd.read_csv(outdir / "estimates.csv")["coba"].to_numpy()).all()
        return
    assert result.exit_code == 1
    lines = result.stderr.strip().split("\n")
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    assert not outdir.exists()
    event("exit status 1")


MCAP = SAMPLES / "sponge_contact_ks500.mcap"
BAG = SAMPLES / "sponge_contact_ks500.bag"
ROS2 = SAMPLES / "sponge_contact_ks500_ros2"


@FEW
@given(data=st.sampled_from([MCAP, BAG]).flatmap(lambda p: st.tuples(st.just(p), damage(p.read_bytes()))))
def test_damaged_mcap_and_ros1_bags(data):
    src, content = data
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / src.name
        log.write_bytes(content)
        if src.with_suffix(".toml").is_file():  # the bag's sidecar, as shipped
            shutil.copy(src.with_suffix(".toml"), Path(tmp))
        _estimate_and_check(log, Path(tmp) / "out")


@FEW
@given(
    member=st.sampled_from(["metadata.yaml", "sponge_contact_ks500_ros2.db3"]).flatmap(
        lambda name: st.tuples(st.just(name), damage((ROS2 / name).read_bytes()))
    )
)
def test_damaged_ros2_bags(member):
    name, content = member
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / ROS2.name
        shutil.copytree(ROS2, bag)
        (bag / name).write_bytes(content)
        shutil.copy(ROS2.with_name(ROS2.name + ".toml"), Path(tmp))
        _estimate_and_check(bag, Path(tmp) / "out")
