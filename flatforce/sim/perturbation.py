r"""A perturbed plant: the real robot differs from the controller's model.

:func:`perturbed_plant` builds it from a system; ``simulate`` takes it in place of a system.
Model errors change the plant's :class:`~flatforce.ConstrainedSystem`:

* mass and rotational inertia scaled, for all links or per link (by its joint's name);
* centre-of-mass offsets per link [m] (in the link frame);
* constraint surfaces moved (f_plant = f − δ [m or rad]) and tilted: the rows' world axes
  turned by a rotation vector [rad].

Effects act while it runs (:class:`PlantEffects`):

* joint friction τ_f = −b q̇ − c tanh(q̇ / v_s) per joint [N·m·s/rad, N·m], the Coulomb part
  smoothed over v_s (default 1e-3 rad/s: within 1 % of ±c beyond 2.6 v_s);
* actuator saturation of τ̄ at the URDF effort limits (``"urdf"``) or given limits;
* Gaussian measurement noise (seeded) on q, q̇ [rad, rad/s] and the force measurement [N];
* a delay of k control samples (with a ``control_period``, the zero-order hold).

The result records the effort the plant applied (saturated, delayed) next to the one asked for.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..model.task import Task

from ..errors import DimensionError, FlatforceError


@dataclass
class PlantEffects:
    """What acts on the plant while it runs (see the module).  ``friction`` maps a joint name
    (or ``"all"``) to ``(viscous, coulomb)``; ``saturation`` is None, ``"urdf"`` or
    ``{actuator: limit}``; ``noise`` maps ``q``, ``v``, ``force`` to a standard deviation."""

    friction: dict = field(default_factory=dict)
    friction_smoothing: float = 1e-3
    saturation: str | dict | None = None
    noise: dict = field(default_factory=dict)
    seed: int = 0
    delay: int = 0

    @property
    def active(self) -> bool:
        return bool(self.friction or self.saturation or any(self.noise.values()) or self.delay)


@dataclass
class PerturbedPlant:
    """The plant's system (model errors) and its effects; ``simulate`` takes it as its plant."""

    system: object
    effects: PlantEffects


def perturbed_plant(
    system,
    mass_scale: float | Mapping[str, float] = 1.0,
    com_offset: Mapping[str, Sequence[float]] | None = None,
    constraint_offsets: Mapping[str, float] | None = None,
    constraint_tilt: Mapping[str, Sequence[float]] | None = None,
    friction: Mapping[str, tuple[float, float]] | None = None,
    friction_smoothing: float = 1e-3,
    saturation: str | Mapping[str, float] | None = None,
    noise: Mapping[str, float] | None = None,
    seed: int = 0,
    delay: int = 0,
) -> PerturbedPlant:
    r"""The plant of ``system`` with model errors and running effects (see the module).

    Args:
        mass_scale: one factor for every link, or ``{joint name: factor}`` per link.
        com_offset: ``{joint name: [dx, dy, dz]}`` [m] moves that link's centre of mass.
        constraint_offsets: ``{constraint name: δ}`` [m or rad]: f_plant = f − δ (of a
            :class:`~flatforce.Task`: any function of its deck, the real surface moved).
        constraint_tilt: ``{constraint name: [rx, ry, rz]}`` [rad]: its world axes turned.
        friction: ``{joint name or "all": (viscous, coulomb)}`` [N·m·s/rad, N·m].
        saturation: ``"urdf"`` or ``{actuator: limit}`` [N·m].
        noise: ``{"q": σ, "v": σ, "force": σ}``.
        delay: k control samples (needs a control period).
    """
    robot = system.robot
    names = set(robot.joints)

    def joint_names(mapping, what):
        for j in mapping:
            if j != "all" and j not in names:
                raise DimensionError(f"{what}: unknown joint {j!r}; joints are {sorted(names)}")

    model = robot.model.copy()
    scales = mass_scale if isinstance(mass_scale, Mapping) else {"all": mass_scale}
    joint_names(scales, "mass_scale")
    for j, sc in scales.items():
        if not np.isfinite(sc) or sc <= 0:
            raise DimensionError(f"mass_scale.{j}: a scale must be a positive number, got {sc}")
    for i in range(1, model.njoints):
        name = model.names[i]
        sc = scales.get(name, scales.get("all", 1.0))
        I = model.inertias[i]
        lever = I.lever.copy()
        if com_offset and name in com_offset:
            d = np.asarray(com_offset[name], dtype=float)
            if d.shape != (3,) or not np.all(np.isfinite(d)):
                raise DimensionError(f"com_offset.{name}: 3 finite numbers [m], got {np.ravel(d).tolist()}")
            lever = lever + d
        model.inertias[i] = pin.Inertia(I.mass * sc, lever, I.inertia * sc)
    joint_names(com_offset or {}, "com_offset")
    plant_robot = robot.with_model(model)
    task = system if isinstance(system, Task) else None
    deck = list(task.functions.values()) if task is not None else list(system.constraints)
    cons = []
    known = {f.name for f in deck}
    for what, mapping in (("constraint_offsets", constraint_offsets or {}), ("constraint_tilt", constraint_tilt or {})):
        unknown = set(mapping) - known
        if unknown:
            raise DimensionError(f"{what}: unknown constraint {sorted(unknown)}; constraints are {sorted(known)}")
    for f in deck:
        g = f
        if constraint_offsets and f.name in constraint_offsets:
            try:
                g = g.offset(constraint_offsets[f.name])
            except FlatforceError as exc:
                raise type(exc)(f"constraint_offsets.{f.name}: {exc}") from None
        if constraint_tilt and f.name in constraint_tilt:
            rv = np.asarray(constraint_tilt[f.name], dtype=float)
            if rv.shape != (3,) or not np.all(np.isfinite(rv)):
                raise DimensionError(f"constraint_tilt.{f.name}: a rotation vector of 3 numbers [rad]")
            try:
                g = g.tilt(pin.exp3(rv))
            except FlatforceError as exc:
                raise type(exc)(f"constraint_tilt.{f.name}: {exc}") from None
        cons.append(g)
    plant_system = task.with_robot(plant_robot, cons) if task is not None else system.with_robot(plant_robot, constraints=cons)
    effects = PlantEffects(dict(friction or {}), float(friction_smoothing), saturation, dict(noise or {}), int(seed), int(delay))
    joint_names(effects.friction, "friction")
    for key in effects.noise:
        if key not in ("q", "v", "force"):
            raise DimensionError(f"noise: unknown signal {key!r}; give q, v or force")
    if effects.delay < 0:
        raise DimensionError(f"delay must be >= 0 control samples, got {effects.delay}")
    if isinstance(saturation, str) and saturation != "urdf":
        raise FlatforceError(f"saturation: 'urdf' or {{actuator: limit}}, got {saturation!r}")
    return PerturbedPlant(plant_system, effects)


class EffectsRuntime:
    """The effects of one run: friction torque, saturation, noise, delay buffer."""

    def __init__(self, system, effects: PlantEffects, split_rhat):
        self.effects = effects
        robot = system.robot
        n = system.n
        self.b, self.c = np.zeros(n), np.zeros(n)
        for name, (visc, coul) in effects.friction.items():
            joints = robot.joints.values() if name == "all" else [robot.joint(name)]
            for j in joints:
                if getattr(j, "is_free_flyer", False):
                    continue
                self.b[j.idx_v : j.idx_v + j.nv] = visc
                self.c[j.idx_v : j.idx_v + j.nv] = coul
        self.vs = effects.friction_smoothing
        self.P = system.actuation.P
        lim = np.full(self.P.shape[1], np.inf)
        if effects.saturation == "urdf":
            lim = system.actuator_limits()
        elif isinstance(effects.saturation, Mapping):
            names = system.actuation.names
            for a, val in effects.saturation.items():
                if a not in names:
                    raise DimensionError(f"saturation: unknown actuator {a!r}; actuators are {names}")
                lim[names.index(a)] = float(val)
        self.limit = lim
        self.rng = np.random.default_rng(effects.seed)
        self.robot = robot
        self.rhat = list(split_rhat)
        self.queue: list[np.ndarray] = []

    def friction(self, v) -> np.ndarray:
        return -self.b * v - self.c * np.tanh(v / self.vs)

    def saturate(self, tau_bar) -> np.ndarray:
        """τ = P clip(τ̄, −limit, limit)."""
        return self.P @ np.clip(tau_bar, -self.limit, self.limit)

    def measure(self, q, v):
        """(q, q̇) as the sensors give them."""
        s = self.effects.noise
        if s.get("q"):
            q = self.robot.integrate(q, self.rng.normal(0.0, s["q"], v.size))
        if s.get("v"):
            v = v + self.rng.normal(0.0, s["v"], v.size)
        return q, v

    def measure_force(self, lam_hat) -> np.ndarray:
        s = self.effects.noise.get("force")
        return lam_hat + self.rng.normal(0.0, s, lam_hat.size) if s else lam_hat

    def delayed(self, tau) -> np.ndarray:
        """The command k control samples old (the first one until k have passed)."""
        self.queue.append(tau)
        if len(self.queue) > self.effects.delay + 1:
            self.queue.pop(0)
        return self.queue[0]
