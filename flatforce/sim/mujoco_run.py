r"""The MuJoCo loop: one run of a :class:`~flatforce.sim.mujoco_plant.MujocoPlant` under a law.

Per control sample at t = t0 + k dt (:class:`MujocoRun`, assembled once, then stepped):

1. the state map (:meth:`MujocoRun.state`): q, q̇ from MuJoCo's qpos, qvel (a precomputed
   gather, :class:`~flatforce.sim.mujoco_model.StateMap`), the task's phase and its active set;
2. ``mj_step1``: positions, velocities, collisions at this state;
3. the law's call (:meth:`MujocoRun.effort`): the force sensor's sample, the explicit sliding
   friction, the law (re-formed first when a contact was lost, ``on_contact_loss: adapt``), the
   effort limits (``continue``) or the plant effects, τ into ``qfrc_applied``; its output checks;
4. ``mj_step2``: the constraint forces at this state, then the step;
5. the force readout (:meth:`MujocoRun.readout`): the measured forces on the constraint rows,
   a lost contact, the slip;
6. the records (:meth:`MujocoRun.record`), into arrays sized for the run, and the equality rows'
   |φ| check; then ``mj_step`` under the held τ for the rest of the sample and the next sample's
   state (:meth:`MujocoRun.advance`).

Everything after the law's call is compiled where it can be (:meth:`MujocoRun.compiled_sample`,
:func:`~flatforce.kernels.mujoco.sample_at`: steps 3's effort and checks through 6, MuJoCo's
functions called at their addresses, the readout in MuJoCo's memory, the arrays by address,
:mod:`~flatforce.sim.mujoco_layout`), bit for bit the Python parts' numbers; the Python parts run
for plant effects, a force sensor, a re-forming law, an effort limited after a loss, and finish a
sample whose readout needs them (a pad's rows, a lost contact to check).  Once a sample is done
by the compiled rest with the next sample's ``mj_step1`` in it (no phase can switch there), the
samples after it run as the steady stretch (:meth:`MujocoRun.steady`): the law's ``step_into`` and
``sample_at``, one after the other in one loop, until a sample needs the parts again.

A stop keeps what was recorded and says why (:meth:`MujocoRun.run`).
"""

from __future__ import annotations

import time as _time

import numpy as np

from ..errors import DimensionError, FlatforceError, NonOrthogonalityError, SingularityError
from ..kernels import mujoco as _k
from ..law.protocol import ControlOutput
from ..model.sliding import is_sliding
from .recorder import progress_bar
from .result import (STOP_CHART, STOP_COMPLETED, STOP_CONTACT_LOST, STOP_INTERRUPTED, STOP_NAN, STOP_NO_LAW,
                     STOP_NONORTH, STOP_VIOLATION, SimulationResult)  # fmt: skip
from .mujoco_layout import ArgTable, step_functions
from .sliding_report import sliding_report
from .stops import Stop, StopPolicy

_UNSTABLE = "MuJoCo: the simulation is unstable (NaN, Inf or huge acceleration)"
SETTLE_TOL = 1e-2
"""A settled start that leaves MuJoCo's force at the start further than this fraction of the
largest rigid force (taken as at least 1 N) from the rigid λ is said in the run's warnings."""


def run_mujoco(plant, controller, q0, v0, duration, dt, t0=0.0, record_every=1, progress=False,
               max_violation=1e-3, min_margin=0.0, max_error="auto", on_contact_loss="stop") -> SimulationResult:  # fmt: skip
    """Drive ``plant`` with ``controller`` from (q0, v0) for ``duration`` [s], one control sample
    every ``dt`` [s] (a multiple of the plant's timestep; see the module).  Stops early, keeping
    its records, on a singular law, a non-finite state, an equality row's |φ| above
    ``max_violation``, or (``on_contact_loss="stop"``) a lost contact: one the law holds as a
    constraint that carries no force with its frame more than ``lift_band`` above its surface
    (``"continue"``: recorded in ``contact_events`` and the warnings, the run goes on; ``"adapt"``:
    the law re-formed on the contacts that remain)."""
    return MujocoRun(plant, controller, q0, v0, duration, dt, t0, record_every, progress, max_violation, max_error,
                     on_contact_loss).run()  # fmt: skip


class _Records:
    """The run's records, one row per recorded sample in one matrix preallocated for its T
    samples (:func:`~flatforce.kernels.mujoco.record`), in the union of the phases' rows (NaN
    where a row is not active): (t, phase), the state and the plant's forces and contacts in
    fixed columns, then the law's output gathered per phase."""

    _STATE = ("q", "v", "lam", "normal", "pen", "slip", "friction", "tang")  # in :meth:`add`'s order
    _OUT = ("tau", "tau_bar", "lambda_expected", "phi", "psi", "psi_ref", "e", "e_dot", "lambda_hat_ref",
            "rcond_chart", "rcond_split", "det_sign_chart", "det_sign_split")  # fmt: skip

    def __init__(self, T, nq, nv, R, Mo, H, K, S, l):
        widths = dict(q=nq, v=nv, lam=R, normal=K, pen=K, slip=K, friction=S, tang=K, tau=nv, tau_bar=l,
                      lambda_expected=R, phi=R, psi=Mo, psi_ref=Mo, e=Mo, e_dot=Mo, lambda_hat_ref=H,
                      rcond_chart=1, rcond_split=1, det_sign_chart=1, det_sign_split=1)  # fmt: skip
        self.cols, c = {"t": (0, 1), "phase": (1, 2)}, 2
        for name in self._STATE + self._OUT:
            self.cols[name] = (c, c + widths[name])
            c += widths[name]
        self.state_width = c_state = self.cols[self._OUT[0]][0] - 2
        self._widths = [widths[name] for name in self._STATE]
        assert c_state == sum(self._widths)
        self.T, self.n = T, 0
        self.M = np.full((T, c), np.nan)
        self.gathers: dict = {}  # (phase, the output's layout) → (src, dst)

    def gather(self, j, lay, maps, law_phi):
        """The output buffer's entries → the record's columns, for phase j's rows ``maps``; φ's
        entries → its columns, φ the law's on its rows (``law_phi``) or the plant's on all."""
        key = (j, id(lay), law_phi)
        g = self.gathers.get(key)
        if g is None:
            ci, oi, hi = maps
            src, dst = [], []
            for name in self._OUT:
                if name == "phi":
                    continue
                (a, b), c = lay[name], self.cols[name][0]
                at = {"lambda_expected": ci, "lambda_hat_ref": hi}.get(name, oi if name in ("psi", "psi_ref", "e", "e_dot")
                                                                       else range(b - a))  # fmt: skip
                src += range(a, b)
                dst += [c + x for x in at]
            g = (np.array(src, np.int64), np.array(dst, np.int64), np.arange(len(ci)) if law_phi else np.array(ci, np.int64),
                 self.cols["phi"][0] + np.array(ci, np.int64), lay)  # the layout kept: its id stays its own  # fmt: skip
            self.gathers[key] = g
        return g

    def views(self, sample) -> list[np.ndarray]:
        """The state's and the plant's vectors (``_STATE``'s order) as views of one buffer of
        ``state_width`` entries, the sample that :meth:`add` records."""
        out, c = [], 0
        for w in self._widths:
            out.append(sample[c : c + w])
            c += w
        return out

    def add(self, t, j, sample, out, maps, phi, law_phi, eq) -> tuple[int, float]:
        """Sample i = n: the state and the plant's measures ``sample`` (:meth:`views`), the law's
        output on its phase's rows (``maps``), φ (the law's on those rows, ``law_phi``, or the
        plant's); returns i and max |φ[eq]| (0 without ``eq``)."""
        i = self.n
        buf, lay = _output_buffer(out)
        src, dst, psrc, pdst, _ = self.gather(j, lay, maps, law_phi)
        worst = _k.record(self.M, i, t, float(j), sample, buf, src, dst, phi, psrc, pdst, eq)
        self.n += 1
        return i, worst

    def get(self, name) -> np.ndarray:
        """The recorded samples of one field (a copy, contiguous)."""
        a, b = self.cols[name]
        return np.ascontiguousarray(self.M[: self.n, a:b])


def _output_buffer(out):
    """(buffer, layout) of a law's output: a :class:`~flatforce.law.protocol.ControlOutput`'s
    own, or one gathered from another output's fields."""
    if isinstance(out, ControlOutput):
        return out._buf, out._lay
    parts = {k: np.atleast_1d(np.asarray(getattr(out, k), float)) for k in ControlOutput._FIELDS}
    parts.update({k: np.atleast_1d(float(getattr(out, k))) for k in ("rcond_chart", "rcond_split", "det_sign_chart",
                                                                     "det_sign_split")})  # fmt: skip
    sizes = tuple(x.size for x in parts.values())
    lay = _LAYOUTS.get(sizes)
    if lay is None:  # one layout per shape, so that the records gather it once
        lay, c = {}, 0
        for k, x in parts.items():
            lay[k] = (c, c + x.size)
            c += x.size
        _LAYOUTS[sizes] = lay
    return np.concatenate(list(parts.values())), lay


_LAYOUTS: dict = {}
_NO_CHECKS = (np.zeros(0), np.full(1, np.nan), np.zeros(0, np.int64), np.zeros(0), np.zeros(0))  # (sample_at: none)


class MujocoRun:
    """One MuJoCo run, assembled once (the phases' row maps, the records, the plant effects, the
    stop checks, the settled start); :meth:`run` steps it (see the module)."""

    def __init__(self, plant, controller, q0, v0, duration, dt, t0=0.0, record_every=1, progress=False,
                 max_violation=1e-3, max_error="auto", on_contact_loss="stop"):  # fmt: skip
        if on_contact_loss not in ("stop", "continue", "adapt"):
            raise DimensionError(f"on_contact_loss: 'stop', 'continue' or 'adapt', got {on_contact_loss!r}")
        #: on_contact_loss: adapt: one re-forming law per phase (one for an unphased run), else None
        self.adapters = _adapters(plant, controller, t0 + duration) if on_contact_loss == "adapt" else None
        if self.adapters is not None and plant.task is None:
            controller = self.adapters[0].law
        self.plant, self.controller, self.mode = plant, controller, on_contact_loss
        h = plant.params.timestep
        self.sub = int(round(dt / h))
        if self.sub < 1 or abs(self.sub * h - dt) > 1e-9 * dt:
            raise DimensionError(f"dt = {dt} s must be a multiple of the MuJoCo timestep {h} s")
        self.t0, self.dt, self.record_every, self.progress = t0, dt, record_every, progress
        self.max_violation = max_violation
        self.steps = int(round(duration / dt))
        task = self.task = plant.task
        self.clock = _PhaseClock(task, controller, t0) if task is not None else None
        rows_c = self.rows = plant.rows
        self.ctrls = controller.controllers if task is not None else [controller]
        if self.adapters is not None:
            self.ctrls = [a.law for a in self.adapters]
        self.systems = [ph.system for ph in task.phases] if task is not None else [controller.system]
        self.outputs = task.rows("outputs") if task is not None else list(controller.system.output_rows)
        self.tracked = [x for x in rows_c if any(x in c.split.hat_names for c in self.ctrls)] if task is not None else \
            controller.split.hat_names  # fmt: skip
        self.maps = [([rows_c.index(r) for r in sysm.constraint_rows], [self.outputs.index(r) for r in sysm.output_rows],
                      [self.tracked.index(r) for r in c.split.hat_names]) for sysm, c in zip(self.systems, self.ctrls)]  # fmt: skip
        R, K = len(rows_c), len(plant.contacts)
        self.sliding = [(k, it.sliding) for k, it in enumerate(plant.contacts) if it.sliding is not None]
        self.recs = _Records(self.steps // record_every + 1, plant.robot.nq, plant.robot.nv, R, len(self.outputs),
                             len(self.tracked), K, len(self.sliding), len(self.ctrls[0].system.actuation.names))  # fmt: skip
        # the sample's state and the plant's measures, views of one buffer in the records' column order
        # (_Records._STATE): filled in place at each sample, recorded by one copy
        self.sample = np.zeros(self.recs.state_width)
        self.q, self.v, self.lam, self.normal, self.pen, self.slip, self.f_slide, self.tangential = self.recs.views(self.sample)
        self.friction = _SlidingFriction(plant, self.sliding) if self.sliding else None
        self.fn_hist = np.full((2, K), np.nan)  # the normal forces of the last two samples
        self.ev = _constraint_evaluator(plant)
        self._phi_k = -1  # the sample the plant's φ was last evaluated at (_phi)
        self.k = 0  # the sample
        # φ recorded, per phase: the law's own (ControlOutput.phi, φ at q on its rows by the
        # protocol) when its constraints are plant functions (the same objects: the same rows of
        # the same kernels at the same q), else the plant's evaluated (offset surfaces, a re-formed
        # law, a law that sees a measured state)
        funcs = {id(f) for f in plant.functions}
        self.phi_from_law = [self.adapters is None and plant.effects is None and sysm is not None
                             and all(id(f) in funcs for f in getattr(sysm, "constraints", [None])) for sysm in self.systems]  # fmt: skip
        self.eq_rows = [i for it in plant.items if it.kind == "equality"
                        for i in range(rows_c.index(it.rows[0]), rows_c.index(it.rows[0]) + it.f.dim)]  # fmt: skip
        self.fb = getattr(controller, "force_feedback", None) if task is None else None  # a sensor: MuJoCo's force
        self.rhat = [rows_c.index(x) for x in self.tracked]
        if self.fb is not None:
            self.fb.reset()
        self.rt = None
        if plant.effects is not None:  # friction, saturation, noise, delay: flatforce's, around MuJoCo
            from .perturbation import EffectsRuntime

            self.rt = EffectsRuntime(self.systems[0], plant.effects, [])
        self.keep_on = on_contact_loss == "continue"  # after a lost contact: the same law, within the effort limits
        T = self.recs.T
        self.tau_applied = np.zeros((T, plant.robot.nv)) if self.rt is not None or self.keep_on else None
        self.limits = [sysm.actuator_limits() for sysm in self.systems] if self.keep_on else None
        self.sticks = np.array([_sticks(it) for it in plant.contacts], dtype=bool)
        self.any_sticks = bool(self.sticks.any())  # a frictionless or a sliding contact slides by design: no slip
        self.gaps = plant.gap_rows()  # a lost contact: no force, its frame above its surface
        self.watched = np.zeros(len(plant.contacts), bool)  # the contacts the phase's law holds (a loss to check)
        self.lost_now: set = set()
        #: contacts lost or released (continue, adapt): {index: armed}, armed once more than lift_band
        #: above their surface; an armed one that carries force again has touched down (:meth:`returns`)
        self.away: dict = {}
        self._seen = 0  # the events already read for new losses and releases
        self._index = {it.f.name: k for k, it in enumerate(plant.contacts)}  # contact name → index
        self._gap_of = {k: (idx, w) for k, idx, w in self.gaps}  # contact index → its gap's φ entries, weights
        self.events, self.warnings = [], []
        self.j_active, self.active_eq, self.eq_at = -1, [], np.zeros(0, np.int64)
        self.watch = [StopPolicy(max_error=max_error) for _ in self.ctrls]  # an angle through its cut, an error past its bound
        for w, c in zip(self.watch, self.ctrls):
            w.watch_outputs(c.system)
            w.watch_error(c, duration)
        self.bad_qacc = int(plant.mujoco.mjtWarning.mjWARN_BADQACC)
        m, d = plant.m, plant.d  # MuJoCo's arrays of a fixed size, viewed once (the views stay d's memory)
        self.qpos, self.qvel, self.qfrc = d.qpos, d.qvel, d.qfrc_applied
        self.kin = (m.site_bodyid, m.body_rootid, d.cvel, d.site_xpos, d.subtree_com, d.site_xmat)
        self.finite = True
        self.steps_at = step_functions(plant.mujoco)  # mj_step, mj_step2 for the compiled parts (None: the bindings)
        warn = d.warning.number  # the int32 counters of a strided view: the bad-acceleration one's address
        self.bad_at = warn.ctypes.data + self.bad_qacc * warn.strides[0]
        self.no_phi = np.zeros(len(self.rows))  # (φ where a sample is not recorded)
        self._plan = None  # the compiled sample's gathers for the last output layout (_plan_of)
        self.stepped1 = False  # the next sample's mj_step1 done by the compiled sample
        self._bar = None  # the run's progress bar (run)
        self.compiled = self._compiled()
        # a phase's law whose output the compiled sample can reuse (no new one per sample): one
        # buffer per phase, filled by the law's step_into (the values its call gives)
        self.reuse = [getattr(c, "reusable_output", lambda: None)() if self.compiled is not None else None
                      for c in self.ctrls]  # fmt: skip
        plant.reset(q0, v0)
        if plant.params.settled_start:
            self.settle(q0, v0)

    def _plan_of(self, j, lay, out, t) -> tuple:
        """(layout, phase, the plan's table, the active equalities' φ entries, φ from the law, the
        output checks' entries and arrays) of the compiled sample for phase j's output layout
        ``lay``: the table (:data:`~flatforce.kernels.mujoco.PLAN`'s rows) holds the effort's, ψ's
        and e's entries, the records' gathers, the φ entries and the checks' arrays; the law's φ
        read in its buffer (the φ entries shifted to its φ field), else the plant's; the checks on
        ψ and e in the buffer (at the phase's first sample, where the error bounds are fixed from
        it, checked here: the kernel checks none)."""
        law = self.phi_from_law[j]
        src, dst, psrc, pdst, _ = self.recs.gather(j, lay, self.maps[j], law)
        eq = self.eq_at
        if law:
            psrc, eq = psrc + lay["phi"][0], eq + lay["phi"][0]
        (a, b), w = lay["tau"], self.watch[j]
        first = w.error_bounds() is None  # (the first sample: its bounds fixed from it, checked now)
        if first:
            w.check_outputs(t, out)
            checks = (0, 0, 0, 0, *_NO_CHECKS)
        else:
            (pa, pb), (ea, eb) = lay["psi"], lay["e"]
            checks = (pa, pb, ea, eb, *w.checks(pb - pa), w.error_bounds())
        values = dict(zip(("psi_a", "psi_b", "e_a", "e_b", "prev", "prev_t", "idx", "half", "bounds"), checks))
        values.update(tau_a=a, tau_b=b, src=src, dst=dst, psrc=psrc, pdst=pdst, eq=eq)
        table = ArgTable(_k.PLAN, values)  # (it keeps the arrays its rows address)
        return (None if first else lay, j, table, eq, law, checks)  # (no layout at the first: built again next sample)

    def _compiled(self):
        """The arguments of the compiled sample after the law (:meth:`compiled_sample`) by address, or
        None where it does not apply: plant effects, a force sensor's
        loop or a re-forming law (their Python between the parts), a sole off its site (its pose
        from Pinocchio first), or a MuJoCo whose memory or library is not the one checked
        (:mod:`flatforce.sim.mujoco_layout`)."""
        plant = self.plant
        if (self.rt is not None or self.fb is not None or self.adapters is not None or plant._layout is None
                or self.steps_at is None or (plant._soles and not plant._sole_sites)):  # fmt: skip
            return None
        m, d, sm = plant.m, plant.d, plant.smap
        fr = self.friction
        v = dict(step2=self.steps_at[1], m=m._address, d=d._address, bad=self.bad_at,
                 q=self.q, iv=sm.iv, jv=sm.jv, rub=sm._rub, ball=sm._ball, free=sm._free, R=sm._R, qfrc=self.qfrc,
                 sites=plant._sites, site_body=m.site_bodyid, body_root=m.body_rootid, cvel=d.cvel, site_xpos=d.site_xpos,
                 subtree_com=d.subtree_com, fn_hist=self.fn_hist, eps=plant.params.sliding_eps, cop=plant.cop,
                 magnitude=self.f_slide, dofnum=m.body_dofnum, dofadr=m.body_dofadr, parent=m.body_parentid,
                 dof_parent=m.dof_parentid, cdof=d.cdof, layout=plant._layout, pyramidal=plant._pyramidal,
                 pair_k=plant._pair_k, pair_sign=plant._pair_sign, sole=plant._is_sole, origin=plant._origin,
                 force=plant._force, torque=plant._torque, normal=self.normal, pen=self.pen, normals=plant._normals,
                 tang=self.tangential, rows=plant._prow, contact=plant._pk, axes=plant._pax, lam=self.lam,
                 on_sites=plant._full[0], full=plant._full[2], full_rows=plant._full[3], full_targets=plant._full[4],
                 site_xmat=d.site_xmat, R3=plant._R3, sticks=self.sticks, dt=self.dt, slipped=self.slip)  # fmt: skip
        v.update(zip(("geom", "efc_address", "dim", "frame", "dist", "pos", "mu"), plant._con))
        v.update(zip(("equality", "eq_active", "eqs", "eq_rows_at", "eq_dims", "tendon", "eq_axes"), plant._eqs))
        v.update(M=self.recs.M, sample=self.sample, finish=2 if plant._rest else int(bool(self.gaps)),
                 max_violation=self.max_violation, step=self.steps_at[0], qpos=self.qpos, qvel=self.qvel, iq=sm.iq, jq=sm.jq,
                 v=self.v, watched=self.watched, step1=self.steps_at[2], step1_next=1)  # fmt: skip
        if fr is not None:
            v.update(which=fr.which, mu_s=fr.mu, normals_s=fr.normals, force_s=fr.force, torque_s=fr.torque, rest_s=fr.rest)
        else:  # (none: the same kernel, no sliding contact)
            v.update(which=np.zeros(0, np.int64), mu_s=np.zeros(0), normals_s=np.zeros((0, 3)), force_s=np.zeros((0, 3)),
                     torque_s=np.zeros((0, 3)), rest_s=np.zeros((0, 3)))  # fmt: skip
        return ArgTable(_k.AFTER_LAW + _k.SAMPLE, v)

    def advance(self, t, sub) -> None:
        """The rest of the sample under the held effort (``sub`` MuJoCo steps), then the next
        sample's q, q̇ from MuJoCo's state (compiled, :func:`~flatforce.kernels.mujoco.advance`,
        where the library is the one checked)."""
        plant, d = self.plant, self.plant.d
        sm = plant.smap
        if self.steps_at is not None:
            code = _k.advance(self.steps_at[0], plant.m._address, d._address, sub, self.bad_at, self.qpos, self.qvel, sm.iq,
                              sm.jq, sm.iv, sm.jv, sm._rub, sm._ball, sm._free, self.q, self.v, sm._R)  # fmt: skip
        else:
            for _ in range(sub):
                plant.mujoco.mj_step(plant.m, d)
            code = 1 if sub and d.warning[self.bad_qacc].number else (0 if sm.to_pin_into(self.qpos, self.qvel, self.q, self.v)
                                                                      else 2)  # fmt: skip
        if code == 1:
            raise Stop(STOP_NAN, f"t = {t:.6g} s: {_UNSTABLE}")
        self.finite = code == 0

    def settle(self, q0, v0) -> None:
        """Every constraint loaded with the rigid law's λ and acceleration at t0
        (:meth:`MujocoPlant.settle`); the law's outputs' velocities held, the friction rows' creep
        velocity in the start state (MuJoCo's state afterwards)."""
        plant, task, t0 = self.plant, self.task, self.t0
        j0 = self.clock.phase(t0, q0) if task is not None else 0
        if task is not None:
            plant.set_active(self.systems[j0].constraint_rows, q0, v0)
        hold = self.systems[j0].kinematics(q0).J_psi
        if self.adapters is not None:  # a law that expects a contact to pull re-forms first: settled as it starts
            self.adapters[j0].check(t0, q0, v0, self.ctrls[j0](t0, q0, v0), self.events, self.warnings)
        lam0 = np.zeros(len(self.rows))
        v = v0
        rate = None
        for _ in range(2):  # the law at the settled velocity (its drift moves with the creep)
            out0 = self.ctrls[j0](t0, q0, v)
            lam0[self.maps[j0][0]] = out0.lambda_expected
            if task is None and self.fb is None and self.adapters is None:
                rate = self._force_rate(q0, v, out0)  # (one law: j0 = 0)
                out0 = self.ctrls[j0](t0, q0, v)
            err, v = plant.settle(q0, v0, out0.tau, lam0, out0.qdd, hold, rate)
        if self.sliding:  # the explicit sliding friction at the start: its normal force the settled contacts'
            tau = out0.tau  # own, and the contacts settled again under the law's effort with that friction
            self.friction.start_at_rest(q0, v0, out0.qdd)  # (a contact at rest: along the law's ŝ)
            for _ in range(2):
                self._start_normals(q0, v, tau)
                qf = np.zeros(plant.m.nv)
                self.friction.apply(self.fn_hist, self.f_slide, qf)
                tau = out0.tau + plant.smap.force_to_pin(q0, qf)
                err, v = plant.settle(q0, v0, tau, lam0, out0.qdd, hold, rate)
            self._start_normals(q0, v, tau)
            if rate is not None:  # the history of a normal force already changing at the rigid rate
                self._start_normal_rates(q0, rate)
        big = float(np.abs(lam0).max(initial=0.0))
        if err > SETTLE_TOL * max(big, 1.0) and plant.settle_worst is not None:  # said, never silent
            row, got, want = plant.settle_worst
            self.warnings.append(f"t = {t0:.6g} s: settled start: MuJoCo's force on {row} is {got:.6g} where the rigid "
                                 f"law has {want:.6g} ({err:.3g} off, more than {SETTLE_TOL:.1%} of the largest force, "
                                 f"{big:.4g}): the run starts with that transient")  # fmt: skip

    def _start_normal_rates(self, q0, rate) -> None:
        """The sliding friction's normal forces of the two samples before the start, f_n − dt ḟ_n
        and f_n − 2 dt ḟ_n (f_n the settled one, ḟ_n the rigid rate's normal force,
        :meth:`UnilateralContacts.normal_forces`, linear in λ): its extrapolation 2 f_n[k−1] −
        f_n[k−2] then follows a force that is already changing, at the first two samples as at
        every later one."""
        from .unilateral import UnilateralContacts

        uni = UnilateralContacts(self.plant.system, None)
        dn = uni.normal_forces(q0, rate, np.zeros(len(uni.names)))
        for k, _ in self.sliding:
            name = self.plant.contacts[k].f.name
            if name in uni.names:
                f, df = self.fn_hist[1, k], self.dt * dn[uni.names.index(name)]
                self.fn_hist[0, k], self.fn_hist[1, k] = f - 2.0 * df, f - df

    def _force_rate(self, q0, v, out0, h: float = 1e-6) -> np.ndarray:
        """The rigid λ̇ at t0 on the plant's rows: the law's λ after an Euler step h along its own
        acceleration (q ⊕ h v, v + h q̈*), by forward difference [N/s]."""
        lam0, qdd = out0.lambda_expected.copy(), out0.qdd.copy()
        robot = self.plant.robot
        out1 = self.ctrls[0](self.t0 + h, robot.integrate(q0, h * v), v + h * qdd)
        rate = np.zeros(len(self.rows))
        rate[self.maps[0][0]] = (out1.lambda_expected - lam0) / h
        return rate

    def _start_normals(self, q0, v0, tau) -> None:
        """MuJoCo's normal forces at the start under ``tau`` into the sliding friction's history."""
        plant, d = self.plant, self.plant.d
        plant.reset(q0, v0)
        plant.smap.force_to_mj(q0, tau, d.qfrc_applied)
        plant.mujoco.mj_forward(plant.m, d)
        plant.measure(q0, np.zeros(len(self.rows)), self.normal, self.pen)
        self.fn_hist[:] = self.normal
        plant.reset(q0, v0)

    # ------------------------------------------------------------ 1. the state map
    def state(self, t):
        """(q, q̇, phase) of the sample at t: q, q̇ mapped from MuJoCo's state (at the end of the last
        sample, :meth:`advance`, or here at the first); mj_step1 moves no coordinate, so MuJoCo's
        state now is this sample's; a new phase's active constraints set (a slider that comes on
        moves only its own coordinates)."""
        plant, q, v = self.plant, self.q, self.v
        if self.k == 0:
            self.finite = plant.smap.to_pin_into(self.qpos, self.qvel, q, v)
        j = self.clock.phase(t, q) if self.task is not None else 0
        if j != self.j_active:
            if self.task is not None:
                active = self.systems[j].constraint_rows
                plant.set_active(active, q, v)
                self.active_eq = [i for i in self.eq_rows if self.rows[i] in active]
                if self.adapters is not None and self.j_active >= 0:
                    self._carry_losses(self.adapters[self.j_active], self.adapters[j])
            else:
                self.active_eq = self.eq_rows
            active = set(self.systems[j].constraint_rows)
            self.watched[:] = [all(r in active for r in it.rows) for it in plant.contacts]
            ci = self.maps[j][0]  # the active equalities' entries in the φ recorded (the law's rows, or the plant's)
            self.eq_at = np.array([ci.index(i) if self.phi_from_law[j] else i for i in self.active_eq], np.int64)
            self.j_active = j
        return q, v, j

    def _carry_losses(self, old, new) -> None:
        """A contact lost in the last phase (or found lost at its last sample) that the new one
        declares and that carries no force now: lost for the new phase's law too, re-formed without
        it before its first effort."""
        unloaded = {it.f.name for k, it in enumerate(self.plant.contacts) if not self.normal[k] > 0.0}
        for x in old.contacts.lost + old.pending:
            if x in new.contacts.names and x in unloaded and x not in new.pending:
                new.pending.append(x)

    # ------------------------------------------------------------ 3. the law's call
    def effort(self, k, t, q, v, j):
        """The law's output at the sample and the effort applied (into ``qfrc_applied``, with the
        explicit sliding friction's)."""
        plant, rt, fb, lam = self.plant, self.rt, self.fb, self.lam
        if fb is not None and k:  # the sensor's last sample: the force that acted over the previous step
            meas = lam[self.rhat] if rt is None else rt.measure_force(lam[self.rhat])
            fb.update(t, self.controller.reference(t).lam, meas)
        if rt is None:
            reuse = self.reuse[j]
            if reuse is not None and self.compiled is not None and not (self.events and self.keep_on):  # (its output reused)
                self.ctrls[j].step_into(t, q, v, None, reuse._buf)
                return reuse, None
            out = self.ctrls[j](t, q, v)
            if self.adapters is not None:  # the law re-formed on the contacts that remain, when one is lost
                out = self.adapters[j].check(t, q, v, out, self.events, self.warnings)
            if self.compiled is not None and isinstance(out, ControlOutput) and not (self.events and self.keep_on):
                return out, None  # checked and applied by the compiled sample (compiled_sample)
            applied = out.tau
            if self.events and self.keep_on:  # a contact was lost (continue): τ̄ within the effort limits
                lim = self.limits[j]
                applied = self.systems[j].actuation.P @ np.clip(out.tau_bar, -lim, lim)
            plant.smap.force_to_mj(q, applied, self.qfrc)
        else:
            qm, vm = rt.measure(q, v)  # the law sees the sensors' state (noise), re-formed on it too
            out = self.ctrls[j](t, qm, vm)
            if self.adapters is not None:
                out = self.adapters[j].check(t, qm, vm, out, self.events, self.warnings)
            tau_bar = out.tau_bar
            if self.events and self.keep_on:  # a contact was lost (continue): τ̄ within the effort limits
                tau_bar = np.clip(tau_bar, -self.limits[j], self.limits[j])
            applied = rt.delayed(rt.saturate(tau_bar))
            plant.smap.force_to_mj(q, applied + rt.friction(v), self.qfrc)
        if self.friction is not None:  # the explicit sliding friction, at this state
            self.friction.apply(self.fn_hist, self.f_slide, self.qfrc)
        self.watch[j].check_outputs(t, out)
        return out, applied

    # ------------------------------------------------------------ 5. the force readout
    def readout(self, t, q, v, j) -> None:
        """The measured forces on the rows, the contacts' normal forces, penetrations and
        tangential forces; a lost contact (stop, recorded, or pending re-formation); the slip."""
        unloaded = self.plant.measure(q, self.lam, self.normal, self.pen, self.tangential)
        self.losses(t, q, v, j, unloaded)
        if self.sliding:  # the last two normal forces, for the explicit sliding friction
            self.fn_hist[0], self.fn_hist[1] = self.fn_hist[1], self.normal
        if self.any_sticks:
            _k.slip(self.sticks, self.normal, self.plant._sites, *self.kin, self.plant._normals, self.plant._is_sole, self.dt,
                    self.slip)  # fmt: skip

    def losses(self, t, q, v, j, unloaded) -> None:
        """A lost contact, when some carry no force: a stop, an event recorded, or a re-formation
        pending (:func:`_contact_loss`); a lost or released one that touched down again
        (:meth:`returns`)."""
        plant, normal = self.plant, self.normal
        if self.mode != "stop" and (self.away or len(self.events) > self._seen):
            self.returns(t, q, v)
        if self.gaps and unloaded:  # a contact the law holds may have left its surface
            adapt = self.adapters[j] if self.adapters is not None else None
            held_rows = self.systems[j].constraint_rows if adapt is None else adapt.held_rows()
            lost = _contact_loss(plant, self.gaps, plant.params.lift_band, normal, lambda: self._phi(q, v), held_rows, t,
                                 self.lost_now, self.events, self.warnings, self.mode)  # fmt: skip
            if lost and adapt is not None:
                adapt.pending += lost  # re-formed before the next sample's effort

    def returns(self, t, q, v) -> None:
        """The contacts lost (MuJoCo's measure) or released (the law expected a pull) since the
        last sample join :attr:`away`; one of them more than ``lift_band`` above its surface is
        armed, and an armed one that carries force again has touched down: an event (t, contact,
        ``touchdown``, its normal force [N]) and a warning; it stays away, disarmed, until it
        leaves again (a law under ``adapt`` holds it as an output still: it is not taken back)."""
        plant, normal, away, index = self.plant, self.normal, self.away, self._index
        for ev in self.events[self._seen :]:
            if ev[2] in ("lost", "released") and ev[1] in index:
                away[index[ev[1]]] = ev[2] == "lost"  # (lost: already past the band)
        self._seen = len(self.events)
        value = None
        for k in list(away):
            if normal[k] > 0.0:
                if away[k]:
                    name = plant.contacts[k].f.name
                    self.events.append((float(t), name, "touchdown", float(normal[k])))
                    self.warnings.append(f"t = {t:.6g} s: contact {name} touched down again (f_n = {normal[k]:.4g} N)")
                    self._seen = len(self.events)
                    away[k] = False
                continue
            if not away[k] and k in self._gap_of:
                idx, w = self._gap_of[k]
                value = self._phi(q, v) if value is None else value
                away[k] = float(w @ value[idx]) > plant.params.lift_band

    def compiled_sample(self, k, t, q, v, j, out) -> bool:
        """The compiled rest of the sample after the law (:func:`~flatforce.kernels.mujoco.sample_at`):
        its effort and the sliding friction into ``qfrc_applied``, ``mj_step2``, the readout in
        MuJoCo's memory, the normal forces' history, the slip, the record, the rest of the
        sample and the next state.  True when it did all that; False when the record and the
        rest are the caller's, after a readout the Python finishes here (a pad's rows, a lost
        contact, more contacts than the readout's scratch)."""
        table, recs, buf, lay = self.compiled, self.recs, out._buf, out._lay
        i = recs.n if k % self.record_every == 0 else -1
        plan = self._plan
        if plan is None or plan[0] is not lay or plan[1] != j:
            plan = self._plan = self._plan_of(j, lay, out, t)
        _, _, pt, eq, law, checks = plan
        phi = buf if law else (self._phi(q, v) if i >= 0 else self.no_phi)  # (the law's φ: in its buffer)
        nxt = k < self.steps  # the next sample's mj_step1 in this one's kernel, where no phase switches before it
        if self.clock is not None:  # (unphased: the table's flag stays 1)
            nxt = nxt and self.clock.steady(self.t0 + (k + 1) * self.dt)
            table.T[_k.STEP1_NEXT, 0] = nxt
        what, n, worst = _k.sample_at(table.T, table.F, pt.T, buf, phi, i, t, float(j), self.sub - 1 if k < self.steps else -1)
        return self._outcome(what, n, worst, k, t, q, v, j, out, i, phi, eq, checks, nxt)

    def _outcome(self, what, n, worst, k, t, q, v, j, out, i, phi, eq, checks, nxt) -> bool:
        """After :func:`~flatforce.kernels.mujoco.sample_at` at sample k (recorded as i, or i < 0;
        ``nxt``: the kernel was asked for the next sample's mj_step1): its outcome's bookkeeping,
        or its stop; True when the sample is done (see :meth:`compiled_sample`)."""
        recs = self.recs
        self.stepped1 = False
        if what == _k.DONE:
            if i >= 0:  # recorded
                recs.n += 1
                if self.tau_applied is not None:
                    self.tau_applied[i] = out.tau
            self.stepped1 = nxt  # (the next sample's mj_step1 done)
            return True
        if what == _k.CHECKED:
            w, (pa, pb, ea, eb) = self.watch[j], checks[:4]
            w.raise_for(n, t, out._buf[pa:pb], out._buf[ea:eb])
        if what == _k.UNSTABLE:
            raise Stop(STOP_NAN, f"t = {t:.6g} s: {_UNSTABLE}")
        plant = self.plant
        if what == _k.UNREAD:  # more contacts than the readout's scratch: read through the bindings (the scratch grown)
            self.readout(t, q, v, j)
            self.compiled = self._compiled()  # (on the new scratch)
            return False
        if what == _k.READ:
            if plant._rest:  # a pad's rows, a sole's off its site
                plant._rest_rows(q, self.lam, plant._force, plant._torque)
            self.losses(t, q, v, j, n)
            return False
        if i >= 0:  # recorded (NOT_FINITE, UNSTABLE_AFTER, VIOLATED)
            recs.n += 1
            if self.tau_applied is not None:
                self.tau_applied[i] = out.tau
        if what == _k.UNSTABLE_AFTER:
            raise Stop(STOP_NAN, f"t = {t:.6g} s: {_UNSTABLE}")
        if what == _k.VIOLATED:
            self._violated(t, phi, worst, eq)
        self.finite = False  # NOT_FINITE: the next sample stops at its state
        return True

    def steady(self, k, j) -> int:
        """Samples k, k + 1, … of phase j where the last one was done by the compiled sample and
        nothing between the parts needs the loop's Python: each sample's mj_step1 done by the one
        before (no phase switches at it: :meth:`_PhaseClock.steady`), the law's output reused
        (:meth:`effort`'s first case) under the compiled sample's plan for it (its gathers and
        checks fixed).  Each sample is the law's ``step_into`` and
        :func:`~flatforce.kernels.mujoco.sample_at`: the calls :meth:`state`, :meth:`effort` and
        :meth:`compiled_sample` make there, in one loop without their layers (the same
        numbers).  Returns the first sample not done here (the loop's parts do it from its
        start), or ``steps + 1``."""
        out, plan, table = self.reuse[j], self._plan, self.compiled
        if (out is None or table is None or (self.events and self.keep_on) or plan is None or plan[0] is not out._lay
                or plan[1] != j):  # fmt: skip
            return k
        _, _, pt, eq, law, checks = plan
        T, F, P, buf, fj, no_phi = table.T, table.F, pt.T, out._buf, float(j), self.no_phi
        step_into, sample_at, outcome = self.ctrls[j].step_into, _k.sample_at, self._outcome
        recs, every, steps, sub, t0, dt = self.recs, self.record_every, self.steps, self.sub - 1, self.t0, self.dt
        clock, q, v, tau_applied, bar = self.clock, self.q, self.v, self.tau_applied, self._bar
        until = clock.until if clock is not None else None
        flag = bool(T[_k.STEP1_NEXT, 0])  # (its value in the table: the kernel reads it there)
        while self.stepped1:
            self.k = k
            t = t0 + k * dt
            step_into(t, q, v, None, buf)
            i = recs.n if k % every == 0 else -1
            phi = buf if law else (self._phi(q, v) if i >= 0 else no_phi)
            last = k == steps
            nxt = not last  # the next sample's mj_step1 in this one's kernel
            if clock is not None:  # (no phase switches in the loop: the clock's limit stays)
                nxt = nxt and t0 + (k + 1) * dt < until
                if nxt != flag:
                    T[_k.STEP1_NEXT, 0] = flag = nxt
            what, n, worst = sample_at(T, F, P, buf, phi, i, t, fj, -1 if last else sub)
            if not outcome(what, n, worst, k, t, q, v, j, out, i, phi, eq, checks, nxt):
                self.rest(k, t, q, v, j, out, out.tau if tau_applied is not None else None)
            if last:
                return k + 1
            if bar is not None and k % 200 == 0:
                bar.update(200)
            k += 1
        return k

    def rest(self, k, t, q, v, j, out, applied) -> None:
        """The sample's record and the rest of its step, where the compiled sample left them to
        the Python parts."""
        if k % self.record_every == 0:
            self.record(t, q, v, j, out, applied)
        if k < self.steps:
            self.advance(t, self.sub - 1)

    def _phi(self, q, v) -> np.ndarray:
        """The plant's φ at the sample's (q, v), evaluated once per sample (the loss check and the
        records share it)."""
        if self._phi_k != self.k:
            self.ev.evaluate(q, v)
            self._phi_k = self.k
        return self.ev.value

    # ------------------------------------------------------------ 6. the records
    def record(self, t, q, v, j, out, applied) -> None:
        """The sample's record; a stop when an active equality's |φ| passes ``max_violation``."""
        law = self.phi_from_law[j]
        phi = out.phi if law else self._phi(q, v)
        i, worst = self.recs.add(t, j, self.sample, out, self.maps[j], phi, law, self.eq_at)
        if self.tau_applied is not None:
            self.tau_applied[i] = applied
        if worst > self.max_violation:
            self._violated(t, phi, worst, self.eq_at)

    def _violated(self, t, phi, worst, eq):
        """The stop at an active equality past ``max_violation`` (``eq``: their entries in ``phi``)."""
        bad = self.active_eq[int(np.argmax(np.abs(phi[eq])))]
        raise Stop(STOP_VIOLATION, f"t = {t:.6g} s: |phi[{self.rows[bad]}]| = {worst:.3g} > {self.max_violation:g}")

    # ------------------------------------------------------------ the loop
    def run(self) -> SimulationResult:
        mj, m, d = self.plant.mujoco, self.plant.m, self.plant.d
        steps, t0, dt = self.steps, self.t0, self.dt
        bad = d.warning[self.bad_qacc]  # a live view of MuJoCo's counter
        bar = self._bar = progress_bar(self.progress, steps, f"mujoco {self.plant.robot.name}")
        stop, message = STOP_COMPLETED, ""
        wall = _time.perf_counter()
        k = 0
        try:
            while k <= steps:
                t = t0 + k * dt
                self.k = k
                q, v, j = self.state(t)
                if self.stepped1:  # (by the last compiled sample)
                    self.stepped1 = False
                else:
                    mj.mj_step1(m, d)
                if not self.finite:
                    raise Stop(STOP_NAN, f"t = {t:.6g} s: state became non-finite")
                out, applied = self.effort(k, t, q, v, j)
                if applied is None:  # the compiled rest of the sample (or its readout, the rest below)
                    done = self.compiled_sample(k, t, q, v, j, out)
                    applied = out.tau if self.tau_applied is not None else None
                else:
                    done = False
                    mj.mj_step2(m, d)
                    if bad.number:  # MuJoCo reset the state: say so and stop, keep the records
                        raise Stop(STOP_NAN, f"t = {t:.6g} s: {_UNSTABLE}")
                    self.readout(t, q, v, j)
                if not done:
                    self.rest(k, t, q, v, j, out, applied)
                if k == steps:
                    break
                if k == 0 and self.friction is not None:  # (a start at rest slides along the law's ŝ at its first sample)
                    self.friction.rest[:] = 0.0
                if bar is not None and k % 200 == 0:
                    bar.update(200 if k else 1)
                k += 1
                if self.stepped1:  # the samples after it, while nothing needs the parts' Python
                    k = self.steady(k, j)
        except SingularityError as exc:
            stop = STOP_NONORTH if isinstance(exc, NonOrthogonalityError) else STOP_CHART
            message = f"t = {t0 + self.k * dt:.6g} s: {exc}"
        except _Timeout as exc:
            stop, message = "touchdown_timeout", str(exc)
        except Stop as exc:
            stop, message = exc.reason, exc.message
        except KeyboardInterrupt:
            stop, message = STOP_INTERRUPTED, f"t = {t0 + self.k * dt:.6g} s: interrupted"
        finally:
            if bar is not None:
                bar.close()
        return self.result(stop, message, _time.perf_counter() - wall)

    def result(self, stop, message, wall) -> SimulationResult:
        """What was recorded, with the measured contacts, the switches, the events."""
        plant, task, recs, rows_c, tracked = self.plant, self.task, self.recs, self.rows, self.tracked
        g = recs.get
        one = lambda name: g(name)[:, 0]  # noqa: E731  (a column of its own)
        names = {"q": plant.robot.q_names, "v": plant.robot.v_names, "actuators": list(self.ctrls[0].system.actuation.names),
                 "constraints": list(rows_c), "outputs": list(self.outputs), "tracked": list(tracked)}  # fmt: skip
        if task is not None:
            names["phases"] = task.names
        lam, lam_hat_ref = g("lam"), g("lambda_hat_ref")
        lam_hat = lam[:, [rows_c.index(x) for x in tracked]]
        if task is not None:  # measured on a tracked row only while it is tracked
            lam_hat[np.isnan(lam_hat_ref)] = np.nan
        res = SimulationResult(
            t=one("t"), q=g("q"), v=g("v"), tau=g("tau"), tau_bar=g("tau_bar"), lam=lam,
            lambda_expected=g("lambda_expected"), lambda_hat=lam_hat, lambda_hat_ref=lam_hat_ref,
            psi=g("psi"), psi_ref=g("psi_ref"), e=g("e"), e_dot=g("e_dot"), phi=g("phi"),
            rcond_chart=one("rcond_chart"), rcond_split=one("rcond_split"), det_sign_chart=one("det_sign_chart"),
            det_sign_split=one("det_sign_split"), names=names, stop_reason=stop, message=message, wall_time=wall, dt=self.dt,
            phase=one("phase").astype(np.int64) if task is not None else None,
        )  # fmt: skip
        if self.tau_applied is not None:
            res.tau_applied = self.tau_applied[: recs.n]
        if self.fb is not None and res.t.size:  # the recorded λ̂_ref was the outer loop's command
            res.lambda_hat_cmd = res.lambda_hat_ref
            res.lambda_hat_ref = np.ascontiguousarray(self.controller.reference(res.t).lam.reshape(res.t.size, -1))
        if self.clock is not None:
            res.switches = self.clock.switches
        res.contact_events, res.warnings = self.events, self.warnings + res.warnings
        if self.adapters is not None:
            res.adaptations = sorted((r for a in self.adapters for r in a.law.reforms), key=lambda r: r["t"])
        sliding = self.sliding
        normal, friction, tang = g("normal"), g("friction"), g("tang")
        res.measured = {"engine": "mujoco", "contacts": [it.f.name for it in plant.contacts], "normal_force": normal,
                        "penetration": g("pen"), "slip": g("slip"),
                        "frictional": self.sticks.tolist(),
                        "sliding_friction": plant.params.sliding_friction,
                        "explicit_friction": {plant.contacts[k].f.name: friction[:, i].copy() for i, (k, _) in enumerate(sliding)}}  # fmt: skip
        ft = {it.f.name: (friction[:, [i for i, (kk, _) in enumerate(sliding) if kk == k][0]] if it.sliding is not None
                          else tang[:, k], normal[:, k]) for k, it in enumerate(plant.contacts)}  # fmt: skip
        res.sliding = sliding_report(plant.system, res, plant.params.sliding_friction, ft)
        if res.t.size:
            self._law_force_warnings(res)
        return res

    def _law_force_warnings(self, res) -> None:
        """A warning where the law's forces λ_expected leave a declared contact's cone or support
        (:meth:`~flatforce.model.contacts.ContactModel.margins` over the run, after it; a task's
        phase by phase, on its phase's rows, a margin within 1e-6 N of 0 unloaded by design at
        its releases and touchdowns): MuJoCo's contact cannot carry them, it lifts off, slides or
        tips there (the own plant, whose contacts hold any wrench, stops: ``contact_violation``)."""
        from ..model.contacts import COP, FRICTION, NORMAL, YAW

        does = {NORMAL: "lifts off where the rigid law pulls", FRICTION: "slides where the rigid law holds it",
                COP: "tips where the rigid law holds it", YAW: "turns where the rigid law holds it"}  # fmt: skip
        tol = 1e-6 if self.task is not None else 0.0
        for j, sysm in enumerate(self.systems):
            cm = sysm.contacts
            at = np.flatnonzero(res.phase == j) if self.task is not None else np.arange(res.t.size)
            if not cm or not at.size:
                continue
            lam = res.lambda_expected[np.ix_(at, self.maps[j][0])]
            ok = np.isfinite(lam).all(axis=1)  # (a re-formed law's lost rows)
            at, lam = at[ok], lam[ok]
            for m in cm.margins(res.t[at], res.q[at], lam) if at.size else []:
                first = m.first_violation(tol)
                if first is not None:
                    where = f" (phase {self.task.phases[j].name!r})" if self.task is not None else ""
                    res.warnings.append(f"the law's forces{where}: {m.message(tol=tol)}: MuJoCo's contact cannot carry them "
                                        f"(it {does.get(first[0], 'gives way')})")  # fmt: skip


class _Timeout(Exception):
    pass


def _adapters(plant, controller, t_end) -> list:
    """One :class:`_Adapt` per phase of a task's law, or the one of an unphased run's law: each a
    law that re-forms itself (:func:`flatforce.planning.adapt.adaptive`)."""
    laws = [controller] if plant.task is None else list(controller.controllers)
    for law in laws:
        if not callable(getattr(law, "adapt", None)):
            raise DimensionError(f"on_contact_loss: adapt in MuJoCo needs a law that re-forms itself "
                                 f"(ff.adaptive(law): an ff.AdaptiveLaw, or a task's law with one per phase), got a "
                                 f"{type(law).__name__}")  # fmt: skip
    return [_Adapt(law, t_end) for law in laws]


class _Adapt:
    """``on_contact_loss: adapt`` in MuJoCo: a law (:class:`~flatforce.AdaptiveLaw`, a phase's or
    the run's) re-formed without a contact, at the sample where it is found lost — MuJoCo's measure
    (no force, its frame past ``lift_band``: :func:`_contact_loss`), or the law's own expectation
    that the contact would pull (f_n of λ_expected below −tol: a soft contact cannot pull, it would
    lift) — or, in a phase that declares a contact lost in the phase before, at its first sample."""

    def __init__(self, controller, t_end):
        from .unilateral import RELEASE_TOL, UnilateralContacts

        self.law, self.t_end, self.tol = controller, float(t_end), RELEASE_TOL
        self.contacts = UnilateralContacts(controller.system, None)
        self.fn = np.zeros(len(self.contacts.names))
        self.pending: list[str] = []  # lost by MuJoCo's measure at the last sample

    def held_rows(self) -> list[str]:
        return self.contacts.held_rows()

    def check(self, t, q, v, out, events, warnings):
        """The law's output at (t, q, v), re-formed first when a contact is found lost (see the
        class): MuJoCo's losses of the last sample together, then the contact the law expects to
        pull most, one at a time (as the own plant releases them) until none pulls."""
        uni, lost = self.contacts, self.pending
        self.pending = []
        for _ in range(len(uni.names) + 1):
            if not lost:
                fn = uni.normal_forces(q, out.lambda_expected, self.fn)  # (a lost contact's λ is 0 there)
                pull = uni.held & (fn < -self.tol)
                if not pull.any():
                    return out
                k = int(np.argmin(np.where(pull, fn, np.inf)))
                lost = [uni.names[k]]
                events.append((float(t), uni.names[k], "released", float(fn[k])))
                warnings.append(f"t = {t:.6g} s: contact {uni.names[k]} released: the law expects it to pull "
                                f"(f_n = {fn[k]:.4g} N) (simulation.on_contact_loss: adapt)")  # fmt: skip
            for name in lost:
                uni.set_held(uni.names.index(name), False)
            lost = []
            try:
                self.law.adapt(t, q, v, uni.lost, self.t_end)
            except FlatforceError as exc:
                raise Stop(STOP_NO_LAW, str(exc)) from None
            out = self.law(t, q, v)
        return out


def _contact_loss(plant, gaps, band, normal, phi, active_rows, t, lost_now, events, warnings, mode) -> None:
    """The contacts the active law holds as constraints that have no force and their frames more
    than ``band`` above their surfaces are lost: a stop naming them all (``mode="stop"``), else an
    event and a warning each (once, until the contact carries force again).  ``phi()``: the plant's
    φ at the sample (evaluated only when a held contact carries no force)."""
    lost, value = [], None
    for k, idx, w in gaps:
        it = plant.contacts[k]
        if normal[k] > 0.0 or not all(r in active_rows for r in it.rows):
            lost_now.discard(k)
            continue
        if value is None:
            value = phi()
        gap = float(w @ value[idx])
        if gap > band and k not in lost_now:
            lost.append((k, it.f.name, gap))
    if not lost:
        return []
    what = (f"t = {t:.6g} s: {', '.join(f'contact {name} lost ({gap:.3g} m above its surface)' for _, name, gap in lost)}: "
            f"no force and more than lift_band = {band:g} m off, while the law holds it as a constraint")  # fmt: skip
    if mode == "stop":
        raise Stop(STOP_CONTACT_LOST, what + " (simulation.on_contact_loss: stop)")
    for k, name, gap in lost:
        lost_now.add(k)
        events.append((float(t), name, "lost", gap))
    warnings.append(what + f" (the run went on: simulation.on_contact_loss: {mode})")
    return [name for _, name, _ in lost]


class _PhaseClock:
    """Which phase of a task a MuJoCo run is in: time-based ends on the task clock (a duration
    from the actual start), a touchdown event when the contact function's normal row reaches
    its surface (the real one: MuJoCo's contact geometry lies on it) after its ``after``; one
    record per switch (planned and actual time)."""

    def __init__(self, task, controller, t0):
        self.task, self.planned = task, controller.task
        self.j, self.start = task.phase_index(t0), t0
        self.switches: list[dict] = []
        self.heights = {k: task.event_height(k) for k in task.events}
        self.until = self._steady_until()  #: the time [s] before which this phase cannot switch

    def _steady_until(self) -> float:
        """The time before which a sample cannot switch the phase (:meth:`steady`): +inf in the
        last phase, −inf before a touchdown event (its height decides), else the phase's
        time-based end less 1e-12 s."""
        task, j = self.task, self.j
        if j >= len(task.phases) - 1:
            return np.inf
        if j in self.heights:
            return -np.inf
        until = task.specs[j].until
        end = self.start + float(until["duration"]) if "duration" in until else float(until["time"])
        return end - 1e-12

    def steady(self, t) -> bool:
        """True when a sample at time t cannot switch the phase (:meth:`phase`): the last phase, or
        a time-based end after t; False before a touchdown event (its height decides)."""
        return t < self.until

    def phase(self, t, q) -> int:
        task, j = self.task, self.j
        if j >= len(task.phases) - 1:
            return j
        switch = False
        if j in self.heights:
            e = task.events[j]
            if t >= e.after and self.heights[j](q) <= 0.0:
                switch = True
            elif t >= e.timeout:
                raise _Timeout(f"t = {t:.6g} s: {e.row} has not touched down by the timeout of phase {task.phases[j].name!r}")
        else:
            switch = t >= self.until
        if switch:
            sw = self.planned.switches[j]
            self.switches.append({"t_planned": sw.t, "t": t, "before": sw.before, "after": sw.after,
                                  "released": list(sw.released), "added": list(sw.added)})  # fmt: skip
            self.j, self.start = j + 1, t
            self.until = self._steady_until()
        return self.j


class _SlidingFriction:
    r"""The explicit Coulomb force of the sliding contacts (``sliding_friction: explicit``), added
    to MuJoCo's ``qfrc_applied`` at each sample: f_t = −μ f_n ŝ_ε at each contact's site (its
    moment r × f_t about the site for a pad's centre of pressure r), ŝ_ε = v_t/√(|v_t|² + ε²)
    from the site's velocity in MuJoCo's kinematics at this sample's state, f_n this sample's
    normal force extrapolated from the last two measured (2 f_n[k−1] − f_n[k−2]: the force is
    solved after the friction is applied; the one-sample lag cost ur5_table 3e-3 N, the
    extrapolation leaves O(dt²)) (:func:`~flatforce.kernels.mujoco.sliding_friction`); the
    generalized force Jᵀ (f_t, r × f_t) as ``mj_applyFT``'s (:func:`~flatforce.kernels.mujoco.apply_ft`)."""

    def __init__(self, plant, sliding):
        self.plant = plant
        self.which = np.array([k for k, _ in sliding], np.int64)
        self.mu = np.array([float(sl[0]) for _, sl in sliding])
        self.normals = np.array([np.asarray(sl[2], float) for _, sl in sliding]).reshape(-1, 3)
        m, d = plant.m, plant.d
        self.kin = (plant._sites, m.site_bodyid, m.body_rootid, d.cvel, d.site_xpos, d.subtree_com)
        self.chain = (m.body_dofnum, m.body_dofadr, m.body_parentid, m.dof_parentid)
        self.cdof = d.cdof
        self.force, self.torque = np.zeros((len(sliding), 3)), np.zeros((len(sliding), 3))
        self.rest = np.zeros((len(sliding), 3))  # ŝ of a start at rest, for its first sample (zero: ŝ_ε)

    def apply(self, fn_hist, magnitude, qfrc) -> None:
        """Add the forces into ``qfrc`` (MuJoCo's coordinates), their magnitudes into ``magnitude`` [N]."""
        plant = self.plant
        _k.sliding_friction(self.which, self.mu, self.normals, self.rest, *self.kin, fn_hist, plant.params.sliding_eps,
                            plant.cop, self.force, self.torque, magnitude, self.chain, self.cdof, qfrc)  # fmt: skip

    def start_at_rest(self, q, v, qdd) -> None:
        """At a settled start (q, q̇) with the rigid law's q̈*: each sliding contact at rest
        (|v_t| ≤ REST_SPEED) slides at its first sample along the direction the law's does, its
        tangential acceleration's (:func:`~flatforce.model.sliding.slip_direction`), not along
        ŝ_ε of the creep velocity (about 0 at rest: no friction where the law has μ f_n)."""
        from ..model.dynamics import REST_SPEED
        from ..model.functions.base import kinematics_pass
        from ..model.sliding import frame_motion, slip_direction

        plant = self.plant
        kinematics_pass(plant.model, plant.data, q, v)
        for i, k in enumerate(self.which):
            Jp, acc, _ = frame_motion(plant.model, plant.data, plant.contacts[k].f.frame_id)
            s, speed = slip_direction(Jp, acc, self.normals[i], v, qdd, REST_SPEED)
            if speed <= REST_SPEED:
                self.rest[i] = s


def _sticks(it) -> bool:
    """A contact meant to stick (friction on a point or a sole, not a sliding one: a one-row
    point or a pad)."""
    return it.f.contact.friction is not None and not is_sliding(it.f)


def _constraint_evaluator(plant):
    from ..model.evaluator import Evaluator

    return Evaluator(plant.robot, plant.functions)
