"""The step-by-step replay (``replay``, ``stiffcli estimate --online``) equals every batch path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stiffcli.errors import MissingSignalError
from stiffcli.estimators.anne import Anne, AnneParams
from stiffcli.estimators.asba import Asba, AsbaParams
from stiffcli.estimators.base import replay
from stiffcli.estimators.coba import Coba, CobaParams
from stiffcli.estimators.coba_window import CobaWindow, CobaWindowParams
from stiffcli.estimators.rls import Rls, RlsJoint, RlsParams
from stiffcli.model.params import ModelParams
from stiffcli.sim import ScenarioOptions, build_scenario, simulate
from tests.anne_models import tiny_anne_model


@pytest.fixture(scope="module")
def contact_log() -> dict[str, np.ndarray]:
    """Free space, impact and contact with noise: every estimator has something to do."""
    cfg = build_scenario("contact", ScenarioOptions(ks=800.0, ksn=600.0, noise_std=0.04, seed=9, duration=0.8))
    result = simulate(cfg)
    return {**result.signals, "t": result.t}  # rls and rls-joint read the stamps


def _estimators(tmp_path_factory):
    model = ModelParams(nominal_stiffness=600.0)
    cache = tmp_path_factory.mktemp("bank")
    return [
        Coba(CobaParams(), model),
        CobaWindow(CobaWindowParams(), model),
        # a made-up bank explains this log poorly: without the residual test, so that it estimates
        Asba(
            AsbaParams(candidates=(300.0, 600.0, 800.0, 1000.0), t_lse=4, t_u=2, t_o=5, max_residual=math.inf),
            model,
            cache_dir=cache,
        ),
        Rls(RlsParams()),
        RlsJoint(RlsParams()),
        Anne(AnneParams(), tiny_anne_model(11), 600.0),
    ]


def test_replay_equals_run_for_every_estimator(contact_log, tmp_path_factory):
    for est in _estimators(tmp_path_factory):
        batch = est.run(contact_log).estimate
        online = replay(est, contact_log)
        assert online.shape == batch.shape
        # NaN (asba's "no estimate") at the same samples, equal numbers elsewhere
        np.testing.assert_array_equal(np.isnan(online), np.isnan(batch), err_msg=est.name)
        both = ~np.isnan(batch)
        scale = np.maximum(np.abs(batch[both]), 1.0)
        assert both.sum() > batch.size // 2, est.name
        assert np.max(np.abs(online[both] - batch[both]) / scale) < 1e-9, est.name
        assert np.unique(batch[both]).size > 1, est.name  # the log moved every estimate at least once


def test_replay_names_a_missing_signal():
    with pytest.raises(MissingSignalError, match="position"):
        replay(Rls(), {"force": np.zeros(3)})
