r"""The fused evaluator of a list of holonomic functions: f(q), J and J̇v of all their rows
from one Pinocchio pass, written into preallocated buffers.

Each function kind says how it compiles (:meth:`HolonomicFunction.compile`): into ops of
:mod:`flatforce.kernels.rows` on a shared table of frames, each frame's placement,
Jacobian and classical acceleration computed once per evaluation however many rows read
it.  A function that cannot compile (a user's own Python subclass, an expression) is
evaluated by its NumPy ``evaluate`` after :func:`~flatforce.model.functions.base.kinematics_pass`,
into the same buffers — the two paths agree to rounding (tests/test_compiled.py).

Per evaluation: ``computeJointJacobians`` (placements and J_w, both read in place; J̇_w is
formed in the kernel from J_w and q̇), one kernel call.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import FlatforceError
from ..kernels import layout as L
from ..kernels import newton, step
from ..kernels.rows import KIND_EXPRESSION, KIND_ORIENTATION, KIND_SPHERE, OP_INTS
from .functions.base import kinematics_pass


class FrameTable:
    """Frames read by compiled rows: one slot per frame, one placement per parent joint."""

    def __init__(self, model: pin.Model):
        self.model = model
        self.frames: list[int] = []
        self.joints: list[int] = []  # distinct parent joints (0 = the world, never fetched)

    def slot(self, frame_id: int) -> int:
        """The slot of a frame (added on first use)."""
        if frame_id not in self.frames:
            self.frames.append(frame_id)
            j = int(self.model.frames[frame_id].parentJoint)
            if j not in self.joints:
                self.joints.append(j)
        return self.frames.index(frame_id)

    def tables(self):
        """(fjoint, fM, fmask): parent joint id, joint-to-frame placement (4 × 4), support columns."""
        model = self.model
        nf = len(self.frames)
        fjoint = np.zeros(nf, dtype=np.int64)
        fM = np.zeros((nf, 4, 4))
        fmask = np.zeros((nf, model.nv), dtype=np.int64)
        for k, fid in enumerate(self.frames):
            frame = model.frames[fid]
            j = int(frame.parentJoint)
            fjoint[k] = j  # the joint id: the row of Evaluator.X
            fM[k] = frame.placement.homogeneous
            for s in model.supports[j]:
                if s == 0:
                    continue
                jm = model.joints[s]
                fmask[k, jm.idx_v : jm.idx_v + jm.nv] = 1
        return fjoint, fM, fmask


def placements_view(data: pin.Data, njoints: int) -> np.ndarray | None:
    """A (njoints × 12) array over the memory of ``data.oMi``: row j is joint j's placement,
    its rotation column-major (9) then its translation (3) [m], updated in place by every
    kinematics pass.  ``oMi[j].rotation`` and ``.translation`` are views into that memory; the
    view is built only when they lie 12 doubles apart in one block and match it exactly
    (checked here), else None (the caller copies instead)."""
    import ctypes

    oMi = data.oMi
    addr = [oMi[j].rotation.__array_interface__["data"][0] for j in range(njoints)]
    taddr = [oMi[j].translation.__array_interface__["data"][0] for j in range(njoints)]
    if any(a != addr[0] + 96 * j or t != a + 72 for j, (a, t) in enumerate(zip(addr, taddr))):
        return None
    memory = (ctypes.c_double * (12 * njoints)).from_address(addr[0])
    memory.owner = data  # the view keeps pin.Data (which owns the memory) alive
    X = np.frombuffer(memory, dtype=np.float64).reshape(njoints, 12)
    for j in range(njoints):
        M = oMi[j]
        if not (np.array_equal(X[j, :9], M.rotation.ravel(order="F")) and np.array_equal(X[j, 9:], M.translation)):
            return None
    X.flags.writeable = False
    return X


def compile_functions(model, functions):
    """(FrameTable, ops (k × OP_INTS), float parameters, python [(function, row0)], rows)."""
    table = FrameTable(model)
    ops, pars, python = [], [], []
    row, off = 0, 0
    for f in functions:
        compiled = f.compile(table) if getattr(f, "compile", None) else None
        if compiled is None:
            python.append((f, row))
        else:
            for op in compiled:
                ops.append([op.kind, row + op.row, op.nrows, op.fa, op.fb, off, op.ia, op.ib])
                pars.append(op.params)
                off += op.params.size
        row += f.dim
    ops = np.array(ops, dtype=np.int64).reshape(-1, OP_INTS)
    fpar = np.concatenate(pars) if pars else np.zeros(0)
    return table, ops, fpar, python, row


class KernelSet:
    """The kernels that evaluate rows, in the version an evaluator's ops need: the ``*_basic``
    ones (:mod:`flatforce.kernels.variant`) when no op is an orientation, a sphere or an
    expression, so a config without such rows never compiles them."""

    __slots__ = ("eval_packed", "control_chart", "plant_kkt", "newton_point", "orientation")

    def __init__(self, orientation: bool):
        self.orientation = orientation
        if orientation:
            self.eval_packed, self.control_chart = step.eval_packed, step.control_chart
            self.plant_kkt, self.newton_point = step.plant_kkt, newton.newton_point
        else:
            self.eval_packed, self.control_chart = step.eval_packed_basic, step.control_chart_basic
            self.plant_kkt, self.newton_point = step.plant_kkt_basic, newton.newton_point_basic


class Evaluator:
    r"""f(q), J (rows × nv) and J̇v of ``functions`` (bound) into :attr:`value`, :attr:`J`,
    :attr:`drift` — views into the packed arrays the kernels read.

    Args:
        robot: the :class:`~flatforce.Robot` the functions are bound to.
        functions: the bound holonomic functions, rows in order.
        data: the ``pin.Data`` to use (default a new one).
        extra: a callable ``(pack, nrows)`` that adds a kernel's own segments (controller,
            plant) before the pack is built.
    """

    def __init__(self, robot, functions, data=None, extra=None, iw_size=None):
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData() if data is None else data
        self.functions = list(functions)
        table, ops, fpar, python, nrows = compile_functions(self.model, self.functions)
        self.python = python
        #: whether a Python row reads Pinocchio's data (frames): else no kinematics pass for them
        self._python_kinematics = any(getattr(f, "uses_kinematics", True) for f, _ in python)
        self.nrows = nrows
        self.frame_table = table  # frame id → slot of the packed frame tables
        self.kernels = KernelSet(bool(len(ops)) and bool(np.isin(ops[:, 0], (KIND_ORIENTATION, KIND_SPHERE, KIND_EXPRESSION)).any()))
        #: the compiled expressions (function, first row): their NaN rows are a point outside their domain
        starts = np.cumsum([0] + [f.dim for f in self.functions])[:-1]
        expr_rows = set(ops[ops[:, 0] == KIND_EXPRESSION, 1].tolist()) if len(ops) else set()
        self.expressions = [(f, int(r)) for f, r in zip(self.functions, starts) if int(r) in expr_rows]
        nv = self.model.nv
        fjoint, fM, fmask = table.tables()
        nf = len(table.frames)
        self.nframes = nf
        pk = L.Pack()
        pk.dims[L.D_NV], pk.dims[L.D_NF], pk.dims[L.D_NOPS], pk.dims[L.D_NROWS] = nv, nf, len(ops), nrows
        pk.dims[L.D_NQ] = self.model.nq
        pk.dims[L.D_NJ] = self.model.njoints
        # the joint tree (parent, first velocity column, columns) for J̇_w from J_w and q̇
        pk.ints(L.I_JTREE, [[int(p), j.idx_v, j.nv] if i else [0, 0, 0]
                            for i, (j, p) in enumerate(zip(self.model.joints, self.model.parents))])  # fmt: skip
        pk.floats(L.F_OV, np.zeros((self.model.njoints, 6)))
        pk.floats(L.F_DJ, np.zeros((6, nv)))
        pk.ints(L.I_FJOINT, fjoint)
        pk.ints(L.I_FMASK, fmask)
        pk.ints(L.I_OPS, ops)
        pk.floats(L.F_FM, fM)
        pk.floats(L.F_FPAR, fpar)
        for slot, shape in ((L.F_P, (nf, 3)), (L.F_R, (nf, 3, 3)), (L.F_JL, (nf, 6, nv)),
                            (L.F_ACC, (nf, 6)), (L.F_W, (nf, 3)), (L.F_VAL, (nrows,)),
                            (L.F_J, (nrows, nv)), (L.F_DRIFT, (nrows,))):  # fmt: skip
            pk.floats(slot, np.zeros(shape))
        if extra is not None:
            extra(pk, nrows)
        self.I, self.F, self.views = pk.build()
        self.iw = np.zeros(iw_size if iw_size is not None else 4 * max(nv, nrows) + 8, dtype=np.int32)
        self.value = self.views[("f", L.F_VAL)]
        self.J = self.views[("f", L.F_J)]
        self.drift = self.views[("f", L.F_DRIFT)]
        self.Jw = self.data.J  # a view into pin.Data, filled in place by the pass
        self._J1 = None
        if self.Jw.ndim == 1:  # nv = 1: Pinocchio hands a 6 × 1 matrix over as a vector
            # A 6 × 1 array is C- and F-contiguous at once and numba types it C, so every kernel
            # would compile a second time for a one-joint robot.  The pass copies it into the
            # first column of a 6 × 2 Fortran buffer, typed F as every other robot's J_w (the
            # kernels read nv = len(q̇) columns).
            self._J1 = self.Jw
            self.Jw = np.zeros((6, 2), order="F")
        # the joint placements: a view of data.oMi itself when its layout allows, else a copy
        # of the parent joints' placements made at each pass
        self.X = placements_view(self.data, self.model.njoints)
        self.fetch = []
        if self.X is None:
            self._X = np.zeros((self.model.njoints, 12))  # the copy, written by the pass
            self._X[:, [0, 4, 8]] = 1.0  # identity rotations (the world, joint 0, stays so)
            self.fetch = [(j, self.data.oMi[j]) for j in table.joints if j != 0]
            self.X = self._X.view()  # read-only as the view of data.oMi is: the kernels compile one signature
            self.X.flags.writeable = False

    @property
    def in_place(self) -> bool:
        """True when :meth:`pinocchio_pass` is the one Pinocchio call alone: the kernels read
        the placements and J_w where it leaves them (no copy to make after it)."""
        return not self.fetch and self._J1 is None

    @property
    def compiled(self) -> bool:
        """True when every row is compiled (no NumPy fallback)."""
        return not self.python

    def pinocchio_pass(self, q, v=None) -> None:
        """The one Pinocchio pass, of the configuration alone (``computeJointJacobians``): the
        placements and J_w, read in place (:attr:`X`, :attr:`Jw`).  J̇_w needs no Pinocchio
        call: the kernels form it from J_w and q̇ (:func:`~flatforce.kernels.rows.joint_jacobian_rate`),
        so ``v`` is not used here."""
        pin.computeJointJacobians(self.model, self.data, q)
        if self._J1 is not None:
            self.Jw[:, 0] = self._J1
        for j, M in self.fetch:  # only when data.oMi could not be viewed: into the copy
            X = self._X
            X[j, :9] = M.rotation.ravel(order="F")
            X[j, 9:] = M.translation

    def python_rows(self, q, v) -> None:
        """Rows of the functions that do not compile, by their NumPy evaluate."""
        if not self.python:
            return
        if self._python_kinematics:
            kinematics_pass(self.model, self.data, q, v)
        for f, row in self.python:
            val, J, drift = f.evaluate(self.model, self.data, q, v)
            self.value[row : row + f.dim] = val
            self.J[row : row + f.dim] = J
            self.drift[row : row + f.dim] = drift

    def evaluate(self, q, v) -> None:
        """Fill :attr:`value`, :attr:`J`, :attr:`drift` at (q, v).

        Raises:
            ExpressionError: an expression row undefined at q (:meth:`explain`)."""
        self.pinocchio_pass(q, v)
        self.kernels.eval_packed(q, v, self.Jw, self.X, self.I, self.F)
        self.python_rows(q, v)
        if self.expressions:
            self.explain(q, v)

    def explain(self, q, v) -> None:
        """Raise the :class:`~flatforce.errors.ExpressionError` that names the point where a
        compiled expression row of the last evaluation is undefined (its kernel wrote NaN there),
        by the expression's own evaluation; nothing if every expression row is finite."""
        for f, row in self.expressions:
            if not np.isfinite(self.value[row]):
                f.evaluate(self.model, self.data, q, v)  # raises, naming the point
                raise FlatforceError(f"{f.name}: its compiled tape is undefined at q = {np.round(q, 6).tolist()}, where "
                                     f"its own evaluation is not: please report it")  # fmt: skip
