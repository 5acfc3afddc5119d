"""Robot files read into Pinocchio: a URDF (checked as XML and as a tree of named links and
joints first, so an error names the file, the line and the element), an SRDF posture, the
example-robot-data set's files, and the visual meshes (only when a viewer asks).
:class:`~flatforce.Robot` assembles the result."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError, UnknownNameError


def build_model(path: Path, free_flyer: bool, root_joint_name: str) -> tuple[pin.Model, str]:
    """(the Pinocchio model of the URDF at ``path``, the URDF's robot name); a free-flyer root
    joint named ``root_joint_name`` when asked."""
    urdf_name = _validate_urdf(path)
    try:
        if free_flyer:
            model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer(), root_joint_name)
        else:
            model = pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError
        raise RobotLoadError(f"Pinocchio could not build a model from {path}: {exc}") from exc
    return model, urdf_name


def reference_posture(model: pin.Model, srdf, posture: str) -> np.ndarray:
    """The configuration named ``posture`` in the SRDF file ``srdf`` (nq)."""
    try:
        pin.loadReferenceConfigurations(model, str(srdf), False)
        return np.array(model.referenceConfigurations[posture])
    except Exception as exc:
        raise RobotLoadError(f"posture {posture!r} not read from {srdf}: {exc}") from exc


@dataclass(frozen=True)
class RobotFiles:
    """Where an example-robot-data robot's files are: its URDF, the folder ``package://`` paths
    resolve in, its SRDF and reference posture (or None), and whether its base floats."""

    urdf: str
    package_dirs: list[str]
    srdf: str | None
    posture: str | None
    free_flyer: bool


def example_robot_data_files(name: str) -> RobotFiles:
    """The files of the example-robot-data robot ``name`` in the installed package."""
    loader = example_robot_data_loader(name)
    df_path = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    from example_robot_data.utils import getModelPath

    try:
        model_path = getModelPath(df_path)
    except Exception as exc:
        raise RobotLoadError(f"example-robot-data has no URDF for {name!r}: {exc}") from exc
    srdf = posture = None
    if loader.srdf_filename:
        srdf = os.path.join(model_path, loader.path, loader.srdf_subpath, loader.srdf_filename)
        posture = loader.ref_posture
    return RobotFiles(os.path.join(model_path, df_path), [os.path.normpath(os.path.join(model_path, "../.."))],
                      srdf, posture, bool(loader.free_flyer))  # fmt: skip


def visual_model(urdf_path, package_dirs, free_flyer: bool, root_joint_name: str, locked: list[str],
                 lock_q) -> pin.GeometryModel:  # fmt: skip
    """The visual geometry (meshes) of a URDF, reduced like the model when joints are locked
    (``locked`` names, at the full model's configuration ``lock_q``)."""
    path = str(urdf_path)
    try:  # (the model and its visual meshes only: buildModelsFromUrdf loads the collision meshes too)
        full = pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer(), root_joint_name) if free_flyer else pin.buildModelFromUrdf(path)
        visual = pin.buildGeomFromUrdf(full, path, pin.GeometryType.VISUAL, package_dirs=package_dirs)
    except Exception as exc:
        raise RobotLoadError(f"visual meshes of {urdf_path} not loaded: {exc}") from exc
    if locked:
        ids = [full.getJointId(n) for n in locked]
        _, visual = pin.buildReducedModel(full, visual, ids, lock_q)
    return visual


_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar", "spherical")


def _validate_urdf(path: Path) -> str:
    """Check the URDF's XML and its tree of names, and return the robot name.

    Strict XML (no recovery, no entities, no network), a ``<robot name=...>`` root, named and
    distinct links and joints, a known joint type, and a parent and a child link that exist.
    Pinocchio reads the numbers afterwards; this check is what lets an error name the file, the
    line and the element.  Raises RobotLoadError.
    """
    from lxml import etree

    try:
        root = etree.parse(str(path), etree.XMLParser(recover=False, resolve_entities=False, no_network=True)).getroot()
    except etree.XMLSyntaxError as exc:
        raise RobotLoadError(f"{path}: malformed XML at line {exc.lineno}: {exc.msg}") from None
    if root.tag != "robot":
        raise RobotLoadError(f"{path}: not a valid URDF: the root element is <{root.tag}>, not <robot>")
    name = root.get("name")
    if not name:
        raise RobotLoadError(f"{path}: not a valid URDF: <robot> at line {root.sourceline} has no name")
    links = _named(path, root.findall("link"), "link")
    if not links:
        raise RobotLoadError(f"{path}: URDF has no links")
    _named(path, root.findall("joint"), "joint")
    for j in root.findall("joint"):
        jname = j.get("name")
        if j.get("type") not in _JOINT_TYPES:
            raise RobotLoadError(f"{path}: joint {jname!r} (line {j.sourceline}) has type {j.get('type')!r}; "
                                 f"a URDF joint is one of {', '.join(_JOINT_TYPES)}")  # fmt: skip
        for role in ("parent", "child"):
            el = j.find(role)
            link = None if el is None else el.get("link")
            if link is None:
                raise RobotLoadError(f"{path}: joint {jname!r} (line {j.sourceline}) has no <{role} link=...>")
            if link not in links:
                raise RobotLoadError(f"{path}: joint {jname!r} names unknown {role} link {link!r}")
    return name


def _named(path: Path, elements, kind: str) -> set[str]:
    """The names of URDF ``elements`` of one ``kind``; RobotLoadError at a missing or repeated one."""
    names: set[str] = set()
    for el in elements:
        n = el.get("name")
        if not n:
            raise RobotLoadError(f"{path}: {kind} at line {el.sourceline} has no name")
        if n in names:
            raise RobotLoadError(f"{path}: {kind} name {n!r} appears twice (again at line {el.sourceline})")
        names.add(n)
    return names


def example_robot_data_names() -> list[str]:
    """The names the installed example-robot-data loaders know."""
    try:
        from example_robot_data.robots_loader import ROBOTS
    except ImportError as exc:
        raise RobotLoadError(
            "example-robot-data loaders not installed (pip install example-robot-data-loaders)"
        ) from exc
    return sorted(ROBOTS)


def example_robot_data_loader(name: str):
    """The loader class of an example-robot-data robot (not instantiated: no meshes loaded)."""
    names = example_robot_data_names()
    from example_robot_data.robots_loader import ROBOTS

    if name not in ROBOTS:
        raise UnknownNameError("example-robot-data robot", name, names)
    loader = ROBOTS[name]
    if not loader.urdf_filename:
        raise RobotLoadError(f"example-robot-data robot {name!r} is SDF-only; give a URDF instead")
    return loader
