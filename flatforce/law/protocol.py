r"""What the simulator and the plant see of a controller: the :class:`Controller` protocol
and the law's output, :class:`ControlOutput`.

A controller is anything with its model (``system``), its force split (``split``, fixed when
it is built) and ``ctrl(t, q, v) → ControlOutput``.  A controller that shares its rows with
the plant may also offer the fused step of :class:`FusedController`; the simulator uses it
when ``shares_rows_with(plant)`` says so, and the plain call otherwise.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..kernels.step import out_layout
from ..model.dynamics import PlantState
from ..model.structure import ForceSplit


class ControlOutput:
    r"""One evaluation of the law; every field is a view into one vector owned by this object.

    Attributes:
        tau: generalized force P τ̄ (nv) [N·m, N].
        tau_bar: actuator efforts τ̄ (l).
        lambda_expected: the constraint force the law expects, λ = R̄ λ̄ + R̂ λ̂_ref (r) [N, N·m].
        lambda_bar: λ̄ (n − l), the forces that follow.
        lambda_hat_ref: λ̂_ref (r − n + l), the tracked forces' reference.
        psi, psi_ref, psi_ref_dot, psi_ref_ddot: output ψ, ψ_ref, ψ̇_ref, ψ̈_ref (n − r).
        e, e_dot: e = ψ − ψ_ref and ė = Jψ q̇ − ψ̇_ref.
        qdd: the commanded acceleration q̈* (nv).
        phi: constraint value φ(q) (r).
        rcond_chart, rcond_split: margins of [Jφ; Jψ] and [Jφᵀ R̄  P] (rcond₁).
        det_sign_chart, det_sign_split: the signs of their determinants (±1): a change
            between two evaluations is a crossing of the singular set.
    """

    __slots__ = ("_buf", "_lay")
    _FIELDS = ("tau", "tau_bar", "lambda_expected", "lambda_bar", "lambda_hat_ref", "psi",
               "psi_ref", "psi_ref_dot", "psi_ref_ddot", "e", "e_dot", "qdd", "phi")  # fmt: skip

    def __init__(self, buf: np.ndarray, layout: dict):
        self._buf, self._lay = buf, layout

    @classmethod
    def from_parts(cls, n: int, r: int, l: int, **parts) -> ControlOutput:
        lay, size = out_layout(n, r, l)
        buf = np.empty(size)
        for name, (a, b) in lay.items():
            buf[a:b] = parts[name]
        return cls(buf, lay)

    def _get(self, name):
        a, b = self._lay[name]
        return self._buf[a:b]

    rcond_chart = property(lambda s: float(s._buf[s._lay["rcond_chart"][0]]))
    rcond_split = property(lambda s: float(s._buf[s._lay["rcond_split"][0]]))
    det_sign_chart = property(lambda s: float(s._buf[s._lay["det_sign_chart"][0]]))
    det_sign_split = property(lambda s: float(s._buf[s._lay["det_sign_split"][0]]))

    def as_dict(self) -> dict:
        d = {k: self._get(k).copy() for k in self._FIELDS}
        d["rcond_chart"], d["rcond_split"] = self.rcond_chart, self.rcond_split
        d["det_sign_chart"], d["det_sign_split"] = self.det_sign_chart, self.det_sign_split
        return d

    def __repr__(self) -> str:
        return f"ControlOutput(tau={np.round(self.tau, 6).tolist()}, rcond_chart={self.rcond_chart:.3g}, rcond_split={self.rcond_split:.3g})"


for _name in ControlOutput._FIELDS:  # the vector fields, read-only views of the one buffer
    setattr(ControlOutput, _name, property(lambda s, _n=_name: s._get(_n)))


@runtime_checkable
class Controller(Protocol):
    """What :func:`~flatforce.simulate` needs of a controller: its system (the model it
    uses), its force split (fixed when it is built) and ``ctrl(t, q, v) → ControlOutput``."""

    system: object
    split: ForceSplit

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> ControlOutput: ...


@runtime_checkable
class FusedController(Controller, Protocol):
    """A :class:`Controller` that can also do the plant's forward dynamics in its own step, at
    the same (q, v), reusing its rows and its RNEA (:meth:`FlatController.step_and_plant`)."""

    def shares_rows_with(self, plant) -> bool: ...

    def step_and_plant(self, t: float, q: np.ndarray, v: np.ndarray, plant) -> tuple[ControlOutput, PlantState]: ...


@runtime_checkable
class AdaptiveController(Controller, Protocol):
    """A :class:`Controller` that re-forms itself when the plant loses contacts
    (``on_contact_loss: adapt``, :class:`~flatforce.AdaptiveLaw`): ``adapt(t, q, v, lost, t_end)``
    makes the law in force one without the contacts ``lost`` (their function names; empty: the
    nominal law), planned to ``t_end`` [s]; a :class:`~flatforce.FlatforceError` when none exists.
    ``reforms`` lists one record per re-formation."""

    reforms: list

    def adapt(self, t: float, q: np.ndarray, v: np.ndarray, lost: list, t_end: float) -> dict: ...
