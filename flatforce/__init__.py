r"""flatforce — flatness-based position/force control of constrained, under-actuated robots.

The model (section 2 of the seed paper):

    M(q) q̈ + H(q, q̇) = Jφ(q)ᵀ λ + P τ̄,    φ(q) = 0  (r rows),

with n = nv degrees of freedom and l ≥ n − r actuators.  Under the non-orthogonality
condition rank [Jφᵀ P] = n the system is flat with flat output (ψ, λ̂): n − r
coordinates ψ(q) along the constraint surface and r − n + l constraint forces λ̂.
:class:`FlatController` tracks both without a force sensor; :func:`plan` gives every
state and input from the flat outputs; :func:`simulate` runs the constrained plant.
"""

from .actuation import Actuation
from .actuators import ActuatorChoice, advise_actuators
from .contacts import Contact
from .distribution import ForceDistribution, distribute_forces
from .controller import ControlOutput, FlatController, ForceFeedback
from .errors import (
    ChartSingularError,
    ConfigError,
    ConstraintViolationError,
    DimensionError,
    ExpressionError,
    FlatforceError,
    ForceSelectionError,
    GainsError,
    InfeasibleError,
    NonOrthogonalityError,
    ReferenceSpecError,
    RobotLoadError,
    SingularityError,
    UnknownNameError,
)
from .expressions import Expression
from .functions import (
    ExpressionFunction,
    FrameOrientation,
    FramePlacement,
    FramePosition,
    FramesCoincide,
    HolonomicFunction,
    JointCoordinate,
)
from .flatsys import FlatTrajectory, to_flatsys, trajectory_reference
from .gains import Gains
from .perturbation import PerturbedPlant, PlantEffects, perturbed_plant
from .planning import Plan, initial_state, plan, project_state, solve_configuration
from .reference import (
    Constant,
    MinimumJerk,
    Polynomial,
    Reference,
    Signal,
    Sine,
    Spline,
    Sum,
)
from .robot import Robot, example_robot_data_names
from .simulate import SimulationResult, simulate
from .sweep import SweepResult, sweep
from .structure import ForceSplit, Structure
from .system import ChartState, ConstrainedSystem

__version__ = "0.1.0"

_LAZY = ("viz", "plotting", "config", "job", "results", "cli")


def __getattr__(name):
    """Submodules with heavier imports (meshcat, matplotlib, pydantic) load on first use:
    ``ff.viz.animate(...)``, ``ff.plotting.figure_result(...)``."""
    if name in _LAZY:
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'flatforce' has no attribute {name!r}")

__all__ = [
    "ActuatorChoice", "Contact", "ForceDistribution", "advise_actuators", "distribute_forces",
    "FlatTrajectory", "to_flatsys", "trajectory_reference",
    "ForceFeedback", "PerturbedPlant", "PlantEffects", "SweepResult", "perturbed_plant", "sweep",
    "Actuation", "ChartSingularError", "ChartState", "ConfigError", "ConstrainedSystem",
    "Constant", "ConstraintViolationError", "ControlOutput", "DimensionError", "Expression",
    "ExpressionError", "ExpressionFunction", "FlatController", "FlatforceError",
    "ForceSelectionError", "ForceSplit", "FrameOrientation", "FramePlacement", "FramePosition",
    "FramesCoincide", "Gains", "GainsError", "HolonomicFunction", "InfeasibleError",
    "JointCoordinate", "MinimumJerk", "NonOrthogonalityError", "Plan", "Polynomial", "Reference",
    "ReferenceSpecError", "Robot", "RobotLoadError", "Signal", "SimulationResult", "Sine",
    "SingularityError", "Spline", "Structure", "Sum", "UnknownNameError",
    "example_robot_data_names", "initial_state", "plan", "project_state", "simulate", "solve_configuration",
]  # fmt: skip
