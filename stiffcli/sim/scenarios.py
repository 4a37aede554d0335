"""Named scenarios of thesis ch. 6, the building blocks of ``stiffcli simulate``."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from stiffcli.errors import ConfigError
from stiffcli.model.params import ModelParams
from stiffcli.sim.inputs import POSITION_LIMIT, InputForce, SineInput, StepInput, TeleopInput, bounded
from stiffcli.sim.palpation import PalpationConfig
from stiffcli.sim.simulate import Disturbance, SimConfig

__all__ = ["LOOP_SCENARIOS", "SCENARIOS", "ScenarioOptions", "build_palpation", "build_scenario"]

LOOP_SCENARIOS = ("step", "sine", "teleop", "contact", "hetero")  # runs of the force-control loop
SCENARIOS = (*LOOP_SCENARIOS, "palpation")  # palpation: a position-controlled probe, no loop


@dataclass(frozen=True)
class ScenarioOptions:
    """What a user may set; None means the scenario's default."""

    ks: float | None = None
    ksn: float | None = None
    duration: float | None = None
    noise_std: float = 0.0
    seed: int = 0
    steps: tuple[tuple[float, float], ...] | None = None
    schedule: tuple[tuple[float, float], ...] | None = None
    sine: tuple[float, float, float] | None = None  # amplitude [N], frequency [Hz], offset [N]
    teleop: tuple[float, float, float] | None = None  # mean [N], std [N], bandwidth [Hz]
    surface_gap: float | None = None
    bias: float = 0.0
    bias_after_contact: float | None = None
    disturbance: Disturbance = Disturbance()
    normal_tilt: float | None = None  # palpation: the normal's angle from z [deg]
    start_in_contact: bool = False  # palpation: start pressed


# Scenario defaults after thesis sec. 6.5.1 (step), 7.3.1 (sine), 6.6 (teleop), 6.5.3 (contact) and
# 6.5.2 (hetero). The control design is ModelParams' (Table 7.1, AOB noise included) unless a config
# gives another; Table 6.1's Q = diag(1e-6, 1e-12, 1e-12, 1e-5) comes with -c.
_DEFAULTS: dict[str, dict[str, Any]] = {
    "step": dict(ks=1000.0, ksn=1000.0, duration=2.0, steps=((1.0, -5.0),)),
    "sine": dict(ks=300.0, ksn=800.0, duration=6.0),
    "teleop": dict(ks=1000.0, ksn=800.0, duration=5.0),
    "contact": dict(ks=6000.0, ksn=3000.0, duration=1.5, steps=((0.1, -10.0),), surface_gap=0.004),
    "hetero": dict(
        ks=None, ksn=1500.0, duration=3.5, steps=((0.2, -10.0), (1.8, -15.0)), schedule=((0.0, 3000.0), (1.8, 300.0))
    ),
}


def build_scenario(name: str, options: ScenarioOptions, model: ModelParams | None = None) -> SimConfig:
    """Return the SimConfig for scenario ``name`` with ``options`` applied over its defaults.

    Raises:
        ConfigError: for an unknown scenario or options that do not fit it.
    """
    if name not in LOOP_SCENARIOS:
        if name in SCENARIOS:
            raise ConfigError(f"the {name} scenario runs no force loop; build it with build_palpation")
        raise ConfigError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}")
    d = _DEFAULTS[name]
    _check_options_fit(name, options)
    ksn = options.ksn if options.ksn is not None else d["ksn"]
    model = replace(model or ModelParams(), nominal_stiffness=float(ksn))
    duration = options.duration if options.duration is not None else d["duration"]
    if options.ks is not None and options.schedule is not None:
        raise ConfigError("give the true stiffness either as --ks or as --schedule, not both")
    if name == "hetero":
        if options.ks is not None:
            raise ConfigError("the hetero scenario takes --schedule T:K,... instead of --ks")
        schedule = options.schedule or d["schedule"]
    else:
        ks = options.ks if options.ks is not None else d["ks"]
        schedule = options.schedule or ((0.0, float(ks)),)
    input_force = _input_force(name, options)
    surface = name == "contact"
    gap = options.surface_gap if options.surface_gap is not None else d.get("surface_gap", 0.0)
    bounded("the surface gap", gap, 0.0, POSITION_LIMIT, "m")
    return SimConfig(
        model=model,
        duration=float(duration),
        stiffness=tuple((float(t), float(k)) for t, k in schedule),
        environment="surface" if surface else "spring",
        surface_position=0.0,
        start_position=float(gap) if surface else 0.0,
        input_force=input_force,
        noise_std=options.noise_std,
        bias=options.bias,
        bias_after_contact=options.bias_after_contact,
        disturbance=options.disturbance,
        seed=options.seed,
    )


def build_palpation(options: ScenarioOptions) -> PalpationConfig:
    """The palpation run of ``options`` (--ks, --duration, --noise-std, --seed, --normal-tilt,
    --start-in-contact) over the scenario's defaults.

    Raises:
        ConfigError: for options of the loop scenarios, or values out of range.
    """
    _check_options_fit("palpation", options)
    given = {
        "stiffness": options.ks,
        "duration": options.duration,
        "tilt_deg": options.normal_tilt,
    }
    return PalpationConfig(
        **{k: float(v) for k, v in given.items() if v is not None},
        start_in_contact=options.start_in_contact,
        noise_std=options.noise_std,
        seed=options.seed,
    )


def _check_options_fit(name: str, options: ScenarioOptions) -> None:
    """Refuse the options of another scenario (``--sine`` for ``step``, ...), naming their flags."""
    loop = name != "palpation"
    misplaced = [
        flag
        for flag, given, fits in (
            ("--ksn", options.ksn, loop),
            ("--steps", options.steps, name in ("step", "contact", "hetero")),
            ("--schedule", options.schedule, name not in ("contact", "palpation")),
            ("--sine", options.sine, name == "sine"),
            ("--teleop", options.teleop, name == "teleop"),
            ("--surface-gap", options.surface_gap, name == "contact"),
            ("--bias", options.bias or None, loop),
            ("--bias-after-contact", options.bias_after_contact, loop),
            ("--disturbance", None if options.disturbance.kind == "none" else options.disturbance, loop),
            ("--normal-tilt", options.normal_tilt, not loop),
            ("--start-in-contact", options.start_in_contact or None, not loop),
        )
        if given is not None and not fits
    ]
    if misplaced:
        raise ConfigError(f"{', '.join(misplaced)} does not apply to the {name} scenario")


def _input_force(name: str, options: ScenarioOptions) -> InputForce:
    """The scenario's input force f_r: its options over its defaults."""
    if name == "sine":
        amp, freq, offset = options.sine or (2.5, 0.5, -2.5)
        return SineInput(amplitude=amp, frequency=freq, offset=offset)
    if name == "teleop":
        mean, std, bandwidth = options.teleop or (-4.0, 1.5, 2.0)
        return TeleopInput(mean=mean, std=std, bandwidth=bandwidth)
    return StepInput(steps=options.steps or _DEFAULTS[name]["steps"])
