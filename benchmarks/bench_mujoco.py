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
           "arm_touch_press_lift", "ur5_touch_slide_lift", "talos_weight_shift", "paper_ring_atlas", "ur5_sphere", "crank_3r",
           "paper_full_friction", "paper_under_friction", "ur5_wipe", "xarm7_table", "solo12_crawl", "solo12_three_feet",
           "paper_ring"]  # fmt: skip (every shipped config: tests/test_small_things.py checks)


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
    cannot do without, each alone at the run's own states (:func:`parts_at_states`): the law's
    step and mj_step1 + mj_step2 (the issue's target: the run at most 1.25 × their sum).  Also
    the same at one state, the start (the law's and an uncontrolled step's, as measured before:
    an uncontrolled robot falls, and its contacts change the step's cost)."""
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
    parts = parts_at_states(name, window)  # paired rounds: a run, then its parts at its states, ratio per round
    pairs = []
    for _ in range(rounds):
        run()
        pairs.append((walls[-1], *parts()))
    law_us, step_us = (statistics.median(p[i] for p in pairs) for i in (1, 2))
    return {"case": name, "floor_us": res["floor"]["median"], "mujoco_us_per_step": per,
            "ratio": per / res["floor"]["median"], "rtf": plant.params.timestep * 1e6 / per, "contacts": len(plant.contacts),
            "law_us": law_us, "step12_us": step_us, "parts_ratio": statistics.median(w / (a + b) for w, a, b in pairs),
            "law_one_us": res["law"]["median"], "step12_one_us": res["step12"]["median"],
            "one_ratio": per / (res["law"]["median"] + res["step12"]["median"])}  # fmt: skip


def parts_at_states(name, window=0.2, repeats=3):
    """The law's step and mj_step1 + mj_step2, each alone at the states of a run of ``window``
    s (one control sample per MuJoCo step): the run's MuJoCo data copied before each sample's
    mj_step2 (its effort applied), then each part timed on its own at every recorded state
    (the copy untimed).  Returns a function whose call times the best of ``repeats`` passes:
    (law, mj_step1 + mj_step2) [µs per sample]."""
    from flatforce.sim.mujoco_run import MujocoRun

    job = Job.from_file(ROOT / "configs" / f"{name}.yaml")
    plant = job.mujoco_plant()
    mj, m, d = plant.mujoco, plant.m, plant.d
    run = MujocoRun(plant, job.controller, job.q0, job.v0, window, plant.params.timestep)
    run.compiled, run.steps_at = None, None  # (the Python sample: its mj_step2 is the bindings', to copy the data at)
    snaps = []
    real = plant.mujoco

    class Copying:  # mj_step2 through a proxy that keeps the data it steps from
        def __getattr__(self, n):
            if n == "mj_step2":
                def step2(m_, d_):
                    snap = real.MjData(m_)
                    real.mj_copyData(snap, m_, d_)
                    snaps.append(snap)
                    real.mj_step2(m_, d_)
                return step2
            return getattr(real, n)

    plant.mujoco = Copying()
    try:
        res = run.run()
    finally:
        plant.mujoco = real
    law, pc = job.controller, time.perf_counter

    def passes():
        best_law = best_step = np.inf
        for _ in range(repeats):
            tl = ts = 0.0
            for i, snap in enumerate(snaps):
                t0 = pc()
                law(res.t[i], res.q[i], res.v[i])
                tl += pc() - t0
                mj.mj_copyData(d, m, snap)
                t0 = pc()
                mj.mj_step1(m, d)
                mj.mj_step2(m, d)
                ts += pc() - t0
            best_law, best_step = min(best_law, tl / len(snaps)), min(best_step, ts / len(snaps))
        return best_law * 1e6, best_step * 1e6

    return passes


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
    """The parts' cost inside the loop itself, per control sample: the law's call, mj_step1, and
    the compiled rest of the sample (kernels.mujoco.sample_at: mj_step2 with the effort, the
    readout, the record, the next state) timed where the loop makes them (a proxy around each),
    the rest the loop's Python (the phase, the checks, the records' gathers).  Inside the loop
    the law and MuJoCo's step each cost more than alone (`cost`): they evict each other's data
    and code from the caches.  The best of ``repeats`` runs."""
    from flatforce.sim import mujoco_run as mr
    from flatforce.sim.mujoco_run import MujocoRun

    job = Job.from_file(ROOT / "configs" / f"{name}.yaml")
    plant = job.mujoco_plant()
    dt = plant.params.timestep  # one control sample per MuJoCo step, as in `cost`
    best = None
    kernels = mr._k
    for _ in range(repeats + 1):  # (the first run warms up)
        acc = {"law": 0.0, "step1": 0.0, "sample": 0.0}
        run = MujocoRun(plant, job.controller, job.q0, job.v0, window, dt)
        run.ctrls = [_Timed(c, acc, "law", ("step_into",)) for c in run.ctrls]  # (the call, or step_into into a reused output)
        real = plant.mujoco
        plant.mujoco = _Timed(real, acc, "step1", ("mj_step1",))
        mr._k = _Timed(kernels, acc, "sample", ("sample_at",))
        try:
            res = run.run()
        finally:
            plant.mujoco, mr._k = real, kernels
        n = max(1, res.t.size)
        row = {"run_us": res.wall_time / n * 1e6, "law_us": acc["law"] / n * 1e6, "step1_us": acc["step1"] / n * 1e6,
               "sample_us": acc["sample"] / n * 1e6}  # fmt: skip
        if best is None or row["run_us"] < best["run_us"]:
            best = row
    best["rest_us"] = best["run_us"] - best["law_us"] - best["step1_us"] - best["sample_us"]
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
    lines += ["", "paper_ring_atlas's peak after its transient is at the ring's top, where the light arm is fastest, "
              "and is that sensitive: starts 1e-7 m apart (its x offset 0.02 m ± 1e-7) gave 0.089–4.29 N unsettled and "
              "0.038–4.5 N settled (measured one after the other, 2026-12-18)."]
    lines += ["", "The whole-run force error is the start: the contacts begin at zero penetration and carry no force "
              "until the robot has settled into them (a few ms). With `simulation.mujoco.settled_start: true` each "
              "constraint is preloaded with the rigid law's λ and acceleration at t = 0 (an equality's anchor, a "
              "tendon's length, a contact pair's margin, a sole's box tilted for its moments; the friction rows' creep "
              "velocity and the rows' velocity of MuJoCo's discrete tracking solution, the rigid λ̇'s rate less the "
              "semi-implicit step's half-step lead, a sole's corners on its split's rate, in the start state; the "
              "acceleration the one MuJoCo's solve sees under implicit joint damping, a = ā + h M⁻¹ D ā); the first "
              "sample's force error and the run's (talos_stand's soles are stiff in its config, `solimp: [0.99, 0.999, "
              "0.001, 0.5, 2]`: under MuJoCo's default impedance its elliptic cones' sole friction alternates ±0.07 N "
              "about the rigid force from MuJoCo step to step under a control sample of two steps while its 5 mm start "
              "offset asks 150 N/s of it, and its settled whole run was 4.6× the error after the transient; "
              "talos_weight_shift's is a touchdown at 3 s; solo12_three_feet's law, which expects HR to pull, "
              "re-forms before the start is settled):", "",
              "| config | first sample N | settled: first sample N | settled: after the transient N (whole run) | stop |",
              "|---|--:|--:|--:|---|", *settled_rows, "",
              "Cost per control sample (the law, the state maps, `mj_step1`/`mj_step2`, the force readout, the records; "
              "`sim/mujoco_run.py`, its sample after the law compiled, `kernels.mujoco.sample_at`) against the bare "
              "Pinocchio floor of the step, and against the two parts the loop cannot do without, the law's step and "
              "`mj_step1` + `mj_step2`, each alone at the run's own states (`parts_at_states`: the run's data copied "
              "before each sample's step, each part timed on its own; in paired rounds, a run then its parts, the median "
              "of the rounds' ratios; the target: at most 1.25 × their sum); then the "
              "same against the parts at one state, the start (the law's, and an uncontrolled step's: the robot falls "
              "and its contacts change the step's cost; the comparison of the earlier tables):", "",
              "| config | contacts | floor µs | MuJoCo run µs/step (/floor) | law µs | mj_step1+2 µs | run / (law + step) "
              "| at the start: law, step µs | run / (law + step) | real-time factor |",
              "|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|"]  # fmt: skip
    for name in ("ur5_table", "solo12_stand", "talos_stand", "arm_touch_press_lift"):
        c = cost(name, rounds, target)
        lines.append(f"| {name} | {c['contacts']} | {c['floor_us']:.1f} | {c['mujoco_us_per_step']:.0f} ({c['ratio']:.1f}) "
                     f"| {c['law_us']:.1f} | {c['step12_us']:.1f} | **{c['parts_ratio']:.2f}** | {c['law_one_us']:.1f}, "
                     f"{c['step12_one_us']:.1f} | {c['one_ratio']:.2f} | {c['rtf']:.1f} |")  # fmt: skip
        print(lines[-1], flush=True)
    lines += ["", "The same parts timed inside the loop (a timing proxy around the law's call, `mj_step1` and the "
              "compiled rest of the sample, `within_loop`; the best of 3 runs of 0.5 s; the proxies add about 0.3 µs "
              "per call): inside the loop the law and MuJoCo's step each cost more than alone, since each evicts the "
              "other's data and code from the caches; the compiled rest holds `mj_step2` (with the effort, the "
              "readout, the record, the next state) and, wherever no phase can switch before it, the next sample's "
              "`mj_step1` (then none is called from Python); the rest is the loop's Python (its steady stretch, "
              "`MujocoRun.steady`, at nearly every sample):", "",
              "| config | run µs/step | law in the loop µs | mj_step1 from Python µs | compiled rest (mj_step2 within) µs | Python rest µs |",
              "|---|--:|--:|--:|--:|--:|"]  # fmt: skip
    for name in ("ur5_table", "solo12_stand", "talos_stand", "arm_touch_press_lift"):
        c = within_loop(name)
        lines.append(f"| {name} | {c['run_us']:.0f} | {c['law_us']:.1f} | {c['step1_us']:.1f} | {c['sample_us']:.1f} "
                     f"| {c['rest_us']:.1f} |")  # fmt: skip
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
