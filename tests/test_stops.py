"""The per-sample output checks of a run (StopPolicy, compiled in kernels.checks) against their
definitions: an output row that moves by more than half its range between two samples (an
angle through its cut), an error past its bound; NaN passes both; the first sample has nothing
to jump from."""

from types import SimpleNamespace

import numpy as np
import pytest

from flatforce.sim.stops import Stop, StopPolicy


def _policy():
    p = StopPolicy(max_error=0.5)
    sysm = SimpleNamespace(output_ranges=np.array([2 * np.pi, 0.0, 2.0]), output_periods=np.array([0.0, 0.0, 0.0]),
                           output_rows=["yaw", "x", "s"])  # fmt: skip
    p.watch_outputs(sysm)
    p.watch_error(SimpleNamespace(system=sysm, reference=None), 1.0)
    return p


def _out(psi, e):
    return SimpleNamespace(psi=np.array(psi, float), e=np.array(e, float))


def test_a_jump_past_half_the_range_stops_naming_the_row_and_its_jump():
    p = _policy()
    p.check_outputs(0.0, _out([3.0, 0.0, 0.9], [0.0, 0.0, 0.0]))  # the first sample: no jump to measure
    p.check_outputs(0.1, _out([3.1, 5.0, 0.0], [0.0, 0.0, 0.0]))  # x has no range: it may move; s by 0.9 < 1
    with pytest.raises(Stop) as exc:
        p.check_outputs(0.2, _out([3.1, 5.0, 1.2], [0.0, 0.0, 0.0]))  # s by 1.2 > its half range 1
    assert exc.value.reason == "output_jump" and "output s jumped by 1.2 between t = 0.1 and 0.2 s" in exc.value.message
    p = _policy()
    p.check_outputs(0.0, _out([3.1, 0.0, 0.0], [0.0, 0.0, 0.0]))
    with pytest.raises(Stop, match="output yaw jumped by -6.2 between t = 0 and 0.001 s"):  # through its cut at ±π
        p.check_outputs(0.001, _out([-3.1, 0.0, 0.0], [0.0, 0.0, 0.0]))


def test_an_error_past_its_bound_stops_and_nan_passes():
    p = _policy()
    p.check_outputs(0.0, _out([0.0, 0.0, 0.0], [0.1, -0.4, 0.0]))
    p.check_outputs(0.1, _out([np.nan, 0.0, 0.0], [np.nan, 0.45, 0.0]))  # NaN passes, 0.45 < 0.5
    with pytest.raises(Stop) as exc:
        p.check_outputs(0.2, _out([0.0, 0.0, 0.0], [0.0, -0.6, 0.0]))
    assert exc.value.reason == "diverged" and "|e[x]| = 0.6 > 0.5" in exc.value.message
    with pytest.raises(Stop, match=r"\|e\[s\]\| = 0.7 > 0.5"):
        p.check_outputs(0.3, _out([0.0, 0.0, 0.0], [0.0, 0.0, 0.7]))
