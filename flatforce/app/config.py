"""YAML configuration → flatforce objects, validated with a schema.

A config is data: it is read by PyYAML's safe loader (:func:`safe_load`; no tags, no code) and validated
by pydantic models that forbid unknown keys and non-finite numbers.  Every error names
the key path (``constraints[0].frame``) and, when the file is known, its line.  See
``docs/config.md`` for every key and its unit.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from ..model import functions as fn
from ..law import reference as rf
from ..law import signals
from ..model.actuation import Actuation
from ..errors import ConfigError, FlatforceError
from ..law.gains import Gains
from ..margins import MIN_MARGIN
from ..model.joint_dynamics import with_joint_dynamics
from ..model.robot import Robot
from ..schema import RotationSpec, SpecModel, Vec3, tagged_union
from ..sim.simulate import MAX_STEPS
from ..model.system import ConstrainedSystem
from ..planning.switching import SwitchTolerance


FunctionSpec = tagged_union(fn.KINDS)
"""A holonomic function in a config: the union of every registered kind's spec (``type`` tag)."""


def build_function(spec) -> fn.HolonomicFunction:
    """The holonomic function a spec describes (not yet bound to a robot), with its ``period``."""
    f = fn.KINDS.from_spec(spec)
    return f if getattr(spec, "period", None) is None else f.periodic(spec.period)


build_signal = signals.from_spec
SignalSpec = signals.signal_spec()


# ---------------------------------------------------------------- sections
class JointDynamicsSpec(SpecModel):
    """One joint's dynamics (flatforce.model.joint_dynamics); an omitted key keeps the URDF's."""

    damping: Annotated[float, Field(ge=0)] | None = None  # [N m s/rad] (N s/m)
    friction: Annotated[float, Field(ge=0)] | None = None  # Coulomb [N m] (N)
    armature: Annotated[float, Field(ge=0)] | None = None  # [kg m^2] (kg)


class FrameSpec(SpecModel):
    """An operational frame added to the robot: its parent frame and its placement in it."""

    parent: str
    position: Vec3 = [0.0, 0.0, 0.0]  # [m] in the parent frame
    rotation: RotationSpec | None = None  # of the new frame in the parent frame


class RobotSpec(SpecModel):
    urdf: str | None = None
    example_robot_data: str | None = None
    package_dirs: list[str] | None = None
    root: Literal["fixed", "free_flyer"] | None = None
    gravity: Vec3 | None = None
    locked_joints: dict[str, float | list[float]] = {}
    joint_dynamics: dict[str, JointDynamicsSpec] | str = "urdf"  # urdf | none | {joint or all: {...}}
    frames: dict[str, FrameSpec] = {}  # operational frames added: name -> {parent, position, rotation}

    @field_validator("joint_dynamics")
    @classmethod
    def _joint_dynamics(cls, v):
        if isinstance(v, str) and v not in ("urdf", "none"):
            raise ValueError(f"'urdf', 'none' or {{joint: {{damping, friction, armature}}}}, got {v!r}")
        return v

    @model_validator(mode="after")
    def _source(self):
        if (self.urdf is None) == (self.example_robot_data is None):
            raise ValueError("give exactly one of 'urdf' (a file) or 'example_robot_data' (a name)")
        return self


class ActuationSpec(SpecModel):
    active: list[str] | None = None
    matrix: list[list[float]] | None = None
    names: list[str] | None = None

    @model_validator(mode="after")
    def _one(self):
        if self.active is not None and self.matrix is not None:
            raise ValueError("give 'active' (joint names) or 'matrix' (P), not both")
        if self.names is not None and self.matrix is None:
            raise ValueError("'names' goes with 'matrix'")
        return self


class DistributionSpec(SpecModel):
    """How ``forces: auto`` chooses λ̂_ref (flatforce.planning.distribution)."""

    smooth: Annotated[float, Field(ge=0)] = 1e-3
    pyramid: Annotated[int, Field(ge=4)] = 8
    ramp: Annotated[float, Field(gt=0)] = 0.3  # [s] of a task: the normal-force ramps before a release, after a touchdown


NonNegative = Annotated[float, Field(ge=0)]


class ReferenceSpec(SpecModel):
    """What the law tracks: ``outputs`` {row: signal}, ``forces`` {row: signal} or ``auto``;
    ``chart``: the output rows an atlas phase's reference is given in (they must be regular along
    its path; default the atlas's first chart)."""

    outputs: dict[str, float | SignalSpec]
    chart: Annotated[list[str], Field(min_length=1)] | None = None
    forces: Literal["auto"] | dict[str, float | SignalSpec] = {}
    distribution: DistributionSpec = DistributionSpec()


class GainsSpec(SpecModel):
    natural_frequency: float | list[float] | None = None
    damping_ratio: float | list[float] = 1.0
    Lambda0: float | list[float] | list[list[float]] | None = None
    Lambda1: float | list[float] | list[list[float]] | None = None

    @model_validator(mode="after")
    def _one(self):
        freq = self.natural_frequency is not None
        mats = self.Lambda0 is not None or self.Lambda1 is not None
        if freq == mats:
            raise ValueError("give natural_frequency (and damping_ratio) or Lambda0 and Lambda1")
        if mats and (self.Lambda0 is None or self.Lambda1 is None):
            raise ValueError("Lambda0 and Lambda1 go together")
        return self

    def build(self) -> Gains:
        if self.natural_frequency is not None:
            return Gains.from_frequency(self.natural_frequency, self.damping_ratio)
        return Gains(self.Lambda0, self.Lambda1)


class InitialSpec(SpecModel):
    """Initial state: ψ(0) (outputs, absolute) or e(0) (offset), or a q projected onto φ = 0."""

    outputs: dict[str, float] | None = None
    offset: dict[str, float] | None = None
    q: list[float] | None = None
    q_guess: list[float] | None = None
    branch: dict[str, Literal["positive", "negative"]] = {}
    v: Literal["zero", "reference"] = "reference"

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("outputs", "offset", "q") if getattr(self, k) is not None]
        if len(given) > 1:
            raise ValueError(f"give one of outputs, offset or q (got {given})")
        return self


class MujocoSpec(SpecModel):
    """MuJoCo's settings when ``simulation.engine: mujoco`` (flatforce.sim.mujoco_plant)."""

    timestep: Annotated[float, Field(gt=0)] = 1e-3
    solref: Annotated[list[float], Field(min_length=2, max_length=2)] = [0.002, 1.0]
    solimp: Annotated[list[float], Field(min_length=5, max_length=5)] = [0.9, 0.95, 0.001, 0.5, 2.0]
    cone: Literal["elliptic", "pyramidal"] = "elliptic"
    impratio: Annotated[float, Field(ge=1)] = 10.0
    noslip_iterations: Annotated[int, Field(ge=0)] = 3
    integrator: Literal["implicitfast", "euler", "implicit", "discrete"] = "implicitfast"
    radius: Annotated[float, Field(gt=0)] = 1e-4
    sole_thickness: Annotated[float, Field(gt=0)] = 0.01
    slider_mass: Annotated[float, Field(gt=0)] = 1e-3
    collisions: bool = False
    sliding_friction: Literal["explicit", "native"] = "explicit"  # a sliding contact's Coulomb friction
    sliding_eps: Annotated[float, Field(gt=0)] = 1e-5  # [m/s] the explicit friction's regularization
    solreffriction: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None  # a frictional pair's
    frictionloss_solref: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None  # None: stick in one step
    frictionloss_solimp: Annotated[list[float], Field(min_length=5, max_length=5)] = [0.9999, 0.9999, 0.001, 0.5, 2.0]
    settled_start: bool = False  # the constraints loaded with the rigid law's λ at t = 0 (MujocoPlant.settle)
    lift_band: Annotated[float, Field(gt=0)] = 1e-3  # [m] a contact with no force this far off its surface is lost

    @field_validator("solref", "solreffriction", "frictionloss_solref")
    @classmethod
    def _solref(cls, v):
        """(timeconst [s], dampratio), both > 0, or MuJoCo's direct (−stiffness, −damping), both ≤ 0."""
        if v is not None and not (min(v) > 0 or max(v) <= 0 < -min(v)):
            raise ValueError(f"{list(v)}: (timeconst [s], damping ratio), both > 0, or MuJoCo's direct (-stiffness, "
                             f"-damping), both <= 0: the signs decide the format")  # fmt: skip
        return v

    @field_validator("solimp", "frictionloss_solimp")
    @classmethod
    def _solimp(cls, v):
        """(d0, d_width, width [m], midpoint, power): impedances in [0, 1) (MuJoCo clamps them to
        [0.0001, 0.9999]), width ≥ 0, midpoint in [0, 1], power ≥ 1."""
        d0, dw, width, mid, power = v
        bad = [f"{name} {x:g} outside {rng}" for name, x, ok, rng in (
            ("d0", d0, 0 <= d0 < 1, "[0, 1)"), ("d_width", dw, 0 <= dw < 1, "[0, 1)"), ("width", width, width >= 0, "[0, inf)"),
            ("midpoint", mid, 0 <= mid <= 1, "[0, 1]"), ("power", power, power >= 1, "[1, inf)")) if not ok]  # fmt: skip
        if bad:
            raise ValueError(f"{list(v)}: " + ", ".join(bad) + " (MuJoCo would clamp the impedances to [0.0001, 0.9999] "
                             "silently)")  # fmt: skip
        return v

    def params(self) -> dict:
        d = self.model_dump()
        d["solref"], d["solimp"] = tuple(d["solref"]), tuple(d["solimp"])
        d["frictionloss_solimp"] = tuple(d["frictionloss_solimp"])
        if d["solreffriction"] is not None:
            d["solreffriction"] = tuple(d["solreffriction"])
        if d["frictionloss_solref"] is not None:
            d["frictionloss_solref"] = tuple(d["frictionloss_solref"])
        return d


class CompensationSpec(SpecModel):
    """How the law compensates the joints' dynamics (flatforce.model.joint_dynamics)."""

    joint_dynamics: bool = True  # false: the law's model has none (the plant keeps them)
    sliding_friction: bool = True  # false: the law takes its sliding contacts frictionless (the plant does not)
    rest_speed: Annotated[float, Field(ge=0)] | None = None  # [rad/s, m/s]; default 0 (own plant), 1e-5 (MuJoCo)
    damping_timestep: Annotated[float, Field(ge=0)] | None = None  # [s]; default 0 (own), mujoco.timestep


class SimulationSpec(SpecModel):
    duration: Annotated[float, Field(gt=0)]
    dt: Annotated[float, Field(gt=0)] = 1e-3
    control_period: Annotated[float, Field(gt=0)] | None = None
    baumgarte: Annotated[float, Field(ge=0)] = 10.0
    projection: bool = False
    max_violation: Annotated[float, Field(gt=0)] = 1e-3
    max_velocity_violation: Annotated[float, Field(gt=0)] = 1e-3
    min_margin: Annotated[float, Field(ge=0)] = MIN_MARGIN
    record_every: Annotated[int, Field(ge=1)] = 1
    stop_on_contact_violation: bool = True
    #: a lost contact (own plant: a declared contact that would pull, released by its unilateral plant; MuJoCo:
    #: no force on a contact the law holds, its frame above its surface): stop the run (default:
    #: stop_on_contact_violation's: the own plant bilateral), record it and go on with the same law, or adapt
    #: the law to the contacts that remain (flatforce.sim.unilateral, flatforce.planning.adapt)
    on_contact_loss: Literal["stop", "continue", "adapt"] | None = None
    #: stop with ``diverged`` past it [m or rad]: auto (10 x the larger of the reference's span, the initial
    #: error and 0.1), a number, {output row: number}, or null (no bound)
    max_error: Literal["auto"] | Annotated[float, Field(gt=0)] | dict[str, Annotated[float, Field(gt=0)]] | None = "auto"
    engine: Literal["own", "mujoco"] = "own"
    mujoco: MujocoSpec = MujocoSpec()
    initial: InitialSpec = InitialSpec()

    @model_validator(mode="after")
    def _steps(self):
        steps = self.duration / self.dt
        if steps > MAX_STEPS:
            raise ValueError(
                f"duration / dt = {self.duration:g} / {self.dt:g} = {steps:.3g} steps exceeds the limit of {MAX_STEPS}"
            )
        return self


Positive = Annotated[float, Field(gt=0)]


class FrictionSpec(SpecModel):
    viscous: NonNegative = 0.0
    coulomb: NonNegative = 0.0


class NoiseSpec(SpecModel):
    q: NonNegative = 0.0
    v: NonNegative = 0.0
    force: NonNegative = 0.0


class PlantSpec(SpecModel):
    """Model errors and running effects of the simulated plant (the controller keeps the
    nominal model): flatforce.sim.perturbation."""

    mass_scale: Positive | dict[str, Positive] = 1.0
    com_offset: dict[str, Vec3] = {}
    constraint_offsets: dict[str, float] = {}
    constraint_tilt: dict[str, Vec3] = {}
    friction: dict[str, FrictionSpec] = {}
    friction_smoothing: Positive = 1e-3
    saturation: Literal["urdf"] | dict[str, Positive] | None = None
    noise: NoiseSpec = NoiseSpec()
    seed: int = 0
    delay: Annotated[int, Field(ge=0)] = 0


class ForceFeedbackSpec(SpecModel):
    """λ̂_cmd = λ̂_ref + kp e + ki ∫ e dt on the tracked rows (a force sensor in the loop)."""

    kp: NonNegative = 0.0
    ki: NonNegative = 0.0
    i_max: Positive = 1e3


class OutputSpec(SpecModel):
    dir: str = "results"
    transient: Annotated[float, Field(ge=0)] = 2.0


class PlanSpec(SpecModel):
    dt: Annotated[float, Field(gt=0)] | None = None


class UntilSpec(SpecModel):
    """When a phase ends: ``time`` (task time [s]), ``duration`` [s] after it starts, or at a
    touchdown: ``contact`` (a contact function whose normal row reaches its surface) ``after``
    [s] and by ``timeout`` [s], nominally ``at`` [s] (default: when its reference does)."""

    time: Annotated[float, Field(gt=0)] | None = None
    duration: Annotated[float, Field(gt=0)] | None = None
    contact: str | None = None
    after: Annotated[float, Field(ge=0)] | None = None
    timeout: Annotated[float, Field(gt=0)] | None = None
    at: Annotated[float, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("time", "duration", "contact") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of time (task time [s]), duration [s] or contact (a touchdown event)")
        if self.contact is None and (self.after, self.timeout, self.at) != (None, None, None):
            raise ValueError("after, timeout and at go with contact")
        if self.contact is not None and self.timeout is None:
            raise ValueError("a touchdown event needs its timeout [s]")
        return self


class HandoverSpec(SpecModel):
    """A re-split of R̄/R̂ inside a phase: at task time ``at`` [s] (``when: time``), or wherever the
    active split nears its singular set (``when: margin``; :class:`~flatforce.Handover`)."""

    at: Annotated[float, Field(gt=0)] | None = None
    controlled_forces: Literal["auto"] | list[str] = "auto"
    when: Literal["time", "margin"] = "time"
    hysteresis: NonNegative = 0.25
    min_dwell: NonNegative = 0.0
    floor: NonNegative = 0.02
    candidates: list[list[str]] | None = None

    @model_validator(mode="after")
    def _when(self):
        if self.when == "time" and self.at is None:
            raise ValueError("a handover at a time needs 'at' [s] (or when: margin)")
        if self.when == "margin" and (self.at is not None or self.controlled_forces != "auto"):
            raise ValueError("when: margin chooses the times and the splits: leave 'at' and 'controlled_forces' out")
        return self


class SelectSpec(SpecModel):
    """How an atlas picks its chart (:class:`~flatforce.model.atlas.Select`)."""

    margin: Literal["tangent"] = "tangent"
    hysteresis: NonNegative = 0.25
    min_dwell: NonNegative = 0.0
    floor: NonNegative = 0.05
    schedule: Literal["plan"] = "plan"


class AtlasSpec(SpecModel):
    """A phase's alternative output sets: ``atlas: [[rows of chart 1], [rows of chart 2], …]``,
    each n − r rows of the deck, chosen along the plan by their margins (``select``)."""

    atlas: Annotated[list[Annotated[list[str], Field(min_length=1)]], Field(min_length=1)]
    select: SelectSpec = SelectSpec()


class PhaseSpec(SpecModel):
    """One phase: its constraint rows, output rows, tracked force rows and gains."""

    name: str
    until: UntilSpec | None = None
    constraints: list[str] = []
    outputs: list[str] | AtlasSpec = []
    controlled_forces: Literal["auto"] | list[str] = "auto"
    gains: GainsSpec | None = None
    impact: Literal["plastic"] | None = None
    handover: HandoverSpec | None = None
    targets: dict[str, list[float] | Literal["at_switch"]] | None = None


class ToleranceSpec(SpecModel):
    """How close to 0 a switch's conditions must hold (:class:`~flatforce.SwitchTolerance`, whose
    defaults these are)."""

    value: NonNegative = SwitchTolerance.value
    velocity: NonNegative = SwitchTolerance.velocity
    acceleration: NonNegative = SwitchTolerance.acceleration
    force: NonNegative = SwitchTolerance.force
    tau_jump: NonNegative = SwitchTolerance.tau_jump
    contact: NonNegative = SwitchTolerance.contact


class SwitchingSpec(SpecModel):
    """``strict``: ``run`` checks every phase and switch first and refuses a failing task;
    ``warn``: runs anyway and records the problems as warnings; ``off``: no checks."""

    continuity: Literal["strict", "warn", "off"] = "strict"
    tolerance: ToleranceSpec = ToleranceSpec()

    @field_validator("continuity", mode="before")
    @classmethod
    def _off(cls, v):
        return "off" if v is False else v  # YAML 1.1 reads a bare `off` as false


class ConfigSpec(SpecModel):
    """The whole file."""

    name: str | None = None
    robot: RobotSpec
    constraints: list[FunctionSpec] = []
    outputs: list[FunctionSpec] = []
    functions: list[FunctionSpec] = []
    phases: list[PhaseSpec] | None = None
    switching: SwitchingSpec = SwitchingSpec()
    actuation: ActuationSpec = ActuationSpec()
    controlled_forces: Literal["auto"] | list[str] = "auto"
    reference: ReferenceSpec
    gains: GainsSpec
    simulation: SimulationSpec
    plant: PlantSpec = PlantSpec()
    force_feedback: ForceFeedbackSpec | None = None
    compensation: CompensationSpec = CompensationSpec()
    plan: PlanSpec = PlanSpec()
    output: OutputSpec = OutputSpec()

    @model_validator(mode="after")
    def _phased(self):
        if self.phases is None:
            if self.functions:
                raise ValueError("functions: the deck of a phased task goes with phases (without phases, use "
                                 "constraints and outputs)")  # fmt: skip
            return self
        given = [k for k in ("constraints", "outputs") if getattr(self, k)]
        if given:
            raise ValueError(f"with phases, declare every function once under functions and name its rows in the "
                             f"phases; {given} go there")  # fmt: skip
        if not self.functions:
            raise ValueError("phases need functions: the deck of holonomic functions the phases name")
        if not self.phases:
            raise ValueError("phases: give at least one phase")
        if self.controlled_forces != "auto":
            raise ValueError("with phases, controlled_forces is given per phase")
        if self.force_feedback is not None:
            raise ValueError("force_feedback is not supported with phases yet")
        p = self.plant
        if (p.friction or p.saturation is not None or p.noise != NoiseSpec() or p.delay) and self.simulation.engine == "own":
            raise ValueError("plant: with phases the plant's model errors (mass_scale, com_offset, constraint_offsets, "
                             "constraint_tilt) are supported, its running effects (friction, saturation, noise, delay) "
                             "not yet")  # fmt: skip
        return self

    @field_validator("name")
    @classmethod
    def _name(cls, v):
        if v is not None and not re.fullmatch(r"[A-Za-z0-9_.-]+", v):
            raise ValueError("name may use letters, digits, '_', '-' and '.' only (it names files)")
        return v


# ---------------------------------------------------------------- loading
#: PyYAML's safe loader, on libyaml's parser where the wheel has it (the same safe constructor: no
#: tags, no code; about ten times faster than the pure-Python parser)
_SAFE = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def safe_load(text: str):
    """``yaml.safe_load`` on :data:`_SAFE`."""
    return yaml.load(text, Loader=_SAFE)


class _LineIndex:
    """Key path → line number, from yaml's node tree (for error messages), composed on the
    first question (a valid config asks none)."""

    def __init__(self, text: str):
        self.text, self._root = text, None

    @property
    def root(self):
        if self._root is None:
            try:
                self._root = yaml.compose(self.text, Loader=_SAFE)
            except yaml.YAMLError:
                self._root = False
        return self._root or None

    def line(self, path: Sequence) -> int | None:
        node = self.root
        line = None
        for key in path:
            if isinstance(node, yaml.MappingNode):
                for k, v in node.value:
                    if k.value == str(key):
                        line, node = k.start_mark.line + 1, v
                        break
                else:
                    return line
            elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
                node = node.value[key]
                line = node.start_mark.line + 1
            else:
                return line
        return line


def format_path(path: Sequence) -> str:
    out = ""
    for k in path:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out


def _clean_loc(loc: Sequence, raw: Any) -> list:
    """Drop pydantic's union-tag and type entries from an error location."""
    out, node = [], raw
    for k in loc:
        if isinstance(node, Mapping) and k in node:
            out.append(k)
            node = node[k]
        elif isinstance(node, list) and isinstance(k, int) and k < len(node):
            out.append(k)
            node = node[k]
        elif isinstance(k, str) and (k in _TAGS or "[" in k or k in _TYPE_WORDS):
            continue  # a discriminator tag or a union member name
        else:
            out.append(k)
            node = None
    return out


_TAGS = set(fn.KINDS) | set(signals.SIGNALS)
_MAX_PROBLEMS = 10


def _is_union_echo(err) -> bool:
    """A union member's complaint about a value another member was meant for: 'Input should be
    a valid number' about a mapping (a signal's real problem is inside it), "Input should be
    'auto'" about anything but a string (``forces: {row: signal}`` beside ``forces: auto``), a
    mapping's or a list's member about a scalar; shown only alone.  The member ends the error's
    path (pydantic names the union's members there: float, literal['auto'], dict[...],
    tagged-union[...])."""
    last, given = (err["loc"] or [None])[-1], err.get("input")
    if not (isinstance(last, str) and (last.split("[")[0] in _TYPE_WORDS or last.startswith("literal["))):
        return False  # a field's own problem inside a member (a missing or unknown key)
    if last.startswith("literal["):
        return not isinstance(given, str)
    if last.split("[")[0] in {"float", "int", "str", "bool"}:
        return isinstance(given, (dict, list))
    return not isinstance(given, (dict, list))  # a mapping's or a list's member about a scalar


_TYPE_WORDS = {"float", "int", "str", "list", "dict", "function-after", "tagged-union", "union"}


@dataclass
class Config:
    """A validated config: the schema object, the raw data and where it came from."""

    spec: ConfigSpec
    raw: dict
    path: Path | None
    name: str

    @property
    def base_dir(self) -> Path:
        return self.path.parent if self.path else Path.cwd()

    # ---------------- building
    def build_robot(self) -> Robot:
        rs = self.spec.robot
        try:
            if rs.urdf is not None:
                urdf = Path(rs.urdf)
                if not urdf.is_absolute():
                    urdf = self.base_dir / urdf
                pkg = [str(self.base_dir / p) for p in rs.package_dirs] if rs.package_dirs else None
                robot = Robot.from_urdf(urdf, pkg, rs.root or "fixed", rs.gravity, rs.locked_joints or None)
            else:
                robot = Robot.from_example_robot_data(rs.example_robot_data, rs.root, rs.gravity, rs.locked_joints or None)
            if rs.frames:
                robot = robot.with_frames({name: (fs.parent, fs.position, fs.rotation.value() if fs.rotation else None)
                                           for name, fs in rs.frames.items()})  # fmt: skip
        except FlatforceError as exc:
            raise ConfigError(f"robot: {exc}") from None
        jd = rs.joint_dynamics
        if isinstance(jd, dict):
            jd = {k: v.model_dump(exclude_none=True) for k, v in jd.items()}
        try:
            return with_joint_dynamics(robot, jd)
        except FlatforceError as exc:
            raise ConfigError(f"robot.{exc}") from None

    def law_settings(self) -> dict:
        """The law's joint-dynamics compensation (``compensation:``): rest_speed and
        damping_timestep, defaulted for the engine (MuJoCo integrates damping implicitly over
        its timestep and its velocities are never exactly 0)."""
        c, s = self.spec.compensation, self.spec.simulation
        mj = s.engine == "mujoco"
        return {"rest_speed": c.rest_speed if c.rest_speed is not None else (1e-5 if mj else 0.0),
                "damping_timestep": c.damping_timestep if c.damping_timestep is not None else (s.mujoco.timestep if mj else 0.0)}

    def build_system(self, robot: Robot | None = None) -> ConstrainedSystem:
        robot = robot or self.build_robot()
        s = self.spec
        funcs = {}
        for section in ("constraints", "outputs"):
            built = []
            for i, f in enumerate(getattr(s, section)):
                if section == "constraints" and f.period is not None:
                    raise ConfigError(f"constraints[{i}] ({f.name}).period: a period goes on an output (a row whose "
                                      f"error wraps); a constraint row is held at 0")  # fmt: skip
                try:
                    func = build_function(f)
                    func.bind(robot)  # resolve names now, to report the key path
                except FlatforceError as exc:
                    raise ConfigError(f"{section}[{i}] ({f.name}): {exc}") from None
                built.append(func)
            funcs[section] = built
        try:
            act = s.actuation
            if act.matrix is not None:
                actuated = Actuation.from_matrix(robot, act.matrix, act.names)
            else:
                actuated = act.active
        except FlatforceError as exc:
            raise ConfigError(f"actuation: {exc}") from None
        try:
            return ConstrainedSystem(robot, funcs["constraints"], funcs["outputs"], actuated, s.controlled_forces)
        except FlatforceError as exc:
            raise ConfigError(str(exc)) from None

    @property
    def phased(self) -> bool:
        return self.spec.phases is not None

    def build_task(self, robot: Robot | None = None, reference=None, frictionless_contacts: bool = False,
                   schedules: dict | None = None):  # fmt: skip
        """The :class:`~flatforce.Task` of ``functions:`` and ``phases:``, read from YAML into the
        model's phases and assembled in one pass (:func:`~flatforce.assemble_task`: handovers,
        atlases, ``at_switch`` targets from ``reference``).  ``frictionless_contacts``: its sliding
        contacts without their friction (the model of a law that ignores it).  ``schedules``:
        {phase name: [(chart, t_end), …]}, an atlas phase's fixed chart segments (None: the phase
        runs in its reference chart, as it is planned)."""
        from ..model.assembly import assemble_task
        from ..model.sliding import frictionless

        robot = robot or self.build_robot()
        s = self.spec
        funcs = []
        for i, f in enumerate(s.functions):
            try:
                func = build_function(f)
                bound = func.bind(robot)  # resolve names now, to report the key path
            except FlatforceError as exc:
                raise ConfigError(f"functions[{i}] ({f.name}): {exc}") from None
            funcs.append(frictionless(bound) if frictionless_contacts else func)
        phases = [self._phase(i, ph, (schedules or {}).get(ph.name)) for i, ph in enumerate(s.phases)]
        values = None if reference is None else _values_of(reference)
        try:
            act = s.actuation
            actuated = Actuation.from_matrix(robot, act.matrix, act.names) if act.matrix is not None else act.active
            return assemble_task(robot, funcs, phases, actuated, values=values)
        except FlatforceError as exc:
            raise ConfigError(f"phases: {exc}") from None

    def _phase(self, i: int, ph, schedule=None):
        """``phases[i]`` as a model :class:`~flatforce.Phase` (its handover and atlas as data)."""
        from ..model.assembly import Handover
        from ..model.atlas import Atlas, Select
        from ..model.task import Phase

        until = None if ph.until is None else {k: v for k, v in ph.until.model_dump().items() if v is not None}
        try:
            gains = None if ph.gains is None else ph.gains.build()
        except FlatforceError as exc:
            raise ConfigError(f"phases[{i}].gains: {exc}") from None
        outputs = ph.outputs
        if isinstance(outputs, AtlasSpec):
            ref = self.spec.reference.chart
            try:
                outputs = Atlas(outputs.atlas, None if ref is None else tuple(ref), Select(**outputs.select.model_dump()))
            except FlatforceError as exc:
                raise ConfigError(f"phases[{i}].outputs: {exc}") from None
            if schedule is not None:
                outputs = outputs.scheduled(schedule)
        h = ph.handover
        handover = False if h is None else Handover(h.at, h.controlled_forces, h.when, h.hysteresis, h.min_dwell, h.floor,
                                                    None if h.candidates is None else tuple(map(tuple, h.candidates)))  # fmt: skip
        if h is not None and h.when == "margin" and schedule is not None:
            handover = handover.scheduled(schedule)
        return Phase(ph.name, until, ph.constraints, outputs, ph.controlled_forces, gains, ph.impact, handover=handover,
                     targets=ph.targets)  # fmt: skip

    def atlas_of(self, name: str):
        """The :class:`~flatforce.model.atlas.Atlas` of phase ``name`` (unscheduled)."""
        i = [ph.name for ph in self.spec.phases].index(name)
        return self._phase(i, self.spec.phases[i]).outputs

    def handover_of(self, name: str):
        """The :class:`~flatforce.Handover` of phase ``name`` (unscheduled)."""
        i = [ph.name for ph in self.spec.phases].index(name)
        return self._phase(i, self.spec.phases[i]).handover

    def margin_handover_phases(self) -> list[str]:
        """The names of the phases whose split is handed over by margin."""
        return [ph.name for ph in self.spec.phases or () if ph.handover is not None and ph.handover.when == "margin"]

    def atlas_phases(self) -> list[str]:
        """The names of the phases whose outputs are an atlas."""
        return [ph.name for ph in self.spec.phases or () if isinstance(ph.outputs, AtlasSpec)]

    def switch_tolerance(self):
        return SwitchTolerance(**self.spec.switching.tolerance.model_dump())

    def build_plant(self, system: ConstrainedSystem):
        """The plant: ``system`` itself, or a :class:`~flatforce.sim.perturbation.PerturbedPlant`."""
        p = self.spec.plant
        if p == PlantSpec():
            return system
        from ..sim.perturbation import perturbed_plant

        try:
            return perturbed_plant(
                system, mass_scale=p.mass_scale, com_offset=p.com_offset, constraint_offsets=p.constraint_offsets,
                constraint_tilt=p.constraint_tilt, friction={k: (v.viscous, v.coulomb) for k, v in p.friction.items()},
                friction_smoothing=p.friction_smoothing, saturation=p.saturation,
                noise={k: v for k, v in p.noise.model_dump().items() if v}, seed=p.seed, delay=p.delay,
            )  # fmt: skip
        except FlatforceError as exc:
            raise ConfigError(f"plant: {exc}") from None

    def build_force_feedback(self):
        """The :class:`~flatforce.ForceFeedback` of ``force_feedback:``, or None."""
        fb = self.spec.force_feedback
        if fb is None:
            return None
        from ..law.feedback import ForceFeedback

        return ForceFeedback(fb.kp, fb.ki, fb.i_max)

    def build_reference(self) -> rf.Reference:
        r = self.spec.reference
        forces = {} if r.forces == "auto" else r.forces  # auto: chosen by the Job (flatforce.planning.distribution)
        try:
            return rf.Reference(
                {k: build_signal(v) for k, v in r.outputs.items()},
                {k: build_signal(v) for k, v in forces.items()},
            )
        except FlatforceError as exc:
            raise ConfigError(f"reference: {exc}") from None

    def build_gains(self) -> Gains:
        try:
            return self.spec.gains.build()
        except FlatforceError as exc:
            raise ConfigError(f"gains: {exc}") from None


def _values_of(reference):
    """``values(row, t)``: the reference's value of an output row at task time t [s], a float, or
    an array of them at an array of times (a KeyError for a row it has no signal for)."""

    def values(row: str, t):
        r = reference.outputs[row].derivatives(t)[0]
        return r if getattr(r, "ndim", 0) else float(r)

    return values


def set_path(data: dict, dotted: str, value_text: str) -> None:
    """Apply one ``--set key.path=value`` (value parsed as YAML, so 2, [1, 2] and names work).

    A key with dots (a force row such as ``HR_FOOT.z``) is reached as written,
    ``reference.forces.HR_FOOT.z``, where the mapping has that key, or has keys with dots beside
    it (a new row of ``reference.forces``); else quoted in brackets, ``reference.forces["a.b"]``."""
    try:
        value = safe_load(value_text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {dotted}: value {value_text!r} is not valid YAML: {exc}") from None
    parts: list = []
    plain: list[bool] = []  # (a bare name between dots, which may join its neighbours into one key)
    # key.path, [index], or ["a key with dots"] / ['...'] (force rows such as HR_FOOT.z)
    for token in re.findall(r"\[\"[^\"]*\"\]|\['[^']*'\]|\[\d+\]|[^.\[\]]+", dotted):
        if token.startswith("[\"") or token.startswith("['"):
            parts.append(token[2:-2])
        else:
            parts.append(int(token[1:-1]) if token.startswith("[") else token)
        plain.append(not token.startswith("["))
    if not parts:
        raise ConfigError(f"--set: empty key path in {dotted!r}")
    parts = _dotted_keys(data, parts, plain)
    node = data
    for i, key in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(key, int):
            if not isinstance(node, list) or key >= len(node):
                raise ConfigError(f"--set {dotted}: {format_path(parts[: i + 1])} does not exist")
            node = node[key]
        else:
            if not isinstance(node, dict):
                raise ConfigError(f"--set {dotted}: {format_path(parts[:i])} is not a mapping")
            node = node.setdefault(key, [] if isinstance(nxt, int) else {})
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ConfigError(f"--set {dotted}: index {last} does not exist")
        node[last] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise ConfigError(f"--set {dotted}: {format_path(parts[:-1])} is not a mapping")


def _dotted_keys(data, parts: list, plain: list[bool]) -> list:
    """``parts`` with runs of bare names joined by dots where the config means one key (see
    :func:`set_path`): at each mapping on the way, the longest run that is a key of it; else, the
    whole run when that mapping's keys have dots (row names: ``reference.forces``)."""
    out, node, i = [], data, 0
    while i < len(parts):
        j = i + 1
        while j < len(parts) and plain[j] and plain[j - 1] and isinstance(parts[j], str):
            j += 1  # parts[i:j]: the run of bare names from i
        key = parts[i]
        if isinstance(node, dict) and plain[i] and isinstance(key, str) and j > i + 1:
            runs = [".".join(parts[i:k]) for k in range(j, i + 1, -1)]
            hit = next((r for r in runs if r in node), None)
            if hit is None and key not in node and any(isinstance(k, str) and "." in k for k in node):
                hit = runs[0] if j == len(parts) else None  # (a new row name: the run to the end)
            if hit is not None:
                key, i = hit, i + hit.count(".")
        out.append(key)
        node = node.get(key) if isinstance(node, dict) else (node[key] if isinstance(node, list) and isinstance(key, int)
                                                             and key < len(node) else None)  # fmt: skip
        i += 1
    return out


def load_config(path: str | Path | None = None, text: str | None = None, overrides: Sequence[str] = ()) -> Config:
    """Read, override and validate a config file (or YAML text).

    Raises:
        ConfigError: with the key path and line of the first problem.
    """
    p = Path(path) if path is not None else None
    if text is None:
        if p is None:
            raise ConfigError("no config given")
        if not p.is_file():
            raise ConfigError(f"config file not found: {p}")
        text = p.read_text(encoding="utf-8")
    try:
        raw = safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{p or 'config'}: malformed YAML{where}: {problem}") from None
    if raw is None:
        raise ConfigError(f"{p or 'config'}: the file is empty")
    if not isinstance(raw, dict):
        raise ConfigError(f"{p or 'config'}: the top level must be a mapping of keys, got {type(raw).__name__}")
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set takes key.path=value, got {item!r}")
        key, val = item.split("=", 1)
        set_path(raw, key.strip(), val)
    lines = _LineIndex(text)
    try:
        spec = ConfigSpec.model_validate(raw)
    except ValidationError as exc:
        def rank(e):  # real problems first; within a union, the member the input was meant for
            return (_is_union_echo(e), e["type"] == "missing", -len(e["loc"]))

        errors = sorted(exc.errors(), key=rank)
        problems, seen = [], set()
        for err in errors:
            loc = _clean_loc(err["loc"], raw)
            line = lines.line(loc)
            where = f" (line {line})" if line else ""
            msg = re.sub(r" or (instance of \w+|object to extract fields from)", "",  # (our schema's class names; pydantic's
                         err["msg"].removeprefix("Value error, "))  # words for a model's input)  # fmt: skip
            if err["type"] == "extra_forbidden":
                msg = "unknown key"
            elif err["type"] == "union_tag_invalid":
                msg = f"unknown type {err.get('input', {}).get('type')!r}; expected one of {err['ctx']['expected_tags']}"
            elif err["type"] == "union_tag_not_found":  # a signal's (a number, or a mapping with a type) or a function's
                signal = bool(loc) and (loc[0] == "reference" or "terms" in loc)
                kinds = sorted(signals.SIGNALS if signal else fn.KINDS)
                msg = f"{err.get('input')!r} has no 'type' (one of {', '.join(kinds)})" + ("; or give a number" if signal else "")
            elif err["type"] == "model_attributes_type" and loc and loc[0] == "reference" and len(loc) > 2:
                msg = (f"{err.get('input')!r} is not a signal: give a number or a mapping with a type (one of "
                       f"{', '.join(sorted(signals.SIGNALS))})")  # fmt: skip
            text = f"{format_path(loc) or 'config'}{where}: {msg}"
            if text not in seen and not (problems and _is_union_echo(err)):
                seen.add(text)
                problems.append(text)
        shown = problems[:_MAX_PROBLEMS]
        more = f"\n  ... and {len(problems) - len(shown)} more" if len(problems) > len(shown) else ""
        if len(shown) == 1:
            raise ConfigError(shown[0]) from None
        raise ConfigError(f"{len(problems)} problems:\n  " + "\n  ".join(shown) + more) from None
    name = spec.name or (p.stem if p else "run")
    return Config(spec, raw, p, name)
