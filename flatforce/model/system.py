r"""ConstrainedSystem: a robot with constraints φ(q) = 0, flat outputs ψ(q) and actuation P.

The model of section 2:

.. math::
    M(q)\ddot q + H(q, \dot q) = J_\phi^\top(q)\,\lambda + P\bar\tau, \qquad \phi(q) = 0,

with n = nv degrees of freedom, r constraint rows, l actuators (l ≥ n − r) and n − r
output rows ψ along the constraint surface.  Together ξ = (φ, ψ) is a local chart.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .actuation import Actuation
from ..errors import DimensionError, FlatforceError
from .functions import HolonomicFunction, evaluate_all, kinematics_pass, stack_rows
from .structure import SINGULAR_TOL, ForceSplit, Structure, analyse, choose_split


@dataclass
class ChartState:
    r"""Everything the control law needs from one kinematics pass at (q, v).

    Attributes:
        q [nq], v [nv]: the state.
        phi, J_phi, drift_phi: φ(q) (r,), Jφ (r × n), J̇φ v (r,).
        psi, J_psi, drift_psi: ψ(q) (n − r,), Jψ, J̇ψ v.
    """

    q: np.ndarray
    v: np.ndarray
    phi: np.ndarray
    J_phi: np.ndarray
    drift_phi: np.ndarray
    psi: np.ndarray
    J_psi: np.ndarray
    drift_psi: np.ndarray

    @property
    def J_chart(self) -> np.ndarray:
        """[Jφ; Jψ] (n × n)."""
        return np.vstack([self.J_phi, self.J_psi])

    @property
    def drift_chart(self) -> np.ndarray:
        return np.concatenate([self.drift_phi, self.drift_psi])


def _as_functions(items, what: str) -> list[HolonomicFunction]:
    if isinstance(items, HolonomicFunction):
        items = [items]
    out = list(items or [])
    for i, f in enumerate(out):
        if not isinstance(f, HolonomicFunction):
            raise FlatforceError(f"{what}[{i}] is a {type(f).__name__}, not a holonomic function")
    return out


class ConstrainedSystem:
    r"""A robot with holonomic constraints, flat outputs and actuators.

    Args:
        robot: a :class:`flatforce.Robot`.
        constraints: the functions whose rows make φ(q) = 0 (r rows in all).
        outputs: the functions whose rows make ψ(q) (exactly n − r rows).
        actuated: the active joint names (default every joint except a free-flyer root),
            or an :class:`Actuation` (e.g. from a general matrix P).
        controlled_forces: ``"auto"`` (R̄/R̂ by column-pivoted QR at the first state
            used) or the names of the r − n + l constraint rows whose forces λ̂ are tracked.

    Raises:
        DimensionError: l < n − r, outputs without n − r rows, repeated row names.
        UnknownNameError: a frame, joint or row that does not exist.
    """

    def __init__(
        self,
        robot,
        constraints: Sequence[HolonomicFunction],
        outputs: Sequence[HolonomicFunction],
        actuated: Sequence[str] | Actuation | None = None,
        controlled_forces: str | Sequence[str] = "auto",
    ):
        self.robot = robot
        self._spec = (constraints, outputs, actuated, controlled_forces)
        self.constraints = [f.bind(robot) for f in _as_functions(constraints, "constraints")]
        self.outputs = [f.bind(robot) for f in _as_functions(outputs, "outputs")]
        self.constraint_rows = stack_rows(self.constraints)
        self.output_rows = stack_rows(self.outputs)
        #: the output rows' periods (n − r), 0 where a row does not wrap (HolonomicFunction.periodic)
        self.output_periods = np.concatenate([f.periods for f in self.outputs]) if self.outputs else np.zeros(0)
        #: the output rows' ranges (n − r), 2π for an angle (HolonomicFunction.value_range), else 0
        self.output_ranges = np.concatenate([f.value_range for f in self.outputs]) if self.outputs else np.zeros(0)
        allrows = self.constraint_rows + self.output_rows
        dup = sorted({x for x in allrows if allrows.count(x) > 1})
        if dup:
            raise DimensionError(f"row names must be unique; repeated: {dup}")
        if isinstance(actuated, Actuation):
            self.actuation = actuated
        else:
            self.actuation = Actuation.from_joints(robot, actuated)
        n, r, l = self.n, self.r, self.l
        if r > n:
            raise DimensionError(f"{r} constraint rows ({', '.join(self.constraint_rows)}) exceed n = nv = {n}")
        if len(self.output_rows) != n - r:
            raise DimensionError(
                f"outputs have {len(self.output_rows)} rows ({', '.join(self.output_rows) or 'none'}); "
                f"they must have n - r = {n} - {r} = {n - r}"
            )
        if l < n - r:
            raise DimensionError(
                f"l = {l} actuators ({', '.join(self.actuation.names) or 'none'}) < n - r = "
                f"{n} - {r} = {n - r}: the system is not flat (Theorem 2 needs l >= n - r)"
            )
        if isinstance(controlled_forces, str):
            if controlled_forces != "auto":
                raise DimensionError(
                    f"controlled_forces must be 'auto' or a list of constraint rows, got {controlled_forces!r}"
                )
            self.controlled_forces = None
        else:
            self.controlled_forces = list(controlled_forces)
            # validate names and count now (rank is checked at a configuration)
            from ..errors import UnknownNameError

            for name in self.controlled_forces:
                if name not in self.constraint_rows:
                    raise UnknownNameError("constraint row", name, self.constraint_rows, "controlled_forces")
            if len(set(self.controlled_forces)) != len(self.controlled_forces) or len(
                self.controlled_forces
            ) != r - n + l:
                raise DimensionError(
                    f"controlled_forces names {len(set(self.controlled_forces))} distinct rows; exactly "
                    f"r - n + l = {r} - {n} + {l} = {r - n + l} force rows can be tracked"
                )
        self.data = robot.model.createData()
        self._evaluator = None

    # ---------------------------------------------------------------- sizes
    @property
    def n(self) -> int:
        return self.robot.nv

    @property
    def r(self) -> int:
        return len(self.constraint_rows)

    @property
    def l(self) -> int:
        return self.actuation.l

    @property
    def model(self) -> pin.Model:
        return self.robot.model

    def names(self) -> dict[str, list[str]]:
        """Coordinate and row names: q, v, actuators, constraints, outputs."""
        return {
            "q": self.robot.q_names, "v": self.robot.v_names, "actuators": self.actuation.names,
            "constraints": self.constraint_rows, "outputs": self.output_rows,
        }  # fmt: skip

    def with_robot(self, robot, constraints=None) -> ConstrainedSystem:
        """The same constraints (or the given ones), outputs and actuation on another robot
        model (e.g. a plant with mass errors for robustness studies)."""
        c, o, a, cf = self._spec
        c = c if constraints is None else constraints
        if isinstance(a, Actuation):
            a = Actuation.from_matrix(robot, a.P, a.names)
        return ConstrainedSystem(robot, c, o, a, cf)

    # ---------------------------------------------------------------- evaluation
    def check_state(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Shapes and finiteness of (q, v)."""
        q = np.asarray(q)
        if q.shape != (self.robot.nq,) or not np.all(np.isfinite(q)):
            raise DimensionError(f"q must be {self.robot.nq} finite numbers, got shape {q.shape}")
        if v is not None:
            v = np.asarray(v)
            if v.shape != (self.n,) or not np.all(np.isfinite(v)):
                raise DimensionError(f"v must be {self.n} finite numbers, got shape {v.shape}")

    def actuator_limits(self) -> np.ndarray:
        """|τ̄_k| ≤ limit_k [N·m or N] per actuator from the URDF effort limits: an actuator that
        drives one coordinate j (column P[:, k] = p e_j) gets effort_j / |p|; any other has none
        (+inf)."""
        eff = self.robot.effort_limits()
        P = self.actuation.P
        out = np.full(P.shape[1], np.inf)
        for k in range(P.shape[1]):
            nz = np.flatnonzero(P[:, k])
            if nz.size == 1:
                out[k] = eff[nz[0]] / abs(P[nz[0], k])
        return out

    @property
    def contacts(self):
        """The declared contacts (:class:`~flatforce.model.contacts.ContactModel`; false when none)."""
        if getattr(self, "_contacts", None) is None:
            from .contacts import ContactModel

            self._contacts = ContactModel(self)
        return self._contacts

    @property
    def evaluator(self):
        """The compiled evaluator of all rows (φ then ψ), built on first use."""
        if self._evaluator is None:
            from .evaluator import Evaluator

            self._evaluator = Evaluator(self.robot, self.constraints + self.outputs)
        return self._evaluator

    def kinematics(
        self, q: np.ndarray, v: np.ndarray | None = None, data: pin.Data | None = None, backend: str = "compiled"
    ) -> ChartState:
        """φ, ψ, their Jacobians and drifts from one kinematics pass at (q, v).

        ``backend="numpy"`` evaluates every function with its own NumPy code (the compiled
        evaluator's oracle) on ``data``."""
        q = np.asarray(q, dtype=float)
        v = np.zeros(self.n) if v is None else np.asarray(v, dtype=float)
        if q.shape != (self.robot.nq,) or v.shape != (self.n,):  # (the compiled rows read past a short one)
            self.check_state(q, v)
        r = self.r
        if backend == "compiled":
            ev = self.evaluator
            ev.evaluate(q, v)
            val, J, d = ev.value.copy(), ev.J.copy(), ev.drift.copy()
            return ChartState(q, v, val[:r], J[:r], d[:r], val[r:], J[r:], d[r:])
        data = self.data if data is None else data
        model = self.robot.model
        kinematics_pass(model, data, q, v)
        phi, Jp, dp = evaluate_all(self.constraints, model, data, q, v, self.n)
        psi, Jo, do = evaluate_all(self.outputs, model, data, q, v, self.n)
        return ChartState(q, v, phi, Jp, dp, psi, Jo, do)

    def constraint_value(self, q: np.ndarray) -> np.ndarray:
        """φ(q) (r,)."""
        return self.kinematics(q).phi

    def force_split(self, q: np.ndarray, tol: float = SINGULAR_TOL, backend: str = "compiled",
                    slip_directions=None) -> ForceSplit:  # fmt: skip
        """R̄/R̂ at q: the user's ``controlled_forces`` rank-checked, or the automatic choice
        (``backend`` of :meth:`kinematics`).  ``slip_directions`` {sliding contact: directions
        ŝ (k × 3, world)}: R̄ must also keep [J_effᵀ R̄ P] regular with each contact sliding
        along each of them (:func:`~flatforce.model.structure.choose_split`'s alternatives)."""
        st = self.kinematics(q, backend=backend)
        alternatives = self.slip_alternatives(q, st.J_phi, slip_directions) if slip_directions else ()
        return choose_split(st.J_phi, self.actuation, self.constraint_rows, self.controlled_forces, tol,
                            alternatives=alternatives)  # fmt: skip

    def slip_alternatives(self, q, J_phi, slip_directions) -> list:
        """[(label, J_eff)] at q: one per sliding contact and direction ŝ in ``slip_directions``
        {contact: (k × 3)}, that contact sliding along ŝ (J_eff,i = Jφ,i − μσ ŝᵀJ_p), the others
        as Jφ."""
        from .functions import kinematics_pass
        from .sliding import effective_jacobian, frame_motion, sliding_contacts

        contacts = {c.name: c for c in sliding_contacts(self.constraints)}
        model, data = self.robot.model, self.model.createData()
        kinematics_pass(model, data, q, np.zeros(self.n))
        out = []
        for name, dirs in slip_directions.items():
            c = contacts.get(name)
            if c is None:
                continue
            motion = frame_motion(model, data, c.frame_id)
            for d in np.atleast_2d(np.asarray(dirs, dtype=float)):
                J = effective_jacobian([c], J_phi, [motion], [d])
                out.append((f"with {name} sliding along {np.round(d, 3).tolist()}", J))
        return out

    def fixed_split(self) -> ForceSplit | None:
        """The split when it cannot depend on q: rows named in ``controlled_forces``, all rows
        tracked (l = n) or none (n − l = r); None when the automatic choice depends on q."""
        rows = self.constraint_rows
        if self.controlled_forces is not None:
            hat = self.controlled_forces
        elif self.n == self.l:
            hat = rows
        elif self.n - self.l == self.r:
            hat = []
        else:
            return None
        rhat = tuple(rows.index(h) for h in hat)
        return ForceSplit(tuple(i for i in range(len(rows)) if i not in rhat), rhat, tuple(rows))

    def structure(self, q: np.ndarray, split: ForceSplit | None = None, tol: float = SINGULAR_TOL) -> Structure:
        """The :class:`Structure` at q: n, r, l, tracked rows, rank margins, worst directions."""
        self.check_state(q)
        st = self.kinematics(q)
        return analyse(
            st.J_phi, st.J_psi, self.actuation, self.constraint_rows, self.output_rows,
            self.robot.v_names, split, self.controlled_forces, tol,
        )  # fmt: skip

    def __repr__(self) -> str:
        return (
            f"ConstrainedSystem({self.robot.name}: n={self.n}, r={self.r}, l={self.l}, "
            f"constraints={self.constraint_rows}, outputs={self.output_rows})"
        )
