"""A config turned into objects — system, reference, gains, a consistent initial state,
controller, plant — in one pass down the layers (:meth:`Job.from_config`): the one place the
command line, notebooks and scripts share.

    job = Job.from_file("configs/paper_full.yaml")
    result = job.simulate()
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError, FlatforceError, GainsError
from ..law.controller import FlatController
from ..law.phased import PhasedController, default_splits
from ..model.task import Task, switch_steps
from ..planning.switching import check_task
from ..law.reference import Reference
from ..model.chart import project_state, solve_configuration
from ..model.joint_dynamics import JointDynamics, with_joint_dynamics
from ..model.sliding import frictionless, sliding_contacts
from ..model.structure import Structure
from ..model.system import ConstrainedSystem
from ..planning.parametrization import Plan, TaskPlan, phase_starts, plan, plan_task
from ..sim.result import SimulationResult
from ..sim.simulate import simulate
from .config import Config, load_config


@dataclass
class Job:
    """Everything one config describes, built and checked."""

    config: Config
    system: ConstrainedSystem
    plant: object  # the ConstrainedSystem itself, or a PerturbedPlant
    reference: Reference
    controller: FlatController
    q0: np.ndarray
    v0: np.ndarray
    structure0: Structure
    info: dict = field(default_factory=dict)

    @classmethod
    def from_file(cls, path: str | Path, overrides=()) -> Job:
        return cls.from_config(load_config(path, overrides=overrides))

    @classmethod
    def from_config(cls, cfg: Config) -> Job:
        """Assemble the config's objects in one pass down the layers; each step is given only
        what it needs, and a step's error names the config key it came from."""
        if cfg.phased:
            return cls._from_phased(cfg)
        system = cfg.build_system()                                  # 1. model: robot, φ, ψ, P
        reference, gains = cfg.build_reference(), cfg.build_gains()  # 2. what the law tracks, how
        q0, v0 = initial_state_from_config(cfg, system, reference)   # 3. a start on φ = 0
        st = _structure_at_start(system, q0)                         #    (the model's rank conditions)
        info = {}
        if cfg.spec.reference.forces == "auto":                      # 4. λ̂_ref from the plan, if asked
            reference, info["distribution"] = _distribute(cfg, system, reference, q0, st)
        ctrl = _controller(cfg, system, reference, gains, q0)        # 5. the law
        plant = cfg.build_plant(system)                              # 6. the plant, and its start
        if plant is not system and _starts_on(cfg, plant.system, q0):  # the real robot starts on the real constraint
            q0, v0 = project_state(plant.system, q0, v0)
        return cls(cfg, system, plant, reference, ctrl, q0, v0, st, info)

    @classmethod
    def _from_phased(cls, cfg: Config) -> Job:
        """The same pass for a phased config: the task (one system per phase; an atlas phase
        first planned in its reference chart and scheduled, :func:`_schedule_atlases`), the
        reference on the task clock and the gains, the start on phase 0's constraints, each
        phase's start (only when an automatic split depends on q), the phased law; the plant is
        the task."""
        reference, gains = cfg.build_reference(), cfg.build_gains()  # 2. what the law tracks, how
        task = cfg.build_task(reference=reference)                   # 1. model: one system per phase
        info, schedules = {}, None                                   #    (at_switch targets from the reference)
        if cfg.atlas_phases():                                       #    an atlas: its charts fixed on the plan
            reference, schedules, info["atlas"], info["path_start"] = _schedule_atlases(cfg, task, reference, gains)
            task = cfg.build_task(reference=reference, schedules=schedules)
        if cfg.margin_handover_phases():                             #    a handover by margin: its times on the plan
            hand, info["handover"], path0 = _schedule_handovers(cfg, task, reference, gains)
            info.setdefault("path_start", path0)
            schedules = {**(schedules or {}), **hand}
            task = cfg.build_task(reference=reference, schedules=schedules)
        if cfg.atlas_phases():
            used = set(task.rows("outputs"))  # the reference chart's own rows stay in the schedule's report
            reference = Reference({r: sg for r, sg in reference.outputs.items() if r in used}, reference.forces)
        plant_task, task = task, _law_task(cfg, task, reference, schedules)  # the law's own model (compensation)
        guess = info.pop("path_start", None)  # an atlas: the path's branch at t = 0
        ctrl, q0, v0 = _phased_law(cfg, task, reference, gains, guess=guess)  # 3.-4. the start, the law
        st = _structure_at_start(task.phases[0].system, q0, ctrl.splits[0])
        plant = cfg.build_plant(plant_task)                          # 5. the plant: the task, or a perturbed one
        if plant is not plant_task:  # the real robot starts on the real (plant's) constraints
            q0, v0 = project_state(plant.system.phases[0].system, q0, v0)
        return cls(cfg, plant_task, plant, ctrl.reference, ctrl, q0, v0, st, info)  # (with the handovers' forces)

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def task(self) -> Task | None:
        """The :class:`~flatforce.Task` of a phased config (None otherwise)."""
        return self.system if isinstance(self.system, Task) else None

    @property
    def phases(self) -> list[PhaseRows]:
        """Each phase the run reaches: name, t_start, t_end [s] (the last ends with the run),
        constraint_rows, output_rows, tracked_rows.  An unphased config is one phase."""
        s = self.config.spec.simulation
        if self.task is None:
            sysm = self.system
            return [PhaseRows("main", 0.0, s.duration, sysm.constraint_rows, sysm.output_rows, self.controller.split.hat_names)]
        return [PhaseRows(p.name, p.t_start, min(p.t_end, s.duration), p.constraint_rows, p.output_rows,
                          self.controller.splits[k].hat_names)
                for k, p in enumerate(self.task.phases) if p.t_start < s.duration]  # fmt: skip

    def mujoco_plant(self):
        """The MuJoCo plant of the config's system or task (``simulation.mujoco`` settings), with
        the plant's model errors when ``plant:`` gives some."""
        return _mujoco_plant(self.config, self.plant)  # a PerturbedPlant: its model errors built in, its running effects kept

    def simulate(self, progress: bool = False) -> SimulationResult:
        s = self.config.spec.simulation
        controller = self.controller
        if s.on_contact_loss == "adapt":  # a fresh law that re-forms itself on a loss (a task's: one per phase)
            from ..planning.adapt import adaptive

            controller = adaptive(controller)
        stop_on_loss = s.stop_on_contact_violation if s.on_contact_loss is None else s.on_contact_loss == "stop"
        if s.engine == "mujoco":
            return simulate(self.mujoco_plant(), controller, self.q0, self.v0, s.duration, s.control_period or s.dt,
                            max_violation=s.max_violation, record_every=s.record_every, progress=progress,
                            max_error=s.max_error, stop_on_contact_violation=stop_on_loss,
                            on_contact_loss=s.on_contact_loss)  # fmt: skip
        extra = {"max_velocity_violation": s.max_velocity_violation,
                 "contact_tol": self.config.spec.switching.tolerance.contact} if self.task is not None else {}  # fmt: skip
        return simulate(
            self.plant, controller, self.q0, self.v0, s.duration, s.dt,
            control_period=s.control_period, baumgarte=s.baumgarte, projection=s.projection,
            max_violation=s.max_violation, min_margin=s.min_margin, record_every=s.record_every,
            progress=progress, stop_on_contact_violation=stop_on_loss, max_error=s.max_error,
            on_contact_loss=s.on_contact_loss, **extra,
        )  # fmt: skip

    def plan_times(self) -> np.ndarray:
        return plan_times(self.config)

    def atlas_report(self, tplan: TaskPlan | None = None) -> dict:
        """{atlas or margin-handover phase: its schedule as a dict}: the chart (or split) segments
        (the active margin, the best alternative), the switches (margins, an atlas's kick gain,
        dwell, and with ``tplan`` the jump at the planned state and its sensitivity to error),
        an atlas's transfer residuals and dwell warnings (:mod:`flatforce.planning.atlas`)."""
        from ..planning.atlas import switch_report

        out = {}
        for kind in ("atlas", "handover"):  # a handover by margin: its candidate splits as the charts
            for name, sched in self.info.get(kind, {}).items():
                if tplan is not None:
                    switch_report(self.controller, sched, tplan)
                out[name] = {"kind": kind, **sched.as_dict()}
        return out

    def check_task(self) -> tuple[TaskPlan, list[str]]:
        """A phased config's plan and its problems, one line each (:func:`~flatforce.planning.switching.check_task`)."""
        tp = self.plan()
        return tp, check_task(self.controller, tp, self.config.switch_tolerance(), self.config.spec.simulation.min_margin)

    def plan(self) -> Plan | TaskPlan:
        if self.task is not None:
            return plan_task(self.controller, self.plan_times(), q_guess=self.q0,
                             branch=self.config.spec.simulation.initial.branch or None)  # fmt: skip
        return plan(
            self.system, self.reference, self.plan_times(), q_guess=self.q0,
            branch=self.config.spec.simulation.initial.branch or None, split=self.controller.split,
            min_margin=0.0,
        )  # fmt: skip


@dataclass(frozen=True)
class PhaseRows:
    """One phase of a job: its name, [t_start, t_end] [s] and rows."""

    name: str
    t_start: float
    t_end: float
    constraint_rows: list[str]
    output_rows: list[str]
    tracked_rows: list[str]

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("name", "t_start", "t_end", "constraint_rows", "output_rows", "tracked_rows")}


def _mujoco_plant(cfg: Config, plant):
    from ..sim.mujoco_plant import MujocoPlant

    try:
        return MujocoPlant(plant, **cfg.spec.simulation.mujoco.params())
    except FlatforceError as exc:
        raise ConfigError(f"simulation.engine: mujoco: {exc}") from None


def mujoco_plant_of(cfg: Config):
    """The config's MuJoCo plant without its law: the plant a :class:`Job` builds (its system or
    task, with ``plant:``'s model errors), from the model alone — no start, no plan, no
    distribution (``export-mujoco``: solo12_crawl's in 0.3 s against 5 s).  A task whose phases
    are an atlas or hand over by margin is planned first (its schedules come from the plan): the
    whole :class:`Job`."""
    if not cfg.phased:
        return _mujoco_plant(cfg, cfg.build_plant(cfg.build_system()))
    if cfg.atlas_phases() or cfg.margin_handover_phases():
        return Job.from_config(cfg).mujoco_plant()
    return _mujoco_plant(cfg, cfg.build_plant(cfg.build_task(reference=cfg.build_reference())))


def _distribute_task(cfg: Config, task: Task, reference: Reference, gains, q0, q_starts) -> Reference:
    """``reference.forces: auto`` of a task: the per-phase LP with ramps and continuity
    (:func:`~flatforce.planning.distribution.distribute_task_forces`), one shape-preserving
    spline per row (a not-a-knot spline overshot the ramps' kinks by 13 N on Talos)."""
    from ..law.signals import Constant, Spline
    from ..planning.distribution import distribute_task_forces

    splits = default_splits(task, q_starts)
    rows = {r for sp in splits for r in sp.hat_names}
    provisional = Reference(reference.outputs, {r: Constant(0.0) for r in rows})
    ctrl = PhasedController(task, provisional, gains, splits=splits)
    d = cfg.spec.reference.distribution
    try:
        samples = distribute_task_forces(ctrl, plan_times(cfg), q_guess=q0, branch=cfg.spec.simulation.initial.branch or None,
                                         ramp=d.ramp, smooth=d.smooth, pyramid=d.pyramid)  # fmt: skip
    except FlatforceError as exc:
        raise ConfigError(f"reference.forces: {exc}") from None
    forces = {}
    for r, (t, val) in samples.items():
        keep = np.r_[True, np.diff(t) > 1e-12]  # a switch time is the end of one phase and the start of the next
        forces[r] = Spline.pchip(t[keep], val[keep]) if keep.sum() > 1 else Constant(float(val[0]))  # no overshoot at the ramps
    return Reference(reference.outputs, forces)


def _handover_forces(cfg: Config, task: Task, reference: Reference, gains, q0, q_starts):
    """(reference, gains, phase_forces) of a task, with the signal of every row that a handover
    newly tracks and that has none: the constant λ_plan(T), the force the old split's plan has
    there, so that τ̄ is continuous on the plan (the flat parametrization of the phases before,
    with placeholders).  A handover by margin's newly tracked rows always take it, in their
    phase only (``phase_forces`` {phase: {row: Constant}}, in time order: each from the plan with
    the ones before)."""
    from ..law.signals import Constant

    splits = default_splits(task, q_starts)
    missing, by_margin = {}, {}
    for k, (ph, spec) in enumerate(zip(task.phases, task.specs)):
        if spec.handover and k:
            new = [r for r in splits[k].hat_names if r not in splits[k - 1].hat_names]
            if k in task.margin_handovers:
                by_margin[k] = new
            elif [r for r in new if r not in reference.forces]:
                missing[k] = [r for r in new if r not in reference.forces]
    if not missing and not by_margin:
        return reference, gains, {}
    rows = {r for new in missing.values() for r in new}
    provisional = Reference(reference.outputs, {**reference.forces, **{r: Constant(0.0) for r in rows if r not in reference.forces}})
    branch = cfg.spec.simulation.initial.branch or None

    def plan_before(k, phase_forces):
        ctrl = PhasedController(task, provisional, gains, splits=splits, phase_forces=phase_forces)
        times = plan_times(cfg)
        tp = plan_task(ctrl, times, q_guess=q0, branch=branch)
        if k - 1 >= len(tp.phases) or not tp.phases[k - 1].t.size:
            if tp.complete and task.phases[k].t_start > times[-1]:  # the run ends before the handover: never used
                return lambda r: Constant(0.0)
            raise ConfigError(f"phases: the handover into {task.phases[k].name!r} (t = {task.phases[k].t_start:g} s) has "
                              f"no planned force: the plan stopped before it ({tp.message or 'no sample of the phase before it'})")  # fmt: skip
        p = tp.phases[k - 1]
        return lambda r: Constant(float(p.lam[-1, p.names["constraints"].index(r)]))

    phase_forces: dict[int, dict] = {}
    for k, new in sorted(by_margin.items()):
        force = plan_before(k, phase_forces)
        phase_forces[k] = {r: force(r) for r in new}
    forces = dict(reference.forces)
    if missing:
        for k, new in missing.items():
            force = plan_before(k, phase_forces)
            forces.update({r: force(r) for r in new})
    return Reference(reference.outputs, forces), gains, phase_forces


def _starts_on(cfg: Config, plant_system, q0) -> bool:
    """Whether the start is projected onto the plant's constraints (its model errors moved them):
    always with the bilateral plant; with a unilateral one (``on_contact_loss: continue | adapt``)
    unless every row off its constraint is a declared contact whose real surface lies below the
    robot (it starts apart: a table lower than the config says)."""
    if cfg.spec.simulation.on_contact_loss not in ("continue", "adapt"):
        return True
    from ..model.contacts import gap_weights

    phi, row = plant_system.constraint_value(q0), 0
    for f in plant_system.constraints:
        val = phi[row : row + f.dim]
        row += f.dim
        if np.abs(val).max(initial=0.0) <= 1e-12:
            continue
        if getattr(f, "contact", None) is None or float(gap_weights(f) @ val) <= 0.0:
            return True
    return False


def _structure_at_start(system, q0, split=None) -> Structure:
    """The system's structure at the initial state; a singular one is a config error."""
    st = system.structure(q0, split)
    try:
        st.raise_if_singular()
    except FlatforceError as exc:
        raise ConfigError(f"simulation.initial: the initial state is singular: {exc}") from None
    return st


def _phased_law(cfg: Config, task: Task, reference: Reference, gains, at_reference: bool = False, guess=None):
    """(the phased law, q0, v0) of a task: the start on phase 0's constraints, each phase's start
    (if a split needs it), ``reference.forces: auto``, the handovers' forces, the switches on the
    (control) grid.  ``at_reference``: the provisional law a schedule plans with (the start at the
    reference, the force signals of rows it does not track left out)."""
    s = cfg.spec.simulation
    try:
        first = task.phases[0]
        ref0 = Reference({r: reference.outputs[r] for r in first.output_rows if r in reference.outputs}, {})
        q0, v0 = initial_state_from_config(cfg, first.system, ref0, at_reference, guess)  # a start on phase 0's φ = 0
        q_starts = phase_starts(task, reference, q0)                 # (each phase's start, if a split needs it)
        if at_reference or cfg.margin_handover_phases():  # a provisional law (a schedule's plan), or a handover by
            #   margin: the rows that might have been tracked first, or later, need no phase that tracks them
            tracked = {r for sp in default_splits(task, q_starts) for r in sp.hat_names}
            reference = Reference(reference.outputs, {r: f for r, f in reference.forces.items() if r in tracked})
        if cfg.spec.reference.forces == "auto":                      # λ̂_ref from the plan, with ramps
            reference = _distribute_task(cfg, task, reference, gains, q0, q_starts)
        reference, gains, phase_forces = _handover_forces(cfg, task, reference, gains, q0, q_starts)
        ctrl = PhasedController(task, reference, gains, q_starts=q_starts, min_margin=s.min_margin, phase_forces=phase_forces,
                                **cfg.law_settings())  # fmt: skip
        hold = 0 if s.control_period is None else int(round(s.control_period / s.dt))
        switch_steps(task, 0.0, s.dt, hold, int(round(s.duration / s.dt)))  # switches on the (control) grid
    except GainsError as exc:
        raise ConfigError(f"gains: {exc}") from None
    except ConfigError:
        raise
    except FlatforceError as exc:
        raise ConfigError(str(exc)) from None
    return ctrl, q0, v0


def _grid_plan(cfg: Config, task: Task, reference: Reference, gains):
    """(the law's plan of ``task`` on the plan grid rounded to a multiple of the control period and
    at every tenth interval's midpoint, that step [s], the law's task): what a schedule on the plan
    reads."""
    s = cfg.spec.simulation
    period = s.control_period or s.dt
    law_task = _law_task(cfg, task, reference)
    ctrl, q0, _ = _phased_law(cfg, law_task, reference, gains, at_reference=True)
    step = period * max(1, int(round(plan_times(cfg)[1] / period)))
    n = max(1, int(round(s.duration / step)))
    grid = np.linspace(0.0, n * step, n + 1)
    times = np.sort(np.concatenate([grid, 0.5 * (grid[1:] + grid[:-1])[::10]]))
    return plan_task(ctrl, times, q_guess=q0, branch=s.initial.branch or None), step, law_task


def _on_grid(p, step: float, on: bool = True):
    """The samples of plan phase ``p`` on the grid of ``step`` [s] (or off it: the midpoints)."""
    mask = np.abs(p.t / step - np.round(p.t / step)) < 1e-6
    mask = mask if on else ~mask
    return _Samples(p.t[mask], p.q[mask], p.v[mask], p.a[mask])


def _schedule_handovers(cfg: Config, task: Task, reference: Reference, gains):
    """({phase: [(tracked rows, t_end)]}, {phase: schedule}, q_path0) of the handovers by margin:
    each such phase's split margins along the law's plan of ``task`` (each margin phase in its
    first split: its path is all that counts; :func:`~flatforce.planning.atlas.schedule_handover`)."""
    from ..planning.atlas import schedule_handover

    tp, step, law_task = _grid_plan(cfg, task, reference, gains)
    out, report = {}, {}
    end = cfg.spec.simulation.duration
    for name in cfg.margin_handover_phases():
        k = law_task.origin.index(name)
        if law_task.phases[k].t_start >= end - 1e-12:  # the run ends before it: no handover to schedule
            continue
        if k >= len(tp.phases) or not tp.phases[k].t.size:
            raise ConfigError(f"phases: {name!r}: handover by margin: the plan stopped before it "
                              f"({tp.message or 'no sample of the phase'})")  # fmt: skip
        try:
            report[name], out[name] = schedule_handover(law_task, k, _on_grid(tp.phases[k], step), cfg.handover_of(name))
        except FlatforceError as exc:
            raise ConfigError(f"phases: {exc}") from None
    return out, report, tp.phases[0].q[0]


def _schedule_atlases(cfg: Config, task: Task, reference: Reference, gains):
    """(reference, schedules, report, q_path0) of a task whose ``task`` runs each atlas phase in
    its reference chart: the law's plan (:func:`_grid_plan`), each atlas phase scheduled on it
    (:func:`~flatforce.planning.atlas.schedule_atlas`), every chart's reference carried over into
    ``reference``; ``schedules`` {phase: [(chart, t_end)]} for :meth:`Config.build_task`;
    ``report`` {phase: AtlasSchedule}; ``q_path0`` the path's configuration at t = 0."""
    from ..planning.atlas import schedule_atlas

    for name in cfg.atlas_phases():
        atlas = cfg.atlas_of(name)
        given = [r for c in atlas.charts for r in c if r in reference.outputs and r not in atlas.reference_rows]
        if given:
            raise ConfigError(f"reference.outputs: {given[0]} is a row of an atlas chart of phase {name!r}, whose reference "
                              f"is carried over from reference.chart {list(atlas.reference_rows)}: leave its signal out")  # fmt: skip
    tp, step, law_task = _grid_plan(cfg, task, reference, gains)
    s_end = cfg.spec.simulation.duration
    L0 = gains.Lambda0
    omega = float(np.sqrt(np.linalg.eigvalsh(L0).min() if L0.ndim == 2 else np.min(L0)))  # the slowest ω [rad/s]
    outputs, schedules, report = dict(reference.outputs), {}, {}
    for name in cfg.atlas_phases():
        k = law_task.origin.index(name)
        if law_task.phases[k].t_start >= s_end - 1e-12:  # the run ends before it: it keeps its reference chart
            continue
        atlas = cfg.atlas_of(name)
        ref_rows = list(atlas.reference_rows)
        if k >= len(tp.phases) or (not tp.complete and k == len(tp.phases) - 1):
            raise ConfigError(f"reference.chart {ref_rows}: the plan of phase {name!r} in its reference chart stopped "
                              f"({tp.message or 'no sample of the phase'}): give the reference in a chart that is regular along the path")  # fmt: skip
        p = tp.phases[k]
        try:
            sched = schedule_atlas(law_task, k, _on_grid(p, step), atlas, mid=_on_grid(p, step, on=False), omega=omega)
        except FlatforceError as exc:
            raise ConfigError(f"phases: {exc}") from None
        outputs.update(sched.signals)
        schedules[name], report[name] = sched.segments, sched
    return Reference(outputs, reference.forces), schedules, report, tp.phases[0].q[0]


@dataclass(frozen=True)
class _Samples:
    """Plan samples (t, q, v, a) of one phase."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray


def _law_task(cfg: Config, task: Task, reference, schedules=None) -> Task:
    """The task the law models: ``task`` itself, or with ``compensation: {joint_dynamics: false}``
    its robot without joint dynamics and with ``sliding_friction: false`` its sliding contacts
    frictionless (the plant keeps both; the phases and their switches are the same)."""
    comp = cfg.spec.compensation
    no_jd = not comp.joint_dynamics and JointDynamics.of(task.robot.model).active
    no_sl = not comp.sliding_friction and bool(sliding_contacts(list(task.functions.values())))
    if not (no_jd or no_sl):
        return task
    robot = with_joint_dynamics(task.robot, "none") if no_jd else task.robot
    return cfg.build_task(robot=robot, reference=reference, frictionless_contacts=no_sl, schedules=schedules)


def _controller(cfg: Config, system, reference, gains, q0) -> FlatController:
    """The law: R̄/R̂ fixed at the initial state, the margins of ``simulation.min_margin``, the
    force-feedback loop of ``force_feedback:``."""
    law_system = system
    comp = cfg.spec.compensation
    if not comp.joint_dynamics and JointDynamics.of(system.model).active:
        law_system = system.with_robot(with_joint_dynamics(system.robot, "none"))  # the law knows none
    if not comp.sliding_friction and sliding_contacts(system.constraints):
        law_system = law_system.with_robot(law_system.robot, constraints=[frictionless(f) for f in law_system.constraints])
    try:
        return FlatController(law_system, reference, gains, q_split=q0, min_margin=cfg.spec.simulation.min_margin,
                              force_feedback=cfg.build_force_feedback(), slip_directions=_plan_slip_directions(cfg, law_system, reference, q0),
                              **cfg.law_settings())  # fmt: skip
    except GainsError as exc:
        raise ConfigError(f"gains: {exc}") from None


def _plan_slip_directions(cfg: Config, system, reference, q0, samples: int = 200) -> dict | None:
    """{sliding contact: its distinct sliding directions along the plan} for the automatic R̄
    (None when the split cannot depend on them: no sliding contact, or a split the system fixes).
    The motion of the plan does not depend on R̄: a provisional split plans it."""
    if not sliding_contacts(system.constraints) or system.fixed_split() is not None:
        return None
    from ..planning.friction import sliding_along

    s = cfg.spec.simulation
    split = system.force_split(q0)
    motion = Reference(reference.outputs, {r: 0.0 for r in split.hat_names})  # (the forces move nothing)
    p = plan(system, motion, np.linspace(0.0, s.duration, samples + 1), q_guess=q0,
             branch=s.initial.branch or None, split=split, min_margin=0.0)  # fmt: skip
    out = {}
    for sl in sliding_along(system, p):
        d = np.unique(np.round(sl.direction[np.linalg.norm(sl.direction, axis=1) > 0.5], 2), axis=0)
        if len(d) > 16:  # a curve: 16 of them, evenly around
            d = d[np.argsort(np.arctan2(d[:, 1], d[:, 0]))][np.linspace(0, len(d) - 1, 16).round().astype(int)]
        out[sl.name] = d
    return out


def plan_times(cfg: Config) -> np.ndarray:
    """The grid of ``flatforce plan`` / ``check`` [s]: ``plan.dt`` (default max(dt, duration/2000)),
    at least one step (a run shorter than half a step plans to the step's end)."""
    s = cfg.spec.simulation
    dt = cfg.spec.plan.dt or max(s.dt, s.duration / 2000)
    n = max(1, int(round(s.duration / dt)))
    return np.linspace(0.0, n * dt, n + 1)


def _distribute(cfg: Config, system, reference, q0, st):
    """``reference.forces: auto``: λ̂_ref from :func:`~flatforce.planning.distribution.distribute_forces`
    on the plan grid, as splines."""
    from ..planning.distribution import distribute_forces

    d_spec = cfg.spec.reference.distribution
    s = cfg.spec.simulation
    try:
        d = distribute_forces(system, reference, plan_times(cfg), q_guess=q0, branch=s.initial.branch or None, split=st.split,
                              smooth=d_spec.smooth, pyramid=d_spec.pyramid)  # fmt: skip
        return d.reference(reference.outputs), d
    except FlatforceError as exc:
        raise ConfigError(f"reference.forces: {exc}") from None


def initial_state_from_config(cfg: Config, system: ConstrainedSystem, reference: Reference, at_reference: bool = False,
                              guess=None):  # fmt: skip
    """(q0, v0) on φ = 0 from ``simulation.initial``; ``at_reference``: at ψ_ref(0) instead, from
    its q or q_guess (the start of a plan in an atlas's reference chart, whose rows the initial
    offset need not name); ``guess``: Newton's start instead of ``q_guess`` (an atlas's first
    chart from the reference chart's start: the branch of the path, where a chart such as x on a
    circle has two)."""
    ini = cfg.spec.simulation.initial
    robot = system.robot
    ref0 = Reference(reference.outputs, {})
    try:
        bound = ref0.bind(system.output_rows, [])
    except FlatforceError as exc:
        raise ConfigError(f"reference.outputs: {exc}") from None
    r0 = bound(0.0)
    if guess is not None:
        guess = np.asarray(guess, dtype=float)
    elif ini.q_guess is not None:
        guess = np.asarray(ini.q_guess, dtype=float)
        if guess.shape != (robot.nq,):
            raise ConfigError(f"simulation.initial.q_guess: {guess.size} numbers for nq = {robot.nq} ({', '.join(robot.q_names)})")
    if at_reference and ini.q is not None:
        guess, ini = np.asarray(ini.q, dtype=float), ini.model_copy(update={"q": None, "outputs": None, "offset": {}})
    elif at_reference:
        ini = ini.model_copy(update={"outputs": None, "offset": {}})
    try:
        if ini.q is not None:
            q = np.asarray(ini.q, dtype=float)
            if q.shape != (robot.nq,):
                raise ConfigError(f"simulation.initial.q: {q.size} numbers for nq = {robot.nq} ({', '.join(robot.q_names)})")
            q, _ = project_state(system, q)
            residual = np.abs(system.constraint_value(q)).max(initial=0.0)
            if residual > 1e-9:
                raise ConfigError(f"simulation.initial.q: could not be projected onto phi = 0 (residual {residual:.3g})")
        else:
            psi = r0.psi.copy()
            for key, values in (("outputs", ini.outputs), ("offset", ini.offset)):
                for row, val in (values or {}).items():
                    if row not in system.output_rows:
                        raise ConfigError(
                            f"simulation.initial.{key}: unknown output row {row!r}; output rows are {system.output_rows}"
                        )
                    i = system.output_rows.index(row)
                    psi[i] = val if key == "outputs" else psi[i] + val
            q = solve_configuration(system, psi, guess, ini.branch or None)
    except ConfigError:
        raise
    except FlatforceError as exc:
        raise ConfigError(f"simulation.initial: {exc}") from None
    if ini.v == "zero":
        return q, np.zeros(system.n)
    st = system.kinematics(q)
    try:
        v = np.linalg.solve(st.J_chart, np.concatenate([np.zeros(system.r), r0.dpsi]))
    except np.linalg.LinAlgError:
        raise ConfigError("simulation.initial: the chart [Jphi; Jpsi] is singular at the initial state") from None
    return q, v
