"""One place per kind: every holonomic function and signal kind is registered by its YAML tag,
documented, buildable from its spec, and tells the viewer and the plant what they need."""

import re

import numpy as np
import pytest

import flatforce as ff
from flatforce.app import config as cf
from flatforce.model.functions import KINDS
from flatforce.registry import Registry, lazy_spec
from flatforce.law.signals import SIGNALS
from conftest import ROOT

DOC = (ROOT / "docs" / "config.md").read_text()


def _documented_types():
    return set(re.findall(r"^\| `([a-z_]+)` \|", DOC, flags=re.M))


def test_every_registered_kind_is_documented_and_in_the_schema():
    documented = _documented_types()
    assert set(KINDS) == {"frame_position", "frame_orientation", "frame_placement", "frames_coincide", "frame_sphere", "joint",
                          "expression"}  # fmt: skip
    assert set(SIGNALS) == {"constant", "sine", "polynomial", "minimum_jerk", "spline", "hermite", "sum"}
    missing = (set(KINDS) | set(SIGNALS)) - documented
    assert not missing, f"kinds without a row in docs/config.md: {sorted(missing)}"
    for tag, cls in {**KINDS, **SIGNALS}.items():
        assert cls.tag == tag and cls.Spec.model_fields["type"].annotation.__args__ == (tag,)


SPECS = {
    "frame_position": {"frame": "tip", "axes": [[0, 0, 1]], "target": -1.2},
    "frame_orientation": {"frame": "tip", "target": {"rpy": [0.1, 0, 0]}},
    "frame_placement": {"frame": "tip", "position": [1, 0, -1]},
    "frames_coincide": {"frame_a": "tip", "frame_b": "universe", "axes": [[1, 0, 0], [0, 0, 1]]},
    "frame_sphere": {"frame": "tip", "centre": [0, 0, -1.2], "radius": 0.4, "rows": ["radius", "azimuth"]},
    "joint": {"joint": "joint2", "target": 0.4},
    "expression": {"expr": "cos(joint1) - L", "parameters": {"L": 0.5}},
}


@pytest.mark.parametrize("tag", sorted(KINDS))
def test_each_function_kind_builds_from_its_spec_as_from_python(tag, arm):
    """The YAML path (spec → from_spec) gives the same rows and values as the class built by hand."""
    spec = KINDS[tag].Spec.model_validate({"type": tag, "name": "f", **SPECS[tag]})
    built = cf.build_function(spec).bind(arm)
    by_hand = {
        "frame_position": lambda: ff.FramePosition("tip", [[0, 0, 1]], -1.2, "f"),
        "frame_orientation": lambda: ff.FrameOrientation("tip", [0.1, 0, 0], "f"),
        "frame_placement": lambda: ff.FramePlacement("tip", None, "f", [1, 0, -1]),
        "frames_coincide": lambda: ff.FramesCoincide("tip", "universe", [[1, 0, 0], [0, 0, 1]], name="f"),
        "frame_sphere": lambda: ff.FrameSphere("tip", [0, 0, -1.2], 0.4, rows=["radius", "azimuth"], name="f"),
        "joint": lambda: ff.JointCoordinate("joint2", 0.4, "f"),
        "expression": lambda: ff.ExpressionFunction("cos(joint1) - L", {"L": 0.5}, "f"),
    }[tag]().bind(arm)
    assert type(built) is KINDS[tag] and built.rows == by_hand.rows
    q, v = np.array([0.3, -0.8]), np.array([0.5, 1.1])
    data = arm.model.createData()
    ff.model.functions.kinematics_pass(arm.model, data, q, v)
    for a, b in zip(built.evaluate(arm.model, data, q, v), by_hand.evaluate(arm.model, data, q, v)):
        np.testing.assert_array_equal(a, b)


def test_signal_kinds_build_from_their_specs():
    S = cf.SignalSpec
    from pydantic import TypeAdapter

    ta = TypeAdapter(S)
    s = cf.build_signal(ta.validate_python({"type": "sum", "terms": [
        {"type": "sine", "amplitude": 0.5, "frequency": 2.0},
        {"type": "sum", "terms": [{"type": "constant", "value": 1.0}, {"type": "polynomial", "coefficients": [0, 3]}]},
    ]}))  # fmt: skip
    t = np.array([0.0, 0.13, 0.7])
    want = ff.Sine(0.5, 2.0).derivatives(t) + ff.Constant(1.0).derivatives(t) + ff.Polynomial([0, 3]).derivatives(t)
    np.testing.assert_allclose(s.derivatives(t), want, atol=1e-15)
    assert [type(x).__name__ for x in s.terms] == ["Sine", "Constant", "Polynomial"]  # sums flatten


def test_sketches_and_anchors(arm):
    """What the viewer draws comes from each kind: a plane for one position row, a line for two,
    a point for three or a loop closure, the force rows of a placement, nothing for a joint."""
    plane = ff.FramePosition("tip", [[0, 0, 2]], -1.2, "line").bind(arm).sketch()
    assert plane.shape == "plane" and np.allclose(plane.direction, [0, 0, 1]) and len(plane.arrows) == 1
    line = ff.FramePosition("tip", [[1, 0, 0], [0, 0, 1]], 0.0, "l").bind(arm).sketch()
    assert line.shape == "line" and np.allclose(np.abs(line.direction), [0, 1, 0])
    assert [a[0] for a in line.arrows] == [0, 1] and np.allclose(line.arrows[1][2], [0, 0, 1])
    point = ff.FramePosition("tip").bind(arm).sketch()
    assert point.shape == "point" and point.direction is None and len(point.arrows) == 3
    placement = ff.FramePlacement("tip", name="sole").bind(arm)
    assert placement.sketch().shape == "point" and [a[0] for a in placement.sketch().arrows] == [0, 1, 2]
    a = placement.anchor()
    assert a.first == 0 and a.frame_id == arm.frame_id("tip") and np.allclose(a.axes, np.eye(3))
    closure = ff.FramesCoincide("tip", "universe", [[1, 0, 0]], name="c").bind(arm).sketch()
    assert closure.shape == "point" and closure.frame_id == arm.frame_id("tip")
    assert ff.JointCoordinate("joint1").bind(arm).sketch() is None
    assert ff.JointCoordinate("joint1").bind(arm).anchor() is None
    assert ff.FrameOrientation("tip").bind(arm).sketch() is None


def test_a_registry_refuses_a_tag_twice_and_a_kind_without_a_spec():
    reg = Registry("gadget")

    class A:
        @lazy_spec
        def Spec():
            return "built"

    class B:
        pass

    reg.register("a", A)
    assert A.Spec == "built"
    with pytest.raises(ff.FlatforceError, match=r"gadget kind 'a' is registered twice \(A, A\)"):
        reg.register("a", A)
    with pytest.raises(ff.FlatforceError, match=r"gadget kind 'b' \(B\) declares no Spec"):
        reg.register("b", B)
    with pytest.raises(ff.FlatforceError, match="holonomic function kind 'joint' is registered twice"):
        class Again(ff.HolonomicFunction, tag="joint"):
            pass
    assert KINDS["joint"] is ff.JointCoordinate
