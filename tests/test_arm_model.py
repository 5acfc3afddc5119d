"""The paper's arm in Pinocchio equals the paper's closed-form model (section 3)."""

import numpy as np
import pinocchio as pin

G = 9.81


def paper_M(q):
    c2 = np.cos(q[1])
    return np.array([[3 + 2 * c2, 1 + c2], [1 + c2, 1.0]])


def paper_C(q, v):
    s2 = np.sin(q[1])
    return np.array([-v[1] * (2 * v[0] + v[1]) * s2, v[0] ** 2 * s2])


def paper_K(q):
    return np.array([2 * G * np.sin(q[0]) + G * np.sin(q[0] + q[1]), G * np.sin(q[0] + q[1])])


def test_crba_rnea_equal_paper_model(arm):
    model = arm.model
    data = model.createData()
    rng = np.random.default_rng(1)
    assert np.allclose(arm.gravity, [0, 0, -G])
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 2)
        v = rng.normal(scale=3.0, size=2)
        a = rng.normal(scale=3.0, size=2)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.abs(M - paper_M(q)).max() < 1e-12
        assert np.abs(pin.rnea(model, data, q, v, np.zeros(2)) - (paper_C(q, v) + paper_K(q))).max() < 1e-12
        tau = pin.rnea(model, data, q, v, a)
        assert np.abs(tau - (paper_M(q) @ a + paper_C(q, v) + paper_K(q))).max() < 1e-12


def test_tip_position_is_the_papers(arm):
    model = arm.model
    data = model.createData()
    fid = arm.frame_id("tip")
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 2)
        pin.framesForwardKinematics(model, data, q)
        p = data.oMf[fid].translation
        x = np.sin(q[0]) + np.sin(q[0] + q[1])
        z = -(np.cos(q[0]) + np.cos(q[0] + q[1]))
        assert np.abs(p - [x, 0.0, z]).max() < 1e-12
