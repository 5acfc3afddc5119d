r"""flatforce — flatness-based position/force control of constrained, under-actuated robots.

The model (section 2 of the seed paper):

    M(q) q̈ + H(q, q̇) = Jφ(q)ᵀ λ + P τ̄,    φ(q) = 0  (r rows),

with n = nv degrees of freedom and l ≥ n − r actuators.  Under the non-orthogonality
condition rank [Jφᵀ P] = n the system is flat with flat output (ψ, λ̂): n − r
coordinates ψ(q) along the constraint surface and r − n + l constraint forces λ̂.
:class:`FlatController` tracks both without a force sensor; :func:`plan` gives every
state and input from the flat outputs; :func:`simulate` runs the constrained plant.  A
:class:`Task` is a sequence of :class:`Phase` s over one deck of functions (contacts made and
broken), driven by a :class:`PhasedController`.
"""

# the foundation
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
    PhaseError,
    ReferenceSpecError,
    RobotLoadError,
    SingularityError,
    UnknownNameError,
)

# the model
from .model.actuation import Actuation
from .model.chart import project_state, solve_configuration
from .model.contacts import Contact
from .model.expressions import Expression
from .model.functions import (
    ExpressionFunction,
    FrameOrientation,
    FramePlacement,
    FramePosition,
    FramesCoincide,
    HolonomicFunction,
    JointCoordinate,
)
from .model.robot import Robot
from .model.urdf import example_robot_data_names
from .model.structure import ForceSplit, Structure
from .model.system import ChartState, ConstrainedSystem
from .model.task import Phase, Task

# the law
from .law.controller import FlatController
from .law.feedback import ForceFeedback
from .law.gains import Gains
from .law.phased import PhasedController
from .law.protocol import ControlOutput, Controller
from .law.reference import (
    Constant,
    MinimumJerk,
    Polynomial,
    Reference,
    Signal,
    Sine,
    Spline,
    Sum,
)

# planning
from .planning.actuators import ActuatorChoice, advise_actuators
from .planning.distribution import ForceDistribution, distribute_forces
from .planning.flatsys import FlatTrajectory, to_flatsys, trajectory_reference
from .planning.parametrization import Plan, TaskPlan, initial_state, plan, plan_task
from .planning.switching import SwitchTolerance, check_task

# simulation
from .sim.perturbation import PerturbedPlant, PlantEffects, perturbed_plant
from .sim.result import SimulationResult
from .sim.simulate import simulate
from .sim.mujoco_plant import MujocoParams, MujocoPlant

# the application's library entry point
from .app.sweep import SweepResult, sweep

__version__ = "0.1.0"

#: ``ff.NAME`` → the module it loads on first use (heavier imports: meshcat, matplotlib, pydantic).
_LAZY = {
    "viz": "view.viz",
    "plotting": "view.plotting",
    "config": "app.config",
    "job": "app.job",
    "results": "app.results",
    "cli": "app.cli",
}


def __getattr__(name):
    """Submodules with heavier imports (meshcat, matplotlib, pydantic) load on first use:
    ``ff.viz.animate(...)``, ``ff.plotting.figure_result(...)``."""
    if name in _LAZY:
        import importlib

        return importlib.import_module(f".{_LAZY[name]}", __name__)
    raise AttributeError(f"module 'flatforce' has no attribute {name!r}")


__all__ = [
    "ActuatorChoice", "Contact", "ForceDistribution", "advise_actuators", "distribute_forces",
    "FlatTrajectory", "to_flatsys", "trajectory_reference",
    "ForceFeedback", "PerturbedPlant", "PlantEffects", "SweepResult", "perturbed_plant", "sweep",
    "Actuation", "ChartSingularError", "ChartState", "ConfigError", "ConstrainedSystem",
    "Constant", "ConstraintViolationError", "ControlOutput", "Controller", "DimensionError", "Expression",
    "ExpressionError", "ExpressionFunction", "FlatController", "FlatforceError",
    "ForceSelectionError", "ForceSplit", "FrameOrientation", "FramePlacement", "FramePosition",
    "FramesCoincide", "Gains", "GainsError", "HolonomicFunction", "InfeasibleError",
    "JointCoordinate", "MinimumJerk", "NonOrthogonalityError", "Plan", "Polynomial", "Reference",
    "ReferenceSpecError", "Robot", "RobotLoadError", "Signal", "SimulationResult", "Sine",
    "SingularityError", "Spline", "Structure", "Sum", "UnknownNameError",
    "example_robot_data_names", "initial_state", "plan", "project_state", "simulate", "solve_configuration",
    "MujocoParams", "MujocoPlant", "Phase", "PhaseError", "PhasedController", "SwitchTolerance", "Task", "TaskPlan", "check_task", "plan_task",
]  # fmt: skip
