r"""A law re-formed on the contacts that remain (``simulation.on_contact_loss: adapt``).

When a contact of the plant is lost (:mod:`flatforce.sim.unilateral`: released, or found
absent at the start), the flat law built for the rigid contact set commands forces the world
cannot give.  :class:`AdaptiveLaw` re-forms it, in the step where the loss is found, on what
remains:

* the constraints: the nominal law's, without the lost contacts' functions (r' < r rows);
* the outputs: the nominal outputs, then each lost contact's rows, held where they left
  (ψ_ref constant at φ(q_loss), ψ̇_ref = ψ̈_ref = 0): a foot that lifted stays where it lifted,
  a tool that found no surface holds its height;
* R̄/R̂: chosen anew at q_loss (:meth:`~flatforce.ConstrainedSystem.force_split`), r' − n + l
  tracked rows;
* λ̂_ref: the force distribution on the new support (:func:`~flatforce.planning.distribution.
  distribute_forces`, every remaining contact in its cone, every actuator within its limit),
  planned along the new reference from t_loss to the end of the run on a grid of
  ``distribution_dt`` [s] and splined — none when no row is left to track;
* the gains, margins and settings of the nominal law.

If no law exists on what remains — too few actuators for the outputs (l < n − r'), a singular
chart or split, no distribution that keeps the remaining contacts — :meth:`AdaptiveLaw.adapt`
raises :class:`~flatforce.errors.FlatforceError` naming why; the run stops with
``no_valid_law``.

A run asks for it with ``on_contact_loss: adapt`` (the config wraps its law; from Python,
``ff.simulate(system, ff.adaptive(law), …, on_contact_loss="adapt")``, which makes a task's law
one with an :class:`AdaptiveLaw` per phase): the simulators see only
its ``adapt`` method (:class:`~flatforce.law.protocol.AdaptiveController`).

The adaptive law keeps the nominal law's interface (``system``, ``split``, ``reference``, its
output layout): a lost row's λ is 0, its φ the value of the output that holds it, a tracked row
that is tracked no more has λ̂_ref NaN.  So a run records the same columns before and after.
"""

from __future__ import annotations

import numpy as np

from ..errors import FlatforceError
from ..law.controller import FlatController
from ..law.protocol import ControlOutput
from ..law.reference import Constant, Reference
from ..model.system import ConstrainedSystem
from .distribution import distribute_forces


def adaptive(controller):
    """The law of ``on_contact_loss: adapt``: ``controller`` (a
    :class:`~flatforce.FlatController`) as an :class:`AdaptiveLaw`; a task's
    :class:`~flatforce.law.phased.PhasedController` as a copy whose phases' laws are each an
    :class:`AdaptiveLaw` (each re-forms itself in its phase); a law that re-forms itself already
    as it is."""
    import copy

    if callable(getattr(controller, "adapt", None)):
        return controller
    phases = getattr(controller, "controllers", None)
    if phases is None:
        return AdaptiveLaw(controller)
    out = copy.copy(controller)
    out.controllers = [c if callable(getattr(c, "adapt", None)) else AdaptiveLaw(c) for c in phases]
    out._span, out._law = (np.inf, -np.inf, None), out.controllers[0]
    return out


class AdaptiveLaw:
    """The nominal law ``law`` (a :class:`~flatforce.FlatController`) until :meth:`adapt`
    re-forms it on the contacts that remain (see the module); ``ctrl(t, q, v)`` evaluates the
    law in force, in the nominal law's output layout."""

    def __init__(self, law, distribution_dt: float = 0.02):
        if not isinstance(law, FlatController):
            raise FlatforceError(f"AdaptiveLaw re-forms a FlatController, got a {type(law).__name__}")
        if law.force_feedback is not None:  # (the simulators would not sample its sensor: the loop would stay open)
            raise FlatforceError("force_feedback with on_contact_loss: adapt is not supported: a re-formed law tracks "
                                 "other force rows than the loop measures; use on_contact_loss: continue, or leave "
                                 "force_feedback out")  # fmt: skip
        self.nominal = law
        self.system, self.split, self.reference = law.system, law.split, law.reference
        self.force_feedback = None
        self.distribution_dt = float(distribution_dt)
        self.current = law
        self.lost: list[str] = []  # the contacts the law in force does without
        self.reforms: list[dict] = []  # per re-formation: t, lost, tracked rows, holds
        self._map = None

    def __call__(self, t, q, v) -> ControlOutput:
        if self._map is None:
            return self.nominal(t, q, v)
        out = self.current(t, q, v)
        src, dst, buf = out._buf, self._map, self._buf
        buf[dst[0]] = src[dst[1]]
        return self._out

    def adapt(self, t: float, q, v, lost: list[str], t_end: float) -> dict:
        """Re-form the law at (t, q, v) without the contacts ``lost`` (names of the nominal
        law's constraint functions; empty: the nominal law again), its λ̂_ref planned to
        ``t_end`` [s]; returns the record of the re-formation."""
        law, sysm = self.nominal, self.nominal.system
        names = {f.name for f in sysm.constraints}
        unknown = [x for x in lost if x not in names]
        if unknown:
            raise FlatforceError(f"on_contact_loss: adapt: {unknown} are no constraints of the law")
        if not lost:
            self.current, self._map, self.lost = law, None, []
            rec = {"t": float(t), "lost": [], "tracked": list(law.split.hat_names), "holds": {}}
            self.reforms.append(rec)
            return rec
        keep = [f for f in sysm.constraints if f.name not in lost]
        held = [f for f in sysm.constraints if f.name in lost]
        why = f"t = {t:.6g} s: on_contact_loss: adapt: no valid law without {', '.join(lost)}"
        try:
            new = ConstrainedSystem(sysm.robot, keep, list(sysm.outputs) + held, sysm.actuation)
        except FlatforceError as exc:
            raise FlatforceError(f"{why}: {exc}") from None
        outputs = dict(zip(sysm.output_rows, law.reference.psi))
        m = sysm.n - sysm.r  # the new outputs: the nominal ones, then the lost contacts' rows
        holds = dict(zip(new.output_rows[m:], new.kinematics(q, v).psi[m:].tolist()))
        outputs.update({row: Constant(x) for row, x in holds.items()})
        try:
            st = new.structure(q)
            if st.split is None:
                raise FlatforceError(f"no force split R̄/R̂ on the {new.r} rows that remain: {st.split_error}")
            split = st.split
            forces = self._forces(new, split, Reference(outputs, {}), t, t_end, q)
            ctrl = FlatController(new, Reference(outputs, forces), law.gains, split=split, min_margin=law.min_margin,
                                  backend=law.backend, rest_speed=law.rest_speed,
                                  damping_timestep=law.damping_timestep)  # fmt: skip
        except FlatforceError as exc:
            raise FlatforceError(f"{why}: {exc}") from None
        self._layout(ctrl)
        self.current, self.lost = ctrl, list(lost)
        rec = {"t": float(t), "lost": list(lost), "tracked": list(split.hat_names), "holds": holds}
        self.reforms.append(rec)
        return rec

    def _forces(self, new, split, reference, t, t_end, q) -> dict:
        """λ̂_ref of the re-formed law: none to track, or the distribution on the new support."""
        if not split.hat_names:
            return {}
        if not new.contacts:
            raise FlatforceError(f"the rows {split.hat_names} are left to track and no declared contact to "
                                 f"distribute them on")  # fmt: skip
        h = self.distribution_dt
        steps = max(3, int(np.ceil((t_end - t) / h)))
        times = t + np.arange(steps + 1) * ((t_end - t) / steps if t_end > t else h)
        dist = distribute_forces(new, reference, times, q_guess=q, split=split)
        return dist.signals()

    def _layout(self, ctrl) -> None:
        """The gather from the re-formed law's output vector into the nominal layout."""
        nom, new = self.nominal, ctrl
        ln, ls = nom._lay, new._lay
        src, dst = [], []

        def put(name_d, rows_d, name_s, rows_s):
            a, b = ln[name_d][0], ls[name_s][0]
            dst.extend(a + i for i in rows_d)
            src.extend(b + i for i in rows_s)

        for name in ("tau", "tau_bar", "lambda_bar", "qdd", "rcond_chart", "rcond_split", "det_sign_chart",
                     "det_sign_split"):  # fmt: skip
            k = ln[name][1] - ln[name][0]
            put(name, range(k), name, range(k))
        m = nom.system.n - nom.system.r
        for name in ("psi", "psi_ref", "psi_ref_dot", "psi_ref_ddot", "e", "e_dot"):
            put(name, range(m), name, range(m))  # the nominal outputs come first in the new law's
        crow, nrow = nom.system.constraint_rows, new.system.constraint_rows
        both = [i for i, x in enumerate(crow) if x in nrow]
        for name in ("lambda_expected", "phi"):
            put(name, both, name, [nrow.index(crow[i]) for i in both])
        orow = new.system.output_rows
        lost_rows = [i for i, x in enumerate(crow) if x in orow]  # a lost row's φ: the output that holds it
        put("phi", lost_rows, "psi", [orow.index(crow[i]) for i in lost_rows])
        hn, hs = nom.split.hat_names, new.split.hat_names
        still = [i for i, x in enumerate(hn) if x in hs]
        put("lambda_hat_ref", still, "lambda_hat_ref", [hs.index(hn[i]) for i in still])
        self._buf = np.zeros(nom._nout)
        for i in range(*ln["lambda_hat_ref"]):
            if i - ln["lambda_hat_ref"][0] not in still:
                self._buf[i] = np.nan  # a row tracked no more
        self._map = (np.array(dst, dtype=np.int64), np.array(src, dtype=np.int64))
        self._out = ControlOutput(self._buf, ln)
