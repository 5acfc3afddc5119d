"""Contacts that only push (flatforce.sim.unilateral) and a law re-formed on what remains
(flatforce.planning.adapt), against closed forms: a point mass pulled off a table, a point mass
dropped onto it, solo12 on three feet, a tool over a table lower than its config says."""

from pathlib import Path

import numpy as np
import pytest

import flatforce as ff
from flatforce import Job
from flatforce.sim.unilateral import EVENT_TOL, RELEASE_TOL

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
G = 9.81


def _point_mass(force):
    """A 1 kg point mass on the table z = 0 (a unilateral contact, normal +z), its x held at 0,
    the table's force tracked to ``force`` [N] (a signal or a number)."""
    robot = ff.Robot.from_urdf(ROOT / "robots" / "point_mass.urdf")
    table = ff.FramePosition("mass", axes=[[0, 0, 1]], target=0.0, name="table", contact=ff.Contact(normal=(0, 0, 1)))
    sysm = ff.ConstrainedSystem(robot, [table], [ff.FramePosition("mass", axes=[[1, 0, 0]], name="x")])
    ctrl = ff.FlatController(sysm, ff.Reference({"x": 0.0}, {"table": force}), ff.Gains.critical(5.0), q_split=np.zeros(2))
    return sysm, ctrl


def test_a_point_mass_pulled_up_is_released_when_its_normal_force_crosses_zero():
    """λ_ref(t) = m g − a t: the law lifts with τ_z = a t, so the table's force is λ = m g − a t
    and the plant releases the mass where λ crosses −tol, t = (m g + tol)/a (closed form), to
    the event's isolation.  While it holds, λ is the KKT plant's exact force; after, λ = 0 and
    the mass rises as z = a (t − m g/a)³ / 6m (continue: the same law)."""
    a = 20.0
    sysm, ctrl = _point_mass(ff.Polynomial([G, -a]))
    res = ff.simulate(sysm, ctrl, np.zeros(2), np.zeros(2), duration=0.8, dt=1e-3, on_contact_loss="continue")
    assert res.completed, res.message
    (t_r, name, kind, fn), = res.contact_events
    assert name == "table" and kind == "released"
    assert abs(t_r - (G + RELEASE_TOL) / a) < 5 * EVENT_TOL and abs(fn + RELEASE_TOL) < 1e-10
    held = res.t < t_r
    assert np.abs(res.lam[held, 0] - (G - a * res.t[held])).max() < 1e-9
    assert np.all(res.lam[~held, 0] == 0.0)
    z = np.where(held, 0.0, a * (res.t - G / a) ** 3 / 6.0)  # z̈ = a (t − g/a) once free (to O(tol³))
    assert np.abs(res.q[:, 1] - z).max() < 1e-14
    assert res.tau_applied.shape == res.tau.shape and any("table released" in w for w in res.warnings)


@pytest.mark.parametrize("t_c", [0.4908, 0.5])
def test_a_touchdown_phase_end_after_a_release_in_its_step_or_a_later_one(t_c):
    """The pulled point mass's run stepped as a phase that ends when its height reaches h* (the
    touchdown-event end, Run.advance_to_event on the unilateral plant): the release at its
    closed-form time (m g + tol)/a comes first, the mass then rises as z = a (t − g/a)³/6, and the
    phase ends where z = h*, at t_c = g/a + (6 h*/a)^(1/3) (closed form), whether t_c falls in
    the release's own 1 ms step (0.4908 s) or a later one (0.5 s)."""
    from flatforce.sim.simulate import Run
    from flatforce.sim.stops import StopPolicy

    a = 20.0
    sysm, ctrl = _point_mass(ff.Polynomial([G, -a]))
    h = a * (t_c - G / a) ** 3 / 6.0
    run = Run(sysm, ctrl, None, 600, 1e-3, 0, 10.0, False, StopPolicy(), 1, False, on_contact_loss="continue")
    t_ev, q, v = run.advance_to_event(0.0, 600, np.zeros(2), np.zeros(2), lambda x: h - x[1], 0.0)
    (t_r, name, kind, _), = run.uni.events
    assert name == "table" and kind == "released" and abs(t_r - (G + RELEASE_TOL) / a) < 5 * EVENT_TOL
    assert t_ev is not None and abs(t_ev - t_c) < 1e-11 and abs(q[1] - h) < 1e-15, (t_ev - t_c, q[1] - h)  # (3.7e-13, 0)
    assert int(np.floor(t_r / 1e-3)) == int(np.floor(t_ev / 1e-3)) or t_c == 0.5  # (the same step, or not)


def test_the_result_figure_marks_each_contact_event():
    """figure_result draws each unplanned contact event as a dotted line at its time, named at the
    foot of the force panel: the pulled point mass's release, the dropped one's no_contact and
    touchdown (a loss red, a touchdown green)."""
    pytest.importorskip("matplotlib")
    from flatforce.view.plotting import figure_result

    a = 20.0
    runs = []
    for force, q0 in ((ff.Polynomial([G, -a]), np.zeros(2)), (G, np.array([0.0, 0.01]))):
        sysm, ctrl = _point_mass(force)
        runs.append(ff.simulate(sysm, ctrl, q0, np.zeros(2), duration=0.6, dt=1e-3, on_contact_loss="continue"))
    for res in runs:
        fig = figure_result(res)
        ax = fig.axes[3]  # the force panel
        lines = [ln for ln in ax.get_lines() if ln.get_label() == "_event"]
        assert [float(ln.get_xdata()[0]) for ln in lines] == [e[0] for e in res.contact_events]
        assert [ln.get_color() for ln in lines] == ["C2" if e[2] == "touchdown" else "C3" for e in res.contact_events]
        texts = [x.get_text().strip() for x in ax.texts]
        assert all(f"{e[1]} {e[2]}" in texts for e in res.contact_events), texts
        fig.clf()
    assert [e[2] for e in runs[0].contact_events] == ["released"] and [e[2] for e in runs[1].contact_events] == ["no_contact", "touchdown"]


def test_a_point_mass_dropped_1_cm_touches_down_at_the_ballistic_time():
    """Dropped from 1 cm with τ_z = 0 (λ_ref = m g): it begins released (no surface under it),
    falls freely and touches down at √(2h/g) at √(2gh) (closed forms); the plastic impact takes
    its kinetic energy m g h, and it then rests on the table with λ = m g."""
    sysm, ctrl = _point_mass(G)
    res = ff.simulate(sysm, ctrl, np.array([0.0, 0.01]), np.zeros(2), duration=0.1, dt=1e-3, on_contact_loss="continue")
    assert res.completed, res.message
    (t0, n0, k0, gap0), (t1, n1, k1, speed) = res.contact_events
    assert (t0, n0, k0) == (0.0, "table", "no_contact") and abs(gap0 - 0.01) < 1e-15
    assert k1 == "touchdown" and abs(t1 - np.sqrt(2 * 0.01 / G)) < 5 * EVENT_TOL
    assert abs(speed + np.sqrt(2 * G * 0.01)) < 1e-10
    (imp,) = res.impacts
    assert abs(imp["kinetic_energy_lost"] - G * 0.01) < 1e-10 and abs(imp["max_abs_impulse"] - np.sqrt(2 * G * 0.01)) < 1e-10
    before, after = res.t < t1, res.t > t1
    assert np.all(res.lam[before, 0] == 0.0) and np.abs(res.lam[after, 0] - G).max() < 1e-9
    assert np.abs(res.q[before, 1] - (0.01 - 0.5 * G * res.t[before] ** 2)).max() < 1e-14
    assert np.abs(res.q[after, 1]).max() < 1e-12 and np.abs(res.v[after, 1]).max() < 1e-11


def test_the_own_plant_releases_a_pulled_foot_as_mujoco_does():
    """solo12 asked to pull its HR foot (−3 N): the own unilateral plant releases HR and, under the
    same four-foot law, FL at t = 0 (MuJoCo lifts both within 2 ms: test_mujoco); with continue the
    law goes on, τ̄ clipped to the URDF limits."""
    sets = ['reference.forces["HR_FOOT.z"]=-3.0', "simulation.duration=0.01", "simulation.on_contact_loss=continue"]
    res = Job.from_file(CONFIGS / "solo12_stand.yaml", sets).simulate()
    first = [(t, name, kind) for t, name, kind, _ in res.contact_events[:2]]
    assert first == [(0.0, "HR_FOOT", "released"), (0.0, "FL_FOOT", "released")], res.contact_events
    assert abs(res.contact_events[0][3] + 3.0) < 1e-9  # the pull the law asked for
    assert np.abs(res.tau_applied).max() <= 1000.0 + 1e-9


def _three_feet_checks(res, duration):
    assert res.completed and res.t[-1] == pytest.approx(duration), res.message
    assert [(t, n, k) for t, n, k, _ in res.contact_events][0] == (0.0, "HR_FOOT", "released")
    (rec,) = res.adaptations
    assert rec["lost"] == ["HR_FOOT"] and len(rec["tracked"]) == 3 and set(rec["holds"]) == {"HR_FOOT.x", "HR_FOOT.y", "HR_FOOT.z"}
    base = [i for i, x in enumerate(res.names["outputs"]) if x.startswith("base.")]
    e = res.e[:, base]
    assert np.abs(e[:, :3]).max() < 0.01 and np.degrees(np.abs(e[:, 3:]).max()) < 2.0
    assert np.abs(res.tau_bar).max() < 3.0  # solo12's real motors
    return e


def test_solo12_stands_on_three_feet_when_a_foot_is_pulled_own_plant(tmp_path):
    """configs/solo12_three_feet.yaml (on_contact_loss: adapt): HR released at t = 0, the law
    re-formed on FL, FR, HL; 3 s standing, the base on its reference (the exact plant: to rounding),
    τ̄ within ±3 N·m, HR's foot held where it left, every foot left pushing.  The saved result keeps
    its events and re-formations, and the viewer's legend says which rows they changed."""
    from flatforce.app.results import load_npz, save_npz
    from flatforce.view.viz import reformation_notes

    res = Job.from_file(CONFIGS / "solo12_three_feet.yaml").simulate()
    back, _ = load_npz(save_npz(tmp_path / "r.npz", res))
    assert back.adaptations == res.adaptations and back.contact_events == [tuple(e) for e in res.contact_events]
    notes, lines = reformation_notes(back.adaptations, back.names["tracked"])
    assert {r: notes[r] for r in ("HR_FOOT.x", "HR_FOOT.z")} == dict.fromkeys(("HR_FOOT.x", "HR_FOOT.z"),
                                                                               "lost at t = 0 s, held as an output")  # fmt: skip
    dropped = [r for r in res.names["tracked"] if r not in res.adaptations[-1]["tracked"] and not r.startswith("HR_")]
    assert dropped and all(notes[r] == "tracked until t = 0 s" for r in dropped)
    added = [r for r in res.adaptations[-1]["tracked"] if r not in res.names["tracked"]]
    assert added and all(notes[r] == "tracked from t = 0 s" for r in added)
    assert lines == [f"law re-formed at t = 0 s without HR_FOOT: tracked {', '.join(res.adaptations[-1]['tracked'])}; "
                     f"holds HR_FOOT.x, HR_FOOT.y, HR_FOOT.z"]  # fmt: skip
    e = _three_feet_checks(res, 3.0)
    assert np.abs(e).max() < 1e-9
    hr = [i for i, x in enumerate(res.names["constraints"]) if x.startswith("HR_FOOT.")]
    assert np.abs(res.phi[:, hr]).max() < 1e-9 and np.all(res.lam[:, hr] == 0.0)
    fz = res.lam[:, [res.names["constraints"].index(f"{x}_FOOT.z") for x in ("FL", "FR", "HL")]]
    assert fz.min() > 1.0


@pytest.mark.xdist_group("mujoco")
def test_solo12_stands_on_three_feet_when_a_foot_is_pulled_mujoco():
    """The same in MuJoCo: the law expects HR to pull at t = 0, so it is released there and the law
    re-formed on the three feet before the first effort; 1 s standing within 1 cm and 2°."""
    pytest.importorskip("mujoco")
    res = Job.from_file(CONFIGS / "solo12_three_feet.yaml", ["simulation.engine=mujoco", "simulation.duration=1.0"]).simulate()
    e = _three_feet_checks(res, 1.0)
    assert np.abs(e[:, :3]).max() < 1e-3  # (measured 2.2e-5 m over 3 s)


@pytest.mark.xdist_group("mujoco")
def test_a_settled_start_settles_the_law_that_starts_the_run():
    """solo12_three_feet settled in MuJoCo: its law expects HR to pull at t = 0, so adapt re-forms
    it before the first effort; the settled start now loads the contacts with that law's forces
    (HR's 0) instead of the nominal law's (HR's pull, which MuJoCo's contact cannot carry): the
    first sample's force error 1.8e-4 N (measured; 2.42 N before), HR released once at t = 0."""
    pytest.importorskip("mujoco")
    res = Job.from_file(CONFIGS / "solo12_three_feet.yaml", ["simulation.engine=mujoco", "simulation.mujoco.settled_start=true",
                                                             "simulation.duration=0.1"]).simulate()  # fmt: skip
    assert res.completed and res.contact_events == [(0.0, "HR_FOOT", "released", -3.0)] and len(res.adaptations) == 1
    d = np.abs(res.lam - res.lambda_expected)
    assert np.nanmax(d[0]) < 1e-3 and np.nanmax(d) < 1e-2, (np.nanmax(d[0]), np.nanmax(d))
    assert not [w for w in res.warnings if "settled start" in w], res.warnings


def test_a_returning_contact_the_law_would_pull_stays_with_the_plant(monkeypatch):
    """solo12_three_feet on a plant 5 % heavier than its law: HR, released at t = 0 and held where
    it left, sinks below its surface and touches down (6.5e-5 s).  The law on four feet would make
    it pull at once, so adapt leaves it out of the law while the plant holds it, pushing (λ_z ≥ 0,
    up to 0.025 N); the nominal law takes it back once it would push.  Before, the law took it back,
    the plant released it, and the two chattered: 6401 events in 0.2 s, the run 'completed'.  A step
    with more events than the plant isolates (MAX_EVENTS, set to 1 here on the dropped point mass)
    stops contact_chatter, naming the contact."""
    from flatforce.sim.simulate import Run

    res = Job.from_file(CONFIGS / "solo12_three_feet.yaml", ["simulation.duration=0.2", "plant.mass_scale=1.05"]).simulate()
    assert res.completed and [(n, k) for _, n, k, _ in res.contact_events] == [("HR_FOOT", "released"), ("HR_FOOT", "touchdown")]
    assert [(a["t"], a["lost"]) for a in res.adaptations] == [(0.0, ["HR_FOOT"])]  # (no re-formation at the touchdown)
    hr = res.names["constraints"].index("HR_FOOT.z")
    after = res.t > res.contact_events[1][0]
    assert res.lam[after, hr].min() >= 0.0 and res.lam[after, hr].max() > 1e-3 and np.abs(res.tau_bar).max() < 3.0
    monkeypatch.setattr(Run, "MAX_EVENTS", 1)
    sysm, ctrl = _point_mass(G)
    drop = ff.simulate(sysm, ctrl, np.array([0.0, 0.01]), np.zeros(2), duration=0.1, dt=1e-3, on_contact_loss="continue")
    assert drop.stop_reason == "contact_chatter" and "table touchdown" in drop.message


def test_adapt_refuses_a_force_feedback_loop():
    """force_feedback with adapt: refused with the reason, naming both keys (before: the run went on
    with the loop silently open, its sensor never sampled)."""
    job = Job.from_file(CONFIGS / "solo12_three_feet.yaml", ["simulation.duration=0.05", "force_feedback={kp: 0.5, ki: 20.0}"])
    with pytest.raises(ff.FlatforceError, match="force_feedback with on_contact_loss: adapt is not supported"):
        job.simulate()


def test_continue_bounds_the_effort_with_plant_effects_too():
    """With running effects (sensor noise here) ``continue`` still bounds τ̄ by the effort limits
    once a contact is lost, in MuJoCo (the law's τ̄ past 1000 N·m, what acts within it) and in the
    own plant (before: the effects' branch applied the law's τ̄ as it was)."""
    pytest.importorskip("mujoco")
    sets = ['reference.forces["HR_FOOT.z"]=-3.0', "simulation.duration=0.2", "simulation.on_contact_loss=continue",
            "plant.noise={q: 1.0e-9}"]  # fmt: skip
    res = Job.from_file(CONFIGS / "solo12_stand.yaml", sets + ["simulation.engine=mujoco"]).simulate()
    assert any(kind == "lost" for _, _, kind, _ in res.contact_events)
    assert np.abs(res.tau_bar).max() > 1000.0 and np.abs(res.tau_applied).max() <= 1000.0 + 1e-9
    sysm, ctrl = _point_mass(ff.Polynomial([G, -200.0]))  # the own plant: released at 49 ms, then τ_z = 200 t past 100 N
    own = ff.simulate(ff.perturbed_plant(sysm, noise={"q": 1e-12}), ctrl, np.zeros(2), np.zeros(2), duration=0.8, dt=1e-3,
                      on_contact_loss="continue")  # fmt: skip
    assert [e[2] for e in own.contact_events] == ["released"]
    assert np.abs(own.tau_bar).max() > 150.0 and np.abs(own.tau_applied).max() <= 100.0 + 1e-9  # the URDF's 100 N


def test_mujoco_adapts_with_plant_effects_too():
    """A MuJoCo plant with running effects (here the URDF's effort limits, 1000 N·m, which never
    bind) re-forms its law as one without: before, the effects' branch skipped the re-formation,
    so HR and FL were lost, the law went on with four feet and MuJoCo went unstable at 82 ms."""
    pytest.importorskip("mujoco")
    sets = ["simulation.engine=mujoco", "simulation.duration=0.3"]
    bare = Job.from_file(CONFIGS / "solo12_three_feet.yaml", sets).simulate()
    sat = Job.from_file(CONFIGS / "solo12_three_feet.yaml", sets + ["plant.saturation=urdf"]).simulate()
    assert sat.completed and sat.adaptations == bare.adaptations and sat.contact_events == bare.contact_events
    assert np.abs(sat.tau_bar - bare.tau_bar).max() < 1e-9 and np.abs(sat.q - bare.q).max() < 1e-12


@pytest.mark.parametrize("engine", ["own", pytest.param("mujoco", marks=pytest.mark.xdist_group("mujoco"))])
def test_a_tool_over_a_lower_table_stops_pressing_and_holds_its_height(engine):
    """ur5_table's table is 5 mm lower than its config says.  With adapt the tool finds no surface
    at the start, the law drops the table (nothing left to track) and holds the tool's height:
    5 mm above the real table, no force.  With continue (the own plant) it presses into air, falls
    and touches down."""
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    sets = ["plant.constraint_offsets.table=-0.005", "simulation.duration=0.4", f"simulation.engine={engine}"]
    res = Job.from_file(CONFIGS / "ur5_table.yaml", sets + ["simulation.on_contact_loss=adapt"]).simulate()
    assert res.completed, res.message
    t, name, kind, gap = res.contact_events[0]
    assert name == "table" and kind == ("no_contact" if engine == "own" else "lost") and abs(gap - 0.005) < 1e-12
    (rec,) = res.adaptations
    assert rec["lost"] == ["table"] and rec["tracked"] == []
    assert any("table" in w for w in res.warnings)
    height = res.phi[:, 0]  # the plant's own table: the gap
    tol = 1e-12 if engine == "own" else 1e-4
    assert np.abs(height - 0.005).max() < tol and np.all(res.lam[:, 0] == 0.0)
    if engine == "own":
        on = Job.from_file(CONFIGS / "ur5_table.yaml", sets + ["simulation.on_contact_loss=continue"]).simulate()
        kinds = [k for _, _, k, _ in on.contact_events]
        assert on.completed and kinds[:2] == ["no_contact", "touchdown"] and on.lam[-1, 0] > 1.0


def test_no_valid_law_on_what_remains_is_named():
    """solo12_stand's base sways across the FR-HL diagonal: on three feet the distribution finds
    no force that keeps FL pushing at t = 1 s, so adapt stops at the loss and says why."""
    sets = ['reference.forces["HR_FOOT.z"]=-3.0', "simulation.on_contact_loss=adapt"]
    res = Job.from_file(CONFIGS / "solo12_stand.yaml", sets).simulate()
    assert res.stop_reason == "no_valid_law"
    assert "without HR_FOOT" in res.message and "FL_FOOT binds" in res.message and "t = 1 s" in res.message


@pytest.mark.parametrize("sets, why", [(["simulation.on_contact_loss=adapt"], "on_contact_loss: adapt releases a contact only where its normal force would pull"),
                                       (["simulation.stop_on_contact_violation=false"], "stop_on_contact_violation is off")])  # fmt: skip
def test_a_violation_the_unilateral_plant_holds_is_said_as_such(sets, why):
    """talos_stand 1 cm off: the left sole's centre of pressure 1.65 cm outside it (the law's
    forces).  Under adapt the own plant releases only a pulling contact, so it holds this sole
    as it is and says so (before, the warning blamed stop_on_contact_violation, left at its
    default); with stop_on_contact_violation off it says that."""
    job = Job.from_file(CONFIGS / "talos_stand.yaml", ["simulation.initial.offset={base.y: 0.01}", "simulation.duration=0.02"] + sets)
    res = job.simulate()
    assert res.completed and len(res.warnings) == 1, res.warnings
    assert res.warnings[0].startswith("t = 0 s: left_sole: centre-of-pressure margin -0.0164") and f"(the run went on: {why}" in res.warnings[0]


def test_unilateral_modes_refused_where_not_built():
    job = Job.from_file(CONFIGS / "arm_touch_press_lift.yaml", ["simulation.duration=0.1"])
    with pytest.raises(ff.FlatforceError, match="on_contact_loss"):
        ff.simulate(job.plant, job.controller, job.q0, job.v0, 0.1, on_contact_loss="pause")
    with pytest.raises(ff.FlatforceError, match=r"adapt needs a law that re-forms itself .*\(ff.adaptive\(law\)"):
        ff.simulate(job.plant, job.controller, job.q0, job.v0, 0.1, on_contact_loss="adapt")  # a task's plain law
    law = ff.adaptive(job.controller)  # each phase's law an AdaptiveLaw, the nominal task law untouched
    assert all(isinstance(c, ff.AdaptiveLaw) for c in law.controllers) and not isinstance(job.controller.controllers[0], ff.AdaptiveLaw)
    assert ff.simulate(job.plant, law, job.q0, job.v0, 0.1, on_contact_loss="adapt").completed
    pytest.importorskip("mujoco")
    paper = Job.from_file(CONFIGS / "paper_full.yaml")  # an unphased law must re-form itself: ff.AdaptiveLaw(law)
    with pytest.raises(ff.FlatforceError, match=r"adapt in MuJoCo needs a law that re-forms itself \(ff.adaptive\(law\)"):
        ff.simulate(paper.mujoco_plant(), paper.controller, paper.q0, paper.v0, 0.1, on_contact_loss="adapt")



def test_a_touchdown_event_phase_on_the_unilateral_plant():
    """solo12_crawl with swing_HR ending at HR's touchdown (after 1.0 s) while it holds three feet,
    under on_contact_loss: continue: the unilateral plant's steps isolate the touchdown as one more
    event beside its contacts' releases and touchdowns (the first first).  No foot pulls here, so
    the run is the bilateral one: to rounding before the touchdown; the touchdown itself, where the
    foot arrives at ~0 speed (a minimum-jerk landing) and its time is ill-conditioned, within
    1e-7 s (measured 1.7e-8 s), and the states after it within 1e-8 (measured 2.6e-9)."""
    ev = Job.from_file(CONFIGS / "solo12_crawl.yaml", ["phases[1].until={contact: HR_FOOT, after: 1.0, timeout: 1.6}"])
    uni = ff.simulate(ev.plant, ev.controller, ev.q0, ev.v0, 1.6, 0.002, on_contact_loss="continue")
    bil = ff.simulate(ev.plant, ev.controller, ev.q0, ev.v0, 1.6, 0.002)
    assert uni.completed and bil.completed and uni.contact_events == [] and uni.t.size == bil.t.size
    (_, s1), (_, b1) = uni.switches, bil.switches
    assert s1["after"] == "shift_FR" and s1["t"] > 1.4 and abs(s1["t"] - b1["t"]) < 1e-7
    before = uni.t < s1["t"] - 0.002
    assert np.abs(uni.q[before] - bil.q[before]).max() < 1e-12 and np.nanmax(np.abs(uni.lam[before] - bil.lam[before])) < 1e-9
    assert np.abs(uni.q - bil.q).max() < 1e-8


def _pulled_press(tmp_path):
    """arm_touch_press_lift whose press force ends pulling 1 N (−5 N + 6 N), then press2 on the
    line (5.8–6 s) and the lift: a YAML file in ``tmp_path``."""
    import yaml

    cfg = yaml.safe_load((CONFIGS / "arm_touch_press_lift.yaml").read_text())
    cfg["robot"]["urdf"] = str(ROOT / "robots" / "two_link_arm.urdf")
    cfg["reference"]["forces"]["line"]["terms"][1]["end"] = 6.0  # -5 N + 6 N: it ends pulling 1 N
    approach, press, lift = cfg["phases"]
    press2 = {"name": "press2", "until": {"time": 6.0}, "constraints": ["line"], "outputs": ["x"], "controlled_forces": ["line"]}
    cfg["phases"] = [approach, {**press, "until": {"time": 5.8}}, press2, lift]
    cfg["simulation"]["duration"] = 6.3
    path = tmp_path / "pull.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_a_phased_task_adapts_each_phase_law_to_a_released_contact(tmp_path):
    """The pulled press under on_contact_loss: adapt.  The own plant releases the line at the same
    closed-form time as under continue; press's law is re-formed there without it (its row an
    output held at the height where it left, no force left to track), and press2, which declares
    the line, starts with it still released, so its law is re-formed at the switch before its
    first sample; the lift phase's law is its own.  So the tip holds the line's height (|φ| <
    1e-12 m, measured 9.8e-14) with λ = 0 until the lift, where under continue it rises; x tracks
    to 1e-12 (measured 2.8e-13 m); both re-formations are recorded."""
    from scipy.optimize import brentq

    res = Job.from_file(_pulled_press(tmp_path), ["simulation.on_contact_loss=adapt"]).simulate()
    assert res.completed and [s["after"] for s in res.switches] == ["press", "press2", "lift"]
    (t_rel, name, kind, _), = res.contact_events
    s = lambda x: 10 * x**3 - 15 * x**4 + 6 * x**5  # noqa: E731
    t_cf = 5.0 + brentq(lambda x: 6.0 * s(x) - (5.0 + RELEASE_TOL), 0.0, 1.0, xtol=1e-15)
    assert name == "line" and kind == "released" and abs(t_rel - t_cf) < 1e-10
    assert [(a["t"], a["lost"], a["tracked"]) for a in res.adaptations] == [(t_rel, ["line"], []), (5.8, ["line"], [])]
    li = res.names["constraints"].index("line")
    on = (res.t > t_rel) & (res.t < 6.0)
    assert np.all(res.lam[on, li] == 0.0) and np.abs(res.phi[on, li]).max() < 1e-12
    assert np.nanmax(np.abs(res.e[on])) < 1e-12 and np.all(np.isfinite(res.tau_bar))


def test_a_phased_task_adapts_to_a_released_contact_in_mujoco(tmp_path):
    """The pulled press in MuJoCo under adapt: the law's own λ is found pulling at the sample after
    the own plant's closed-form release (5.6973 s; MuJoCo at 5.698 s), press's law re-formed there and
    press2's at its switch (the line still carries no force); the tip holds the line's height within
    1e-5 m (measured 1.2e-6: the soft contact just touching, 0.06 N) and x within 2e-4 m (7e-5),
    where under continue it rises 2.4 cm before the lift and x's error grows to 3.4e-2 m."""
    pytest.importorskip("mujoco")
    path = _pulled_press(tmp_path)
    sets = ["simulation.engine=mujoco", "simulation.duration=6.0"]
    res = Job.from_file(path, sets + ["simulation.on_contact_loss=adapt"]).simulate()
    assert res.completed and [s["after"] for s in res.switches] == ["press", "press2", "lift"]  # (lift at 6.0 s)
    (t_rel, name, kind, _), = res.contact_events
    assert name == "line" and kind == "released" and 5.6973 < t_rel <= 5.6973 + 2e-3
    assert [(a["t"], a["lost"], a["tracked"]) for a in res.adaptations] == [(t_rel, ["line"], []), (5.8, ["line"], [])]
    li = res.names["constraints"].index("line")
    on = (res.t > t_rel) & (res.t < 6.0)
    assert np.abs(res.phi[on, li]).max() < 1e-5 and np.nanmax(np.abs(res.e[on])) < 2e-4
    cont = Job.from_file(path, sets + ["simulation.on_contact_loss=continue"]).simulate()
    assert -np.nanmin(cont.phi[cont.t < 6.0, li]) > 1e-2  # without the re-formed law the tip rises off the line


@pytest.mark.parametrize("approach", ["time", "event"])
def test_a_phased_task_releases_a_pulling_contact_and_keeps_it_released(tmp_path, approach):
    """arm_touch_press_lift with its press force ending at a 1 N pull, and a second phase on the
    line (press2, 5.8-6 s), under on_contact_loss: continue.  The own plant releases the line at
    the closed-form time where the tracked force crosses -tol (λ = -5 + 6 s((t - 5)/1 s), s the
    minimum-jerk profile: f_n = -λ = -1e-9 N); until then the run is the bilateral one (to rounding:
    the bilateral law's step is fused with its plant);
    after it λ = 0 and the tip rises; press2 starts with the line still released (no new event,
    its law clipped to the effort limits), and the lift phase follows.  The same when the approach
    ends at a touchdown event (the tip descending at 5 cm/s through the line: at 2 s)."""
    from scipy.optimize import brentq

    path = _pulled_press(tmp_path)
    event = ["phases[0].until={contact: line, after: 1.5, timeout: 2.5}", "phases[1].impact=plastic",
             "reference.outputs.line={type: polynomial, coefficients: [-0.1, 0.05]}"] if approach == "event" else []
    res = Job.from_file(path, event + ["simulation.on_contact_loss=continue"]).simulate()
    bil = Job.from_file(path, event + ["simulation.stop_on_contact_violation=false"]).simulate()
    assert abs(res.switches[0]["t"] - 2.0) < 1e-9
    assert res.completed and [s["after"] for s in res.switches] == ["press", "press2", "lift"]
    (t_rel, name, kind, fn), = res.contact_events
    s = lambda x: 10 * x**3 - 15 * x**4 + 6 * x**5  # noqa: E731
    t_cf = 5.0 + brentq(lambda x: 6.0 * s(x) - (5.0 + RELEASE_TOL), 0.0, 1.0, xtol=1e-15)
    assert name == "line" and kind == "released" and abs(t_rel - t_cf) < 1e-10 and abs(fn + RELEASE_TOL) < 1e-11
    before = res.t < t_rel - 1e-3
    gap = {f: float(np.nanmax(np.abs(getattr(res, f)[before] - getattr(bil, f)[before]))) for f in ("q", "v", "tau", "lam")}
    assert gap["q"] < 1e-14 and gap["v"] < 1e-13 and gap["tau"] < 1e-11 and gap["lam"] < 1e-11, gap  # (1e-16 .. 3e-14)
    li = res.names["constraints"].index("line")
    on = (res.t > t_rel) & (res.t < 6.0)  # press after the release, then press2
    assert np.all(res.lam[on, li] == 0.0) and np.all(-res.phi[on, li][1:] > 0.0)  # no force; the tip above the line
    assert np.all(bil.lam[on, li] > 0.0)  # the bilateral plant pulls instead
    assert res.tau_applied is not None and res.tau_applied.shape == res.tau.shape


def test_with_a_zero_order_hold_the_law_reacts_to_an_event_at_its_next_tick():
    """ur5_table over a table 5 mm lower, continue, the law sampled every 4 ms (control_period):
    the tool touches down at 0.138 s, between two ticks.  The plant takes the contact at once;
    the law is sampled at its ticks only (never at the event), so the effort applied over every
    period is the one commanded at its tick, the touchdown's period included, as on a sampled
    controller."""
    job = Job.from_file(CONFIGS / "ur5_table.yaml", ["plant.constraint_offsets.table=-0.005", "simulation.duration=0.3",
                                                    "simulation.on_contact_loss=continue"])  # (its start stays apart)  # fmt: skip
    calls = []

    class Logged:  # the law, its calls' times logged
        system, split, reference = job.controller.system, job.controller.split, job.controller.reference

        def __call__(self, t, q, v):
            calls.append(t)
            return job.controller(t, q, v)

    res = ff.simulate(job.plant, Logged(), job.q0, job.v0, 0.3, 1e-3, control_period=0.004, on_contact_loss="continue")
    assert res.completed and [e[2] for e in res.contact_events] == ["no_contact", "touchdown"]
    t_td = res.contact_events[1][0]
    assert abs(t_td / 0.004 - round(t_td / 0.004)) > 1e-3  # between two ticks
    ticks = np.asarray(calls) / 0.004
    assert np.abs(ticks - np.round(ticks)).max() < 1e-9  # the law sampled at its ticks only
    k = np.arange(res.t.size)
    np.testing.assert_array_equal(res.tau_applied, res.tau_applied[(k // 4) * 4])  # held over each period


@pytest.mark.xdist_group("mujoco")
def test_a_contact_that_returns_touches_down_in_both_plants():
    """ur5_table asked to pull on its table for a while (λ_ref = 2 + 6 sin(2πt) N), continue: the
    own plant releases the tool at t = 0.554 s and it touches down again at 1.468 s (the law pushes
    once more; released again at 1.554 s); MuJoCo loses it at 0.647 s (its frame 1 mm above the
    table, no force) and records its touchdown within 5 ms of the own plant's, with the force of
    its first loaded sample (measured: 1.468 s)."""
    pytest.importorskip("mujoco")
    sets = ["simulation.on_contact_loss=continue", "simulation.duration=1.5",
            "reference.forces.table={type: sine, offset: 2.0, amplitude: 6.0, frequency: 1.0}"]  # fmt: skip
    own = Job.from_file(CONFIGS / "ur5_table.yaml", sets).simulate()
    mj = Job.from_file(CONFIGS / "ur5_table.yaml", sets + ["simulation.engine=mujoco"]).simulate()
    assert own.completed and mj.completed
    assert [k for _, _, k, _ in own.contact_events] == ["released", "touchdown"]
    assert [k for _, _, k, _ in mj.contact_events] == ["lost", "touchdown"]
    t_own, t_mj = own.contact_events[1][0], mj.contact_events[1][0]
    assert 1.4 < t_own < 1.5 and abs(t_mj - t_own) < 5e-3, (t_own, t_mj)
    assert mj.contact_events[1][3] > 0.0 and any(w.startswith(f"t = {t_mj:.6g} s: contact table touched down again") for w in mj.warnings)
