"""The own plant deciding its Coulomb modes itself: its simulated step against the fused step of
the same config and the bare Pinocchio floor, measured in one process.

    python benchmarks/bench_events.py [--quick]

Where the law's model is the plant's and it compensates the friction, the law hands the plant its
own ŝ and one kernel steps both (the fused path).  Otherwise the plant decides its modes itself:
each RK4 step is a piece with the modes frozen (``Plant.freeze``), checked at its end for a friction
event (``Plant.friction_event``; bisected to 1e-12 s where one happened), and the law and the plant
are called apart at each stage.  Two such cases per config: the law ignoring the friction
(``compensation: {joint_dynamics: false, sliding_friction: false}``) and a 10 % heavier plant under
the compensating law.  Each figure is the simulator's own wall time per step, median over
interleaved rounds (``bench_step.run_suite``), beside the floor of the same robot
(``bench_step.floor_fn``); the table goes to standard output.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from bench_step import floor_fn, machine, run_suite  # noqa: E402

from flatforce.app.job import Job  # noqa: E402

CONFIGS = ["paper_full_friction", "paper_under_friction", "ur5_table", "ur5_wipe", "xarm7_table", "talos_stand"]
VARIANTS = [("fused", []), ("law ignores friction", ["compensation.joint_dynamics=false", "compensation.sliding_friction=false"]),
            ("10 % heavier plant", ["plant.mass_scale=1.1"])]  # fmt: skip


def measure(config, duration, rounds, target_s):
    jobs = {name: Job.from_file(HERE.parent / "configs" / f"{config}.yaml", sets + [f"simulation.duration={duration}"])
            for name, sets in VARIANTS}  # fmt: skip
    base = jobs["fused"]
    floor, _ = floor_fn(base.system, base.q0, base.v0)
    walls = {name: [] for name in jobs}
    events = {}

    def sim(name):
        def run():
            r = jobs[name].simulate()
            walls[name].append(r.wall_time / max(1, r.t.size - 1) * 1e6)
            events[name] = (len(r.friction_events), r.stop_reason)

        return run

    res = run_suite([("floor", floor)] + [(name, sim(name)) for name in jobs], rounds, target_s)
    fl = res["floor"]["median"]
    return {name: (statistics.median(walls[name][-rounds:]), fl, *events[name]) for name in jobs}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer rounds, shorter runs")
    args = ap.parse_args(argv)
    rounds, target, duration = (3, 0.2, 0.5) if args.quick else (7, 0.5, 1.0)
    print(f"Machine: {machine()}\n")
    print("| config | plant / law | events | stop | simulate µs/step | / floor | / fused |")
    print("|---|---|--:|---|--:|--:|--:|")
    for config in CONFIGS:
        rows = measure(config, duration, rounds, target)
        fused = rows["fused"][0]
        for name, (us, fl, n_events, stop) in rows.items():
            print(f"| {config} | {name} | {n_events} | {stop} | {us:.0f} | {us / fl:.1f} | {us / fused:.2f} |", flush=True)
    print(f"\n(floor: the bare Pinocchio + LAPACK step of the config's robot; runs of {duration} s, {rounds} rounds)")


if __name__ == "__main__":
    main()
