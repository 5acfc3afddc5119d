"""Holonomic functions: the rows of φ(q) (constraints) and ψ(q) (outputs).

One module per kind; each class declares its YAML tag and spec, its compiled ops, how a
plant offset moves it and what the viewer draws (see :mod:`flatforce.model.functions.base`).
:data:`KINDS` maps every YAML ``type`` to its class; config, viewer and plant read it.
"""

from .base import (
    KINDS,
    Anchor,
    HolonomicFunction,
    Sketch,
    evaluate_all,
    kinematics_pass,
    stack_rows,
)
from .expression import ExpressionFunction
from .frame_orientation import FrameOrientation, jlog3, jlog3_rate
from .frame_placement import FramePlacement
from .frame_position import FramePosition
from .frame_sphere import FrameSphere
from .frames_coincide import FramesCoincide
from .joint_coordinate import JointCoordinate, joint_angle

__all__ = [
    "KINDS", "Anchor", "ExpressionFunction", "FrameOrientation", "FramePlacement", "FramePosition",
    "FrameSphere", "FramesCoincide", "HolonomicFunction", "JointCoordinate", "Sketch", "evaluate_all", "jlog3", "jlog3_rate",
    "joint_angle", "kinematics_pass", "stack_rows",
]  # fmt: skip
