"""The eq. 7.3 gate ([coba] g_min = 2 mm) on stiff contacts, measured (docs/theory.md#the-gate-on-stiff-contacts)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stiffcli.config import load_toml
from stiffcli.estimators.coba import Coba, CobaParams
from stiffcli.io import read_log
from stiffcli.model.params import ModelParams
from tests.cli_helpers import invoke, ok


def _run(tmp_path: Path, *args: object):
    """Simulate a run with the CLI; the log and the [model] of its sidecar."""
    path = tmp_path / "run.csv"
    ok(invoke("simulate", path, *args))
    table = load_toml(path.with_suffix(".toml"))["model"]
    model = ModelParams(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in table.items()})
    return read_log(path), model


def _gate(log, model, g_min: float):
    """How many contact samples pass the gate, whether any passes after the first reference step, and
    the median estimate over the last 0.5 s."""
    trace = Coba(CobaParams(g_min=g_min), model).run(log.signals)
    quality, t = trace.extra["quality"], log.t
    passing = (quality >= g_min) & (log.signals["stiffness"] > 0)
    step = int(np.flatnonzero(log.signals["reference"] != 0)[0])
    return int(passing.sum()), bool(passing[step:].any()), float(np.median(trace.estimate[t >= t[-1] - 0.5]))


@pytest.mark.parametrize(("K_s", "g_ok"), [(4000, 0.0005), (6000, 0.00025)])
def test_thesis_gate_blocks_a_step_on_a_stiff_object(tmp_path, K_s, g_ok):
    """In contact from the start, -5 N at 1 s, K_sn = K_s / 2, noise 0.04 N: the object deforms by
    5 N / K_s (1.25 mm at 4000 N/m, 0.83 mm at 6000), |G_k| peaks below that, so with the thesis's
    2 mm no sample passes and COBA holds K_sn (50 % off) to the end; a gate of 0.3 times the
    deformation accepts half the samples and ends within 1 %."""
    log, model = _run(tmp_path, "--scenario", "step", "--ks", K_s, "--ksn", K_s // 2, "--noise-std", 0.04, "--seed", 1)
    n, after_step, median = _gate(log, model, 0.002)
    assert n == 0 and not after_step
    assert median == K_s / 2
    n, after_step, median = _gate(log, model, g_ok)
    assert n > 0.25 * log.t.shape[0] and after_step
    assert abs(median / K_s - 1.0) < 0.01


@pytest.mark.parametrize("K_s", [1500, 4000])
def test_gate_is_not_what_keeps_coba_off_after_free_space(tmp_path, K_s):
    """The sponge command with stiffer objects: the 4 mm approach in free space makes |G_k| large, so
    the 2 mm gate passes most contact samples (86 % at 1500 N/m, 89 % at 4000); COBA's error there
    (-55 %, -52 %) is its memory of free space, and no smaller gate brings it within 40 %."""
    sponge = ("--scenario", "contact", "--ksn", 800, "--steps", "0.1:-5", "--duration", 2, "--noise-std", 0.04)
    log, model = _run(tmp_path, *sponge, "--ks", K_s, "--bias", 0.05, "--bias-after-contact", 0.12, "--seed", 4)
    in_contact = int((log.signals["stiffness"] > 0).sum())
    n, _, median = _gate(log, model, 0.002)
    assert n > 0.85 * in_contact
    assert median < 0.6 * K_s
    for g_min in (0.0005, 0.0):
        assert _gate(log, model, g_min)[2] < 0.6 * K_s
