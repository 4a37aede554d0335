"""The longest input delay a model may have (``MAX_DELAY`` samples) runs every model-based command to
the end, and a longer one is refused in one line. Before the AOB's gains were computed by doubling,
the delay line's products kept sparse and the settled gain held, ASBA took 28 s and ``simulate`` 98 s
at 200 samples (2 s log), and a delay of 5000 samples never answered; both now take about 5 s. The
timeout below only stops a hang: it is no speed bound."""

from __future__ import annotations

import subprocess
import sys

import pytest

from stiffcli.model.params import MAX_DELAY
from tests.cli_helpers import invoke, one_line_error

HANG = 600  # [s]


def _model(delay: int) -> str:
    q = [1e-4, 1e-12] + [1e-12] * delay + [1e-4]
    return f"[model]\ndelay = {delay}\nq_noise = {q}\n"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "stiffcli", *args], capture_output=True, text=True, timeout=HANG, check=False
    )


def test_asba_and_simulate_finish_at_the_longest_delay(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    cfg = tmp_path / "delay.toml"
    cfg.write_text(_model(MAX_DELAY))
    log = tmp_path / "run.csv"
    sim = _run("simulate", str(log), "-c", str(cfg), "--scenario", "step", "--duration", "1")
    assert sim.returncode == 0, sim.stderr
    est = _run("estimate", str(log), "-e", "asba", "-e", "coba", "-o", str(tmp_path / "out"), "--no-plots")
    assert est.returncode == 0, est.stderr
    assert (tmp_path / "out" / "estimates.csv").is_file()


@pytest.mark.parametrize("delay", [MAX_DELAY + 1, 5000])
def test_a_longer_delay_is_refused_in_one_line(tmp_path, delay):
    cfg = tmp_path / "delay.toml"
    cfg.write_text(_model(delay))
    result = invoke(
        "estimate", "sample_logs/matched_ks1000.csv", "-c", str(cfg), "-e", "asba", "-o", str(tmp_path / "o")
    )
    assert "[model] delay" in one_line_error(result) and str(MAX_DELAY) in result.stderr
    assert not (tmp_path / "o").exists()
