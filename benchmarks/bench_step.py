"""The control step, the plan and the simulator against the bare Pinocchio floor, measured
in one process (and TSID's step when this runs in a venv that has TSID).

    python benchmarks/bench_step.py                 # all cases; writes benchmarks/results.md
    python benchmarks/bench_step.py --quick --cases ur5_table,solo12_stand
    TSID_VENV/bin/python benchmarks/bench_step.py   # adds TSID (shared/bench/tsid_step.py)

The floor is the bare cost of the step with no flatforce code around it: one kinematics
pass with zero acceleration (forwardKinematics + computeJointJacobians), per frame the
functions read its placement, LOCAL_WORLD_ALIGNED Jacobian and classical acceleration,
one RNEA and two n × n LAPACK solves (dgesv), timed back to back.  Every figure is a
median over interleaved rounds (all benchmarks of a case run once per round, so drifts of
the machine's load hit them alike); the spread is p10–p90.  Speed is measured here, never
asserted in a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

ROOT = Path(__file__).resolve().parents[1]
SHARED_BENCH = ROOT.parent / "shared" / "bench"

import flatforce as ff  # noqa: E402
from flatforce.model.evaluator import FrameTable  # noqa: E402
from flatforce.app.job import Job  # noqa: E402
from flatforce.model.dynamics import Plant  # noqa: E402

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


# ----------------------------------------------------------------------------- timing
def run_suite(benches, rounds, target_s):
    """Calibrated batches, interleaved rounds, medians [µs] (the method of shared/bench)."""
    numbers = {}
    for name, fn in benches:
        fn()
        n = 1
        while True:
            t = timeit.Timer(fn).timeit(n)
            if t >= target_s or n >= 1 << 20:
                break
            n = max(n * 2, int(n * target_s / t * 1.1)) if t > 1e-4 else n * 4
        numbers[name] = n
    samples = {name: [] for name, _ in benches}
    for _ in range(rounds):
        for name, fn in benches:
            samples[name].append(timeit.Timer(fn).timeit(numbers[name]) / numbers[name] * 1e6)
    out = {}
    for name, s in samples.items():
        s = sorted(s)
        k = len(s)
        out[name] = {"median": statistics.median(s), "p10": s[int(0.1 * (k - 1))], "p90": s[int(round(0.9 * (k - 1)))]}
    return out


# ----------------------------------------------------------------------------- cases
def case_config(name):
    job = Job.from_file(ROOT / "configs" / f"{name}.yaml")
    return job.system, job.controller, job.q0, job.v0, job.reference


def case_panda():
    """Panda, fingers locked: the TCP on a table (z), TCP x, y and orientation plus the elbow
    (panda_joint3) as outputs.  n = 7, r = 1, l = 7."""
    robot = ff.Robot.from_example_robot_data(
        "panda", locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    )
    q = robot.q_reference.copy()
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    T = d.oMf[robot.frame_id("panda_hand_tcp")]
    sysm = ff.ConstrainedSystem(
        robot,
        [ff.FramePosition("panda_hand_tcp", axes=[[0, 0, 1]], target=T.translation[2], name="table")],
        [ff.FramePosition("panda_hand_tcp", axes=[[1, 0, 0], [0, 1, 0]], name="tcp"),
         ff.FrameOrientation("panda_hand_tcp", target=T.rotation, name="tcp_R"),
         ff.JointCoordinate("panda_joint3", target=q[2], name="elbow")],
    )  # fmt: skip
    ref = ff.Reference(
        {"tcp.x": ff.Sine(0.05, 0.2, offset=T.translation[0]),
         "tcp.y": ff.Sine(0.05, 0.2, offset=T.translation[1], phase=1.5707963),
         "tcp_R.rx": 0.0, "tcp_R.ry": 0.0, "tcp_R.rz": 0.0, "elbow": 0.0},
        {"table": ff.Constant(10.0)},
    )  # fmt: skip
    ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(8.0))
    q0, v0 = ff.initial_state(sysm, ref, q_guess=q)
    return sysm, ctrl, q0, v0, ref


def case_talos():
    """Talos, full model (n = 38): two 6-D soles (r = 12), the base placement and the 20
    upper-body joints as outputs; l = 32, six force rows tracked."""
    robot = ff.Robot.from_example_robot_data("talos")
    q = robot.q_reference.copy()
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    soles = [ff.FramePlacement(f, target=d.oMf[robot.frame_id(f)], name=f) for f in ("left_sole_link", "right_sole_link")]
    legs = [j for j in robot.joint_names if "leg" in j]
    upper = [j for j in robot.joint_names if j not in legs and j != "root_joint"]
    outputs = [ff.FramePlacement("base_link", target=d.oMf[robot.frame_id("base_link")], name="base")]
    outputs += [ff.JointCoordinate(j, target=q[robot.joint(j).idx_q], name=j) for j in upper]
    sysm = ff.ConstrainedSystem(robot, soles, outputs)
    st = sysm.structure(q)
    rows = {r: 0.0 for r in sysm.output_rows}
    rows["base.y"] = ff.Sine(0.02, 0.5)
    ref = ff.Reference(rows, {r: 400.0 if r.endswith(".z") else 0.0 for r in st.tracked})
    ctrl = ff.FlatController(sysm, ref, ff.Gains.critical(6.0), split=st.split)
    return sysm, ctrl, q, np.zeros(sysm.n), ref


def scaling_rows(rounds, target_s):
    """The step's cost against the number of functions and of signal terms, on panda: the
    case as it is; every position row its own function; every reference row a sum of 8
    sines.  The same rows either way, so the step should cost the same up to a small constant
    per function and per term."""
    sysm, ctrl, q, v, ref = case_panda()
    robot = sysm.robot
    table = sysm.constraints[0]
    tcp = ff.FramePosition("panda_hand_tcp", axes=[[1, 0, 0]], name="tcp.x"), ff.FramePosition(
        "panda_hand_tcp", axes=[[0, 1, 0]], name="tcp.y")
    split = ff.ConstrainedSystem(robot, [table], [*tcp, *sysm.outputs[1:]])
    sums = ff.Reference(
        {k: sum((ff.Sine(0.001, 0.1 * (i + 1)) for i in range(8)), ff.Constant(0.0)) + s
         for k, s in ref.outputs.items()}, ref.forces)  # fmt: skip
    variants = [
        ("as configured", ctrl),
        ("one function per position row", ff.FlatController(split, ref, ctrl.gains, split=ctrl.split)),
        ("8 sine terms on every reference row", ff.FlatController(sysm, sums, ctrl.gains, split=ctrl.split)),
    ]
    res = run_suite([(name, (lambda c=c: c(0.1, q, v))) for name, c in variants], rounds, target_s)
    return [(name, len(c.system.constraints) + len(c.system.outputs),
             sum(len(sig.compile() or []) for sig in c.reference.signals), res[name]["median"])
            for name, c in variants]  # fmt: skip


CASES = {
    "paper_full": lambda: case_config("paper_full"),
    "paper_under": lambda: case_config("paper_under"),
    "ur5_table": lambda: case_config("ur5_table"),
    "panda_table": case_panda,
    "solo12_stand": lambda: case_config("solo12_stand"),
    "talos_stand": case_talos,
}


def floor_fn(sysm, q, v):
    """The bare Pinocchio + LAPACK cost of one step (see the module docstring)."""
    model = sysm.model
    data = model.createData()
    frames = FrameTable(model)
    for f in sysm.constraints + sysm.outputs:
        f.compile(frames)
    fids = list(frames.frames)
    zero = np.zeros(model.nv)
    A = np.random.default_rng(0).normal(size=(model.nv, model.nv)) + model.nv * np.eye(model.nv)
    b = np.ones(model.nv)

    def floor():
        pin.forwardKinematics(model, data, q, v, zero)
        pin.computeJointJacobians(model, data)
        for fid in fids:
            pin.updateFramePlacement(model, data, fid)
            pin.getFrameJacobian(model, data, fid, LWA)
            pin.getFrameClassicalAcceleration(model, data, fid, LWA)
        pin.rnea(model, data, q, v, zero)
        lapack.dgesv(A, b)
        lapack.dgesv(A, b)

    return floor, len(fids)


def measure(name, rounds, target_s, sim_time, plan_samples):
    sysm, ctrl, q, v, reference = CASES[name]()
    floor, nframes = floor_fn(sysm, q, v)
    plant = Plant(sysm)
    out = ctrl(0.1, q, v)
    tau = out.tau
    numpy_ctrl = ff.FlatController(sysm, ctrl.reference, ctrl.gains, split=ctrl.split, backend="numpy")
    dev = float(np.abs(numpy_ctrl(0.1, q, v).tau - tau).max())
    # plan: whole calls on N and 2N samples; the per-sample cost is the slope (t_2N - t_N) / N,
    # the setup (first configuration, controller) the rest.  simulate: the loop's own wall time.
    # All of them run in the same interleaved rounds as the floor, so load drifts hit them alike.
    grids = {k: np.linspace(0.0, k * 1e-3, k + 1) for k in (plan_samples, 2 * plan_samples)}
    plans = {}

    def plan_run(k):
        def run():
            plans[k] = ff.plan(sysm, reference, grids[k], q_guess=q, split=ctrl.split)
        return run

    dt = 1e-3
    sim_walls, sims = [], []

    def sim_run():
        r = ff.simulate(sysm, ctrl, q, v, duration=sim_time, dt=dt)
        sim_walls.append(r.wall_time / max(1, r.t.size - 1) * 1e6)
        sims[:] = [r]

    benches = [
        ("floor", floor),
        ("step", lambda: ctrl(0.1, q, v)),
        ("step_numpy", lambda: numpy_ctrl(0.1, q, v)),
        ("plant", lambda: plant.accel(q, v, tau)),
        ("plan_N", plan_run(plan_samples)),
        ("plan_2N", plan_run(2 * plan_samples)),
        ("sim", sim_run),
    ]
    res = run_suite(benches, rounds, target_s)
    t1, t2 = res["plan_N"]["median"] * 1e-6, res["plan_2N"]["median"] * 1e-6
    plan_per_sample = (t2 - t1) / plan_samples * 1e6
    plan_setup = (t1 - plan_per_sample * 1e-6 * (plan_samples + 1)) * 1e3
    p, r = plans[2 * plan_samples], sims[0]
    fl = res["floor"]["median"]
    st = res["step"]["median"]
    sim = statistics.median(sim_walls[-rounds:])
    return {
        "case": name, "n": sysm.n, "r": sysm.r, "l": sysm.l, "tracked": ctrl.split.hat_names, "frames": nframes,
        "floor_us": fl, "floor_spread": (res["floor"]["p10"], res["floor"]["p90"]),
        "step_us": st, "step_spread": (res["step"]["p10"], res["step"]["p90"]), "step_ratio": st / fl,
        "step_numpy_us": res["step_numpy"]["median"], "compiled_vs_numpy_tau": dev,
        "plant_us": res["plant"]["median"],
        "plan_us_per_sample": plan_per_sample, "plan_ratio": plan_per_sample / fl, "plan_setup_ms": plan_setup,
        "plan_complete": bool(p.complete),
        "sim_us_per_step": sim, "sim_ratio": sim / fl, "real_time_factor": dt * 1e6 / sim,
        "sim_completed": bool(r.completed), "sim_stop": r.stop_reason,
    }  # fmt: skip


def tsid_rows(rounds, target_s):
    """TSID's step on its own robots and contact sets, beside the floor of the same robot."""
    try:
        import tsid  # noqa: F401
    except ImportError:
        return None
    sys.path.insert(0, str(SHARED_BENCH))
    import tsid_step

    rows = []
    for key, case in (("ur5_contact", "ur5_table"), ("solo12_4pt", "solo12_stand"), ("talos_2x6d", "talos_stand")):
        rng = np.random.default_rng(0)
        _, _, benches = tsid_step.scenario_benches(key, rng)
        sysm, ctrl, q, v, _ = CASES[case]()
        floor, _ = floor_fn(sysm, q, v)
        step = dict(benches)["TSID_STEP_fast"]
        res = run_suite([("floor", floor), ("tsid", step), ("flatforce", lambda: ctrl(0.1, q, v))], rounds, target_s)
        rows.append({"tsid_case": key, "case": case, "floor_us": res["floor"]["median"],
                     "tsid_us": res["tsid"]["median"], "flatforce_us": res["flatforce"]["median"]})  # fmt: skip
    return rows


PHASED = {"arm_touch_press_lift": 3.0, "ur5_touch_slide_lift": 3.0}  # config → a time inside its press phase [s]


def phased_rows(rounds, target_s, window=0.2):
    """Issue 15's figure: the simulator's step inside one phase of a task against the plain
    step of that phase's system, timed in the same interleaved rounds, from the same state
    (the task's run inside a phase is the plain run, bit for bit: this measures what the
    phases' dispatch adds).  Also the whole task's run over its switches, and
    ``PhasedController.__call__`` (the phase lookup by t) against the phase's own law."""
    rows = []
    for name, t_in in PHASED.items():
        job = Job.from_file(ROOT / "configs" / f"{name}.yaml")
        task, ctrl = job.task, job.controller
        j = task.phase_index(t_in)
        res = job.simulate()
        k = int(np.searchsorted(res.t, t_in))
        t0, q, v = res.t[k], res.q[k], res.v[k]
        sysm, law = task.phases[j].system, ctrl.controllers[j]
        walls = {"phased": [], "plain": []}

        def run(which):
            def go():
                plant = task if which == "phased" else sysm
                c = ctrl if which == "phased" else law
                r = ff.simulate(plant, c, q, v, window, 1e-3, t0=t0)
                walls[which].append(r.wall_time / max(1, r.t.size - 1) * 1e6)
            return go

        whole = []

        def run_whole():
            r = job.simulate()
            whole.append(r.wall_time / max(1, r.t.size - 1) * 1e6)

        res_t = run_suite([("phased", run("phased")), ("plain", run("plain")), ("whole", run_whole),
                           ("call_phased", lambda: ctrl(t0, q, v)), ("call_plain", lambda: law(t0, q, v))],
                          rounds, target_s)  # fmt: skip
        ph, pl = statistics.median(walls["phased"][-rounds:]), statistics.median(walls["plain"][-rounds:])
        rows.append({"case": name, "phase": task.phases[j].name, "phased_us_per_step": ph, "plain_us_per_step": pl,
                     "ratio": ph / pl, "whole_us_per_step": statistics.median(whole[-rounds:]),
                     "switches": len(res.switches), "max_dtau": max(s["max_abs_dtau_bar"] for s in res.switches),
                     "call_phased_us": res_t["call_phased"]["median"], "call_plain_us": res_t["call_plain"]["median"]})  # fmt: skip
        r = rows[-1]
        print(f"{name:<22} {r['phase']}: phased {ph:6.1f} µs/step, plain {pl:6.1f} ({r['ratio']:.3f}x); whole run "
              f"{r['whole_us_per_step']:.1f} µs/step over {r['switches']} switches (max |d tau_bar| {r['max_dtau']:.1e}); "
              f"call {r['call_phased_us']:.1f} vs {r['call_plain_us']:.1f} µs", flush=True)  # fmt: skip
    return rows


def phased_table(prows):
    lines = ["", "Phases (issue 15): the simulator's step inside one phase of a task and the plain step of that "
             "phase's system, from the same state, in the same rounds (RK4, dt = 1 ms); the whole task's run "
             "with its switches; `ctrl(t, q, v)` of the task (the phase looked up from t) and of the phase's law.", "",
             "| config | phase | phased µs/step | plain µs/step | phased / plain | whole run µs/step | switches "
             "(max \|Δτ̄\|) | call µs: task / phase |", "|---|---|--:|--:|--:|--:|--:|--:|"]  # fmt: skip
    for r in prows:
        lines.append(f"| {r['case']} | {r['phase']} | {r['phased_us_per_step']:.1f} | {r['plain_us_per_step']:.1f} | "
                     f"**{r['ratio']:.3f}** | {r['whole_us_per_step']:.1f} | {r['switches']} ({r['max_dtau']:.1e}) | "
                     f"{r['call_phased_us']:.1f} / {r['call_plain_us']:.1f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def machine():
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import numba
    import scipy

    return (f"{cpu} × {os.cpu_count()}, Python {platform.python_version()}, pin {pin.__version__}, "
            f"numpy {np.__version__}, scipy {scipy.__version__}, numba {numba.__version__}, "
            f"flatforce {ff.__version__}, load average {os.getloadavg()[0]:.2f}")  # fmt: skip


def table(rows, trows, info, srows=None):
    lines = [f"Machine: {info}", "",
             "| case | n | r | l | tracked | floor µs | step µs (p10–p90) | step / floor | NumPy step µs "
             "| plan µs/sample (/floor) | plan setup ms | simulate µs/step (/floor) | real-time factor | plant eval µs |",
             "|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|"]  # fmt: skip
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['n']} | {r['r']} | {r['l']} | {len(r['tracked'])} | {r['floor_us']:.1f} | "
            f"{r['step_us']:.1f} ({r['step_spread'][0]:.1f}–{r['step_spread'][1]:.1f}) | **{r['step_ratio']:.2f}** | "
            f"{r['step_numpy_us']:.0f} | {r['plan_us_per_sample']:.0f} ({r['plan_ratio']:.1f}) | {r['plan_setup_ms']:.1f} | "
            f"{r['sim_us_per_step']:.0f} ({r['sim_ratio']:.1f}) | {r['real_time_factor']:.1f} | {r['plant_us']:.1f} |"
        )
    lines.append("")
    lines.append("Plan: the per-sample cost is the slope between plans of N and 2N samples at 1 ms; the setup "
                 "(the first configuration by Newton from q_guess, the controller) is paid once per call.")
    lines.append("")
    lines.append("Simulate: RK4 at dt = 1 ms, the law evaluated at every stage, so per step the controller "
                 "and the plant each run 4 times; the real-time factor is simulated time over CPU time.")  # fmt: skip
    if srows:
        lines += ["", "Scaling (panda_table, the same rows): the step against the number of functions and signal terms.", "",
                  "| variant | functions | signal terms | step µs |", "|---|--:|--:|--:|"]  # fmt: skip
        lines += [f"| {name} | {nf} | {nt} | {us:.1f} |" for name, nf, nt, us in srows]
    if trows:
        lines += ["", "TSID (a QP on Pinocchio, C++) on its own robots and contact sets, in the same process:", "",
                  "| TSID case | flatforce case | floor µs | TSID step µs (/floor) | flatforce step µs (/floor) "
                  "| flatforce / TSID |", "|---|---|--:|--:|--:|--:|"]  # fmt: skip
        for r in trows:
            f = r["floor_us"]
            lines.append(f"| {r['tsid_case']} | {r['case']} | {f:.1f} | {r['tsid_us']:.1f} ({r['tsid_us'] / f:.2f}) | "
                         f"{r['flatforce_us']:.1f} ({r['flatforce_us'] / f:.2f}) | **{r['flatforce_us'] / r['tsid_us']:.2f}** |")  # fmt: skip
    else:
        lines += ["", "TSID is not importable here (run this in the venv of shared/bench/setup_tsid_venv.sh)."]
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--quick", action="store_true", help="fewer rounds, shorter runs")
    ap.add_argument("--json", help="also write the rows as JSON")
    ap.add_argument("--no-phases", action="store_true", help="skip the phased-task rows")
    ap.add_argument("--phases-only", action="store_true", help="only the phased-task rows (printed, no file written)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results.md"))
    args = ap.parse_args(argv)
    rounds, target, sim_time, plan_n = (7, 0.002, 0.1, 100) if args.quick else (21, 0.004, 0.5, 500)
    if args.phases_only:
        print(phased_table(phased_rows(rounds, target)))
        return
    rows = []
    for name in args.cases.split(","):
        row = measure(name, rounds, target, sim_time, plan_n)
        rows.append(row)
        print(f"{name:<14} floor {row['floor_us']:6.1f} µs  step {row['step_us']:6.1f} µs ({row['step_ratio']:.2f}x)  "
              f"plan {row['plan_ratio']:.1f}x  sim {row['sim_ratio']:.1f}x (RTF {row['real_time_factor']:.1f}, "
              f"{row['sim_stop']})  |tau - numpy| {row['compiled_vs_numpy_tau']:.1e}", flush=True)  # fmt: skip
    trows = tsid_rows(rounds, target)
    srows = scaling_rows(rounds, target) if "panda_table" in args.cases.split(",") else None
    prows = [] if args.no_phases else phased_rows(rounds, target)
    text = table(rows, trows, machine(), srows) + (phased_table(prows) if prows else "")
    print(text)
    Path(args.out).write_text("# Benchmark: `python benchmarks/bench_step.py`\n\n" + text)
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "tsid": trows, "phases": prows}, indent=2))


if __name__ == "__main__":
    main()
