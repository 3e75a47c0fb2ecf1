"""LiveSource status logic, the One Euro filter and the dropout policy."""
import numpy as np
import pytest

from animesh.components import quat
from animesh.devices.filters import DropoutPolicy, OneEuroFilter
from animesh.devices.joint_sets import KINECT_V1, skeleton
from animesh.devices.live import LiveSource
from animesh.devices.source import CONNECTING, LIVE, LOST, STALLED, Topology


class _Manual(LiveSource):
    def _start(self):
        self.link(True)

    def _stop(self):
        pass


def test_live_source_states_and_faults():
    s = _Manual("m", Topology(skeleton(KINECT_V1), kind="positions"), capacity=4)
    s.lost_after = 2.0
    s.open()
    assert s.poll(0.0) == [] and s.status.state == CONNECTING
    pos = np.zeros((20, 3))
    assert s.emit(1.0, 1.0, positions=pos)
    assert not s.emit(1.1, 1.1, positions=np.full((20, 3), np.nan))
    assert not s.emit(0.9, 1.2, positions=pos)  # out of order
    assert len(s.poll(1.2)) == 1 and s.status.state == LIVE and s.status.faults == 2
    assert s.poll(1.8).__len__() == 0 and s.status.state == STALLED
    assert s.poll(3.5) == [] and s.status.state == LOST
    for k in range(10):
        s.emit(2.0 + k * 0.01, 3.6 + k * 0.001, positions=pos + k)
    out = s.poll(3.7)
    assert [f.positions[0, 0] for f in out] == [6, 7, 8, 9]  # the oldest were dropped
    assert s.status.dropped == 6 and s.status.state == LIVE
    s.close()
    assert s.status.state == LOST


def test_one_euro_smooths_jitter_and_follows_motion():
    rng = np.random.default_rng(0)
    f = OneEuroFilter()
    t = np.arange(0, 2, 1 / 120)
    still = 0.01 * rng.normal(size=(len(t), 5, 3))
    out = np.array([f(x, ti) for x, ti in zip(still, t)])
    assert out[60:].std() < 0.3 * still[60:].std()
    # A fast ramp (2 m/s) is followed with little lag once the speed is known.
    g = OneEuroFilter()
    ramp = (2.0 * t)[:, None, None] * np.ones((1, 5, 3))
    res = np.array([g(x, ti) for x, ti in zip(ramp, t)])
    lag = (ramp[-1] - res[-1]).max() / 2.0
    slow = OneEuroFilter(beta=0.0)
    res0 = np.array([slow(x, ti) for x, ti in zip(ramp, t)])
    assert lag < 0.05 and (ramp[-1] - res0[-1]).max() > 4 * (ramp[-1] - res[-1]).max()
    # Units: the same filter in millimetres gives the same result, scaled.
    h = OneEuroFilter(units=0.001)
    res_mm = np.array([h(x * 1000, ti) for x, ti in zip(ramp, t)])
    np.testing.assert_allclose(res_mm / 1000, res, rtol=1e-9, atol=1e-12)


def test_one_euro_nan_keeps_last_value_and_quaternions_stay_unit():
    f = OneEuroFilter()
    f(np.ones((2, 3)), 0.0)
    x = np.array([[np.nan, 0, 0], [2.0, 2.0, 2.0]])
    out = f(x, 0.01)
    np.testing.assert_array_equal(out[0], [1, 1, 1])
    assert np.all(out[1] > 1) and np.all(np.isfinite(out))
    g = OneEuroFilter()
    q = quat.from_axis_angle(np.array([[0, 1.0, 0]]), np.array([0.3]))
    g.rotations(q, 0.0)
    r = g.rotations(-q, 0.01)  # the same rotation, other sign: no jump through zero
    np.testing.assert_allclose(np.abs(r), np.abs(q), atol=1e-12)
    assert abs(np.linalg.norm(r) - 1) < 1e-12


def test_dropout_hold_and_relax():
    p = DropoutPolicy(2, mode=["hold", "relax"], relax_seconds=1.0)
    rest = np.zeros((2, 3))
    good = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    out, conf = p.apply_positions(good, np.array([1.0, 1.0]), 0.0, rest)
    np.testing.assert_array_equal(out, good)
    bad = np.full((2, 3), 5.0)
    out, conf = p.apply_positions(bad, np.array([0.0, 0.1]), 1.0, rest)
    np.testing.assert_array_equal(out, good)  # the relax starts now
    out, conf = p.apply_positions(bad, np.array([0.0, 0.1]), 1.5, rest)
    np.testing.assert_allclose(out, [[1.0, 0, 0], [0, 1.0, 0]])
    out, conf = p.apply_positions(np.full((2, 3), np.nan), None, 3.0, rest)
    np.testing.assert_allclose(out, [[1.0, 0, 0], [0, 0, 0]])
    assert list(conf) == [0.0, 0.0]
    q = DropoutPolicy(1, mode="relax", relax_seconds=2.0)
    turn = quat.from_axis_angle(np.array([[0, 0, 1.0]]), np.array([1.0]))
    q.apply_rotations(turn, None, 0.0)
    q.apply_rotations(turn, np.array([0.0]), 1.0)
    half, _ = q.apply_rotations(turn, np.array([0.0]), 2.0)
    np.testing.assert_allclose(half, quat.from_axis_angle(np.array([[0, 0, 1.0]]), np.array([0.5])), atol=1e-12)
    with pytest.raises(ValueError):
        DropoutPolicy(2, mode="wiggle")
