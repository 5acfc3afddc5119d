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

from __future__ import annotations

import importlib as _importlib
from typing import TYPE_CHECKING as _TYPE_CHECKING

__version__ = "0.1.0"

#: Where each public name lives, layer by layer; ``import flatforce`` loads none of them: a name
#: loads its module on first use (PEP 562), so the command line and the first run's warm-up start
#: without importing the whole package (scipy, pinocchio, numba, pydantic).
_PUBLIC = {
    "errors": ('ChartSingularError', 'ConfigError', 'ConstraintViolationError', 'DimensionError', 'ExpressionError', 'FlatforceError', 'ForceSelectionError', 'GainsError', 'InfeasibleError', 'NonOrthogonalityError', 'PhaseError', 'ReferenceSpecError', 'RobotLoadError', 'SingularityError', 'UnknownNameError',),
    "model.actuation": ('Actuation',),
    "model.chart": ('project_state', 'solve_configuration',),
    "model.contacts": ('Contact',),
    "model.dynamics": ('Plant',),
    "model.expressions": ('Expression',),
    "model.functions": ('ExpressionFunction', 'FrameOrientation', 'FramePlacement', 'FramePosition', 'FrameSphere', 'FramesCoincide', 'HolonomicFunction', 'JointCoordinate',),
    "model.joint_dynamics": ('JointDynamics', 'with_joint_dynamics',),
    "model.robot": ('Robot',),
    "model.urdf": ('example_robot_data_names',),
    "model.structure": ('ForceSplit', 'Structure',),
    "model.system": ('ChartState', 'ConstrainedSystem',),
    "model.task": ('Phase', 'Task',),
    "model.assembly": ('Handover', 'assemble_task',),
    "model.atlas": ('Atlas', 'Select',),
    "law.controller": ('FlatController',),
    "law.feedback": ('ForceFeedback',),
    "law.gains": ('Gains',),
    "law.phased": ('PhasedController',),
    "law.protocol": ('AdaptiveController', 'ControlOutput', 'Controller',),
    "law.reference": ('Constant', 'Hermite', 'MinimumJerk', 'Polynomial', 'Reference', 'Signal', 'Sine', 'Spline', 'Sum',),
    "planning.actuators": ('ActuatorChoice', 'advise_actuators',),
    "planning.adapt": ('AdaptiveLaw', 'adaptive',),
    "planning.distribution": ('ForceDistribution', 'distribute_forces',),
    "planning.flatsys": ('FlatTrajectory', 'to_flatsys', 'trajectory_reference',),
    "planning.parametrization": ('Plan', 'TaskPlan', 'initial_state', 'plan', 'plan_task',),
    "planning.switching": ('SwitchTolerance', 'check_task',),
    "sim.perturbation": ('PerturbedPlant', 'PlantEffects', 'perturbed_plant',),
    "sim.result": ('SimulationResult',),
    "sim.simulate": ('simulate',),
    "sim.mujoco_plant": ('MujocoParams', 'MujocoPlant',),
    "app.sweep": ('SweepResult', 'sweep',),
    "app.job": ('Job',),
    "app.config": ('Config', 'load_config',),
}
_WHERE = {name: module for module, names in _PUBLIC.items() for name in names}

#: ``ff.NAME`` → a submodule (heavier imports: meshcat, matplotlib, pydantic).
_LAZY = {
    "viz": "view.viz",
    "plotting": "view.plotting",
    "config": "app.config",
    "job": "app.job",
    "results": "app.results",
    "cli": "app.cli",
}

__all__ = sorted(_WHERE)


def __getattr__(name):
    """A public name or one of the :data:`_LAZY` submodules, imported on first use and kept."""
    if name in _WHERE:
        value = getattr(_importlib.import_module(f".{_WHERE[name]}", __name__), name)
    elif name in _LAZY:
        value = _importlib.import_module(f".{_LAZY[name]}", __name__)
    else:
        raise AttributeError(f"module 'flatforce' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    """The public names and submodules (not the module's own imports and flags)."""
    return sorted({n for n in globals() if not n.startswith("_") and n != "annotations"} | set(_WHERE) | set(_LAZY)
                  | {"__version__", "__all__"})


if _TYPE_CHECKING:  # the same names, for type checkers and editors
    from .errors import ChartSingularError, ConfigError, ConstraintViolationError, DimensionError, ExpressionError, FlatforceError, ForceSelectionError, GainsError, InfeasibleError, NonOrthogonalityError, PhaseError, ReferenceSpecError, RobotLoadError, SingularityError, UnknownNameError
    from .model.actuation import Actuation
    from .model.chart import project_state, solve_configuration
    from .model.contacts import Contact
    from .model.dynamics import Plant
    from .model.expressions import Expression
    from .model.functions import ExpressionFunction, FrameOrientation, FramePlacement, FramePosition, FrameSphere, FramesCoincide, HolonomicFunction, JointCoordinate
    from .model.joint_dynamics import JointDynamics, with_joint_dynamics
    from .model.robot import Robot
    from .model.urdf import example_robot_data_names
    from .model.structure import ForceSplit, Structure
    from .model.system import ChartState, ConstrainedSystem
    from .model.task import Phase, Task
    from .model.assembly import Handover, assemble_task
    from .model.atlas import Atlas, Select
    from .law.controller import FlatController
    from .law.feedback import ForceFeedback
    from .law.gains import Gains
    from .law.phased import PhasedController
    from .law.protocol import AdaptiveController, ControlOutput, Controller
    from .law.reference import Constant, Hermite, MinimumJerk, Polynomial, Reference, Signal, Sine, Spline, Sum
    from .app.config import Config, load_config
    from .app.job import Job
    from .planning.actuators import ActuatorChoice, advise_actuators
    from .planning.adapt import AdaptiveLaw, adaptive
    from .planning.distribution import ForceDistribution, distribute_forces
    from .planning.flatsys import FlatTrajectory, to_flatsys, trajectory_reference
    from .planning.parametrization import Plan, TaskPlan, initial_state, plan, plan_task
    from .planning.switching import SwitchTolerance, check_task
    from .sim.perturbation import PerturbedPlant, PlantEffects, perturbed_plant
    from .sim.result import SimulationResult
    from .sim.simulate import simulate
    from .sim.mujoco_plant import MujocoParams, MujocoPlant
    from .app.sweep import SweepResult, sweep
