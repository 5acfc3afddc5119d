r"""MJCF with every number of the model at full precision.

MuJoCo's writer (``MjSpec.to_xml``) prints numbers with 6 significant digits: a reloaded solo12
was 4.4e-6 kg off, Talos 1.2e-5 kg, and a joint range of ±2π read ``-6.28319 6.28319``.
:func:`exact_xml` keeps MuJoCo's file (its structure, defaults and order) and writes each
numeric attribute of a named element — and of a body's ``<inertial>`` — again from the spec
itself, with 17 significant digits (``repr`` of the double: it reads back to the same bits).

An attribute is rewritten only where the spec holds the same numbers to within the writer's
rounding (the value the writer printed, read back, agrees with the spec's to 1e-5 relative), so a
field whose XML form differs from the spec's (a unit conversion, a derived value) is left as
MuJoCo wrote it.  A body's ``<inertial>`` comes from the compiled model (the writer prints the
principal inertia and its frame), a mesh's vertices from its spec (32-bit floats, written so that
they read back to the same bits).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

#: XML tag → the MjSpec lookup of a named element of that tag
_LOOKUP = {"body": "body", "joint": "joint", "geom": "geom", "site": "site", "equality": "equality",
           "tendon": "tendon", "camera": "camera", "light": "light", "mesh": "mesh"}  # fmt: skip
#: a body's <inertial> attributes → the spec body's fields
_INERTIAL = {"pos": "ipos", "quat": "iquat", "mass": "mass", "diaginertia": "inertia", "fullinertia": "fullinertia"}
#: equality element tags (connect, weld, joint, tendon, ...) read their numbers from spec.equality
_EQUALITY_TAGS = ("connect", "weld", "joint", "tendon", "flex", "distance")


def _format(values) -> str:
    return " ".join(repr(float(x)) for x in values)


def _rewrite(el: ET.Element, obj, names: dict | None = None) -> int:
    """Each numeric attribute of ``el`` again from ``obj`` (the spec element) at full precision;
    ``names`` maps an XML attribute to the spec's field where they differ.  Returns how many."""
    n = 0
    for attr, text in list(el.attrib.items()):
        field = (names or {}).get(attr, attr)
        if names is not None and attr not in names:
            continue
        tokens = text.split()
        if all(t.lstrip("+-").isdigit() for t in tokens):
            continue  # integers (counts, flags, bit masks) are written exactly
        try:
            written = np.array([float(x) for x in tokens])
        except ValueError:
            continue  # a name, a keyword, a list of names
        if not written.size or not hasattr(obj, field):
            continue
        try:
            value = np.asarray(getattr(obj, field), dtype=float).ravel()
        except (TypeError, ValueError):
            continue
        if value.size < written.size:
            continue
        value = value[: written.size]
        scale = np.maximum(np.abs(value), 1e-300)
        if np.all(np.abs(value - written) <= 1e-5 * scale + 1e-6 * (np.abs(written) < 1e-4)):  # the same numbers, rounded
            el.set(attr, _format(value))
            n += 1
    return n


class _CompiledInertial:
    """A body's compiled inertial (the principal inertia and its frame, as MuJoCo writes them)."""

    def __init__(self, m, b):
        self.pos, self.quat = m.body_ipos[b], m.body_iquat[b]
        self.mass, self.diaginertia = m.body_mass[b], m.body_inertia[b]


def exact_xml(spec, model=None) -> str:
    """``spec.to_xml()`` with its numbers at full precision (see the module); with the compiled
    ``model``, a body's ``<inertial>`` from it (the writer prints the principal inertia and its
    frame, which the compiler derived from a full inertia)."""
    root = ET.fromstring(spec.to_xml())
    for el in root.iter():
        name = el.get("name")
        if el.tag == "inertial":
            continue  # with its body, below
        if name is None:
            if el.tag == "option":
                _rewrite(el, spec.option)
            continue
        kind = "equality" if el.tag in _EQUALITY_TAGS and _parent_tag(root, el) == "equality" else _LOOKUP.get(el.tag)
        if kind is None:
            continue
        try:
            obj = getattr(spec, kind)(name)
        except Exception:  # noqa: BLE001 (MuJoCo's lookups raise several kinds; the element then stays as written)
            obj = None
        if obj is None:
            continue
        if kind == "mesh":
            _rewrite(el, obj, {"vertex": "uservert", "normal": "usernormal", "scale": "scale"})
            continue
        if kind == "equality":
            _rewrite(el, obj, {"solref": "solref", "solimp": "solimp", "anchor": "data", "polycoef": "data"})
            continue
        _rewrite(el, obj)
        if el.tag == "body":
            for child in el.findall("inertial"):
                if model is not None:
                    import mujoco

                    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
                    _rewrite(child, _CompiledInertial(model, b)) if b >= 0 else _rewrite(child, obj, _INERTIAL)
                else:
                    _rewrite(child, obj, _INERTIAL)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _parent_tag(root: ET.Element, el: ET.Element) -> str | None:
    for parent in root.iter():
        if el in list(parent):
            return parent.tag
    return None
