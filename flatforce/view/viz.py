r"""See the robot: meshcat live viewer and standalone HTML animations.

Both show the robot's visual model (pinocchio's ``MeshcatVisualizer``), every
constraint where it lives — a plane for a one-row frame position (normal a, offset c),
a line for two rows, a marker for a point or a loop closure — the path of the output
reference, and each constraint force as an arrow from the contact point, of length
λ · ``force_scale`` [m/N] along the row's direction.  Tracked force rows (λ̂) are
orange, rows that follow the motion (λ̄) blue; a legend in the HTML gives the scale.

meshcat is imported lazily: the core library does not need it.  A standalone page
(:func:`export_html`, :func:`animate`) is built in this process (:class:`InProcessServer`:
meshcat's own server logic, no process, socket or port); every meshcat server this module starts
for a live viewer binds to 127.0.0.1 and is stopped when the call ends.
"""

from __future__ import annotations

import atexit
import contextlib
import time
from dataclasses import dataclass
from html import escape as html_escape
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import FlatforceError
from ..files import atomic_write_text

TRACKED_COLOR = 0xF28E1C  # λ̂: orange
FOLLOW_COLOR = 0x1F77B4  # λ̄: blue
SURFACE_COLOR = 0x8FBC8F
INFEASIBLE_COLOR = 0xE0201B  # an arrow while its contact would lift off, slip or tip
CONE_COLOR = 0x9467BD
PATH_COLOR = 0xD62728


def _meshcat():
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
        import meshcat.transformations
    except ImportError as exc:  # pragma: no cover - meshcat is a dependency
        raise FlatforceError(f"the viewer needs meshcat (pip install meshcat): {exc}") from exc
    return meshcat


# --------------------------------------------------------------------------- servers
class Server:
    """A meshcat server subprocess on 127.0.0.1, stopped by :meth:`close` (and at exit)."""

    def __init__(self, zmq_url: str | None = None):
        mc = _meshcat()
        with contextlib.redirect_stdout(None):
            self.viewer = mc.Visualizer(zmq_url=zmq_url)
        self.proc = getattr(self.viewer.window, "server_proc", None)
        self.url = self.viewer.url()
        if zmq_url is None and "127.0.0.1" not in self.url:  # pragma: no cover - meshcat's default
            self.close()
            raise FlatforceError(f"meshcat server did not bind to 127.0.0.1: {self.url}")
        atexit.register(self.close)

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def scene_html(self) -> str:
        """meshcat's static export: the whole scene and animation in one HTML page."""
        return self.viewer.static_html()

    def close(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except Exception:  # pragma: no cover
                self.proc.kill()
                self.proc.wait(timeout=5)
        with contextlib.suppress(Exception):
            self.viewer.window.zmq_socket.close(linger=0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _Replies:
    """The reply end of meshcat's ZMQ server, in this process: keeps the last reply."""

    last = b""

    def send(self, data: bytes) -> None:
        self.last = data


class _InProcessWindow:
    """A meshcat viewer window whose server is meshcat's own ``ZMQWebSocketBridge`` request
    handler called in this process: the same scene tree and the same standalone page as the
    server's, without its process, sockets, tornado application or port (its ``__init__``, which
    makes them, is not run; only ``handle_zmq``, which reads ``tree``, ``websocket_pool`` and
    ``zmq_socket``, is)."""

    web_url = None
    server_proc = None

    def __init__(self):
        from meshcat.servers.tree import SceneTree
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

        bridge = object.__new__(ZMQWebSocketBridge)
        bridge.tree, bridge.websocket_pool, bridge.zmq_socket = SceneTree(), set(), _Replies()
        self._bridge = bridge

    def _request(self, frames: list[bytes]) -> bytes:
        self._bridge.handle_zmq(frames)
        return self._bridge.zmq_socket.last

    def send(self, command) -> None:
        """As meshcat's ``ViewerWindow.send``: the command's three frames, answered "ok"."""
        import umsgpack

        data = command.lower()
        reply = self._request([data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)])
        if reply != b"ok":
            raise FlatforceError(f"meshcat refused a {data['type']} command at {data['path']}: {reply[:200]!r}")

    def get_scene(self) -> str:
        """The standalone page of the scene so far (meshcat's ``get_scene``)."""
        return self._request([b"get_scene"]).decode("utf-8")


class InProcessServer:
    """:class:`Server`'s interface (``viewer``, :meth:`scene_html`, :meth:`close`, a context
    manager) for a scene that is only exported: kept in this process (:class:`_InProcessWindow`),
    no server process to start or stop."""

    url = None
    pid = None

    def __init__(self):
        mc = _meshcat()
        self.viewer = mc.Visualizer(window=_InProcessWindow())

    def scene_html(self) -> str:
        """meshcat's static export: the whole scene and animation in one HTML page."""
        return self.viewer.static_html()

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# --------------------------------------------------------------------------- scene
@dataclass
class ForceArrow:
    path: str
    row: int
    frame_id: int
    direction: np.ndarray
    tracked: bool
    contact: str | None = None  # the declared contact the row belongs to


def _rotation_y_to(d: np.ndarray) -> np.ndarray:
    """A rotation taking the y axis (meshcat cylinders) onto the unit vector d."""
    y = np.array([0.0, 1.0, 0.0])
    d = d / np.linalg.norm(d)
    c = float(y @ d)
    if c < -1 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(y, d)
    K = pin.skew(v)
    return np.eye(3) + K + K @ K / (1 + c)


class TaskView:
    """What the viewer draws of a :class:`~flatforce.Task`: every function that is a constraint
    in some phase (its rows in the order of a task result's ``lam`` columns) and every one that
    is an output in some phase (``psi_ref`` columns).  A row's columns are NaN in the phases
    where it is inactive, and the scene hides its surface and arrows there."""

    def __init__(self, task):
        from ..model.contacts import ContactModel

        self.robot = task.robot
        self.constraints = task.deck("constraints")
        self.outputs = task.deck("outputs")
        self.r = sum(f.dim for f in self.constraints)
        self.contacts = ContactModel(self)


def drawable(system):
    """The system itself, or the :class:`TaskView` of a task."""
    return TaskView(system) if hasattr(system, "phases") and hasattr(system, "functions") else system


class Scene:
    """The robot, its constraints, the reference path and the force arrows in one viewer."""

    def __init__(self, system, viewer, force_scale: float | None = None, root: str = "robot"):
        from pinocchio.visualize import MeshcatVisualizer

        system = drawable(system)
        self.system = system
        self.viewer = viewer
        self.mc = _meshcat()
        robot = system.robot
        visual = robot.load_visual_model()
        self.pviz = MeshcatVisualizer(robot.model, visual, visual)
        with contextlib.redirect_stdout(None):
            self.pviz.initViewer(viewer=viewer)
            self.pviz.loadViewerModel(rootNodeName=root)
        self.model = robot.model
        self.data = robot.model.createData()
        self.visual = visual
        self.visual_data = visual.createData()
        self.force_scale = force_scale
        #: the longest an arrow draws [m] (None: |λ|·scale however long; an automatic scale caps its spikes)
        self.max_length: float | None = None
        self.arrows: list[ForceArrow] = []
        self.objects = len(visual.geometryObjects)
        self.cones = 0
        self.sliding_cones = 0  # of one-row contacts with friction: they slide, their force on the cone's surface
        self.red_frames = 0  # animation frames with at least one infeasible contact
        self.surfaces: list[tuple[str, list[int]]] = []  # (viewer path, its force rows) per drawn constraint

    # -- decorations
    def draw_constraints(self, q: np.ndarray, tracked_rows=()) -> None:
        """Planes, lines and markers where the constraints live, and one arrow per force row,
        as each function's :meth:`~flatforce.HolonomicFunction.sketch` describes them."""
        g = self.mc.geometry
        pin.framesForwardKinematics(self.model, self.data, q)
        pts = np.array([f.translation for f in self.data.oMf])
        patch = float(np.clip(0.6 * np.ptp(pts, axis=0).max(), 0.3, 1.5))  # [m], scaled to the robot
        row, drawn = 0, 0
        for f in self.system.constraints:
            sk = f.sketch()
            if sk is not None:
                drawn += 1
                path = f"constraints/{f.name}"
                p = self.data.oMf[sk.frame_id].translation
                if sk.shape == "point":
                    self._marker(path, p)
                else:
                    T = np.eye(4)
                    T[:3, :3], T[:3, 3] = _rotation_y_to(sk.direction), p
                    if sk.shape == "plane":  # a finite translucent patch of the plane a·x = c at the contact
                        obj = g.Box([patch, 0.004, patch]), g.MeshPhongMaterial(color=SURFACE_COLOR, opacity=0.3, transparent=True)
                    else:  # a segment of the line, centred at the contact
                        obj = g.Cylinder(patch, 0.006), g.MeshPhongMaterial(color=SURFACE_COLOR, opacity=0.6, transparent=True)
                    self.viewer[path].set_object(*obj)
                    self.viewer[path].set_transform(T)
                self.surfaces.append((path, list(range(row, row + f.dim))))
                contact = f.name if f.contact is not None else None
                for k, frame_id, direction in sk.arrows:
                    self._arrow(f"forces/{f.rows[k]}", row + k, frame_id, direction, f.rows[k] in tracked_rows, contact)
            if f.contact is not None and f.contact.friction is not None:
                self._cone(f, sk)
            row += f.dim
        self.objects += drawn + len(self.arrows) + self.cones

    def _marker(self, path, p):
        g = self.mc.geometry
        self.viewer[path].set_object(g.Sphere(0.03), g.MeshPhongMaterial(color=SURFACE_COLOR))
        T = np.eye(4)
        T[:3, 3] = p
        self.viewer[path].set_transform(T)

    def _arrow(self, path, row, frame_id, direction, tracked, contact=None):
        g = self.mc.geometry
        color = TRACKED_COLOR if tracked else FOLLOW_COLOR
        shaft = np.eye(4)
        shaft[1, 3] = 0.5  # unit cylinder from the origin along +y
        self.viewer[path]["shaft"].set_object(g.Cylinder(1.0, 0.012), g.MeshLambertMaterial(color=color))
        self.viewer[path]["shaft"].set_transform(shaft)
        if contact is not None:  # the same arrow in red, shown while the contact is infeasible
            self.viewer[path]["shaft_red"].set_object(g.Cylinder(1.0, 0.016), g.MeshLambertMaterial(color=INFEASIBLE_COLOR))
            self.viewer[path]["shaft_red"].set_transform(shaft)
            self.viewer[path]["shaft_red"].set_property("visible", False)
        self.arrows.append(ForceArrow(path, row, frame_id, np.asarray(direction, float), tracked, contact))

    def _cone(self, f, sketch, height: float = 0.12) -> None:
        """The friction cone of a contact: apex at the contact point, axis along the normal
        (a sole's: its z axis at the drawn configuration), half-angle atan μ."""
        g = self.mc.geometry
        p = self.data.oMf[sketch.frame_id].translation
        n = np.asarray(f.contact.normal) if f.contact.normal is not None else self.data.oMf[sketch.frame_id].rotation[:, 2]
        T = np.eye(4)
        T[:3, :3] = _rotation_y_to(n)
        T[:3, 3] = p + 0.5 * height * n / np.linalg.norm(n)
        cone = g.Cylinder(height, radiusTop=height * f.contact.friction, radiusBottom=0.0)
        self.viewer[f"contacts/{f.name}"].set_object(cone, g.MeshPhongMaterial(color=CONE_COLOR, opacity=0.3, transparent=True))
        self.viewer[f"contacts/{f.name}"].set_transform(T)
        self.cones += 1
        self.sliding_cones += f.dim == 1

    def infeasible(self, t, q, lam) -> np.ndarray:
        """(T × arrows) True where the arrow's contact is infeasible at the samples."""
        t, q, lam = np.atleast_1d(t), np.atleast_2d(q), np.atleast_2d(lam)
        bad = np.zeros((t.size, len(self.arrows)), dtype=bool)
        contacts = self.system.contacts
        if not contacts or not any(a.contact for a in self.arrows):
            return bad
        ok = {m.name: np.logical_and.reduce([(v >= 0) | np.isnan(v) for v in m.margins.values()])  # NaN: inactive
              for m in contacts.margins(t, q, lam)}  # fmt: skip
        for i, a in enumerate(self.arrows):
            if a.contact is not None:
                bad[:, i] = ~ok[a.contact]
        return bad

    def draw_path(self, points: np.ndarray, name: str = "reference") -> None:
        """A polyline through 3-D points (N × 3) [m]."""
        if points is None or len(points) < 2:
            return
        g = self.mc.geometry
        pts = np.asarray(points, dtype=np.float32).T
        self.viewer[f"paths/{name}"].set_object(g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(color=PATH_COLOR, linewidth=2)))
        self.objects += 1

    # -- poses
    def _geometry_transforms(self, q):
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.visual, self.visual_data)
        for i, obj in enumerate(self.visual.geometryObjects):
            yield self.pviz.getViewerNodeName(obj, pin.GeometryType.VISUAL), self.visual_data.oMg[i].homogeneous

    def _arrow_transform(self, arrow: ForceArrow, lam: float):
        """(pose, length [m]) of an arrow: from the contact point along sign(λ)·a, |λ|·scale long
        (a floor of 0.1 mm keeps the transform invertible for a zero force; at most
        :attr:`max_length` when set)."""
        p = self.data.oMf[arrow.frame_id].translation
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = _rotation_y_to(arrow.direction if lam >= 0 else -arrow.direction), p
        length = max(abs(float(lam)) * self.force_scale, 1e-4)
        return T, length if self.max_length is None else min(length, self.max_length)

    def _place_arrow(self, arrow: ForceArrow, lam: float) -> None:
        T, length = self._arrow_transform(arrow, lam)
        T[:3, 1] *= length  # meshcat takes the scale from the matrix (set_property("scale") is ignored)
        self.viewer[arrow.path].set_transform(T)

    def show(self, q: np.ndarray, lam: np.ndarray | None = None) -> None:
        """Put the robot (and arrows, if forces are given) at q now; an arrow turns red while
        its contact is infeasible."""
        self.pviz.display(q)
        if lam is not None and self.arrows:
            bad = self.infeasible([0.0], q, lam)[0]
            pin.framesForwardKinematics(self.model, self.data, q)
            for a, red in zip(self.arrows, bad):
                active = not np.isnan(lam[a.row])
                self._place_arrow(a, lam[a.row] if active else 0.0)
                self.viewer[a.path].set_property("visible", active)
                if a.contact is not None:
                    self.viewer[a.path]["shaft"].set_property("visible", not red)
                    self.viewer[a.path]["shaft_red"].set_property("visible", bool(red))
        if lam is not None:
            for path, rows in self.surfaces:  # a task's constraint: drawn only while it is active
                self.viewer[path].set_property("visible", bool(np.any(~np.isnan(lam[rows]))))

    def animation(self, t: np.ndarray, q: np.ndarray, lam: np.ndarray, fps: int = 30, speed: float = 1.0):
        """A meshcat Animation of the samples (t, q, λ), resampled at ``fps`` frames per
        second of (sped-up) viewing time."""
        mc = self.mc
        anim = mc.animation.Animation(default_framerate=fps)
        n_frames = max(2, int(np.floor((t[-1] - t[0]) / speed * fps)) + 1)
        times = t[0] + np.arange(n_frames) * speed / fps
        idx = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
        bad = self.infeasible(t[idx], q[idx], lam[idx])
        self.red_frames = int(bad.any(axis=1).sum())
        switched = bool(np.isnan(lam).any())  # a task's run: rows come and go with the phases
        for frame, k in enumerate(idx):
            with anim.at_frame(self.viewer, frame) as f:
                for path, T in self._geometry_transforms(q[k]):
                    f[path].set_transform(T)
                if switched:
                    for path, rows in self.surfaces:
                        f[path].set_property("visible", "boolean", bool(np.any(~np.isnan(lam[k, rows]))))
                if self.arrows:
                    pin.updateFramePlacements(self.model, self.data)
                    for i, a in enumerate(self.arrows):  # animation tracks: position, quaternion, scale
                        active = not np.isnan(lam[k, a.row])
                        T, length = self._arrow_transform(a, lam[k, a.row] if active else 0.0)
                        f[a.path].set_transform(T)
                        f[a.path].set_property("scale", "vector3", [1.0, length, 1.0])
                        if switched:
                            f[a.path].set_property("visible", "boolean", active)
                        if a.contact is not None:  # red while the contact is infeasible
                            f[a.path]["shaft"].set_property("visible", "boolean", not bad[frame, i])
                            f[a.path]["shaft_red"].set_property("visible", "boolean", bool(bad[frame, i]))
        return anim, n_frames


#: an automatic scale draws the largest force (or the run's 99th percentile, past a spike) this long [m]
ARROW_LENGTH = 0.25
#: a run's largest force more than this many times its 99th percentile is a spike (an impact)
SPIKE = 4.0


def _auto_force_scale(lam: np.ndarray) -> float:
    """Scale [m/N] so that the largest force draws :data:`ARROW_LENGTH` long; where the run's
    largest force is a spike (more than :data:`SPIKE` × the 99th percentile of each sample's
    largest |λ|: an impact), so that the 99th percentile does, and the spike's arrows are capped
    (:attr:`Scene.max_length`) instead of shrinking every other arrow to nothing."""
    if not np.size(lam):
        return 0.01
    per = np.nanmax(np.abs(np.atleast_2d(lam)), axis=1, initial=0.0)
    peak = float(per.max(initial=0.0))
    if peak <= 0:
        return 0.01
    typical = float(np.percentile(per, 99))
    return ARROW_LENGTH / (typical if 0 < typical and peak > SPIKE * typical else peak)


def reference_path(system, result) -> np.ndarray | None:
    r"""The Cartesian path of the output reference, for outputs that are frame positions.

    For the frame of the first output with position rows (its
    :meth:`~flatforce.HolonomicFunction.anchor`), stack every position row on it (outputs
    with ψ_ref, constraints with their targets) as A p = b and move the simulated point
    onto it with the least-squares step p_ref = p + A⁺ (b − A p).
    """
    system = drawable(system)
    anchors = [(col, a) for col, a in _anchors(system.outputs) if a is not None]
    if not anchors:
        return None
    frame = anchors[0][1].frame_id
    rows_A, rows_b = [], []
    for col, a in anchors:
        if a.frame_id == frame:
            k = len(a.target)
            rows_A.append(a.axes)
            rows_b.append(result.psi_ref[:, col + a.first : col + a.first + k] + a.target)
    for col, a in _anchors(system.constraints):
        if a is not None and a.frame_id == frame:
            k = len(a.target)
            rows_A.append(a.axes)  # a task's constraint rows count only while active (λ not NaN)
            active = ~np.isnan(result.lam[:, col + a.first : col + a.first + k])
            rows_b.append(np.where(active, a.target, np.nan))
    A = np.vstack(rows_A)
    b = np.hstack(rows_b)
    model = system.robot.model
    data = model.createData()
    pts = []
    switched = bool(np.isnan(b).any())
    Ap = None if switched else np.linalg.pinv(A)
    for k in range(len(result.t)):
        pin.framesForwardKinematics(model, data, result.q[k])
        p = data.oMf[frame].translation
        if switched:  # the rows active at this sample
            m = ~np.isnan(b[k])
            pts.append(p + np.linalg.pinv(A[m]) @ (b[k, m] - A[m] @ p) if m.any() else p.copy())
        else:
            pts.append(p + Ap @ (b[k] - A @ p))
    return np.array(pts)


def _anchors(functions):
    """(first column, :meth:`~flatforce.HolonomicFunction.anchor`) of each function."""
    col = 0
    for f in functions:
        yield col, f.anchor()
        col += f.dim


def _camera(viewer, system, q):
    """Look at the robot from the side (−y), a little above."""
    data = system.robot.model.createData()
    pin.framesForwardKinematics(system.robot.model, data, q)
    pts = np.array([f.translation for f in data.oMf])
    center = pts.mean(axis=0)
    extent = max(0.5, float(np.ptp(pts, axis=0).max()))
    T = np.eye(4)
    T[:3, 3] = center
    viewer["/Cameras/default"].set_transform(T)
    # the camera position is in meshcat's y-up frame: (x, z_world, -y_world)
    viewer["/Cameras/default/rotated/<object>"].set_property("position", [0.45 * extent, 0.4 * extent, 1.6 * extent])


def reformation_notes(adaptations, tracked=()) -> tuple[dict, list[str]]:
    """What the law's re-formations (``on_contact_loss: adapt``, ``result.adaptations``) did to
    each row of the nominal law (its ``tracked`` rows): {row: "tracked from t = … s; tracked until
    t = … s; lost at t = … s, held as an output" (the changes in order)}, and one line per
    re-formation (its time, the contacts it went without, the rows it tracked and held)."""
    notes, lines, before = {}, [], list(tracked)
    for a in adaptations or []:
        t, now, holds = float(a["t"]), list(a["tracked"]), a.get("holds", {})
        for row in holds:
            notes.setdefault(row, []).append(f"lost at t = {t:.4g} s, held as an output")
        for row in before:
            if row not in now and row not in holds:
                notes.setdefault(row, []).append(f"tracked until t = {t:.4g} s")
        for row in now:
            if row not in before:
                notes.setdefault(row, []).append(f"tracked from t = {t:.4g} s")
        before = now
        what = f"without {', '.join(a['lost'])}" if a["lost"] else "on every contact again"
        lines.append(f"law re-formed at t = {t:.4g} s {what}: tracked {', '.join(now) or 'none'}"
                     + (f"; holds {', '.join(holds)}" if holds else ""))  # fmt: skip
    return {row: "; ".join(x) for row, x in notes.items()}, lines


def _legend_html(scene: Scene, tracked, force_scale, name, adaptations=()) -> str:
    notes, lines = reformation_notes(adaptations, tracked)
    row_of = lambda a: a.path.split("/", 1)[1]  # noqa: E731
    rows = "".join(
        f'<div><span style="display:inline-block;width:14px;height:4px;background:#{(TRACKED_COLOR if a.tracked else FOLLOW_COLOR):06x};'
        f'margin-right:6px;vertical-align:middle"></span>{row_of(a)}'
        f' ({"tracked" if a.tracked else "follows"}{"; " + notes[row_of(a)] if row_of(a) in notes else ""})</div>'
        for a in scene.arrows
    ) + "".join(f"<div>{html_escape(x)}</div>" for x in lines)
    return (
        '<div id="flatforce-legend" style="position:fixed;left:10px;bottom:10px;background:rgba(255,255,255,0.85);'
        'font:12px sans-serif;padding:6px 8px;border-radius:4px;z-index:10">'
        f"<b>{name}</b><br>force arrows: {force_scale * 100:.3g} cm per N"
        + (f" (capped at {scene.max_length:g} m)" if scene.max_length is not None else "") + f" {rows}"
        f'<div><span style="display:inline-block;width:14px;height:2px;background:#{PATH_COLOR:06x};margin-right:6px;vertical-align:middle"></span>output reference path</div>'
        + (f'<div><span style="display:inline-block;width:14px;height:3px;background:#{INFEASIBLE_COLOR:06x};margin-right:6px;vertical-align:middle"></span>'
           f'contact infeasible (lifts off, slips or tips); cones: friction'
           + ("; a sliding contact's force lies on its cone" if scene.sliding_cones else "")
           + "</div>" if scene.cones or any(a.contact for a in scene.arrows) else "")
        + "</div>"
    )


def build_scene(server_viewer, system, result=None, q=None, force_scale=None, speed=1.0, fps=30):
    """Fill a viewer with the robot, decorations and (for a result) the animation."""
    tracked = result.names.get("tracked", []) if result is not None else []
    q0 = result.q[0] if result is not None else q
    auto = force_scale is None
    if auto:
        force_scale = _auto_force_scale(result.lam) if result is not None else 0.01
    scene = Scene(system, server_viewer, force_scale)
    if auto:
        scene.max_length = SPIKE * ARROW_LENGTH
    scene.draw_constraints(q0, tracked)
    _camera(server_viewer, system, q0)
    if result is not None:
        scene.draw_path(reference_path(system, result))
        scene.show(q0, result.lam[0])
        anim, n = scene.animation(result.t, result.q, result.lam, fps=fps, speed=speed)
        server_viewer.set_animation(anim, play=True, repetitions=1)
        scene.n_frames = n
    else:
        scene.show(q0)
        scene.n_frames = 0
    return scene


def export_html(result, system, path, title=None, force_scale=None, speed=1.0, fps=30) -> Path:
    """Write a standalone HTML file with the whole animation embedded (meshcat's static
    export), openable offline in any browser; returns the path.  ``title`` names it in the
    legend (default: the robot's name)."""
    name = title or system.robot.name
    with InProcessServer() as server:
        scene = build_scene(server.viewer, system, result, force_scale=force_scale, speed=speed, fps=fps)
        html = server.scene_html()
    legend = _legend_html(scene, result.names.get("tracked", []), scene.force_scale, name, result.adaptations)
    html = html.replace("</body>", legend + "\n</body>", 1) if "</body>" in html else html + legend
    return atomic_write_text(path, html)


def animate(result, system, force_scale=None, speed=1.0, height=500):
    """The animation as an HTML object for a Jupyter cell (standalone: works offline)."""
    from IPython.display import HTML

    with InProcessServer() as server:
        scene = build_scene(server.viewer, system, result, force_scale=force_scale, speed=speed)
        html = server.scene_html()
    del scene
    srcdoc = html.replace("&", "&amp;").replace('"', "&quot;")
    return HTML(f'<iframe srcdoc="{srcdoc}" style="width:100%;height:{height}px;border:none"></iframe>')


def show(system, q, height=400, zmq_url=None):
    """Show the system at q: returns (server, scene); in Jupyter display
    ``server.viewer.jupyter_cell()``.  Call ``server.close()`` when done."""
    server = Server(zmq_url)
    scene = build_scene(server.viewer, system, q=np.asarray(q, dtype=float))
    return server, scene


def play_live(result, system, speed=1.0, zmq_url=None, force_scale=None, out=print) -> dict:
    """Start (or connect to) a meshcat server on 127.0.0.1, load the model and play the
    result at ``speed`` × real time; the server this call started is stopped at the end."""
    if not speed > 0:
        raise FlatforceError(f"--speed must be > 0, got {speed}")
    server = Server(zmq_url)
    try:
        out(f"meshcat viewer: {server.url}" + (f" (server pid {server.pid})" if server.pid else ""))
        scale = force_scale or _auto_force_scale(result.lam)
        scene = build_scene(server.viewer, system, q=result.q[0], force_scale=scale)
        scene.draw_path(reference_path(system, result))
        tracked = result.names.get("tracked", [])
        out(f"force arrows: {scale * 100:.3g} cm per N; orange = tracked {tracked or '(none)'}, blue = follow the motion")
        for line in reformation_notes(result.adaptations, tracked)[1]:
            out(line)
        t0 = time.perf_counter()
        frames = 0
        step = max(1, int(round((1 / 30) * speed / max(result.dt, 1e-9))))
        for k in range(0, len(result.t), step):
            wait = (result.t[k] - result.t[0]) / speed - (time.perf_counter() - t0)
            if wait > 0:
                time.sleep(wait)
            scene.show(result.q[k], result.lam[k])
            frames += 1
        n_objects = server.scene_html().count("handle_command_bytearray")
        out(f"meshcat: sent the model ({scene.objects} objects) and {frames} frames; scene holds {n_objects} commands")
        return {"url": server.url, "pid": server.pid, "frames": frames, "objects": scene.objects}
    finally:
        server.close()
        out("meshcat server stopped")
