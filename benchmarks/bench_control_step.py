"""Time one control step (FlatController.__call__) and one plant evaluation (KKT) for the
paper's arm, ur5 on a plane and solo12 on four feet.

    python benchmarks/bench_control_step.py            # prints µs per call
    python benchmarks/bench_control_step.py --json out.json

Speed is measured here, never asserted in a test.
"""

from __future__ import annotations

import argparse
import json
import sys
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import flatforce as ff  # noqa: E402
from flatforce.simulate import _Plant  # noqa: E402


def cases():
    arm = ff.Robot.from_urdf(ROOT / "robots" / "two_link_arm.urdf")
    line = ff.FramePosition("tip", axes=[[0, 0, -1]], target=1.2, name="line")
    x = ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")
    arm_sys = ff.ConstrainedSystem(arm, [line], [x])
    ref = ff.Reference({"x": ff.Sine(0.4, 0.25, offset=0.3)}, {"line": 5.0})
    q, v = ff.initial_state(arm_sys, ref, branch={"joint2": "positive"})
    yield "arm (n=2, r=1, l=2)", arm_sys, ref, q, v

    ur5 = ff.Robot.from_example_robot_data("ur5")
    q = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.2])
    d = ur5.model.createData()
    pin.framesForwardKinematics(ur5.model, d, q)
    T = d.oMf[ur5.frame_id("tool0")]
    sysm = ff.ConstrainedSystem(
        ur5,
        [ff.FramePosition("tool0", axes=[[0, 0, 1]], target=T.translation[2], name="table")],
        [ff.FramePosition("tool0", axes=[[1, 0, 0], [0, 1, 0]], name="tool"),
         ff.FrameOrientation("tool0", target=T.rotation, name="tool_R")],
    )  # fmt: skip
    ref = ff.Reference({r: 0.0 for r in sysm.output_rows}, {"table": 10.0})
    yield "ur5 plane (n=6, r=1, l=6)", sysm, ref, q, np.zeros(6)

    from conftest import solo_standing_system

    solo = ff.Robot.from_example_robot_data("solo12")
    q = solo.q_reference
    sysm = solo_standing_system(solo, q)
    st = sysm.structure(q)
    ref = ff.Reference({r: 0.0 for r in sysm.output_rows}, {r: 1.0 for r in st.tracked})
    yield "solo12 feet (n=18, r=12, l=12)", sysm, ref, q, np.zeros(18)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--json")
    ap.add_argument("--number", type=int, default=2000)
    args = ap.parse_args(argv)
    rows = []
    for name, sysm, ref, q, v in cases():
        ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(5.0), q_split=q)
        plant = _Plant(sysm, 10.0)
        tau = ctrl(0.0, q, v).tau
        kin = min(timeit.repeat(lambda: sysm.kinematics(q, v), number=args.number, repeat=5)) / args.number
        c = min(timeit.repeat(lambda: ctrl(0.1, q, v), number=args.number, repeat=5)) / args.number
        p = min(timeit.repeat(lambda: plant.accel(q, v, tau), number=args.number, repeat=5)) / args.number
        rows.append({"case": name, "kinematics_us": kin * 1e6, "control_step_us": c * 1e6, "plant_eval_us": p * 1e6})
        print(f"{name:<34} kinematics {kin * 1e6:7.1f} µs   control step {c * 1e6:7.1f} µs   plant KKT {p * 1e6:7.1f} µs")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
