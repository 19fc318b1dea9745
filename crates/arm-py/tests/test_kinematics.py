"""Kinematics bindings against the shared vectors, identities, and batch/single agreement."""

import math
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import armcore as ac
from conftest import random_q

MM = np.r_[1000.0, 1000.0, 1000.0, 1.0, 1.0, 1.0][:, None]


def test_problem3_configurations_match_vectors(seed):
    q = ac.circle_configurations(37)
    np.testing.assert_allclose(q, np.array(seed["problem3_configurations"]), atol=1e-12)
    # The report's table, to its 4 decimals.
    np.testing.assert_allclose(q, np.array(seed["problem3_table1_seed_4dp"]), atol=5.01e-5)


def test_circle_points_match_vectors(seed):
    np.testing.assert_allclose(ac.circle_points(37) * 1000, np.array(seed["problem3_tip_targets_mm"]), atol=1e-9)


@pytest.mark.parametrize("key", ["0", "9", "18", "27"])
def test_problem4_jacobians_match_vectors(seed, key):
    case = seed["problem4"][key]
    q = np.array(case["q"])
    np.testing.assert_allclose(ac.jacobian_stylus(q) * MM, np.array(case["jacobian_stylus"]), atol=1e-9)
    if "jacobian_camera" in case:
        np.testing.assert_allclose(ac.jacobian_camera(q) * MM, np.array(case["jacobian_camera"]), atol=1e-9)


def test_camera_transform_matches_vectors(seed):
    t45 = np.array(seed["problem4_camera_from_frame4_mm"])
    t45[:3, 3] /= 1000.0
    np.testing.assert_allclose(ac.ArmModel.dtu().camera, t45, atol=1e-15)
    q = np.array(seed["problem3_configurations"][5])
    np.testing.assert_allclose(ac.camera_pose(q), ac.stylus_pose(q) @ t45, atol=1e-14)


def test_problem5_inverse_velocity(seed):
    q = np.array(seed["problem3_configurations"][9])
    qd = ac.inverse_velocity(q, [0.0, -0.003, 0.0], 0.0)
    np.testing.assert_allclose(qd, np.array(seed["problem5_qdot_rad_s"]), atol=1e-12)


def test_problem9_static_torques(seed):
    q = np.array(seed["problem3_configurations"][0])
    tau = ac.static_torques_tip_force(q, [0.0, 0.0, -1.0])
    np.testing.assert_allclose(tau * 1000, np.array(seed["problem9_tau_Nmm_phi0"]), atol=1e-9)
    j = ac.jacobian_stylus(q)
    np.testing.assert_allclose(ac.static_torques(j, [0, 0, -1.0, 0, 0, 0]), tau, atol=1e-15)


def test_stretched_out_pose_is_the_dh_sum():
    t = ac.stylus_pose([0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(t[:3, 3], [0.093 + 0.093 + 0.050, 0.0, 0.050], atol=1e-15)
    up = ac.tip_position([0.0, math.pi / 2, 0.0, 0.0])
    np.testing.assert_allclose(up, [0.0, 0.0, 0.050 + 0.093 + 0.093 + 0.050], atol=1e-15)
    assert ac.pitch([0.0, 0.3, -0.1, -0.2]) == pytest.approx(0.0, abs=1e-15)


def test_frames_chain_and_tip(rng):
    q = random_q(rng, 5)
    f = ac.frames(q)
    assert f.shape == (5, 5, 4, 4)
    np.testing.assert_allclose(f[:, 0], np.broadcast_to(np.eye(4), (5, 4, 4)), atol=0)
    np.testing.assert_allclose(f[:, 4], ac.stylus_pose(q), atol=1e-15)


def test_ik_roundtrip_every_branch(rng):
    q = random_q(rng, 200)
    p = ac.tip_position(q)
    ph = ac.pitch(q)
    qs, reach, valid = ac.ik_all(p, ph)
    assert qs.shape == (200, 4, 4) and reach.dtype == np.bool_ and valid.shape == (200, 4)
    for b in range(4):
        ok = reach[:, b]
        np.testing.assert_allclose(ac.tip_position(qs[ok, b]), p[ok], atol=1e-12)
    # The original configuration is one of the solutions (up to 2 pi).
    d = np.abs((qs - q[:, None, :] + np.pi) % (2 * np.pi) - np.pi).max(axis=2)
    assert np.all(np.where(reach, d, np.inf).min(axis=1) < 1e-9)


def test_ik_single_and_named_branches():
    sols = ac.ik_all([0.15, 0.0, 0.12], 0.0)
    assert [s.branch for s in sols][0] == "front_up"
    assert all(isinstance(s, ac.IkSolution) for s in sols)
    up = ac.ik_branch([0.15, 0.0, 0.12], 0.0, "front_up")
    np.testing.assert_allclose(up, sols[0].q, atol=0)
    assert up[2] < 0  # elbow up
    closest = ac.ik_closest([0.15, 0.0, 0.12], 0.0, up + 0.01)
    np.testing.assert_allclose(closest, up, atol=1e-15)
    eight = ac.ik_o4_x4z([0.15, 0.0, 0.12], 0.0)
    assert 1 <= len(eight) <= 8
    for s in eight:
        np.testing.assert_allclose(ac.tip_position(s.q), [0.15, 0.0, 0.12], atol=1e-12)


def test_jacobian_is_derivative_of_fk(rng):
    q = random_q(rng, 20)
    j = ac.jacobian_stylus(q)
    h = 1e-6
    for k in range(4):
        dq = np.zeros(4)
        dq[k] = h
        fd = (ac.tip_position(q + dq) - ac.tip_position(q - dq)) / (2 * h)
        np.testing.assert_allclose(j[:, :3, k], fd, atol=1e-8)


def test_task_jacobian_and_inverse_velocity(rng):
    q = random_q(rng, 50)
    t = ac.task_jacobian(q)
    # Drop the samples near a singularity (where inverse_velocity raises SingularError,
    # tested below); the rest must all invert.
    s = np.linalg.svd(t, compute_uv=False)
    keep = s[:, -1] / s[:, 0] > 1e-6
    assert keep.sum() >= 45, keep.sum()
    q, t = q[keep], t[keep]
    v = rng.normal(size=(len(q), 3)) * 0.01
    w = rng.normal(size=len(q)) * 0.1
    qd = ac.inverse_velocity(q, v, w)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", t, qd), np.c_[v, w], atol=1e-9)


def test_singular_values_condition_manipulability(rng):
    q = random_q(rng, 10)
    j = ac.jacobian_stylus(q)
    s = ac.singular_values(j)
    np.testing.assert_allclose(s, np.linalg.svd(j, compute_uv=False), rtol=1e-10)
    np.testing.assert_allclose(ac.condition_number(j), s[:, 0] / s[:, 3], rtol=1e-12)
    np.testing.assert_allclose(ac.manipulability(j), s.prod(axis=1), rtol=1e-12)
    t = ac.task_jacobian(q)
    np.testing.assert_allclose(ac.singular_values(t), np.linalg.svd(t, compute_uv=False), rtol=1e-10)
    assert isinstance(ac.condition_number(j[0]), float)


def test_singularity_raises_singular_error():
    # Stretched straight up along z0: the tip velocity loses a direction.
    with pytest.raises(ac.SingularError) as e:
        ac.inverse_velocity([0.0, math.pi / 2, 0.0, 0.0], [0.001, 0.0, 0.0], 0.0)
    assert isinstance(e.value, ac.ArmError) and e.value.rcond < 1e-9


# ------------------------------------------------------------- batch == single (Hypothesis)

angles = hnp.arrays(np.float64, (4,), elements=st.floats(-3.0, 3.0, allow_nan=False))
batch = hnp.arrays(np.float64, st.tuples(st.integers(1, 12), st.just(4)),
                   elements=st.floats(-3.0, 3.0, allow_nan=False))

PER_Q = [ac.frames, ac.stylus_pose, ac.camera_pose, ac.camera_optical_pose, ac.tip_position,
         ac.pitch, ac.jacobian_stylus, ac.jacobian_camera, ac.task_jacobian,
         ac.static_torques_tip_force]


@pytest.mark.parametrize("f", PER_Q, ids=lambda f: f.__name__)
@settings(max_examples=40, deadline=None)
@given(qs=batch)
def test_batch_equals_single(f, qs):
    out = f(qs)
    assert out.shape[0] == qs.shape[0]
    for i in range(qs.shape[0]):
        np.testing.assert_array_equal(out[i], f(qs[i]))


def test_long_batch_split_over_threads_equals_single(rng):
    q = random_q(rng, 20000)  # long enough to run on several threads
    out = ac.jacobian_stylus(q)
    for i in (0, 9999, 10000, 19999):
        np.testing.assert_array_equal(out[i], ac.jacobian_stylus(q[i]))


@settings(max_examples=30, deadline=None)
@given(q=angles)
def test_inputs_as_list_int_float32_and_views(q):
    ref = ac.stylus_pose(q)
    np.testing.assert_array_equal(ac.stylus_pose(list(q)), ref)
    np.testing.assert_allclose(ac.stylus_pose(q.astype(np.float32)), ac.stylus_pose(q.astype(np.float32).astype(float)))
    strided = np.zeros((4, 2))
    strided[:, 0] = q
    np.testing.assert_array_equal(ac.stylus_pose(strided[:, 0]), ref)
    np.testing.assert_array_equal(ac.stylus_pose(np.asfortranarray(np.tile(q, (3, 1))))[1], ref)


def test_gil_is_released_for_batches(rng):
    q = random_q(rng, 200000)
    results = []
    threads = [threading.Thread(target=lambda: results.append(ac.stylus_pose(q)[-1])) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 2
    np.testing.assert_array_equal(results[0], ac.stylus_pose(q[-1]))


# ------------------------------------------------------------------- errors

BAD = [
    ([1.0, 2.0, 3.0], "shape"),
    (np.zeros((2, 3)), "shape"),
    (np.zeros((2, 2, 4)), "shape"),
    ([0.0, np.nan, 0.0, 0.0], "NaN"),
    ([0.0, np.inf, 0.0, 0.0], "infinity"),
    (["a", "b", "c", "d"], "dtype"),
    ([1j, 0, 0, 0], "dtype"),
    (None, "None"),
]


@pytest.mark.parametrize("f", PER_Q, ids=lambda f: f.__name__)
@pytest.mark.parametrize("bad,what", BAD)
def test_bad_q_raises_value_error_naming_q(f, bad, what):
    with pytest.raises(ValueError, match=r"^q: ") as e:
        f(bad)
    assert what in str(e.value)


def test_nan_in_batch_names_the_row():
    q = np.zeros((5, 4))
    q[3, 2] = np.nan
    with pytest.raises(ValueError, match=r"^q: row 3 "):
        ac.jacobian_stylus(q)


def test_other_arguments_are_named():
    with pytest.raises(ValueError, match=r"^position: "):
        ac.ik_branch([0.1, 0.2], 0.0)
    with pytest.raises(ValueError, match=r"^pitch: "):
        ac.ik_branch([0.15, 0.0, 0.12], float("nan"))
    with pytest.raises(ValueError, match=r"^v: "):
        ac.inverse_velocity(np.zeros(4), [1.0, 2.0])
    with pytest.raises(ValueError, match=r"^j: "):
        ac.condition_number(np.zeros((5, 4)))
    with pytest.raises(ValueError, match=r"^branch: "):
        ac.ik_branch([0.15, 0.0, 0.12], 0.0, "sideways")
    with pytest.raises(ValueError, match=r"^x4z: "):
        ac.ik_o4_x4z([0.15, 0.0, 0.12], 2.0)
    with pytest.raises(ValueError, match=r"^q_ref: "):
        ac.ik_closest([[0.15, 0.0, 0.12]] * 3, 0.0, np.zeros((2, 4)))


def test_domain_errors_have_their_own_classes():
    with pytest.raises(ac.UnreachableError) as e:
        ac.ik_branch([1.0, 0.0, 0.0], 0.0)
    assert isinstance(e.value, ac.ArmError) and e.value.miss > 0.5 and e.value.index is None
    with pytest.raises(ac.UnreachableError) as e:
        ac.ik_branch([[0.15, 0.0, 0.12], [1.0, 0.0, 0.0]], 0.0)
    assert e.value.index == 1 and str(e.value).startswith("row 1: ")


def test_a_target_given_in_millimetres_gets_a_unit_hint():
    # The README's point (150, 0, 120) mm typed as metres: the miss is about 192 m.
    with pytest.raises(ac.UnreachableError, match=r"in metres \(150 mm is 0\.15\)"):
        ac.ik_all([150.0, 0.0, 120.0], 0.0)
    # A target just out of reach is not a unit slip: no hint.
    with pytest.raises(ac.UnreachableError) as e:
        ac.ik_all([0.5, 0.0, 0.1], 0.0)
    assert "metres" not in str(e.value)


def test_joint_limit_errors_carry_the_joint_and_every_class_is_an_arm_error():
    with pytest.raises(ac.JointLimitError) as e:
        ac.ArmModel.dtu().check_limits([0.0, -0.5, 0.0, 0.0])
    assert (e.value.joint, e.value.value, e.value.min) == (2, -0.5, 0.0)
    with pytest.raises(ac.JointLimitError):
        ac.circle_configurations(37, pitch=0.0, branch="front_down")
    for cls in (ac.UnreachableError, ac.JointLimitError, ac.SingularError,
                ac.UnsupportedModelError, ac.NumericalError):
        assert issubclass(cls, ac.ArmError) and not issubclass(cls, ValueError)


def test_unsupported_model_for_closed_form_ik():
    dh = ac.ArmModel.dtu().dh
    dh[1, 0] = 0.01  # d2 != 0: joints 2..4 no longer parallel-planar
    m = ac.ArmModel(dh=dh)
    with pytest.raises(ac.UnsupportedModelError):
        ac.ik_all([0.15, 0.0, 0.12], 0.0, model=m)
    # FK still works, and d2 shows up in the tip position.
    assert ac.tip_position([0.0, 0.0, 0.0, 0.0], model=m)[1] == pytest.approx(-0.01)


def test_model_fields_and_custom_model():
    m = ac.ArmModel.dtu()
    np.testing.assert_allclose(m.dh[:, :2], [[0.05, 0.0], [0.0, 0.093], [0.0, 0.093], [0.0, 0.05]])
    np.testing.assert_allclose(m.masses, [0.06, 0.08, 0.08, 0.04])
    np.testing.assert_allclose(m.gravity, [0.0, 0.0, -9.81])
    assert m == ac.ArmModel.dtu() and m != ac.ArmModel.dtu(1e-4)
    np.testing.assert_allclose(ac.ArmModel.dtu(2e-5).inertias[3], np.eye(3) * 0.5 * 2e-5)
    longer = ac.ArmModel(dh=np.array([[0.05, 0, np.pi / 2, 0], [0, 0.1, 0, 0], [0, 0.1, 0, 0], [0, 0.05, 0, 0]]))
    assert ac.tip_position(np.zeros(4), model=longer)[0] == pytest.approx(0.25)
    with pytest.raises(ValueError, match=r"^limits: "):
        ac.ArmModel(limits=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="min is greater than max"):
        ac.ArmModel(limits=[[1, 0]] * 4)
    with pytest.raises(ValueError, match=r"^tool: "):
        ac.ArmModel(tool=np.ones((4, 4)))


def test_out_argument_is_filled_and_returned(rng):
    q = random_q(rng, 10000)
    out = np.full((10000, 4, 4), np.nan)
    res = ac.stylus_pose(q, out=out)
    assert res is out
    np.testing.assert_array_equal(out, ac.stylus_pose(q))
    one = np.empty((6, 4))
    assert ac.jacobian_stylus(q[3], out=one) is one
    np.testing.assert_array_equal(one, ac.jacobian_stylus(q[3]))
    with pytest.raises(ValueError, match=r"^out: "):
        ac.stylus_pose(q, out=np.empty((10000, 4, 3)))
    with pytest.raises(ValueError, match=r"^out: "):
        ac.stylus_pose(q[:2], out=np.empty((2, 4, 4), dtype=np.float32))
    ro = np.empty((2, 4, 4))
    ro.flags.writeable = False
    with pytest.raises(ValueError, match=r"^out: "):
        ac.stylus_pose(q[:2], out=ro)
    with pytest.raises(ValueError, match=r"^out: "):
        ac.stylus_pose(q[:2], out=np.empty((4, 4, 2)).transpose(2, 0, 1))


def test_long_batch_error_names_the_first_failing_row():
    p = np.tile(ac.circle_points(37)[:1], (20000, 1))
    p[15000] = [1.0, 0.0, 0.0]
    p[12000] = [1.0, 0.0, 0.0]
    with pytest.raises(ac.UnreachableError) as e:
        ac.ik_branch(p, 0.0)
    assert e.value.index == 12000
    big = ac.ik_branch(p[:11000], 0.0)
    np.testing.assert_array_equal(big[10999], ac.ik_branch(p[0], 0.0))
