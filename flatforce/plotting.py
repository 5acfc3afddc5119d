"""The paper's figure set with matplotlib (imported lazily: the core does not need it).

A simulation gives four panels, as figures 2–5 (fully actuated) and 6–9 (under-actuated)
of the seed paper: reference position ψ_ref (solid) with tracking error e (dashed) [m];
joint angles [rad]; actuator torques [N·m]; contact forces λ (solid) with λ̂_ref
(dashed) [N].  The horizontal axis is time [s].
"""

from __future__ import annotations

import numpy as np

_MAX_LINES = 12


def _mpl():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _lines(ax, t, arr, names, style="-", prefix=""):
    for i, n in enumerate(names[:_MAX_LINES]):
        ax.plot(t, arr[:, i], style, lw=1.2, label=f"{prefix}{n}")
    if len(names) > _MAX_LINES:
        ax.text(0.99, 0.02, f"(+{len(names) - _MAX_LINES} more rows)", transform=ax.transAxes, ha="right", fontsize=7)


def figure_result(result, title: str = ""):
    """A 2 × 2 matplotlib Figure of a :class:`~flatforce.SimulationResult`."""
    plt = _mpl()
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
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper right")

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

    ax = axes[1, 1]
    _lines(ax, t, result.lam, nm["constraints"])
    tracked = nm.get("tracked", [])
    for j, n in enumerate(tracked[:_MAX_LINES]):
        ax.plot(t, result.lambda_hat_ref[:, j], "k--", lw=0.9, label=f"ref {n}" if j < 3 else None)
    ax.set_title("contact forces" + (" (dashed: tracked reference)" if tracked else " (follow the motion)"))
    ax.set_ylabel("lambda [N]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7, loc="upper right")
    for a in axes.ravel():
        a.grid(alpha=0.3)
    stop = "" if result.stop_reason == "completed" else f"  [stopped: {result.stop_reason}]"
    fig.suptitle(f"{title}{stop}")
    fig.tight_layout()
    return fig


def figure_plan(p, title: str = "", effort_limits: np.ndarray | None = None, contacts=None):
    """Flat parametrization: q, τ̄ (with effort limits) and λ along the plan, and when
    contacts are declared their smallest margin per contact (unilateral and friction, N)."""
    plt = _mpl()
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
    _lines(axes[2], p.t, p.lam, nm["constraints"])
    axes[2].axhline(0.0, color="k", lw=0.6)
    axes[2].set_ylabel("lambda [N]")
    if contacts:
        for k, m in enumerate(contacts[:_MAX_LINES]):
            force = [v for c, v in m.margins.items() if c in ("normal", "friction")]
            axes[3].plot(p.t, np.minimum.reduce(force), color=f"C{k}", lw=1.2, label=m.name)
        axes[3].axhline(0.0, color="r", lw=0.8)
        axes[3].set_ylabel("contact margin [N]")
    axes[-1].set_xlabel("time [s]")
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    fig.suptitle(title + ("" if p.complete else "  [plan incomplete]"))
    fig.tight_layout()
    return fig
