"""The thesis force-control loop: plant, state feedback and active observer (thesis ch. 3)."""

from stiffcli.model.aob import ActiveObserver, ForceController, kalman_gains
from stiffcli.model.controller import ForceLoopDesign, ackermann, design_force_loop, desired_poles
from stiffcli.model.params import ModelParams
from stiffcli.model.plant import Plant, discretize, force_block, stiffness_sensitivity

__all__ = [
    "ActiveObserver",
    "ForceController",
    "ForceLoopDesign",
    "ModelParams",
    "Plant",
    "ackermann",
    "design_force_loop",
    "desired_poles",
    "discretize",
    "force_block",
    "kalman_gains",
    "stiffness_sensitivity",
]
