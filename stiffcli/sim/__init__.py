"""Simulator of the thesis force-control loop (thesis ch. 6)."""

from stiffcli.sim.inputs import InputForce, SineInput, StepInput, TeleopInput
from stiffcli.sim.scenarios import SCENARIOS, ScenarioOptions, build_scenario
from stiffcli.sim.simulate import SIGNALS, Disturbance, SimConfig, SimResult, simulate

__all__ = [
    "Disturbance",
    "SCENARIOS",
    "ScenarioOptions",
    "build_scenario",
    "InputForce",
    "SIGNALS",
    "SimConfig",
    "SimResult",
    "SineInput",
    "StepInput",
    "TeleopInput",
    "simulate",
]
