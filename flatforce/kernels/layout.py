r"""One int64 and one float64 array hold every table and buffer a kernel reads, so that a
kernel call unboxes a handful of arrays instead of thirty (each costs ~0.1 µs).

``I[0:NDIM]`` holds the sizes, then one offset per int segment and per float segment
(``I_*`` and ``F_*`` slots); :class:`Pack` builds both arrays and NumPy views into them.
"""

from __future__ import annotations

import numpy as np

# sizes
(D_NV, D_R, D_M, D_L, D_NB, D_NH, D_NF, D_NOPS, D_NSIG, D_NTERMS, D_NROWS, D_PREF, D_NQ, D_NH_EXT, D_NJ,
 D_JDYN, D_NSL) = range(17)  # fmt: skip
NDIM = 17
# int segments
(I_FJOINT, I_FMASK, I_OPS, I_SROWS, I_SEXT, I_STERMS, I_RBAR, I_RHAT, I_JTREE, I_SLIDE) = range(10)
NI = 10
# float segments
(F_FM, F_FPAR, F_P, F_R, F_JL, F_ACC, F_W, F_VAL, F_J, F_DRIFT, F_SPAR, F_REF, F_L0, F_L1,
 F_PMAT, F_W1, F_FW, F_LU2, F_RC2, F_NT, F_OV, F_DJ, F_JDYN, F_SLIDE, F_JSAVE, F_PER) = range(26)  # fmt: skip
NF = 26
#: F_PER: the output rows' periods (m), 0 where a row does not wrap (its error is taken modulo P)
#: F_SLIDE columns per sliding contact: μσ, the normal n (3), rest speed, rest acceleration, the
#: slip direction ŝ the last step used (3), how many times it turned back (ŝ · ŝ_prev < 0), and a
#: pad's μ τ_j of its two tilt rows (2 × 3; zeros for a point)
SL_COLS = 16
#: I_SLIDE columns per sliding contact: its normal row, its frame slot, how many tilt rows (0 or 2)
#: and those rows; F_JSAVE keeps SL_ROWS saved rows of J per contact (the normal row, then the tilts)
SI_COLS = 5
SL_ROWS = 3
HDR = NDIM + NI + NF


class Pack:
    """Collect named segments, then :meth:`build` the two arrays and the views."""

    def __init__(self):
        self.dims = np.zeros(NDIM, dtype=np.int64)
        self._ints: dict[int, np.ndarray] = {}
        self._floats: dict[int, np.ndarray] = {}

    def ints(self, slot: int, array) -> None:
        self._ints[slot] = np.ascontiguousarray(array, dtype=np.int64)

    def floats(self, slot: int, array) -> None:
        self._floats[slot] = np.ascontiguousarray(array, dtype=np.float64)

    def build(self):
        """(I, F, views): views[("i"|"f", slot)] is the segment's array, reshaped, sharing memory."""
        sizes_i = [self._ints.get(s, np.zeros(0, np.int64)) for s in range(NI)]
        sizes_f = [self._floats.get(s, np.zeros(0)) for s in range(NF)]
        ni = HDR + sum(a.size for a in sizes_i)
        I = np.zeros(ni, dtype=np.int64)
        F = np.zeros(max(1, sum(a.size for a in sizes_f)))
        I[:NDIM] = self.dims
        views = {}
        off = HDR
        for s, a in enumerate(sizes_i):
            I[NDIM + s] = off
            I[off : off + a.size] = a.ravel()
            views[("i", s)] = I[off : off + a.size].reshape(a.shape)
            off += a.size
        off = 0
        for s, a in enumerate(sizes_f):
            I[NDIM + NI + s] = off
            F[off : off + a.size] = a.ravel()
            views[("f", s)] = F[off : off + a.size].reshape(a.shape)
            off += a.size
        return I, F, views
