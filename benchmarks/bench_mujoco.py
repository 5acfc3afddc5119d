"""The shipped configs in MuJoCo against flatforce's own (rigid) plant, and what a MuJoCo step costs.

    python benchmarks/bench_mujoco.py                # writes benchmarks/mujoco.md
    python benchmarks/bench_mujoco.py --quick

Per config that MuJoCo can express, after the config's transient: the tracking error max |e| on
both plants, the force error max |λ − λ_expected| (the law's rigid prediction) in MuJoCo, the
deepest penetration and the largest slip.  The cost: controller plus ``mj_step`` per control
sample against the bare Pinocchio floor of the step (the same floor as bench_step.py), measured
in the same process, and the real-time factor.  A study: ur5_table's force error against the
contact's ``solref`` time constant.  Measured here, never asserted in a test.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import flatforce as ff  # noqa: E402
from flatforce.app.job import Job  # noqa: E402
from flatforce.sim.mujoco_plant import MujocoPlant  # noqa: E402
from bench_step import floor_fn, machine, run_suite  # noqa: E402

CONFIGS = ["paper_full", "paper_under", "ur5_table", "ur5_table_passive", "panda_wipe", "five_bar", "solo12_stand", "talos_stand",
           "arm_touch_press_lift", "ur5_touch_slide_lift", "talos_weight_shift", "paper_ring_atlas", "ur5_sphere", "crank_3r"]  # fmt: skip


def compare(name, duration=None):
    sets = [] if duration is None else [f"simulation.duration={duration}"]
    job = Job.from_file(ROOT / "configs" / f"{name}.yaml", sets)
    tr = job.config.spec.output.transient
    own = job.simulate()
    try:
        mj = Job.from_file(ROOT / "configs" / f"{name}.yaml", sets + ["simulation.engine=mujoco"]).simulate()
    except ff.FlatforceError as exc:
        return {"case": name, "skipped": str(exc)}
    s = mj.summary(transient=tr)
    m = s["mujoco"]
    slips = [v for v in m["slip"].values() if v is not None]
    settled = Job.from_file(ROOT / "configs" / f"{name}.yaml", sets + ["simulation.engine=mujoco",
                                                                      "simulation.mujoco.settled_start=true"]).simulate()  # fmt: skip
    st = settled.summary(transient=tr)["mujoco"]["force_error"]
    first = lambda r: float(np.nanmax(np.abs(r.lam[0] - r.lambda_expected[0]), initial=0.0))  # noqa: E731
    return {"case": name, "transient": tr, "stop": mj.stop_reason, "e_own": own.summary(tr)["max_abs_e_after_transient"],
            "first": first(mj), "first_settled": first(settled), "settled_whole": st["whole_run"],
            "settled_after": st["after_transient"], "settled_stop": settled.stop_reason,
            "e_mujoco": s["max_abs_e_after_transient"], "force_error": m["force_error"]["after_transient"],
            "force_error_whole": m["force_error"]["whole_run"],
            "penetration": max(m["max_penetration"].values(), default=0.0), "slip": max(slips, default=None),
            "liftoffs": sum(len(v) for v in m["liftoff"].values()), "wall_per_step_us": mj.wall_time / max(1, mj.t.size) * 1e6,
            "dt": mj.dt}  # fmt: skip


def cost(name, rounds, target_s, window=0.2):
    """Per control sample in the same rounds: the MuJoCo run (the law, the state maps,
    mj_step1/mj_step2, the force readout, the records), the floor, and the two parts the loop
    cannot do without: the law's step at the start state and mj_step1 + mj_step2 on the same model
    (the issue's target: the run at most 1.25 × their sum)."""
    job = Job.from_file(ROOT / "configs" / f"{name}.yaml")
    sysm = job.task.phases[0].system if job.task is not None else job.system
    q, v = job.q0, job.v0
    floor, _ = floor_fn(sysm, q, v)
    plant = job.mujoco_plant()
    mj, m, d = plant.mujoco, plant.m, plant.d
    law = job.controller
    walls = []

    def run():
        r = ff.simulate(plant, law, q, v, window, plant.params.timestep)
        walls.append(r.wall_time / max(1, r.t.size) * 1e6)

    def step12():
        mj.mj_step1(m, d)
        mj.mj_step2(m, d)

    def law_step():
        law(0.0, q, v)

    plant.reset(q, v)
    res = run_suite([("floor", floor), ("sim", run), ("law", law_step), ("step12", step12)], rounds, target_s)
    per = statistics.median(walls[-rounds:])
    parts = res["law"]["median"] + res["step12"]["median"]
    return {"case": name, "floor_us": res["floor"]["median"], "mujoco_us_per_step": per,
            "ratio": per / res["floor"]["median"], "rtf": plant.params.timestep * 1e6 / per, "contacts": len(plant.contacts),
            "law_us": res["law"]["median"], "step12_us": res["step12"]["median"], "parts_ratio": per / parts}  # fmt: skip


class _Timed:
    """A proxy that adds the wall time of its target's calls (or of the named functions of a
    module) into ``acc[key]``."""

    def __init__(self, target, acc, key, names=None):
        self._t, self._acc, self._key, self._names = target, acc, key, names

    def __call__(self, *a):
        t0 = time.perf_counter()
        out = self._t(*a)
        self._acc[self._key] += time.perf_counter() - t0
        return out

    def __getattr__(self, name):
        x = getattr(self._t, name)
        return _Timed(x, self._acc, self._key) if self._names and name in self._names else x


def within_loop(name, window=0.5, repeats=3):
    """The parts' cost inside the loop itself, per control sample: the law's call and mj_step1 +
    mj_step2 timed where the loop makes them (a proxy around each), the rest the loop's own
    bookkeeping.  Inside the loop both cost more than alone at one state (`cost`): MuJoCo's step
    and the law evict each other's data from the caches.  The best of ``repeats`` runs."""
    from flatforce.sim.mujoco_run import MujocoRun

    job = Job.from_file(ROOT / "configs" / f"{name}.yaml")
    plant = job.mujoco_plant()
    dt = plant.params.timestep  # one control sample per MuJoCo step, as in `cost`
    best = None
    for _ in range(repeats + 1):  # (the first run warms up)
        acc = {"law": 0.0, "step": 0.0}
        run = MujocoRun(plant, job.controller, job.q0, job.v0, window, dt)
        run.ctrls = [_Timed(c, acc, "law") for c in run.ctrls]
        real = plant.mujoco
        plant.mujoco = _Timed(real, acc, "step", ("mj_step1", "mj_step2"))
        try:
            res = run.run()
        finally:
            plant.mujoco = real
        n = max(1, res.t.size)
        row = {"run_us": res.wall_time / n * 1e6, "law_us": acc["law"] / n * 1e6, "step12_us": acc["step"] / n * 1e6}
        if best is None or row["run_us"] < best["run_us"]:
            best = row
    best["rest_us"] = best["run_us"] - best["law_us"] - best["step12_us"]
    best["parts_ratio"] = best["run_us"] / (best["law_us"] + best["step12_us"])
    return best


def solref_study(tcs=(0.002, 0.004, 0.008, 0.016, 0.032)):
    job = Job.from_file(ROOT / "configs" / "ur5_table.yaml", ["simulation.duration=3.0"])
    rows = []
    for tc in tcs:
        res = ff.simulate(MujocoPlant(job.system, solref=(tc, 1.0)), job.controller, job.q0, job.v0, 3.0, 1e-3)
        a = res.t >= 1.5
        rows.append((tc, float(np.abs(res.lam - res.lambda_expected)[a].max()), float(res.measured["penetration"][a].max())))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "mujoco.md"))
    args = ap.parse_args(argv)
    rounds, target = (5, 0.002) if args.quick else (11, 0.004)
    lines = ["# MuJoCo as the plant: `python benchmarks/bench_mujoco.py`", "", f"Machine: {machine()}", "",
             "Each shipped config on flatforce's rigid plant and in MuJoCo (default contact settings: 1 ms, "
             "solref (0.002, 1), solimp (0.9, 0.95, 0.001, 0.5, 2), elliptic cones, impratio 10, 3 noslip "
             "iterations, implicitfast), after the config's transient:", "",
             "| config | transient s | max \\|e\\| own | max \\|e\\| MuJoCo | force error N (whole run) | max penetration m "
             "| max slip m | lift-offs | stop |", "|---|--:|--:|--:|--:|--:|--:|--:|---|"]  # fmt: skip
    settled_rows = []
    for name in CONFIGS:
        r = compare(name)
        if "skipped" in r:
            lines.append(f"| {name} | | | | not expressible in MuJoCo here: {r['skipped']} | | | | |")
            print(name, "skipped:", r["skipped"], flush=True)
            continue
        fmt = lambda x: "-" if x is None else f"{x:.2e}"  # noqa: E731
        lines.append(f"| {name} | {r['transient']:g} | {fmt(r['e_own'])} | {fmt(r['e_mujoco'])} | {fmt(r['force_error'])} "
                     f"({fmt(r['force_error_whole'])}) | {fmt(r['penetration'])} | {fmt(r['slip'])} | {r['liftoffs']} | {r['stop']} |")  # fmt: skip
        print(lines[-1], flush=True)
        settled_rows.append(f"| {name} | {fmt(r['first'])} | {fmt(r['first_settled'])} | {fmt(r['settled_after'])} "
                            f"({fmt(r['settled_whole'])}) | {r['settled_stop']} |")  # fmt: skip
    lines += ["", "The whole-run force error is the start: the contacts begin at zero penetration and carry no force "
              "until the robot has settled into them (a few ms). With `simulation.mujoco.settled_start: true` each "
              "constraint is preloaded with the rigid law's λ and acceleration at t = 0 (an equality's anchor, a "
              "tendon's length, a contact pair's margin, a sole's box tilted for its moments; the friction rows' creep "
              "velocity and the rows' velocity of MuJoCo's discrete tracking solution, the rigid λ̇'s rate less the "
              "semi-implicit step's half-step lead, in the start state); the first sample's force error and "
              "the run's:", "",
              "| config | first sample N | settled: first sample N | settled: after the transient N (whole run) | stop |",
              "|---|--:|--:|--:|---|", *settled_rows, "",
              "Cost per control sample (the law, the state maps, `mj_step1`/`mj_step2`, the force readout, the records; "
              "`sim/mujoco_run.py`) against the bare Pinocchio floor of the step, and against the two parts the loop "
              "cannot do without, the law's step and `mj_step1` + `mj_step2` on the same model, same rounds (the "
              "target: at most 1.25 × their sum):", "",
              "| config | contacts | floor µs | MuJoCo run µs/step (/floor) | law µs | mj_step1+2 µs | run / (law + step) "
              "| real-time factor |", "|---|--:|--:|--:|--:|--:|--:|--:|"]  # fmt: skip
    for name in ("ur5_table", "solo12_stand", "talos_stand", "arm_touch_press_lift"):
        c = cost(name, rounds, target)
        lines.append(f"| {name} | {c['contacts']} | {c['floor_us']:.1f} | {c['mujoco_us_per_step']:.0f} ({c['ratio']:.1f}) "
                     f"| {c['law_us']:.1f} | {c['step12_us']:.1f} | **{c['parts_ratio']:.2f}** | {c['rtf']:.1f} |")  # fmt: skip
        print(lines[-1], flush=True)
    lines += ["", "The same parts timed inside the loop (a timing proxy around the law's call and around "
              "`mj_step1`/`mj_step2`, `within_loop`; the best of 3 runs of 0.5 s; the proxies add about 0.3 µs per "
              "call): inside the loop the law and MuJoCo's step each cost more than alone at one state, since each "
              "evicts the other's data from the caches; the rest is the loop's own bookkeeping (state map, effort "
              "map, sliding friction, force readout, records, checks):", "",
              "| config | run µs/step | law in the loop µs | mj_step1+2 in the loop µs | rest µs | run / (in-loop law + step) |",
              "|---|--:|--:|--:|--:|--:|"]  # fmt: skip
    for name in ("ur5_table", "solo12_stand", "talos_stand", "arm_touch_press_lift"):
        c = within_loop(name)
        lines.append(f"| {name} | {c['run_us']:.0f} | {c['law_us']:.1f} | {c['step12_us']:.1f} | {c['rest_us']:.1f} "
                     f"| **{c['parts_ratio']:.2f}** |")  # fmt: skip
        print(lines[-1], flush=True)
    lines += ["", "Where the rigid law stops holding: ur5_table's force error after 1.5 s against the contact's time "
              "constant (solref[0]; stiffness ∝ 1/tc²):", "", "| solref tc s | force error N | max penetration m |",
              "|--:|--:|--:|"]  # fmt: skip
    for tc, err, pen in solref_study():
        lines.append(f"| {tc:g} | {err:.2e} | {pen:.2e} |")
        print(lines[-1], flush=True)
    Path(args.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
