"""Friction in both plants, with and without the law's compensation: the table of
``benchmarks/friction.md``.

``python benchmarks/bench_friction.py [--out benchmarks/friction.md]``: per config, the own plant
and MuJoCo, the law compensating the friction (joint dynamics and sliding contacts) or ignoring it
(``compensation: {joint_dynamics: false, sliding_friction: false}``): the stop reason, max |e|
after the transient, the force error max |λ − λ_expected| after it (the plant's force against the
law's prediction), and the sliding report (reversals, time stuck, τ̄'s jump at a reversal).
Then MuJoCo's native sliding friction on the paper's arm, and the timestep study of the damping
compensation.  Numbers measured on the machine that runs it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from flatforce.app.job import Job  # noqa: E402

CASES = [("paper_full_friction", 6.0), ("paper_under_friction", 6.0), ("ur5_table", 4.0), ("ur5_wipe", 4.0),
         ("xarm7_table", 4.0), ("panda_wipe", 4.0)]  # fmt: skip
OFF = ["compensation.joint_dynamics=false", "compensation.sliding_friction=false"]
#: the native friction's tip hops off its line: the study runs on through each loss (the default stops at the first)
GO_ON = ["simulation.on_contact_loss=continue"]


def measure(config, sets, transient):
    res = Job.from_file(ROOT / "configs" / f"{config}.yaml", sets).simulate()
    a = res.t >= transient
    e = float(np.abs(res.e[a]).max()) if a.any() else float("nan")
    f = float(np.nanmax(np.abs(res.lam - res.lambda_expected)[a])) if a.any() else float("nan")
    sl = next(iter(res.sliding.values()), None)
    return res, e, f, sl


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    lines = ["| config | plant | law | stop | max \\|e\\| after transient | force error after transient [N] | reversals | stuck [s] | max \\|Δτ̄\\| at a reversal |",
             "|---|---|---|---|--:|--:|--:|--:|--:|"]  # fmt: skip
    for config, duration in CASES:
        for engine in ("own", "mujoco"):
            for comp in (True, False):
                sets = [f"simulation.engine={engine}", f"simulation.duration={duration}", *([] if comp else OFF)]
                res, e, f, sl = measure(config, sets, 2.0 if duration > 4 else 1.5)
                rev = "–" if sl is None else str(len(sl["reversals"]))
                stuck = "–" if sl is None else f"{sl['stuck_time']:.3g}"
                jump = "–" if sl is None else f"{sl['max_abs_dtau_reversal']:.3g}"
                lines.append(f"| {config} | {engine} | {'compensates' if comp else 'ignores'} | {res.stop_reason} | {e:.2e} | {f:.2e} | {rev} | {stuck} | {jump} |")
                print(lines[-1], flush=True)
    lines += ["", "MuJoCo's native sliding friction (condim 3) on paper_full_friction, 6 s:", "",
              "| sliding_friction | in contact after 2 s | max normal force [N] | force error after 2 s [N] |", "|---|--:|--:|--:|"]  # fmt: skip
    for mode in ("explicit", "native"):
        res, e, f, _ = measure("paper_full_friction", ["simulation.engine=mujoco", "simulation.duration=6.0", *GO_ON,
                                                       f"simulation.mujoco.sliding_friction={mode}"], 2.0)  # fmt: skip
        nf = res.measured["normal_force"][:, 0]
        a = res.t >= 2.0
        lines.append(f"| {mode} | {100 * np.mean(nf[a] > 0):.1f} % | {nf.max():.3g} | {f:.3g} |")
        print(lines[-1], flush=True)
    lines += ["", "MuJoCo's native sliding friction on paper_full_friction (6 s), swept over the settings the issue names: "
              "the share of samples in contact after 2 s, the largest normal force, the force error after 2 s "
              "(the issue's bar for a native default: >= 99 % in contact and < 0.05 N).", "",
              "| cone | impratio | noslip | solreffriction | in contact | max normal force [N] | force error [N] |",
              "|---|--:|--:|---|--:|--:|--:|"]  # fmt: skip
    for cone in ("elliptic", "pyramidal"):
        for imp in (1, 10, 100):
            for noslip in (0, 3):
                for srf in (None, "[0.02,1]"):
                    if cone == "pyramidal" and srf is not None:
                        continue  # (MuJoCo takes solreffriction on elliptic cones only)
                    sets = ["simulation.engine=mujoco", "simulation.duration=6.0", *GO_ON, "simulation.mujoco.sliding_friction=native",
                            f"simulation.mujoco.cone={cone}", f"simulation.mujoco.impratio={imp}",
                            f"simulation.mujoco.noslip_iterations={noslip}"] + ([f"simulation.mujoco.solreffriction={srf}"] if srf else [])  # fmt: skip
                    res, e, f, _ = measure("paper_full_friction", sets, 2.0)
                    nf = res.measured["normal_force"][:, 0]
                    a = res.t >= 2.0
                    lines.append(f"| {cone} | {imp} | {noslip} | {srf or 'solref'} | {100 * np.mean(nf[a] > 0):.1f} % | {nf.max():.3g} | {f:.3g} |")
                    print(lines[-1], flush=True)
    lines += ["", "The paper's arm with 2 N·m·s/rad of damping on both joints in MuJoCo (paper_full, 3 s): the force error after 2 s [N].", "",
              "| timestep | no damping | D (q̇ + h q̈*) | D q̇ | uncompensated |", "|---|--:|--:|--:|--:|"]  # fmt: skip
    D = ["robot.joint_dynamics.joint1.damping=2.0", "robot.joint_dynamics.joint2.damping=2.0"]
    for h in (1e-3, 5e-4):
        base = ["simulation.engine=mujoco", "simulation.duration=3.0", f"simulation.mujoco.timestep={h}", f"simulation.dt={h}"]
        row = []
        for extra in ([], D, D + ["compensation.damping_timestep=0"], D + ["compensation.joint_dynamics=false"]):
            row.append(measure("paper_full", base + extra, 2.0)[2])
        lines.append(f"| {h:g} s | " + " | ".join(f"{x:.2e}" for x in row) + " |")
        print(lines[-1], flush=True)
    lines += ["", "The joints' Coulomb friction in MuJoCo (`frictionloss`): max |e| and the force error after the transient, per "
              "friction-row solver parameters and integrator. \"one step\": flatforce's default (impedance 0.9999, "
              "a_ref = −q̇/h); \"MuJoCo's\": MuJoCo's defaults (solref 0.02 1, solimp 0.9 0.95). paper arm: paper_full with "
              "0.5 N·m of friction and 2 N·m·s/rad of damping on both joints, 4 s; xarm7_table: its URDF's.", "",
              "| case | friction rows | integrator | max \\|e\\| | force error [N] |", "|---|---|---|--:|--:|"]  # fmt: skip
    soft = ["simulation.mujoco.frictionloss_solref=[0.02,1]", "simulation.mujoco.frictionloss_solimp=[0.9,0.95,0.001,0.5,2]"]
    arm = ["robot.joint_dynamics.all.friction=0.5", "robot.joint_dynamics.all.damping=2.0"]
    for case, config, extra in (("paper arm", "paper_full", arm), ("xarm7_table", "xarm7_table", [])):
        for rows, rx in (("one step", []), ("MuJoCo's", soft)):
            for integ in ("implicitfast", "discrete"):
                sets = ["simulation.engine=mujoco", "simulation.duration=4.0", f"simulation.mujoco.integrator={integ}", *extra, *rx]
                _, e, f, _ = measure(config, sets, 1.5)
                lines.append(f"| {case} | {rows} | {integ} | {e:.2e} | {f:.2e} |")
                print(lines[-1], flush=True)
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
