r"""Where the MuJoCo loop's readout finds a sample's contacts in ``mjData``'s own memory.

The contact list and the constraint forces live in ``mjData``'s arena, at addresses and counts
that change with every step; the Python bindings hand each over as a new wrapper and one new
NumPy view per field, per sample (the largest part of a readout's cost).  The compiled readout
(:func:`~flatforce.kernels.mujoco.readout_raw`) reads them in place instead: the counts
``ncon``, ``nefc`` and the pointers ``contact``, ``efc_type``, ``efc_id``, ``efc_force`` at
their offsets in ``mjData``, and each contact's fields at their offsets in ``mjContact``.

The offsets are C's, of the structs as ``mujoco.introspect`` declares them (ctypes lays them
out), and are used only once checked against the bindings of the installed MuJoCo
(:func:`raw_layout`): every pointer field the bindings expose points where their array is,
every count is the bindings' count, and each contact field of a probe contact sits where the
bindings' view of it does.  Any mismatch (another MuJoCo, another platform): ``None``, and the
loop reads through the bindings as before.

Also here: the addresses of ``mj_step``, ``mj_step2``, ``mj_step1`` in the library the bindings
load, for the compiled sample to call (:func:`step_functions`, checked on the probe: a step
through each is the bindings' step bit for bit), and :class:`ArgTable`, a compiled kernel's
arrays by address (one argument instead of eighty).
"""

from __future__ import annotations

import ctypes
from functools import lru_cache

import numpy as np

_SCALARS = {"int": ctypes.c_int, "mjtNum": ctypes.c_double, "float": ctypes.c_float, "mjtSize": ctypes.c_uint64,
            "size_t": ctypes.c_size_t, "uintptr_t": ctypes.c_size_t, "uint64_t": ctypes.c_uint64, "mjtBool": ctypes.c_ubyte,
            "mjtByte": ctypes.c_ubyte}  # fmt: skip
_COUNTS = ("ncon", "ne", "nf", "nl", "nefc", "nJ")
#: the int64 layout table's entries (kernels.mujoco.readout_raw)
(L_NCON, L_NEFC, L_CONTACT, L_EFC_TYPE, L_EFC_ID, L_EFC_FORCE, L_STRIDE, L_DIST, L_POS, L_FRAME, L_FRICTION, L_DIM,
 L_GEOM, L_EFC_ADDRESS) = range(14)  # fmt: skip
_CONTACT_FIELDS = ("dist", "pos", "frame", "friction", "dim", "geom", "efc_address")


class _Unknown(Exception):
    pass


def _struct(name, structs, ast, made):
    """The ctypes.Structure of a struct that ``mujoco.introspect`` declares."""
    if name in made:
        return made[name]
    fields = []
    for f in structs[name].fields:
        fields.append((f.name, _ctype(f.type, structs, ast, made)))
    cls = type(name, (ctypes.Structure,), {"_fields_": fields})
    made[name] = cls
    return cls


def _ctype(t, structs, ast, made):
    if isinstance(t, ast.PointerType):
        return ctypes.c_void_p
    if isinstance(t, ast.ArrayType):
        inner = _ctype(t.inner_type, structs, ast, made)
        for n in reversed(t.extents):
            inner = inner * int(n)
        return inner
    if isinstance(t, ast.ValueType):
        if t.name in _SCALARS:
            return _SCALARS[t.name]
        if t.name in structs:
            return _struct(t.name, structs, ast, made)
    raise _Unknown(f"{t}")


@lru_cache(maxsize=None)
def _layouts(mujoco):
    """(mjData, mjContact) as ctypes structures, or None when a field's type is not known."""
    try:
        from mujoco.introspect import ast_nodes as ast
        from mujoco.introspect import structs

        made: dict = {}
        return _struct("mjData", structs.STRUCTS, ast, made), _struct("mjContact", structs.STRUCTS, ast, made)
    except (ImportError, AttributeError, KeyError, _Unknown):
        return None


def _probe(mujoco):
    """A sphere resting on a plane, stepped once: one contact, its constraint rows."""
    m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="plane" size="1 1 .1"/><body pos="0 0 .099">'
                                       '<freejoint/><geom size=".1"/></body></worldbody></mujoco>')  # fmt: skip
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    return m, d


def _checked(mujoco, Data, Contact, d) -> bool:
    """The layouts against the bindings at a state of ``d`` (its contacts and constraint rows)."""
    raw = Data.from_address(d._address)
    seen = 0
    for name, _ in Data._fields_:
        x = getattr(d, name, None)
        if not isinstance(x, np.ndarray) or x.size == 0 or not isinstance(getattr(raw, name), (int, type(None))):
            continue
        if getattr(Data, name).size != ctypes.sizeof(ctypes.c_void_p) or not getattr(raw, name):
            continue  # (a null pointer: a field this model does not allocate, the bindings' own empty array)
        if getattr(raw, name) != x.ctypes.data:
            return False
        seen += 1
    if seen < 30 or any(int(getattr(raw, c)) != int(getattr(d, c)) for c in _COUNTS):
        return False
    if d.ncon < 1:
        return False
    con, base = d.contact, raw.contact
    if con.dist.strides[0] != ctypes.sizeof(Contact):
        return False
    return all(getattr(con, f).ctypes.data - base == getattr(Contact, f).offset for f in _CONTACT_FIELDS)


@lru_cache(maxsize=None)
def _static(mujoco):
    layouts = _layouts(mujoco)
    if layouts is None:
        return None
    Data, Contact = layouts
    try:
        _, d = _probe(mujoco)
        if not _checked(mujoco, Data, Contact, d):
            return None
    except Exception:  # a binding that exposes the fields otherwise: read through the bindings
        return None
    return Data, Contact


@lru_cache(maxsize=None)
def step_functions(mujoco) -> tuple[int, int, int] | None:
    """The addresses of ``mj_step``, ``mj_step2`` and ``mj_step1`` in the MuJoCo library the bindings load (a
    compiled loop calls them, :func:`~flatforce.kernels.mujoco.call_mj`), checked on the probe:
    a step through each address is the bindings' step bit for bit; None where the library or
    the check fails (the loop then steps through the bindings)."""
    import glob
    import os

    libs = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    if not libs or _static(mujoco) is None:
        return None
    try:
        lib = ctypes.CDLL(libs[0])
        lib.mj_versionString.restype = ctypes.c_char_p
        if lib.mj_versionString().decode() != mujoco.mj_versionString():
            return None
        fns = []
        for name in ("mj_step", "mj_step2", "mj_step1"):
            f = getattr(lib, name)
            f.argtypes, f.restype = [ctypes.c_void_p, ctypes.c_void_p], None
            fns.append(f)
        m, d = _probe(mujoco)
        a, b = mujoco.MjData(m), mujoco.MjData(m)
        for x in (a, b):
            mujoco.mj_copyData(x, m, d)
        fns[0](m._address, a._address)
        mujoco.mj_step(m, b)
        fns[2](m._address, a._address)
        mujoco.mj_step1(m, b)
        fns[1](m._address, a._address)
        mujoco.mj_step2(m, b)
        if not (np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qvel, b.qvel) and a.time == b.time):
            return None
        return tuple(int(ctypes.cast(f, ctypes.c_void_p).value) for f in fns)
    except (OSError, AttributeError, ValueError):
        return None


def raw_layout(mujoco, d) -> np.ndarray | None:
    """The int64 table of :func:`~flatforce.kernels.mujoco.readout_raw` for ``d`` (its address,
    then the L_* entries: the counts' and pointers' addresses in ``d``, ``mjContact``'s size and
    its fields' offsets), or None when the installed MuJoCo's structs are not the ones checked
    (see the module)."""
    st = _static(mujoco)
    if st is None:
        return None
    Data, Contact = st
    a = int(d._address)
    t = np.zeros(14, np.int64)
    t[L_NCON], t[L_NEFC] = a + Data.ncon.offset, a + Data.nefc.offset
    t[L_CONTACT], t[L_EFC_TYPE], t[L_EFC_ID], t[L_EFC_FORCE] = (a + Data.contact.offset, a + Data.efc_type.offset,
                                                                a + Data.efc_id.offset, a + Data.efc_force.offset)  # fmt: skip
    t[L_STRIDE] = ctypes.sizeof(Contact)
    for slot, f in zip(range(L_DIST, L_EFC_ADDRESS + 1), _CONTACT_FIELDS):
        t[slot] = getattr(Contact, f).offset
    return t


_KINDS = {"f1": (np.float64, 1), "f2": (np.float64, 2), "f3": (np.float64, 3), "i1": (np.int64, 1), "i2": (np.int64, 2),
          "j1": (np.int32, 1), "j2": (np.int32, 2), "b1": (np.bool_, 1)}  # fmt: skip


class ArgTable:
    """A compiled kernel's arguments by address (:mod:`flatforce.kernels.mujoco`'s ``_f1`` …):
    ``T`` one row (address, n0, n1, n2) per array, in the order of ``spec`` ((name, kind) pairs:
    ``f1``/``f2``/``f3`` float64, ``i1``/``i2`` int64, ``j1``/``j2`` int32, ``b1`` bool arrays of
    that many axes, C-contiguous; ``int`` a value in the row; ``float`` an index into ``F``).
    The arrays are kept here: the table is valid while they are the arrays the run fills (one
    replaced, the table is built again)."""

    def __init__(self, spec, values: dict):
        from ..errors import DimensionError

        self.T = np.zeros((len(spec), 4), np.int64)
        floats, self._keep = [], []
        for i, (name, kind) in enumerate(spec):
            x = values[name]
            if kind == "int":
                self.T[i, 0] = int(x)
            elif kind == "float":
                self.T[i, 0] = len(floats)
                floats.append(float(x))
            else:
                dtype, ndim = _KINDS[kind]
                if not (isinstance(x, np.ndarray) and x.dtype == dtype and x.ndim == ndim and x.flags.c_contiguous):
                    got = f"{x.dtype}, {x.ndim} axes, contiguous {x.flags.c_contiguous}" if isinstance(x, np.ndarray) else type(x).__name__
                    raise DimensionError(f"compiled MuJoCo sample: argument {name} must be a C-contiguous {np.dtype(dtype)} "
                                         f"array of {ndim} axes, got {got}")  # fmt: skip
                self.T[i, 0] = x.ctypes.data
                self.T[i, 1 : 1 + ndim] = x.shape
                self._keep.append(x)
        self.F = np.array(floats, float)
