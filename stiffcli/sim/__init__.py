"""Simulator of the thesis force-control loop (thesis ch. 6)."""

from stiffcli.sim.files import simulate_to_file
from stiffcli.sim.inputs import InputForce, SineInput, StepInput, TeleopInput
from stiffcli.sim.scenarios import SCENARIOS, ScenarioOptions, build_scenario
from stiffcli.sim.simulate import SIGNALS, Disturbance, SimConfig, SimResult, simulate
from stiffcli.sim.suites import SUITES, SuiteResult, SuiteRun, write_anne_suite

__all__ = [
    "Disturbance",
    "SCENARIOS",
    "ScenarioOptions",
    "build_scenario",
    "InputForce",
    "SIGNALS",
    "SUITES",
    "SimConfig",
    "SimResult",
    "SineInput",
    "StepInput",
    "SuiteResult",
    "SuiteRun",
    "TeleopInput",
    "simulate",
    "simulate_to_file",
    "write_anne_suite",
]
