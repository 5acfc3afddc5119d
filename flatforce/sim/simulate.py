r"""Constrained-dynamics simulation of a plant driven by a controller.

The plant (:class:`~flatforce.model.dynamics.Plant`, a :class:`~flatforce.ConstrainedSystem`
possibly different from the controller's: mass errors, constraint offsets) gives q̈ and λ by a
KKT solve with Baumgarte drift control, and the state advances by classical RK4 on the manifold
(:mod:`.integrator`).  The control is evaluated at every RK4 stage, or held (zero-order hold)
over ``control_period``.  An optional projection after each step puts q back on φ = 0 and q̇
on Jφ q̇ = 0.

A run is assembled, then stepped, then closed (:class:`Run`):

1. the coupling of controller and plant at one (t, q, v) (:meth:`Run.coupling`): the fused
   step of a controller that shares the plant's rows, the plain call, or the call through
   the plant effects (saturation, delay, noise, friction);
2. per control sample (:meth:`Run.sample`): the force sensor's sample for the feedback loop,
   the control and the plant, the record, the stop policy (:mod:`.stops`), the contacts;
3. the RK4 step to the next sample, the optional projection; with Coulomb joint friction on
   a plant that decides its own modes, the step is cut at every stick, slip and reversal
   event (:meth:`Run.integrate`: modes frozen over a piece, the event isolated by bisection);
4. the result (:mod:`.result`), with what stopped the run.

A run stops cleanly — keeping everything recorded so far and saying why — on a controller
singularity, a singular KKT matrix, a NaN, a constraint violation above ``max_violation``, an
infeasible contact or Ctrl-C.  The simulator sees the controller only through the
:class:`~flatforce.law.protocol.Controller` protocol.
"""

from __future__ import annotations

import time as _time

import numpy as np

from ..errors import DimensionError, FlatforceError, NonOrthogonalityError, SingularityError
from ..law.protocol import FusedController
from ..margins import MIN_MARGIN
from ..model.chart import project_state
from ..model.dynamics import REST_SPEED, Plant, plastic_impact
from ..model.task import Task
from .integrator import RK4
from .mujoco_plant import MujocoPlant
from .mujoco_run import run_mujoco
from .perturbation import EffectsRuntime, PerturbedPlant
from .recorder import Recorder, progress_bar
from .unilateral import EVENT_TOL, UnilateralContacts, event_warnings
from .sliding_report import sliding_report
from .result import (
    STOP_CHART,
    STOP_CHATTER,
    STOP_COMPLETED,
    STOP_CONTACT,
    STOP_INTERRUPTED,
    STOP_NAN,
    STOP_NONORTH,
    STOP_NO_LAW,
    SimulationResult,
)
from .stops import Stop, StopPolicy

#: Largest number of integration steps a single run may take.
MAX_STEPS = 20_000_000


def simulate(
    system,
    controller,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    dt: float = 1e-3,
    control_period: float | None = None,
    baumgarte: float = 10.0,
    projection: bool = False,
    max_violation: float = 1e-3,
    min_margin: float = MIN_MARGIN,
    record_every: int = 1,
    t0: float = 0.0,
    progress: bool = False,
    stop_on_contact_violation: bool = True,
    max_velocity_violation: float = 1e-3,
    contact_tol: float = 1e-6,
    max_error="auto",
    on_contact_loss: str | None = None,
) -> SimulationResult:
    r"""Simulate the constrained plant ``system`` under ``controller`` from (q0, v0) for
    ``duration`` [s] with step ``dt`` [s].

    Args:
        system: the plant's :class:`~flatforce.ConstrainedSystem`, or a
            :class:`~flatforce.PerturbedPlant` (a system with plant effects).
        controller: a :class:`~flatforce.law.protocol.Controller` (``system``, ``split`` and
            ``ctrl(t, q, v)`` → :class:`~flatforce.ControlOutput`), e.g. a
            :class:`~flatforce.FlatController`.
        control_period: zero-order hold period [s] (a multiple of dt); None evaluates the
            control at every RK4 stage (continuous-time control).
        baumgarte: drift-control frequency ω_b [rad/s] (0: none).
        projection: project onto φ = 0, Jφ q̇ = 0 after each step.
        max_violation: stop when max |φ| exceeds this [m or rad].
        min_margin: stop when a margin of the law (rcond₁ of the chart or of [Jφᵀ R̄  P],
            :mod:`flatforce.margins`) falls below this, before torques blow up.
        record_every: keep every k-th step.
        progress: show a progress bar on stderr (only when it is a terminal).
        stop_on_contact_violation: stop when a declared contact of the plant would lift off,
            slip or tip (:mod:`flatforce.model.contacts`); False records the first one as a warning.
            In MuJoCo: stop when a contact the law holds is lost (no force, its frame off its
            surface: ``contact_lost``); False records each loss in ``contact_events``.
        max_velocity_violation: of a task, the largest |J_A q̇| [m/s or rad/s] at which the
            plant adds the rows A at a touchdown (:mod:`.phased`).
        max_error: stop with ``diverged`` when an output's |e| passes it [m or rad]: a number, a
            mapping {row: number}, ``"auto"`` (10 × the larger of the reference's span over the
            run, the row's initial |e| and 0.1: :meth:`~flatforce.sim.stops.StopPolicy.watch_error`)
            or None (no bound).
        contact_tol: of a task, the band [N] a contact margin may fall below 0 by (its
            releases and touchdowns, where the normal force is 0 by design).
        on_contact_loss: None (``stop_on_contact_violation`` decides), ``"stop"``, ``"continue"``
            or ``"adapt"``.  The own plant: ``stop`` is the bilateral plant that stops at a violation;
            ``continue`` and ``adapt`` make its declared contacts unilateral
            (:mod:`.unilateral`: released where they would pull, touching down again), ``continue``
            keeping the law (its τ̄ clipped to the URDF effort limits once a contact is lost),
            ``adapt`` re-forming it on the contacts that remain (:mod:`flatforce.planning.adapt`).

    ``system`` may be a :class:`~flatforce.Task` with a
    :class:`~flatforce.law.phased.PhasedController`: its plant switches constraint sets with
    the phases (:mod:`.phased`); under ``adapt`` each phase's law re-forms itself (a
    :class:`~flatforce.AdaptiveLaw`: ``ff.adaptive(controller)`` wraps them all), at a release
    inside its phase and at the switch into a phase that declares a contact still released.
    """
    if on_contact_loss not in (None, "stop", "continue", "adapt"):
        raise DimensionError(f"on_contact_loss: 'stop', 'continue' or 'adapt', got {on_contact_loss!r}")
    if isinstance(system, MujocoPlant):  # MuJoCo: soft, unilateral contacts (.mujoco_plant)
        q, v = _check_inputs(system.task.phases[0].system if system.task else system.system, controller, q0, v0, duration, dt)
        mode = on_contact_loss or ("stop" if stop_on_contact_violation else "continue")
        return run_mujoco(system, controller, q, v, duration, dt, t0=t0, record_every=max(1, int(record_every)),
                          progress=progress, max_violation=max_violation, max_error=max_error,
                          on_contact_loss=mode)  # fmt: skip
    effects = None
    if isinstance(system, PerturbedPlant):
        system, effects = system.system, system.effects
    if isinstance(system, Task):
        return _simulate_task(system, controller, effects, q0, v0, duration, dt, control_period, baumgarte, projection,
                              max_violation, min_margin, record_every, t0, progress, stop_on_contact_violation,
                              max_velocity_violation, contact_tol, max_error, on_contact_loss)  # fmt: skip
    q, v = _check_inputs(system, controller, q0, v0, duration, dt)
    steps, hold = _grid(duration, dt, control_period)
    run = Run(system, controller, effects, steps, dt, hold, baumgarte, projection,
              StopPolicy(min_margin, max_violation, max_error=max_error), max(1, int(record_every)),
              stop_on_contact_violation, on_contact_loss=on_contact_loss)  # fmt: skip
    return run.execute(t0, q, v, progress)


def _simulate_task(task, controller, effects, q0, v0, duration, dt, control_period, baumgarte, projection,
                   max_violation, min_margin, record_every, t0, progress, stop_on_contact, max_velocity,
                   contact_tol, max_error="auto", on_contact_loss=None) -> SimulationResult:  # fmt: skip
    """A task's run (:func:`~flatforce.sim.phased.simulate_task`): one :class:`Run` per phase
    (``on_contact_loss: continue | adapt``: each phase's plant unilateral, a contact released in one
    phase released in the next that declares it, :func:`~flatforce.sim.phased.carry_contacts`;
    ``adapt``: each phase's law one that re-forms itself, :func:`flatforce.planning.adapt.adaptive`)."""
    from .phased import check_task_inputs, simulate_task

    check_task_inputs(task, controller, effects)
    q, v = _check_inputs(task.phases[task.phase_index(t0)].system, controller, q0, v0, duration, dt)
    steps, hold = _grid(duration, dt, control_period)
    every = max(1, int(record_every))

    def make_run(system, ctrl, k, samples):
        return Run(system, ctrl, None, k, dt, hold, baumgarte, projection,
                   StopPolicy(min_margin, max_violation, max_error=max_error), every, stop_on_contact, samples=samples,
                   contact_tol=contact_tol, on_contact_loss=on_contact_loss)  # fmt: skip

    return simulate_task(task, controller, q, v, steps, dt, hold, t0, make_run, every, progress, max_violation,
                         max_velocity)  # fmt: skip


def _check_inputs(system, controller, q0, v0, duration, dt):
    """The initial state as float arrays, checked against the plant; the controller checked
    against the protocol; duration and dt positive."""
    q = np.array(q0, dtype=float)
    v = np.array(v0, dtype=float)
    system.check_state(q, v)
    for attr in ("system", "split"):
        if not hasattr(controller, attr) or not callable(controller):
            raise FlatforceError(
                f"controller must have .system, .split and be callable as ctrl(t, q, v) (the Controller "
                f"protocol); a {type(controller).__name__} has no {attr!r}"
            )
    for name, val in (("duration", duration), ("dt", dt)):
        if not np.isfinite(val) or val <= 0:
            raise DimensionError(f"{name} must be a positive finite number [s], got {val}")
    return q, v


def _grid(duration, dt, control_period) -> tuple[int, int]:
    """(steps, hold): the number of RK4 steps and the zero-order hold in steps (0: none)."""
    steps = int(round(duration / dt))
    if steps > MAX_STEPS:
        raise DimensionError(f"duration / dt = {steps} steps exceeds the limit of {MAX_STEPS}")
    hold = 0
    if control_period is not None:
        hold = int(round(control_period / dt))
        if hold < 1 or abs(hold * dt - control_period) > 1e-9 * control_period:
            raise DimensionError(f"control_period {control_period} s must be a multiple of dt = {dt} s")
    return steps, hold


class Run:
    """One simulation, assembled once: the plant, the integrator, the stop policy, the
    recorder and the coupling of controller and plant; :meth:`execute` steps it."""

    def __init__(self, system, controller, effects, steps, dt, hold, baumgarte, projection, policy,
                 record_every, stop_on_contact_violation, samples=None, contact_tol=0.0, on_contact_loss=None):  # fmt: skip
        self.mode = on_contact_loss if on_contact_loss in ("continue", "adapt") else None
        if self.mode == "adapt":
            controller = _adaptive(controller)
        self.system, self.controller = system, controller
        self.contact_tol = float(contact_tol)
        self.steps, self.dt, self.hold, self.projection = steps, dt, hold, projection
        self.policy, self.record_every, self.stop_on_contact = policy, record_every, stop_on_contact_violation
        policy.watch_outputs(getattr(controller, "system", None))  # an angle output through its cut stops the run
        policy.watch_error(controller, steps * dt)  # and so does an error past its bound (diverged)
        rt = EffectsRuntime(system, effects, controller.split.rhat) if effects is not None and effects.active else None
        if rt is not None and effects.delay and not hold:
            raise DimensionError(f"a delay of {effects.delay} control samples needs a control_period (the zero-order hold)")
        self.rt = rt
        self.fb = getattr(controller, "force_feedback", None)
        if self.fb is not None:
            self.fb.reset()
        self.rhat = list(controller.split.rhat)
        self.plant = Plant(system, baumgarte)
        #: the unilateral plant's contacts (on_contact_loss: continue | adapt), else None
        self.uni = UnilateralContacts(system, self.plant) if self.mode else None
        if self.uni is not None and not self.uni:
            self.uni = None
        if self.uni is not None:
            self.stop_on_contact = False  # a lost contact is survived: a violation is recorded, not a stop
            if projection:
                raise DimensionError(f"projection puts q back on every constraint, a released contact's too: not with "
                                     f"on_contact_loss: {self.mode}")  # fmt: skip
        self.clip = None  # the effort limits τ̄ is clipped to once a contact is lost (continue)
        #: adapt: contacts the plant holds (they came back) that the law leaves out, as they would pull
        self.excluded: list[str] = []
        self._law_contacts = UnilateralContacts(controller.system, None) if self.mode == "adapt" else None
        self._cache = None  # (q, output, plant state) of the end of the last step (unilateral)
        self.touchdown_at = None  # the touchdown a unilateral step stopped at (advance_to_event)
        self._react_at_tick = False  # an event between two ticks of a hold: the law reacts at the next
        self._started = False
        self.t_end = np.inf
        self.rk4 = RK4(system.robot)
        samples = steps // record_every + 1 if samples is None else samples
        self.rec = Recorder(self.plant, controller, samples, held=bool(hold) or rt is not None)
        self.tau_applied = np.zeros((samples, system.n)) if rt is not None or self.mode else None
        self.names = {**system.names(), "tracked": [system.constraint_rows[i] for i in controller.split.rhat]}
        self.contacts = system.contacts
        self.warnings: list[str] = []
        self.tau_held = self.out = None  # the held effort and the control output it came from
        self.last = [0.0, None, None]  # the last stage state, to tell a NaN from a singularity
        self.fused = False
        self.control_and_plant = self.coupling()
        # Coulomb joint friction the plant decides itself (a fused law hands the plant its own ŝ,
        # the plant's unique Coulomb mode, so no event needs isolating there)
        self.coulomb_events = self.plant.has_coulomb and not self.fused
        self.friction_events: list[tuple[float, str, str]] = []
        self._modes_prev = None  # the plant's friction modes the last step ended with
        self._reversals = getattr(controller, "slip_reversals", 0)

    # ------------------------------------------------------------ step 1: the coupling
    def command(self, ts, qs, vs):
        """The control at a stage or sample: measured state in, (output, applied τ) out."""
        rt, controller = self.rt, self.controller
        if rt is None:
            out = controller(ts, qs, vs)
            if self.clip is not None:  # a contact was lost (on_contact_loss: continue): τ̄ within the limits
                return out, self.system.actuation.P @ np.clip(out.tau_bar, -self.clip, self.clip)
            return out, out.tau
        out = controller(ts, *rt.measure(qs, vs))
        return out, rt.saturate(self._clipped(out.tau_bar))

    def _clipped(self, tau_bar):
        """τ̄ within the effort limits once a contact is lost (``continue``), else as it is."""
        return tau_bar if self.clip is None else np.clip(tau_bar, -self.clip, self.clip)

    def coupling(self):
        """``f(t, q, v) → (ControlOutput, PlantState)``: the control and the plant's response at
        one state, without a hold: through the plant effects; fused in one kernel for a
        controller that shares the plant's rows; or the plain call then the plant."""
        rt, plant, controller = self.rt, self.plant, self.controller
        if self.uni is not None:
            def unilateral(ts, qs, vs):
                out, tau = self.command(ts, qs, vs)
                return out, plant.accel(qs, vs, tau if rt is None else tau + rt.friction(vs))

            return unilateral
        if rt is not None:
            def through_effects(ts, qs, vs):
                out, tau = self.command(ts, qs, vs)
                return out, plant.accel(qs, vs, tau + rt.friction(vs))

            return through_effects
        if not self.hold and isinstance(controller, FusedController) and controller.shares_rows_with(plant):
            fused = controller.step_and_plant
            self.fused = True
            return lambda ts, qs, vs: fused(ts, qs, vs, plant)

        def plain(ts, qs, vs):
            out = controller(ts, qs, vs)
            return out, plant.accel(qs, vs, out.tau)

        return plain

    def held_accel(self, qs, vs):
        """The plant under the held effort τ (plus friction with plant effects)."""
        rt = self.rt
        return self.plant.accel(qs, vs, self.tau_held if rt is None else self.tau_held + rt.friction(vs))

    def accel(self, ts, qs, vs):
        """q̈ at an RK4 stage (the control evaluated there, or held)."""
        last = self.last
        last[0], last[1], last[2] = ts, qs, vs
        ps = self.held_accel(qs, vs) if self.hold else self.control_and_plant(ts, qs, vs)[1]
        if ps.rcond < self.policy.min_kkt:
            self.policy.kkt(ts, ps.rcond)
        return ps.qdd

    # ------------------------------------------------------------ step 2: one control sample
    def sample(self, k, t, q, v, ps_prev):
        """Sample k at t: the feedback loop's sensor sample, the control and the plant, the
        record, the stop policy and the contacts; returns the plant's state."""
        hold, rt, fb = self.hold, self.rt, self.fb
        if fb is not None and ps_prev is not None and (hold == 0 or k % hold == 0):
            meas = ps_prev.lam[self.rhat] if rt is None else rt.measure_force(ps_prev.lam[self.rhat])
            fb.update(t, self.controller.reference(t).lam, meas)  # the sensor's last sample
        if self.excluded and (hold == 0 or k % hold == 0) and self.retake_excluded(t, q, v):
            self._cache = None  # (the law re-formed: the step's last evaluation was the old law's)
        if hold == 0:
            c, self._cache = self._cache, None
            out, ps = (c[1], c[2]) if c is not None and c[0] is q else self.control_and_plant(t, q, v)
            applied = out.tau if rt is None else None
        else:
            if k % hold == 0:
                if self._react_at_tick:  # an event since the last tick: the law reacts now
                    self.react(t, q, v)
                out, tau_cmd = self.command(t, q, v)
                self.tau_held = tau_cmd if rt is None else rt.delayed(tau_cmd)
                self.out = out
            out = self.out
            applied = self.tau_held
            ps = self.held_accel(q, v)
        if self.uni is not None:
            out, ps = self.unilateral_sample(t, q, v, out, ps, tick=hold == 0 or k % hold == 0)
            applied = self.tau_held if hold else None  # (an event at a tick commands anew)
        self.policy.kkt(t, ps.rcond)
        if k % self.record_every == 0:
            if self.tau_applied is not None:
                self.tau_applied[self.rec.k] = applied if applied is not None else self.command_effort(out)
            self.rec.record(t, q, v, out, ps)
        reversals = getattr(self.controller, "slip_reversals", 0)  # the split jumped at a sliding reversal
        self.policy.sample(t, out, ps, jumped=reversals != self._reversals)
        self._reversals = reversals
        if self.contacts:
            self.check_contacts(t, q, ps)
        return ps

    def command_effort(self, out):
        """The generalized effort the plant applies for the output ``out`` (saturated with plant
        effects; τ̄ clipped to the effort limits once a contact is lost under ``continue``)."""
        if self.rt is not None:
            return self.rt.saturate(self._clipped(out.tau_bar))
        if self.clip is not None:
            return self.system.actuation.P @ np.clip(out.tau_bar, -self.clip, self.clip)
        return out.tau

    # ------------------------------------------------------------ the unilateral plant's events
    def unilateral_sample(self, t, q, v, out, ps, tick=True):
        """At a sample: the contacts apart from their surfaces at the start begin released
        (``no_contact``); a held contact that pulls (f_n < −tol: at the start, or where a held
        effort changed) is released now, the most negative first, until none pulls.  ``tick``:
        whether the law is sampled here (always without a hold).  Returns the control output and
        the plant state after them."""
        uni = self.uni
        uni.measure(q, ps.lam, ps.phi)
        if not self._started:
            self._started = True
            apart = np.flatnonzero(uni.held & (uni.gap > uni.band))
            for k in apart:
                uni.release(t, k, "no_contact")
            if apart.size:
                out, ps = self.after_events(t, q, v, tick)
                uni.measure(q, ps.lam, ps.phi)
        for _ in range(len(uni.names)):
            rel, _ = uni.pending()
            if not rel.any():
                break
            uni.release(t, int(np.argmin(np.where(rel, uni.fn, np.inf))))
            out, ps = self.after_events(t, q, v, tick)
            uni.measure(q, ps.lam, ps.phi)
        uni.arm()
        return out, ps

    def after_events(self, t, q, v, tick=True):
        """After a release or touchdown at (t, q, v): the plant evaluated anew with its new
        contact set, and the law's reaction (:meth:`react`) — here when the law is sampled here
        (``tick``: always without a hold), else, between two ticks of a zero-order hold, at the
        next tick: the held effort acts until then, as on a sampled controller."""
        if self.hold and not tick:
            self._react_at_tick = True
            return self.out, self.held_accel(q, v)
        self.react(t, q, v)
        if self.hold:
            self.out, self.tau_held = self.command(t, q, v)
            return self.out, self.held_accel(q, v)
        return self.control_and_plant(t, q, v)

    def react(self, t, q, v) -> None:
        """The law's reaction to the contacts' events: ``continue`` clips τ̄ to the effort limits
        from now on, ``adapt`` re-forms the law on the contacts that hold (a stop
        ``no_valid_law`` naming why when none exists)."""
        self._react_at_tick = False
        if self.mode == "continue":
            self.clip = self.system.actuator_limits()
            return
        if not hasattr(self.controller, "lost") or not hasattr(self.controller, "nominal"):  # another AdaptiveController
            self._adapt(t, q, v, list(self.uni.lost))
            return
        held = set(self.uni.names) - set(self.uni.lost)
        self.excluded = [x for x in self.excluded if x in held]  # (one the plant released is lost anyway)
        before = set(self.controller.lost)
        for _ in range(len(self.uni.names) + 1):
            lost = list(self.uni.lost) + self.excluded
            back = [x for x in before if x in held and x not in lost]  # returned, to be in the law again
            if lost:  # the law without them: formed, then asked
                if set(lost) != set(self.controller.lost):
                    self._adapt(t, q, v, lost)
                pull = self._law_pulls(t, q, v, back, self.controller)
            else:  # the law on every contact is at hand: asked before it is formed again
                pull = self._law_pulls(t, q, v, back, self.controller.nominal)
                if pull is None and self.controller.lost:
                    self._adapt(t, q, v, [])
            if pull is None:
                return
            self.excluded.append(pull)  # the plant holds it, the law leaves it out while it would pull

    def _adapt(self, t, q, v, lost) -> None:
        try:
            self.controller.adapt(t, q, v, lost, self.t_end)
        except FlatforceError as exc:
            raise Stop(STOP_NO_LAW, str(exc)) from None
        self.policy.restart()  # the law's determinants start anew with it

    def _law_pulls(self, t, q, v, names, ctrl) -> str | None:
        """Of the contacts ``names``, the one the law ``ctrl`` would make pull most at (t, q, v)
        (its λ_expected's f_n below −tol), or None."""
        if not names:
            return None
        law = self._law_contacts
        fn = law.normal_forces(q, ctrl(t, q, v).lambda_expected, np.zeros(len(law.names)))
        worst = min(names, key=lambda x: fn[law.names.index(x)])
        return worst if fn[law.names.index(worst)] < -self.uni.tol else None

    def retake_excluded(self, t, q, v) -> bool:
        """``adapt``: contacts the plant holds and the law leaves out (they would pull) taken back
        into the law once the nominal law, on every contact, would make none of them pull; True
        when the law was re-formed."""
        if not self.excluded or self.uni.lost or self._law_pulls(t, q, v, self.excluded, self.controller.nominal):
            return False
        self.excluded = []
        self._adapt(t, q, v, [])
        return True

    def _evaluate(self, t, q, v):
        """The control and the plant at a state inside a step (the held effort with a hold)."""
        if self.hold:
            return self.out, self.held_accel(q, v)
        return self.control_and_plant(t, q, v)

    def _snapshot(self):
        return self._modes_prev, len(self.friction_events), self.plant.last_modes

    def _restore(self, snap) -> None:
        self._modes_prev, n, self.plant.last_modes = snap
        del self.friction_events[n:]

    def integrate_unilateral(self, t, q, v, qdd, dt, height=None):
        """:meth:`integrate` with the unilateral plant's events: a step cut at each release or
        touchdown, the event isolated by bisection on the piece re-integrated from its start (to
        :data:`~.unilateral.EVENT_TOL`), applied (:meth:`apply_events`), the rest of the step
        integrated with the new contact set.  The evaluation at the step's end is the next
        sample's (kept in ``_cache``).

        ``height`` (a function of q, or None): a phase that ends at a touchdown event
        (:meth:`advance_to_event`); its row's crossing, height(q) ≤ 0, is one more event, isolated
        the same way: the step stops there, the contacts' events up to it applied, and its time
        goes to ``touchdown_at`` (else None)."""
        uni, t0, rem = self.uni, t, dt
        self.touchdown_at = None
        down = (lambda x: height(x) <= 0.0) if height is not None else (lambda x: False)  # noqa: E731
        for _ in range(self.MAX_EVENTS):
            snap = self._snapshot()
            q1, v1, finite = self.integrate(t0, q, v, qdd, rem)
            if not finite:
                return q1, v1, finite
            out1, ps1 = self._evaluate(t0 + rem, q1, v1)
            uni.measure(q1, ps1.lam, ps1.phi)
            if not uni.event() and not down(q1):
                uni.arm()
                self._cache = (q1, out1, ps1)
                return q1, v1, True
            lo, hi = 0.0, rem
            while hi - lo > EVENT_TOL:
                mid = 0.5 * (lo + hi)
                self._restore(snap)
                qm, vm, ok = self.integrate(t0, q, v, qdd, mid)
                uni.measure(qm, *self._lam_phi(t0 + mid, qm, vm))
                if ok and (uni.event() or down(qm)):
                    hi = mid
                else:
                    lo = mid
            self._restore(snap)
            q, v, _ = self.integrate(t0, q, v, qdd, hi)
            t0, rem = t0 + hi, rem - hi
            uni.measure(q, *self._lam_phi(t0, q, v))
            if uni.event():
                v = self.apply_events(t0, q, v)
                out, ps = self.after_events(t0, q, v, tick=False)  # inside a step: between two ticks of a hold
                out, ps = self.unilateral_sample(t0, q, v, out, ps, tick=False)  # a release the event brought about
                qdd = ps.qdd
            if down(q):  # the phase's touchdown: its run ends here
                uni.arm()
                self.touchdown_at = t0
                return q, v, bool(np.all(np.isfinite(q)) and np.all(np.isfinite(v)))
            if rem <= EVENT_TOL:
                return q, v, bool(np.all(np.isfinite(q)) and np.all(np.isfinite(v)))
        last = ", ".join(f"{name} {kind}" for _, name, kind, _ in uni.events[-4:])
        raise Stop(STOP_CHATTER, f"t = {t0:.9g} s: {self.MAX_EVENTS} contact events inside one step, the last "
                                 f"{last}: a contact chatters (released and touching down again at once), which "
                                 f"the unilateral plant does not resolve")  # fmt: skip

    def _lam_phi(self, t, q, v):
        ps = self._evaluate(t, q, v)[1]
        return ps.lam, ps.phi

    def apply_events(self, t, q, v):
        """The events at the last measure (t, q, v): each pulling contact released, each one back
        at its surface held again, q̇ through the plastic impact map over every held row when
        one arrives moving; each recorded.  Returns q̇ after them."""
        uni = self.uni
        rel, td = uni.pending()
        for k in np.flatnonzero(rel):
            uni.release(t, k)
        down = np.flatnonzero(td)
        if not down.size:
            return v
        st = self.system.kinematics(q, v)
        for k in down:
            uni.touch(t, k, st.J_phi, v)
        act = self.plant.active if self.plant.active is not None else np.arange(self.system.r)
        J = st.J_phi[act]
        if np.abs(J @ v).max(initial=0.0) > 1e-12:
            v, impulse, dke = plastic_impact(self.system.model, q, v, J, self.plant.data)
            uni.impacts.append({"t": float(t), "contacts": [uni.names[k] for k in down],
                                "kinetic_energy_lost": float(dke), "max_abs_impulse": float(np.abs(impulse).max())})  # fmt: skip
        return v

    def check_contacts(self, t, q, ps):
        """The declared contacts under the plant's forces: a stop, or the first warning."""
        bad = self.contacts.violation(q, ps.lam, self.contact_tol)
        if bad is None:
            return
        if self.stop_on_contact:
            raise Stop(STOP_CONTACT, f"t = {t:.6g} s: {bad}")
        if not self.warnings:
            why = ("stop_on_contact_violation is off" if self.uni is None else
                   f"on_contact_loss: {self.mode} releases a contact only where its normal force would pull; the "
                   f"own plant holds this one as it is: its contacts do not slip, its soles do not tip")  # fmt: skip
            self.warnings.append(f"t = {t:.6g} s: {bad} (the run went on: {why})")

    # ------------------------------------------------------------ steps 2-3 over time, step 4
    def execute(self, t0, q, v, progress=False) -> SimulationResult:
        """Step from (t0, q, v) to the end or to a stop; the result of what was recorded."""
        self.last[:] = [t0, q, v]
        bar = progress_bar(progress, self.steps, f"simulate {self.system.robot.name}")
        wall = _time.perf_counter()
        self.t_now, self.t_end = t0, t0 + self.steps * self.dt
        try:
            self.advance(t0, 0, self.steps, q, v, True, bar)
            stop, message = STOP_COMPLETED, ""
        except BaseException as exc:
            stop, message = self.stopped(exc)
        finally:
            if bar is not None:
                bar.close()
        return self.result(stop, message, _time.perf_counter() - wall)

    def advance(self, t0, k0, k1, q, v, final=True, bar=None, ps=None):
        """Samples k0 … k1 − 1 at t = t0 + k dt, each followed by its RK4 step, and the sample
        k1 too when ``final``; returns (q, v) at k1 dt.  A stop raises (:meth:`stopped`)."""
        dt = self.dt
        for k in range(k0, k1 + 1):
            t = self.t_now = t0 + k * dt
            if k == k1 and not final:
                break
            ps = self.sample(k, t, q, v, ps)
            if k == k1:
                break
            q, v, finite = self.step(t, q, v, ps.qdd, dt)
            if not finite:
                self.policy.non_finite(t + dt)
            if self.projection:
                q, v = project_state(self.system, q, v)
            if bar is not None and k % 200 == 0:
                bar.update(200 if k else 1)
        return q, v

    #: the width [s] to which a friction event is isolated, and the most events in one step
    EVENT_TOL, MAX_EVENTS = 1e-12, 32

    def step(self, t, q, v, qdd, dt):
        """One step of ``dt`` from a sample: :meth:`integrate`, or with the unilateral plant
        :meth:`integrate_unilateral`."""
        if self.uni is not None:
            return self.integrate_unilateral(t, q, v, qdd, dt)
        return self.integrate(t, q, v, qdd, dt)

    def integrate(self, t, q, v, qdd, dt):
        r"""(q, v, finite) one step of ``dt`` later: the RK4 step, or — with Coulomb friction
        the plant decides itself (joints, sliding contacts) — RK4 pieces between friction
        events.  Over a piece the plant's modes (each slipping, or stuck) are frozen, so its
        dynamics are smooth there; a piece ends where a slipping joint's q̇_j or a slipping
        contact's v_t reaches 0 (then set to 0 exactly), or a stuck one's force reaches its
        Coulomb bound (breakaway), isolated by bisection on the piece re-integrated from its
        start (to :attr:`EVENT_TOL`; one at the piece's very start, a stuck one at its bound, is
        found in one try); the modes are then decided anew at rest (stick, or slip either way:
        Coulomb consistency)."""
        if not self.coulomb_events:
            return self.rk4.step(self.accel, t, q, v, qdd, dt)
        plant = self.plant
        prev = self._modes_prev
        if prev is None:  # a start at rest counts as stuck
            prev = plant.freeze(q, v)
            prev.joints[v[plant.coulomb] == 0.0] = 0.0
            prev.contacts[:] = [float(np.linalg.norm(x) > REST_SPEED) for x in plant.tangential_velocity(q, v)]
        now = plant.last_modes
        if prev.sticks():  # slipping from rest at a sample: a hold's new effort, or the start
            for i in np.flatnonzero((prev.joints == 0) & (now.joints != 0)):
                self._event(t, "joint", i, "breakaway")
            for k in np.flatnonzero((prev.contacts == 0) & (now.contacts != 0)):
                self._event(t, "contact", k, "breakaway")
        q1, v1, finite = self._integrate_pieces(t, q, v, qdd, dt)
        self._modes_prev = plant.last_modes.copy()
        return q1, v1, finite

    def _event(self, t, kind, i, what):
        name = self.system.robot.v_names[self.plant.coulomb[i]] if kind == "joint" else self.plant.sliding[i].name
        self.friction_events.append((float(t), name, what))

    def _integrate_pieces(self, t, q, v, qdd, dt):
        """:meth:`integrate` with Coulomb events: the pieces and their events."""
        rk4, plant = self.rk4, self.plant
        t0, remaining = t, dt
        for _ in range(self.MAX_EVENTS):
            modes = plant.freeze(q, v)
            j_rest = v[plant.coulomb] == 0.0  # starting the piece from rest: its start is already an event
            c_rest = modes.contacts == 0
            plant.modes = modes
            stuck = modes.sticks()

            def piece(h):
                """The piece of length h and whether it holds an event; a stuck one's force is
                taken at the piece's end state (not at its last stage's prediction)."""
                q1, v1, finite = rk4.step(self.accel, t0, q, v, qdd, h)
                if stuck and finite:
                    self.accel(t0 + h, q1, v1)
                return q1, v1, finite, finite and plant.friction_event(modes, q1, v1)

            try:
                q1, v1, finite, event = piece(remaining)
                if not event:
                    return (*self._keep_stuck(q1, v1, modes), finite)
                lo, hi = 0.0, remaining
                if remaining > self.EVENT_TOL:  # an event at the piece's start (a stuck one at its bound, a mode
                    qm, vm, _, event = piece(self.EVENT_TOL)  # decided at rest that does not hold): isolated at once
                    if event:
                        hi, q1, v1 = self.EVENT_TOL, qm, vm
                while hi - lo > self.EVENT_TOL:
                    mid = 0.5 * (lo + hi)
                    qm, vm, _, event = piece(mid)
                    if event:
                        hi, q1, v1 = mid, qm, vm
                    else:
                        lo = mid
                q, v = q1, v1  # (the piece that ends at hi)
            finally:
                plant.modes = None
            v, jstop, cstop = plant.come_to_rest(q, v, modes)
            t0, remaining = t0 + hi, remaining - hi
            qdd = self.accel(t0, q, v)  # decides the modes at the event
            new = plant.last_modes
            for i in np.flatnonzero((jstop & ~j_rest) | (new.joints != modes.joints)):
                if jstop[i]:
                    what = "stick" if new.joints[i] == 0 else ("reversal" if new.joints[i] == -modes.joints[i] else "slip")
                else:
                    what = "breakaway" if modes.joints[i] == 0 else "slip"
                self._event(t0, "joint", i, what)
            for k in np.flatnonzero((cstop & ~c_rest) | (new.contacts != modes.contacts)):
                if modes.contacts[k] == 0:
                    what = "breakaway" if new.contacts[k] else "stick"
                elif new.contacts[k] == 0:
                    what = "stick"
                else:
                    what = "reversal" if new.dirs[k] @ modes.dirs[k] < 0.0 else "slip"
                if what != "stick" or modes.contacts[k] != 0:
                    self._event(t0, "contact", k, what)
            if remaining <= self.EVENT_TOL:
                return q, v, bool(np.all(np.isfinite(q)) and np.all(np.isfinite(v)))
        return self.rk4.step(self.accel, t0, q, v, qdd, remaining)

    def _keep_stuck(self, q1, v1, modes):
        """(q, v) with the joints and contacts that were stuck over the piece exactly at rest
        (not the 1e-17 rounding leaves)."""
        plant = self.plant
        if not modes.joints.all():
            v1[plant.coulomb[modes.joints == 0]] = 0.0
        if plant.sliding and not modes.contacts.all():
            plant.evaluate_rows(q1, v1)  # (the stuck contacts' J_p at the piece's end)
            for k in np.flatnonzero(modes.contacts == 0):
                v1 = plant.stop_contact(k, v1)
        return q1, v1

    def advance_to_event(self, t0, kmax, q, v, height, after, bar=None):
        """Samples k = 0, 1, … at t = t0 + k dt with their RK4 steps until ``height(q)`` falls
        from > 0 to ≤ 0 at a time ≥ ``after`` (a touchdown), at most ``kmax`` steps.  The event
        time is isolated inside its step by bisection on the step re-integrated from its start
        (RK4 with the shorter step), to 1e-12 s.  Returns (t_event, q, v) at the event, or
        (None, q, v) after ``kmax`` steps without one."""
        dt, ps = self.dt, None
        h_prev = height(q)
        for k in range(kmax + 1):
            t = self.t_now = t0 + k * dt
            ps = self.sample(k, t, q, v, ps)
            if k == kmax:
                return None, q, v
            if self.uni is not None:  # the unilateral plant: its events and the touchdown, the first first
                armed = h_prev > 0.0 and t + dt >= after
                q1, v1, finite = self.integrate_unilateral(t, q, v, ps.qdd, dt, height if armed else None)
                if not finite:
                    self.policy.non_finite(t + dt)
                if self.touchdown_at is not None:
                    return self.touchdown_at, q1, v1
                q, v, h_prev = q1, v1, height(q1)
                if bar is not None and k % 200 == 0:
                    bar.update(200 if k else 1)
                continue
            q1, v1, finite = self.rk4.step(self.accel, t, q, v, ps.qdd, dt)
            if not finite:
                self.policy.non_finite(t + dt)
            h1 = height(q1)
            if h_prev > 0.0 >= h1 and t + dt >= after:
                lo, hi = 0.0, dt
                while hi - lo > 1e-12:
                    mid = 0.5 * (lo + hi)
                    if height(self.rk4.step(self.accel, t, q, v, ps.qdd, mid)[0]) > 0.0:
                        lo = mid
                    else:
                        hi = mid
                qe, ve, _ = self.rk4.step(self.accel, t, q, v, ps.qdd, hi)
                return t + hi, qe, ve
            q, v, h_prev = q1, v1, h1
            if bar is not None and k % 200 == 0:
                bar.update(200 if k else 1)
        return None, q, v

    def stopped(self, exc) -> tuple[str, str]:
        """(stop reason, message) of the exception that ended a run early (re-raised when it
        is none of the run's stops)."""
        t = self.t_now
        if isinstance(exc, Stop):
            return exc.reason, exc.message
        if isinstance(exc, SingularityError):
            return self.singular_stop(t, exc)
        if isinstance(exc, KeyboardInterrupt):
            return STOP_INTERRUPTED, f"t = {t:.6g} s: interrupted"
        raise exc

    def singular_stop(self, t, exc) -> tuple[str, str]:
        """The stop reason of a singular step: a NaN state, or the matrix that was singular."""
        last = self.last
        if not (np.all(np.isfinite(last[1])) and np.all(np.isfinite(last[2]))):
            return STOP_NAN, f"t = {last[0]:.6g} s: state became non-finite"
        if isinstance(exc, NonOrthogonalityError):
            return STOP_NONORTH, f"t = {t:.6g} s: {exc}"
        return STOP_CHART, f"t = {t:.6g} s: {exc}"

    def result(self, stop, message, wall) -> SimulationResult:
        """Step 4: the recorded fields, the applied efforts, the feedback command, the contacts."""
        res = self.rec.result(self.names, stop, message, wall, self.dt)
        res.warnings = self.warnings
        res.friction_events = list(self.friction_events)
        if self.plant.sliding:
            res.sliding = sliding_report(self.system, res, events=self.coulomb_events)
        if self.tau_applied is not None:
            res.tau_applied = self.tau_applied[: res.t.size]
        if self.fb is not None and res.t.size:  # the recorded λ̂_ref was the outer loop's command
            res.lambda_hat_cmd = res.lambda_hat_ref
            res.lambda_hat_ref = np.ascontiguousarray(self.controller.reference(res.t).lam.reshape(res.t.size, -1))
        if self.contacts and res.t.size:
            res.contacts = {m.name: m.summary(self.contact_tol) for m in self.contacts.margins(res.t, res.q, res.lam)}
        if self.uni is not None:
            res.contact_events = list(self.uni.events)
            res.warnings = event_warnings(self.uni.events) + res.warnings
            res.impacts = list(self.uni.impacts)
            if self.mode == "adapt":
                res.adaptations = list(self.controller.reforms)
        return res


def _adaptive(controller):
    """The law of ``on_contact_loss: adapt``: one that re-forms itself on the contacts that remain
    (:class:`~flatforce.law.protocol.AdaptiveController`, e.g. :class:`~flatforce.AdaptiveLaw`)."""
    if not callable(getattr(controller, "adapt", None)):
        raise DimensionError(f"on_contact_loss: adapt needs a law that re-forms itself on the contacts that remain "
                             f"(ff.adaptive(law): an ff.AdaptiveLaw, or a task's law with one per phase), got a "
                             f"{type(controller).__name__}")  # fmt: skip
    return controller
