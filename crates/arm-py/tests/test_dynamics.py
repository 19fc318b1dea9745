"""Dynamics, trajectory and plan bindings against the shared vectors and identities."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import armcore as ac
from armcore import reference as R
from conftest import random_q


def cases(dyn_vectors):
    for c in dyn_vectors["cases"]:
        yield tuple(np.array(c[k]) for k in ("q", "qd", "qdd", "D", "C", "g", "tau"))


def test_d_c_g_rnea_match_pinocchio_vectors(dyn_vectors):
    n = 0
    for q, qd, qdd, d, c, g, tau in cases(dyn_vectors):
        np.testing.assert_allclose(ac.mass_matrix(q), d, atol=1e-15)
        np.testing.assert_allclose(ac.coriolis_matrix(q, qd), c, atol=1e-15)
        np.testing.assert_allclose(ac.gravity_torques(q), g, atol=1e-14)
        np.testing.assert_allclose(ac.rnea(q, qd, qdd), tau, atol=1e-14)
        np.testing.assert_allclose(ac.inverse_dynamics(q, qd, qdd), tau, atol=1e-14)
        n += 1
    assert n >= 3


def test_batch_dynamics_equal_single(rng):
    q = random_q(rng, 30)
    qd = rng.normal(size=(30, 4))
    qdd = rng.normal(size=(30, 4))
    tau = rng.normal(size=(30, 4)) * 0.1
    for f, args in [(ac.mass_matrix, (q,)), (ac.coriolis_matrix, (q, qd)), (ac.gravity_torques, (q,)),
                    (ac.rnea, (q, qd, qdd)), (ac.inverse_dynamics, (q, qd, qdd)),
                    (ac.bias_torques, (q, qd)), (ac.forward_dynamics, (q, qd, tau)),
                    (ac.kinetic_energy, (q, qd)), (ac.potential_energy, (q,))]:
        out = f(*args)
        for i in (0, 17, 29):
            np.testing.assert_array_equal(out[i], f(*(a[i] for a in args)))
    # A (4,) companion serves every row.
    np.testing.assert_allclose(ac.rnea(q, np.zeros(4), np.zeros(4)), ac.gravity_torques(q), atol=1e-14)


@settings(max_examples=25, deadline=None)
@given(q=hnp.arrays(np.float64, (4,), elements=st.floats(-3, 3)),
       qd=hnp.arrays(np.float64, (4,), elements=st.floats(-3, 3)),
       tau=hnp.arrays(np.float64, (4,), elements=st.floats(-0.5, 0.5)))
def test_forward_dynamics_inverts_rnea(q, qd, tau):
    qdd = ac.forward_dynamics(q, qd, tau)
    np.testing.assert_allclose(ac.rnea(q, qd, qdd), tau, atol=1e-9)


def test_step_conserves_energy_without_torque(rng):
    q = random_q(rng, 1)[0]
    qd = np.zeros(4)
    e0 = ac.kinetic_energy(q, qd) + ac.potential_energy(q)
    for _ in range(200):
        q, qd = ac.step(q, qd, np.zeros(4), 1e-4)
    e1 = ac.kinetic_energy(q, qd) + ac.potential_energy(q)
    assert abs(e1 - e0) < 1e-6 * max(1.0, abs(e0))
    assert np.abs(qd).max() > 0  # it fell


def test_dynamics_errors():
    with pytest.raises(ValueError, match=r"^qd: "):
        ac.coriolis_matrix(np.zeros(4), [1.0, 2.0])
    with pytest.raises(ValueError, match=r"^qd: "):
        ac.rnea(np.zeros((3, 4)), np.zeros((2, 4)), np.zeros(4))
    with pytest.raises(ValueError, match=r"^tau: "):
        ac.forward_dynamics(np.zeros(4), np.zeros(4), [np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match=r"^dt: "):
        ac.step(np.zeros(4), np.zeros(4), np.zeros(4), 0.0)
    massless = ac.ArmModel(masses=[0.0, 0.0, 0.0, 0.0], inertias=np.zeros((4, 3, 3)))
    with pytest.raises(ac.NumericalError):
        ac.forward_dynamics(np.zeros(4), np.zeros(4), np.zeros(4), model=massless)


def test_problem6_segments_match_vectors(seed):
    coeffs = seed["problem6_segments_coefficients_c0_to_c5_per_joint"]
    p = ac.plan()
    for k, name in enumerate("ABCD"):
        if name in coeffs:
            np.testing.assert_allclose(p.segments[k], np.array(coeffs[name]), atol=1e-12)
    np.testing.assert_allclose(R.problem6(), p.segments, atol=0)


def test_plan_is_consistent_with_the_kinematics():
    p = ac.plan()
    np.testing.assert_allclose(p.configurations, ac.circle_configurations(37), atol=1e-12)
    np.testing.assert_allclose(p.tip, ac.tip_position(p.q), atol=1e-12)
    np.testing.assert_allclose(p.tau, ac.rnea(p.q, p.qd, p.qdd), atol=1e-12)
    np.testing.assert_allclose(p.tau_payload, R.problem9(), atol=1e-12)
    assert p.t.shape == (100,) and p.t[-1] == pytest.approx(8.0)
    assert p.deviation.max() == pytest.approx(p.deviation_max)
    # The exact-circle interpolant stays on the circle; problem 6's quintic misses by mm.
    assert ac.plan(interpolant="exact_circle").deviation_max < 1e-9
    assert 1e-3 < p.deviation_max < 5e-3


def test_quintic_and_trajectory_hit_the_knots():
    p = ac.plan()
    k = p.knots
    c = ac.quintic(k[0], k[1], 2.0)
    np.testing.assert_allclose(c, p.segments[0], atol=1e-12)
    t = np.array([0.0, 2.0, 4.0, 6.0, 8.0])
    q, qd, qdd, segs = ac.quintic_trajectory(k, 2.0, t)
    np.testing.assert_allclose(q, k[:, 0], atol=1e-12)
    np.testing.assert_allclose(qd, k[:, 1], atol=1e-12)
    np.testing.assert_allclose(segs, p.segments, atol=1e-12)
    with pytest.raises(ValueError, match=r"^knots: "):
        ac.quintic_trajectory(np.zeros((3, 4)), 2.0, t)
    with pytest.raises(ValueError, match=r"^interpolant: "):
        ac.plan(interpolant="linear")


def test_reference_problems_6_7_10_compare():
    assert R.compare(R.problem6(), "problem6")
    res = R.compare(R.problem6()[..., ::-1], "problem6")
    assert not res and any("reverse order" in h for h in res.hints)
    assert R.compare(R.problem7(), "problem7")
    res = R.compare(R.problem7() * 1000, "problem7")
    assert not res and any("millimetres" in h for h in res.hints)
    assert R.compare(R.problem10(), "problem10")
    res = R.compare(-R.problem10(), "problem10")
    assert not res and any("opposite sign" in h for h in res.hints)
