"""The paper's figure set with matplotlib (imported lazily: the core does not need it).

A simulation gives four panels, as figures 2–5 (fully actuated) and 6–9 (under-actuated)
of the seed paper: reference position ψ_ref (solid) with tracking error e (dashed) [m];
joint angles [rad]; actuator torques [N·m]; contact forces λ (solid) with λ̂_ref
(dashed) [N].  The horizontal axis is time [s].
"""

from __future__ import annotations

import numpy as np

_MAX_LINES = 12


def pyplot():
    """matplotlib's pyplot on the file backend Agg (unless the user chose one already)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _lines(ax, t, arr, names, style="-", prefix=""):
    for i, n in enumerate(names[:_MAX_LINES]):
        ax.plot(t, arr[:, i], style, lw=1.2, label=f"{prefix}{n}")
    if len(names) > _MAX_LINES:
        ax.text(0.99, 0.02, f"(+{len(names) - _MAX_LINES} more rows)", transform=ax.transAxes, ha="right", fontsize=7)


_STYLE = {"x": "-", "y": "--", "z": ":", "rx": "-", "ry": "--", "rz": ":"}


def _is_torque(row: str) -> bool:
    """A log3 row (``name.rx`` …, ``name.r0`` …): its force is a torque [N·m]."""
    suffix = row.rsplit(".", 1)[-1] if "." in row else ""
    return len(suffix) == 2 and suffix[0] == "r" and (suffix[1] in "xyz" or suffix[1].isdigit())


def _force_panel(ax, t, lam, lam_ref, rows, tracked):
    """Constraint forces grouped per function (one colour each, a line style per component),
    forces [N] on the left axis and torques [N·m] on a right one; every tracked reference is a
    wide translucent band of its row's colour, each in the legend."""
    groups = list(dict.fromkeys(r.rsplit(".", 1)[0] if "." in r else r for r in rows))
    torque_rows = [r for r in rows if _is_torque(r)]
    axT = ax.twinx() if torque_rows and len(torque_rows) < len(rows) else None
    handles = []
    for i, row in enumerate(rows[: 4 * _MAX_LINES]):
        g = row.rsplit(".", 1)[0] if "." in row else row
        color = f"C{groups.index(g) % 10}"
        style = _STYLE.get(row.rsplit(".", 1)[-1], "-")
        a = axT if (axT is not None and row in torque_rows) else ax
        handles += a.plot(t, lam[:, i], style, color=color, lw=1.2, label=row + (" [N m]" if row in torque_rows else ""))
        if row in tracked:
            j = tracked.index(row)
            handles += a.plot(t, lam_ref[:, j], "-", color=color, lw=4.0, alpha=0.25, label=f"ref {row}")
    ax.set_ylabel("force [N]" if len(torque_rows) < len(rows) else "torque [N m]")
    if axT is not None:
        axT.set_ylabel("torque [N m]")
    ax.set_title("constraint forces" + (" (bands: tracked references)" if tracked else " (follow the motion)"))
    ax.set_xlabel("time [s]")
    ax.legend(handles=handles, fontsize=6, loc="upper right", ncol=2 if len(handles) > 8 else 1)


def figure_result(result, title: str = ""):
    """A 2 × 2 matplotlib Figure of a :class:`~flatforce.SimulationResult`."""
    plt = pyplot()
    nm = result.names
    t = result.t
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    ax = axes[0, 0]
    _lines(ax, t, result.psi_ref, nm["outputs"], "-", "ref ")
    ax.set_ylabel("psi_ref [m, rad]")
    ax2 = ax.twinx()
    for i, n in enumerate(nm["outputs"][:_MAX_LINES]):
        ax2.plot(t, result.e[:, i], "--", lw=1.0, color=f"C{i + 3}", label=f"e {n}")
    ax2.set_ylabel("tracking error e (dashed)")
    ax.set_title("reference position and tracking error")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    k = min(len(h1), 6)  # at most 6 rows named: their reference and their error
    ax.legend(h1[:k] + h2[:k], l1[:k] + l2[:k], fontsize=7, loc="upper right", ncol=2 if k > 3 else 1)

    ax = axes[0, 1]
    scalar = [i for i, n in enumerate(nm["q"]) if not n.startswith("root_joint.")]
    _lines(ax, t, result.q[:, scalar], [nm["q"][i] for i in scalar])
    ax.set_title("joint angles")
    ax.set_ylabel("q [rad]")
    ax.legend(fontsize=7, loc="upper right")

    ax = axes[1, 0]
    _lines(ax, t, result.tau_bar, nm["actuators"])
    ax.set_title("control torques")
    ax.set_ylabel("tau [N m]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7, loc="upper right")

    _force_panel(axes[1, 1], t, result.lam, result.lambda_hat_ref, nm["constraints"], nm.get("tracked", []))
    mark_contact_events(axes[1, 1], getattr(result, "contact_events", []))
    for a in axes.ravel():
        a.grid(alpha=0.3)
    shade_phases(axes.ravel(), t, result.phase, nm.get("phases", []))
    stop = "" if result.stop_reason == "completed" else f"  [stopped: {result.stop_reason}]"
    fig.suptitle(f"{title}{stop}")
    fig.tight_layout()
    return fig


#: a contact event's line colour: a loss red, a touchdown green
_EVENT_COLOR = {"released": "C3", "lost": "C3", "no_contact": "C3", "touchdown": "C2"}


def mark_contact_events(ax, events, most: int = 8) -> None:
    """The unplanned contact events (``SimulationResult.contact_events``: t [s], contact, kind,
    value) as dotted vertical lines on ``ax``, the first ``most`` of them named at its foot."""
    for i, (t, name, kind, _) in enumerate(events):
        ax.axvline(t, color=_EVENT_COLOR.get(kind, "0.3"), lw=1.0, ls=":", label="_event")
        if i < most:
            ax.text(t, 0.02, f" {name} {kind}", transform=ax.get_xaxis_transform(), rotation=90, ha="right",
                    va="bottom", fontsize=6, color=_EVENT_COLOR.get(kind, "0.3"))  # fmt: skip  (below the legend)


def shade_phases(axes, t, phase, names) -> None:
    """A task's phases as shaded bands (alternate phases grey) on every axis, each named at the
    top of the first; nothing for a run without phases."""
    if phase is None or not len(t):
        return
    starts = [int(i) for i in np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]])]
    for j, i0 in enumerate(starts):
        t0 = t[i0]
        t1 = t[starts[j + 1]] if j + 1 < len(starts) else t[-1]
        k = int(phase[i0])
        for a in axes:
            if k % 2:
                a.axvspan(t0, t1, color="0.5", alpha=0.12, lw=0)
            if j:
                a.axvline(t0, color="0.35", lw=0.7, ls="--")
        if k < len(names):
            ax = axes[0]
            ax.text(0.5 * (t0 + t1), 0.02, names[k], transform=ax.get_xaxis_transform(), ha="center", va="bottom",
                    fontsize=7, color="0.25")  # fmt: skip


def figure_plan(p, title: str = "", effort_limits: np.ndarray | None = None, contacts=None):
    """Flat parametrization: q, τ̄ (with effort limits) and λ along the plan, and when
    contacts are declared their smallest margin per contact (unilateral and friction, N)."""
    plt = pyplot()
    nm = p.names
    fig, axes = plt.subplots(4 if contacts else 3, 1, figsize=(9, 10 if contacts else 8), sharex=True)
    scalar = [i for i, n in enumerate(nm["q"]) if not n.startswith("root_joint.")]
    _lines(axes[0], p.t, p.q[:, scalar], [nm["q"][i] for i in scalar])
    axes[0].set_ylabel("q [rad]")
    _lines(axes[1], p.t, p.tau_bar, nm["actuators"])
    if effort_limits is not None:
        peak = np.abs(p.tau_bar).max(initial=0.0)
        for k, lim in enumerate(effort_limits[:_MAX_LINES]):
            if np.isfinite(lim) and lim < 2 * peak:  # only limits that are in play
                axes[1].axhline(lim, color=f"C{k}", ls=":", lw=0.8)
                axes[1].axhline(-lim, color=f"C{k}", ls=":", lw=0.8)
    axes[1].set_ylabel("tau [N m]")
    _force_panel(axes[2], p.t, p.lam, p.lambda_hat_ref, nm["constraints"], nm.get("tracked", []))
    axes[2].axhline(0.0, color="k", lw=0.6)
    axes[2].set_xlabel("")
    if contacts:
        for k, m in enumerate(contacts[:_MAX_LINES]):
            force = [v for c, v in m.margins.items() if c in ("normal", "friction")]
            axes[3].plot(p.t, np.minimum.reduce(force), color=f"C{k}", lw=1.2, label=m.name)
        axes[3].axhline(0.0, color="r", lw=0.8)
        axes[3].set_ylabel("contact margin [N]")
    axes[-1].set_xlabel("time [s]")
    for i, a in enumerate(axes):
        a.grid(alpha=0.3)
        if i != 2:  # the force panel has its own legend (forces and torques, two axes)
            a.legend(fontsize=7, loc="upper right")
    shade_phases(list(axes), p.t, getattr(p, "phase", None), nm.get("phases", []))
    fig.suptitle(title + ("" if p.complete else "  [plan incomplete]"))
    fig.tight_layout()
    return fig


def singular_grids(system, joints, ranges=None, q=None, split=None, n: int = 121) -> dict:
    r"""det [Jφ; Jψ], det [Jφᵀ R̄  P] and φ over a grid of two joint coordinates, the other
    coordinates held at ``q`` (default the robot's reference posture).

    Args:
        joints: two 1-dof joint names (a, b).
        ranges: ((a_min, a_max), (b_min, b_max)) [rad or m] (default ±π).
        split: the force split for R̄ (default the system's at ``q``).

    Returns a dict: ``a``, ``b`` (n,), ``det_chart``, ``det_split`` (n × n, rows over b),
    ``phi`` (n × n × r).
    """
    robot = system.robot
    ja, jb = (robot.joint(j, where="singular_map") for j in joints)
    if ja.nq != 1 or jb.nq != 1:
        raise ValueError(f"singular_map needs two 1-dof joints with one coordinate each, got {joints}")
    q = robot.q_reference.copy() if q is None else np.array(q, dtype=float)
    ranges = ranges or ((-np.pi, np.pi), (-np.pi, np.pi))
    a, b = np.linspace(*ranges[0], n), np.linspace(*ranges[1], n)
    if split is None:
        split = system.fixed_split() or system.structure(q).split
    if split is None:
        from ..errors import NonOrthogonalityError

        raise NonOrthogonalityError("singular_map: no force split at the held configuration q; give split= (a controller's .split)")
    Rbar, P = split.Rbar, system.actuation.P
    det_chart, det_split = np.zeros((n, n)), np.zeros((n, n))
    phi = np.zeros((n, n, system.r))
    for i, vb in enumerate(b):
        for k, va in enumerate(a):
            q[ja.idx_q], q[jb.idx_q] = va, vb
            st = system.kinematics(q)
            det_chart[i, k] = np.linalg.det(st.J_chart)
            det_split[i, k] = np.linalg.det(np.hstack([st.J_phi.T @ Rbar, P]))
            phi[i, k] = st.phi
    return {"a": a, "b": b, "det_chart": det_chart, "det_split": det_split, "phi": phi, "joints": tuple(joints)}


def singular_map(system, joints, ranges=None, q=None, plan=None, split=None, n: int = 121, ax=None):
    r"""The singular sets on a map of two joint coordinates (the others held at ``q``):
    det [Jφ; Jψ] = 0 (the chart, red), det [Jφᵀ R̄  P] = 0 (non-orthogonality, blue), the
    constraint manifold φ = 0 (black) and, when given, the planned path (green).  For the
    paper's arm on (joint1, joint2) this is the picture behind figures 6–9: the path must stay
    on φ = 0 between the two families of curves.  Returns the Figure.
    """
    plt = pyplot()
    g = singular_grids(system, joints, ranges, q, split, n)
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.5, 5.5))
    else:
        fig = ax.figure
    A, B = np.meshgrid(g["a"], g["b"])
    ax.contour(A, B, g["det_chart"], levels=[0.0], colors="C3", linewidths=1.6)
    ax.contour(A, B, g["det_split"], levels=[0.0], colors="C0", linewidths=1.6)
    for k in range(g["phi"].shape[2]):
        ax.contour(A, B, g["phi"][:, :, k], levels=[0.0], colors="k", linewidths=1.0, linestyles="--")
    handles = [plt.Line2D([], [], color="C3", lw=1.6, label="det [Jphi; Jpsi] = 0 (chart)"),
               plt.Line2D([], [], color="C0", lw=1.6, label="det [Jphi^T Rbar P] = 0 (non-orthogonality)"),
               plt.Line2D([], [], color="k", lw=1.0, ls="--", label="phi = 0")]  # fmt: skip
    if plan is not None:
        robot = system.robot
        ia, ib = (robot.joint(j).idx_q for j in joints)
        ax.plot(plan.q[:, ia], plan.q[:, ib], color="C2", lw=2.2)
        handles.append(plt.Line2D([], [], color="C2", lw=2.2, label="planned path"))
    ax.set_xlabel(f"{joints[0]} [rad]")
    ax.set_ylabel(f"{joints[1]} [rad]")
    ax.legend(handles=handles, fontsize=7, loc="upper right")
    ax.set_title("singular sets and the constraint manifold")
    return fig
