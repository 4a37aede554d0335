"""The simulator refuses absurd options (infinite, NaN, beyond a physical bound) in its own config
classes, so the library refuses them as the command line does."""

from __future__ import annotations

import math

import pytest

from stiffcli.errors import ConfigError
from stiffcli.sim import Disturbance, SimConfig, SineInput, StepInput, TeleopInput
from stiffcli.sim.adapt import AdaptRule
from tests.cli_helpers import invoke, one_line_error

BAD = (math.inf, -math.inf, math.nan, 1e308, -1e308)


@pytest.mark.parametrize(
    "args",
    [
        ("--duration", "1e12"),
        ("--duration", "1e308"),
        ("--seed", "-1"),
        ("--seed", str(2**70)),
        ("--bias", "inf"),
        ("--bias", "nan"),
        ("--bias", "1e300"),
        ("--bias-after-contact", "-inf"),
        ("--noise-std", "1e300"),
        ("--ks", "1e300"),
        ("--ksn", "inf"),
        ("--steps", "0.2:inf"),
        ("--steps", "1e300:-5"),
        ("--scenario", "sine", "--sine", "inf,0.5,0"),
        ("--scenario", "sine", "--sine", "1,nan,0"),
        ("--scenario", "sine", "--sine", "1,0.5,1e300"),
        ("--scenario", "teleop", "--teleop", "nan,1,1"),
        ("--scenario", "teleop", "--teleop", "-4,1e300,1"),
        ("--scenario", "contact", "--surface-gap", "nan"),
        ("--scenario", "contact", "--surface-gap", "1e300"),
        ("--scenario", "hetero", "--schedule", "0:inf"),
    ],
)
def test_simulate_refuses_absurd_options_in_one_line(tmp_path, args):
    result = invoke("simulate", tmp_path / "run.csv", *args)
    one_line_error(result)
    assert not (tmp_path / "run.csv").exists()


@pytest.mark.parametrize("value", BAD)
@pytest.mark.parametrize(
    "make",
    [
        lambda v: SimConfig(duration=v),
        lambda v: SimConfig(bias=v),
        lambda v: SimConfig(bias_after_contact=v),
        lambda v: SimConfig(noise_std=v),
        lambda v: SimConfig(surface_position=v),
        lambda v: SimConfig(start_position=v),
        lambda v: SimConfig(stiffness=((0.0, v),)),
        lambda v: SimConfig(stiffness=((v, 1000.0),)),
        lambda v: StepInput(steps=((v, -5.0),)),
        lambda v: StepInput(steps=((0.1, v),)),
        lambda v: SineInput(amplitude=v),
        lambda v: SineInput(frequency=v),
        lambda v: SineInput(offset=v),
        lambda v: SineInput(start=v),
        lambda v: TeleopInput(mean=v),
        lambda v: TeleopInput(std=v),
        lambda v: TeleopInput(bandwidth=v),
        lambda v: TeleopInput(start=v),
        lambda v: Disturbance(kind="constant", level=v),
        lambda v: AdaptRule(period=v),
        lambda v: AdaptRule(start=v),
        lambda v: AdaptRule(high=v),
        lambda v: AdaptRule(grid=(v,)),
    ],
)
def test_the_sim_config_classes_refuse_absurd_numbers(make, value):
    with pytest.raises(ConfigError):
        make(value)


@pytest.mark.parametrize("seed", [-1, 2**64, 1.5, True])
def test_the_seed_is_a_whole_number_a_generator_takes(seed):
    with pytest.raises(ConfigError, match="seed"):
        SimConfig(seed=seed)


def test_the_duration_is_bounded_by_a_sample_count():
    from stiffcli.sim.simulate import MAX_SAMPLES

    with pytest.raises(ConfigError, match="duration"):
        SimConfig(duration=(MAX_SAMPLES + 10) * 0.0012)
    assert SimConfig(duration=60.0).n_samples == 50001
