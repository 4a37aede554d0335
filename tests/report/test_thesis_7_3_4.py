"""Thesis sec. 7.3.3-7.3.4 staged in the simulator: free space, contact, free space, contact with the
same object and a sensor bias that grows after the first contact.

With the threshold the thesis's Fig. 7.10 starts from (epsilon = 0) the bias makes free space read
as contact, RLS takes X0 at the wrong place and its two contacts disagree; COBA, which never uses the
position, agrees with itself across the contacts when its force observers forget fast enough
(K_c = (0.01, 0); with Table 7.2's 0.001 the faithful COBA keeps the memory of the free space: see
docs/baselines.md, where these figures are recorded).
"""

from __future__ import annotations

import pytest

from stiffcli.app.compare import compare_logs
from stiffcli.config import UserConfig, dump_toml
from stiffcli.sim import ScenarioOptions, build_scenario, simulate_to_file

RUN = dict(
    ks=500.0,
    ksn=1500.0,
    duration=4.0,
    steps=((0.1, -5.0), (1.6, 1.0), (2.2, -5.0)),
    noise_std=0.04,
    bias=0.05,
    bias_after_contact=0.12,
    seed=7,
)


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    folder = tmp_path_factory.mktemp("transitions")
    log = folder / "transitions.csv"
    simulate_to_file(build_scenario("contact", ScenarioOptions(**RUN)), log, scenario="contact")
    config = folder / "compare.toml"
    config.write_text(
        dump_toml({"coba": {"gains": [0.01, 0.0]}, "rls": {"threshold": 0.0, "forgetting": 0.9995, "onset": "thesis"}})
    )
    return compare_logs([log], estimators=["coba"], baseline="rls", user=UserConfig.load(config))


def test_the_run_has_two_contacts_with_the_same_object(comparison):
    (log,) = comparison.logs
    assert len(log.episodes) == 2
    assert log.metrics["coba"]["episodes"] == log.metrics["rls"]["episodes"] == 2


def test_rls_contacts_disagree_and_cobas_agree(comparison):
    metrics = comparison.logs[0].metrics
    rls, coba = metrics["rls"]["consistency_ratio"], metrics["coba"]["consistency_ratio"]
    assert rls > 1.3  # measured 1.42: 359 against 253 N/m
    assert coba < 1.15  # measured 1.11: 516 against 466 N/m
    assert rls - 1 > 3 * (coba - 1)


def test_rls_with_epsilon_zero_reports_stiffness_in_free_space(comparison):
    """Fig. 7.10: with epsilon = 0, noise and bias trigger contact in free space."""
    assert comparison.logs[0].metrics["rls"]["free_space_false_pct"] > 30
