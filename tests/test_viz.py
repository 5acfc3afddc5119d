"""The viewer: standalone HTML rendered in headless Chromium, and the live meshcat server.

The browser test needs Debian's chromium (``.ci/run`` installs it); without it the test is
skipped with that reason.  Screenshots are kept under the test's temporary folder.
"""

import os
import re
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

import flatforce as ff
from flatforce.app.cli import main
from conftest import ROOT, tagged_processes

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_browser = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on this machine (apt-get install chromium)")


def screenshots(html, shots):
    """The page ``html`` at each (png, profile, budget_ms): one headless chromium per shot, all
    started at once (each mostly waits: its start, the page's virtual time), then the images."""
    cmds = [[CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
             f"--user-data-dir={profile}", "--window-size=900,700", f"--virtual-time-budget={budget_ms}",
             f"--screenshot={png}", f"file://{html}"] for png, profile, budget_ms in shots]  # fmt: skip
    procs = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for cmd in cmds]
    try:
        for proc in procs:
            proc.wait(timeout=120)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    from PIL import Image

    images = []
    for (png, _, _), cmd in zip(shots, cmds):
        assert png.exists(), f"chromium wrote no screenshot: {' '.join(cmd)}"
        images.append(np.asarray(Image.open(png).convert("RGB")).astype(int))
    return images


def screenshot(html, png, profile, budget_ms):
    return screenshots(html, [(png, profile, budget_ms)])[0]


def robot_pixels(img):
    """Pixels of the arm: grey links and black masses (low saturation), unlike meshcat's
    blue background, the green constraint plane or the orange arrows."""
    sat = img.max(axis=2) - img.min(axis=2)
    return (sat < 35) & (img.max(axis=2) < 200)


@pytest.mark.slow
@needs_browser
def test_html_export_renders_the_arm_and_animates(tmp_path):
    html = tmp_path / "paper_full.html"
    code = main(["run", str(ROOT / "configs" / "paper_full.yaml"), "-o", str(tmp_path), "-q", "--no-plot",
                 "--set", "simulation.duration=6", "--html", str(html)])  # fmt: skip
    assert code == 0 and html.stat().st_size > 100_000
    text = html.read_text()
    assert "force arrows:" in text and "line (tracked)" in text  # the legend with the scale
    early, late = screenshots(html, [(tmp_path / "t_early.png", tmp_path / "p1", 300),
                                     (tmp_path / "t_late.png", tmp_path / "p2", 2300)])  # x at 0.48 m, then 0.12 m: half a period
    h, w, _ = early.shape
    region = (slice(h // 3, h), slice(w // 5, 4 * w // 5))  # below the base, around the arm
    n_early = robot_pixels(early)[region].sum()
    n_late = robot_pixels(late)[region].sum()
    assert n_early > 1500 and n_late > 1500, (n_early, n_late)
    changed = (np.abs(early - late).sum(axis=2) > 40).mean()
    assert changed > 0.002, changed  # the arm moved between the two animation times


@pytest.mark.slow
@needs_browser
def test_view_command_exports_a_saved_result(tmp_path):
    assert main(["run", str(ROOT / "configs" / "paper_under.yaml"), "-o", str(tmp_path), "-q", "--no-plot",
                 "--set", "simulation.duration=2"]) == 0  # fmt: skip
    html = tmp_path / "view.html"
    assert main(["view", str(tmp_path / "paper_under.npz"), "--html", str(html)]) == 0
    img = screenshot(html, tmp_path / "view.png", tmp_path / "p3", 1000)
    h, w, _ = img.shape
    assert robot_pixels(img)[h // 3 :, w // 5 : 4 * w // 5].sum() > 1500
    assert "line (follows)" in html.read_text()  # under-actuated: the force row is not tracked


_DATA = re.compile(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)")
_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")


def scene_commands(html: str) -> tuple[str, list]:
    """A standalone meshcat page as (its HTML with each command's data cut out, the commands
    decoded from their msgpack), each uuid meshcat draws for an object renamed by its first
    appearance (uuid0, uuid1, …): two builds of one scene then compare equal."""
    import base64

    import umsgpack

    ids: dict = {}

    def plain(x):
        if isinstance(x, dict):
            return {k: plain(v) for k, v in sorted(x.items())}
        if isinstance(x, (list, tuple)):
            return [plain(v) for v in x]
        if isinstance(x, str) and _UUID.fullmatch(x):
            return ids.setdefault(x, f"uuid{len(ids)}")
        return x

    commands = [plain(umsgpack.unpackb(base64.b64decode(b))) for b in _DATA.findall(html)]
    return _DATA.sub("DATA", html), commands


def test_two_configurations_give_different_scenes(arm_full_system):
    """Without a browser: the exported scene encodes the pose (different q, different commands;
    the same q, the same commands)."""
    from flatforce.view import viz

    pages = []
    for q in ([-0.66, 1.81], [0.3, 1.2], [-0.66, 1.81]):
        with viz.InProcessServer() as s:
            viz.build_scene(s.viewer, arm_full_system, q=np.array(q))
            pages.append(s.scene_html())
    a, b, again = (scene_commands(p) for p in pages)
    assert len(a[1]) == len(b[1]) > 8 and a[0] == b[0]
    assert a != b and a == again


@pytest.mark.parametrize("config, duration", [("paper_full", 1.0), ("solo12_stand", 0.1)])
def test_an_exported_page_is_the_meshcat_servers_own(config, duration):
    """The page built in this process (``InProcessServer``: meshcat's own request handler called
    here, no server process) is the page a meshcat server returns for the same scene: the same
    HTML around the commands and the same commands (meshes, arrows, the animation), up to the
    uuids meshcat draws for each object."""
    from flatforce.app.job import Job
    from flatforce.view import viz

    job = Job.from_file(ROOT / "configs" / f"{config}.yaml", [f"simulation.duration={duration}"])
    res = job.simulate()
    pages = []
    for kind in (viz.Server, viz.InProcessServer):
        with kind() as s:
            viz.build_scene(s.viewer, job.system, res)
            pages.append(s.scene_html())
    served, here = (scene_commands(p) for p in pages)
    assert len(here[1]) > 8 and here == served


@pytest.mark.slow
def test_live_viewer_on_loopback_and_clean_shutdown(tmp_path):
    """The run starts a meshcat server on 127.0.0.1, plays the result and stops the server:
    after it, no process the run started is left (each inherits the run's tagged environment;
    the server's port may be taken again at once by another test's server, so the port itself
    proves nothing under parallel tests)."""
    if not Path("/proc/self/environ").exists():
        pytest.skip("needs /proc to find the run's processes")
    tag = f"FLATFORCE_TEST_RUN={uuid.uuid4().hex}"
    env = dict(os.environ, FLATFORCE_TEST_RUN=tag.split("=", 1)[1])
    r = subprocess.run(
        [sys.executable, "-m", "flatforce", "run", str(ROOT / "configs" / "paper_full.yaml"), "-o", str(tmp_path),
         "-q", "--no-plot", "--set", "simulation.duration=1", "--meshcat", "--speed", "4"],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    m = re.search(r"meshcat viewer: http://127\.0\.0\.1:(\d+)/static/ \(server pid (\d+)\)", r.stdout)
    assert m, r.stdout
    port, pid = int(m.group(1)), int(m.group(2))
    sent = re.search(r"sent the model \((\d+) objects\) and (\d+) frames; scene holds (\d+) commands", r.stdout)
    assert sent and int(sent.group(1)) >= 5 and int(sent.group(2)) >= 5 and int(sent.group(3)) > 8, r.stdout
    assert "meshcat server stopped" in r.stdout
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # no stray server process
    assert 7000 <= port < 8000 and tagged_processes(tag) == []  # nor any other process of the run
    probe = subprocess.Popen(["sleep", "30"], env=env)  # the scan sees a tagged process while it lives
    try:
        for _ in range(100):  # (once it has exec'd: before, its environ is still the parent's)
            if probe.pid in tagged_processes(tag):
                break
            time.sleep(0.02)
        assert probe.pid in tagged_processes(tag)
    finally:
        probe.kill()
        probe.wait()


def test_jupyter_animation_object(arm_full_system):
    from flatforce.view import viz

    ref = ff.Reference({"x": ff.Sine(0.2, 0.5, offset=0.3)}, {"line": 5.0})
    q0, v0 = ff.initial_state(arm_full_system, ref, branch={"joint2": "positive"})
    ctrl = ff.FlatController(arm_full_system, ref, ff.Gains.critical(5))
    res = ff.simulate(arm_full_system, ctrl, q0, v0, duration=0.5, dt=5e-3)
    obj = viz.animate(res, arm_full_system)
    assert obj.data.startswith("<iframe srcdoc=") and "handle_command_bytearray" in obj.data


def test_example_robot_data_meshes_are_exported(tmp_path):
    """ur5 from example-robot-data: every visual mesh of the URDF reaches the scene."""
    from flatforce.view import viz

    ur5 = ff.Robot.from_example_robot_data("ur5")
    visual = ur5.load_visual_model()
    assert visual.ngeoms >= 7 and all(g.meshPath for g in visual.geometryObjects)
    q = np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
    sysm = ff.ConstrainedSystem(
        ur5, [ff.FramePosition("tool0", axes=[[0, 0, 1]], target=0.1, name="table")],
        [ff.FramePosition("tool0", axes=[[1, 0, 0], [0, 1, 0]], name="tool"), ff.FrameOrientation("tool0", name="R")],
    )  # fmt: skip
    with viz.InProcessServer() as s:
        scene = viz.build_scene(s.viewer, sysm, q=q)
        html = s.scene_html()
    assert scene.objects >= visual.ngeoms + 2  # meshes, the table plane, the force arrow
    assert len(html) > 1_000_000  # the mesh data is embedded: the page needs no files


@pytest.mark.parametrize("lam", [7.5, -3.0, 0.0])
def test_force_arrow_ends_at_contact_plus_scaled_force(arm_full_system, lam):
    """The arrow's tip is at p_contact + λ · scale · a (the row direction): length |λ|·scale,
    pointing along −a for a negative force, (almost) nothing for a zero force."""
    from flatforce.view import viz

    q = np.array([-0.66, 1.81])
    with viz.InProcessServer() as s:
        scene = viz.Scene(arm_full_system, s.viewer, force_scale=0.04)
        scene.draw_constraints(q, ["line"])
        import pinocchio as pin

        pin.framesForwardKinematics(scene.model, scene.data, q)
        (arrow,) = scene.arrows
        T, length = scene._arrow_transform(arrow, lam)
    T[:3, 1] *= length
    tip = (T @ np.array([0.0, 1.0, 0.0, 1.0]))[:3]  # the unit shaft runs from y = 0 to y = 1
    p = scene.data.oMf[arrow.frame_id].translation
    expected = p + lam * 0.04 * np.array([0.0, 0.0, -1.0])
    assert np.abs(tip - expected).max() < 1e-4 + 1e-12


def test_an_impact_spike_does_not_shrink_every_arrow(arm_full_system):
    """The automatic scale draws the run's largest force 0.25 m long; where that force is a spike
    (an impact: ur5_table's tool touched down at 2800 N in MuJoCo, its press a few N), the 99th
    percentile of each sample's largest force draws 0.25 m instead and a spike's arrow stops at
    1 m; an explicit scale is drawn as asked, however long."""
    from flatforce.view import viz

    lam = np.full((1000, 1), 5.0)
    assert viz._auto_force_scale(lam) == pytest.approx(0.25 / 5.0)
    lam[500] = 2800.0  # one sample's impact
    assert viz._auto_force_scale(lam) == pytest.approx(0.25 / 5.0)
    ramp = np.linspace(0.0, 10.0, 1000)[:, None]  # no spike: the largest force sets the scale
    assert viz._auto_force_scale(ramp) == pytest.approx(0.25 / 10.0)
    q = np.array([-0.66, 1.81])
    with viz.InProcessServer() as s:
        scene = viz.Scene(arm_full_system, s.viewer, force_scale=0.05)
        scene.draw_constraints(q, ["line"])
        (arrow,) = scene.arrows
        assert scene._arrow_transform(arrow, 2800.0)[1] == pytest.approx(140.0)  # as asked
        scene.max_length = 1.0
        assert scene._arrow_transform(arrow, 2800.0)[1] == 1.0 and scene._arrow_transform(arrow, 5.0)[1] == pytest.approx(0.25)


def test_a_task_shows_a_constraint_only_while_it_is_active():
    """The arm's line (surface and force arrow) is hidden while the tip is free and shown while
    it presses: the animation's visibility tracks follow the phase of each frame."""
    from flatforce.app.job import Job
    from flatforce.view import viz

    job = Job.from_file(ROOT / "configs" / "arm_touch_press_lift.yaml", ["simulation.duration=3"])
    res = job.simulate()
    with viz.InProcessServer() as server:
        scene = viz.build_scene(server.viewer, job.task, res)
        anim, n = scene.animation(res.t, res.q, res.lam, fps=10)
    assert scene.surfaces == [("constraints/line", [0])] and [a.path for a in scene.arrows] == ["forces/line"]
    tracks = {p.lower(): clip.tracks for p, clip in anim.clips.items()}  # meshcat paths by their string
    times = res.t[0] + np.arange(n) / 10
    pressing = [bool(x) for x in times >= 2.0]
    for path in ("/meshcat/constraints/line", "/meshcat/forces/line"):
        vis = tracks[path]["visible"]
        assert list(vis.frames) == list(range(n)) and list(vis.values) == pressing, path


def test_legend_says_a_sliding_contacts_force_lies_on_its_cone(tmp_path):
    """A sliding contact's cone is drawn too (its force lies on the surface while it slides), and
    the legend says so; a sticking foot's legend does not."""
    from flatforce.app.job import Job
    from flatforce.view import viz

    for config, sliding in (("paper_full_friction", True), ("solo12_stand", False)):
        job = Job.from_file(ROOT / "configs" / f"{config}.yaml", ["simulation.duration=0.02"])
        text = Path(viz.export_html(job.simulate(), job.system, tmp_path / f"{config}.html")).read_text()
        assert "cones: friction" in text
        assert ("a sliding contact's force lies on its cone" in text) == sliding, config
