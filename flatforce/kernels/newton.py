r"""One Newton iteration of the flat parametrization on the chart ξ(q) = (φ(q), ψ(q)).

After a Pinocchio pass at q, :func:`newton_point` evaluates the rows, the residual
‖ξ(q) − ξ*‖ and factors the chart [Jφ; Jψ] once; then either the residual is below the
tolerance and the same factors give the velocity q̇ = [Jφ; Jψ]⁻¹ (0, ψ̇*), or they give the
Newton step δq = −[Jφ; Jψ]⁻¹ (ξ(q) − ξ*) (to be applied as q ⊕ δq).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .lu import lu_solve
from .layout import D_NV, D_R, F_FW, F_J, F_NT, F_PER, F_VAL, F_W1
from .step import _f, _f2, control_chart, control_chart_basic, eval_packed, eval_packed_basic
from .variant import variant


@njit(cache=True, error_model="numpy")
def newton_point(q, Jw, X, I, F, iw, S, tol, euclidean, q_next, t, out):
    """Rows at q after a position pass (with q̇ = 0: no drift is needed, so J̇_w is not read),
    the residual against ξ* = (0, S[0, :m]) and, with the chart factored once, either the
    velocity for (0, S[1, :m]) (converged) or the step; both in the F_NT segment (a
    zero q̇, δq, q̇, then rcond₁).  The chart's work arrays are the control step's (F_W1, F_FW, iw).
    For a Euclidean robot the next iterate q ⊕ δq = q + δq goes into q_next.  At convergence,
    when ``out`` is not empty, the control step's first solve at (q, q̇) follows on the same
    factors (:func:`~flatforce.kernels.step.control_chart`, reference S, time t): the rows
    with q̇, e, ė and q̈* into ``out``, J̇_w formed from J_w and q̇ (no second Pinocchio pass).
    Returns (residual, rcond₁ of the chart, converged)."""
    n, r = I[D_NV], I[D_R]
    NT = _f(I, F, F_NT, 3 * n + 1)
    v0, dq, v = NT[:n], NT[n : 2 * n], NT[2 * n : 3 * n]
    eval_packed(q, v0, Jw, X, I, F)
    val = _f(I, F, F_VAL, n)
    J = _f2(I, F, F_J, n, n)
    At = _f2(I, F, F_W1, n, n)
    per = _f(I, F, F_PER, n - r)
    s = 0.0
    for k in range(n):
        e = val[k] - (S[0, k - r] if k >= r else 0.0)
        if k >= r and per[k - r] > 0.0:  # a wrapping output: the residual modulo its period
            e -= per[k - r] * np.floor(e / per[k - r] + 0.5)
        s += e * e
        dq[k] = -e
        v[k] = S[1, k - r] if k >= r else 0.0
        for c in range(n):
            At[c, k] = J[k, c]  # column-major chart
    nrm = np.sqrt(s)
    converged = nrm < tol
    rc = lu_solve(At, v if converged else dq, iw, _f(I, F, F_FW, 4 * n + 2))
    NT[3 * n] = rc
    if converged and out.shape[0] > 0:
        control_chart(t, q, v, Jw, X, I, F, iw, out, np.int64(5), S)  # rows (1), the chart's factors (4); int64, not a
        # literal 5, so that the caller from Python and this one share one compiled signature
    if euclidean and not converged:
        for k in range(n):
            q_next[k] = q[k] + dq[k]
    return nrm, rc, converged


@njit(cache=True, error_model="numpy")
def predict(q, v, a, h, euclidean, d, q_out):
    """The predictor of the next sample: d = q̇ h + ½ q̈ h², and q ⊕ d = q + d into q_out for
    a Euclidean robot (else the caller integrates)."""
    for j in range(v.shape[0]):
        d[j] = h * v[j] + 0.5 * h * h * a[j]
        if euclidean:
            q_out[j] = q[j] + d[j]


#: :func:`newton_point` without the orientation rows (:mod:`.variant`)
newton_point_basic = variant(newton_point, "newton_point_basic", eval_packed=eval_packed_basic,
                             control_chart=control_chart_basic)  # fmt: skip
