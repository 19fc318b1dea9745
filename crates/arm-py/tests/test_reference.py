"""armcore.reference: reference values against the shared vectors, and compare/check as
GRADING.md describes them, exercised through the graders' own packages."""

import importlib.util
import json
import math
import unittest

import numpy as np
import pytest

import armcore as ac
from armcore import reference as R
from conftest import REPO_ROOT


# ----------------------------------------------------------------- reference values


def test_problem3_reference_matches_vectors(seed):
    np.testing.assert_allclose(R.problem3(), np.array(seed["problem3_configurations"]), atol=1e-12)


def test_problem4_reference_matches_vectors(seed):
    j = R.problem4("stylus")
    mm = np.r_[1000.0, 1000.0, 1000.0, 1.0, 1.0, 1.0][:, None]
    for k, key in enumerate(["0", "9", "18", "27"]):
        np.testing.assert_allclose(j[k] * mm, np.array(seed["problem4"][key]["jacobian_stylus"]), atol=1e-9)
    np.testing.assert_allclose(R.problem4("stylus", phi=math.pi / 2), j[1], atol=1e-15)


def test_problem5_and_problem9_references_match_vectors(seed):
    np.testing.assert_allclose(R.problem5(), np.array(seed["problem5_qdot_rad_s"]), atol=1e-12)
    np.testing.assert_allclose(R.problem9()[0] * 1000, np.array(seed["problem9_tau_Nmm_phi0"]), atol=1e-9)


def test_problem8_is_the_mm_condition_number():
    j = ac.jacobian_stylus(R.problem3())
    j[:, :3, :] *= 1000.0
    s = np.linalg.svd(j, compute_uv=False)
    np.testing.assert_allclose(R.problem8(), s[:, 0] / s[:, -1], rtol=1e-10)


def test_problem1_and_problem2_references(seed):
    # Against the seed's own numbers, not against the functions problem1 calls: each of
    # the 37 configurations puts the tip on its circle target with the stylus horizontal,
    # and the camera sits at the seed's T45 from frame 4.
    qs = np.array(seed["problem3_configurations"])
    targets = np.array(seed["problem3_tip_targets_mm"]) / 1000.0
    t45 = np.array(seed["problem4_camera_from_frame4_mm"])
    t45[:3, 3] /= 1000.0
    for q, target in zip(qs, targets):
        t = R.problem1(q)
        np.testing.assert_allclose(t[:3, 3], target, atol=1e-9)
        np.testing.assert_allclose(t[2, 0], 0.0, atol=1e-9)  # x4 horizontal: pitch 0
        np.testing.assert_allclose(R.problem1(q, camera=True), t @ t45, atol=1e-12)
        np.testing.assert_allclose(R.problem2(target, 0.0), q, atol=1e-9)


# ------------------------------------------------------------------ compare()

REF3 = None


def ref3():
    global REF3
    if REF3 is None:
        REF3 = R.problem3()
    return REF3.copy()


def test_exact_answer_passes_with_fixed_repr():
    res = R.compare(ref3(), "problem3")
    assert res and res.passed and res.score == 1.0 and res.mismatches == ()
    assert repr(res) == "ComparisonResult(passed=True)"
    assert repr(R.compare(R.problem5(), "problem5")) == "ComparisonResult(passed=True)"


def test_lists_ints_and_wrapped_angles_are_accepted():
    r = ref3()
    assert R.compare(r.tolist(), "problem3")
    assert R.compare(r + 2 * np.pi, "problem3")
    assert R.compare(r - 4 * np.pi, "problem3")
    assert R.compare([0, 0, 0, 0], "problem1", q=[0, 0, 0, 0]).passed is False


def test_partial_credit_and_message_format():
    s = ref3()
    s[3, 1] += 7e-5
    s[5, 2] -= 1e-3
    res = R.compare(s, "problem3")
    assert not res and res.score == pytest.approx(35 / 37)
    lines = str(res).splitlines()
    assert lines[0] == "problem3: 2 of 148 entries outside tolerance (|err| <= 1e-06 + 1e-06*|expected|)"
    assert lines[1].startswith("  [3,1] (row 3, q2): got ")
    assert "|err| 7.0e-05" in lines[1]
    assert [m.index for m in res.mismatches] == [(3, 1), (5, 2)]
    assert res.max_abs_err == pytest.approx(1e-3, rel=1e-6)
    assert res.mismatches[0].allowed == pytest.approx(1e-6 + 1e-6 * abs(ref3()[3, 1]))
    # Stable: identical on every run, plain ASCII, at most about 10 lines.
    assert str(R.compare(s, "problem3")) == str(res)
    str(res).encode("ascii")
    assert len(lines) <= 10


def test_many_mismatches_are_summarised_in_few_lines():
    res = R.compare(ref3() + 0.1, "problem3")
    assert res.score == 0.0 and len(str(res).splitlines()) <= 10
    assert "... and 143 more" in str(res)


def test_degrees_fail_with_a_hint():
    res = R.compare(np.degrees(ref3()), "problem3")
    assert not res.passed
    assert any("degrees" in h for h in res.hints)
    assert str(res).splitlines()[-1] == res.hints[-1]


def test_velocities_are_not_wrapped():
    qd = R.problem5()
    assert not R.compare(qd + 2 * np.pi, "problem5")


def test_wrong_shape_nan_and_garbage_fail_without_raising(capsys):
    r = ref3()
    t = R.compare(r.T, "problem3")
    assert not t and t.score == 0.0 and "expected shape (37, 4), got (4, 37)" in str(t)
    assert any("transposed" in h for h in t.hints)
    s = r.copy()
    s[4, 0] = np.nan
    n = R.compare(s, "problem3")
    assert not n and n.mismatches[0].index == (4, 0) and "got nan" in str(n)
    for junk in ("abc", [[1, 2], [3]], None, {"a": 1}, [1j] * 4, object()):
        res = R.compare(junk, "problem5")
        assert not res and res.score == 0.0
    out = capsys.readouterr()
    assert out.err == "" and out.out == ""


def test_hidden_tests_do_not_leak_the_reference():
    s = ref3()
    s[3, 1] += 7e-5
    res = R.compare(s, "problem3", show_expected=False)
    assert f"{ref3()[3, 1]:.5f}" not in str(res)
    assert all(m.expected is None for m in res.mismatches)


def test_instructor_misuse_raises():
    with pytest.raises(ValueError, match="unknown problem"):
        R.compare(ref3(), "problem99")
    with pytest.raises(ValueError, match="^ik: "):
        R.compare(ref3(), "problem3", ik="sideways")
    with pytest.raises(ValueError, match="^ik: "):
        R.compare(R.problem5(), "problem5", ik="any_branch")
    with pytest.raises(TypeError, match="needs the keyword"):
        R.compare(np.eye(4), "problem1")


def test_zero_entries_pass_with_default_atol():
    j = R.problem4("stylus")
    exact_zero = j == 0.0
    assert exact_zero.any()
    s = j.copy()
    s[exact_zero] = 1e-12
    assert R.compare(s, "problem4_stylus")


def test_tolerance_is_scaled_by_the_reference_not_the_student():
    # PrairieLearn-style |s-r| <= rtol*|s| would let a huge answer pass; ours must not.
    r = R.problem8()
    assert not R.compare(r * 100, "problem8", rtol=0.5)
    assert R.compare(r * 1.4, "problem8", rtol=0.5)


def test_ik_any_branch_reports_the_branch():
    qs, reach, _ = ac.ik_all(ac.circle_points(37), np.zeros(37))
    assert reach[:, 1].all()
    down = qs[:, 1]
    assert not R.compare(down, "problem3")
    res = R.compare(down, "problem3", ik="any_branch")
    assert res and res.branch == "front_down"
    mixed = ref3()
    mixed[::2] = down[::2]
    res = R.compare(mixed, "problem3", ik="any_branch")
    assert res and isinstance(res.branch, tuple) and res.branch[0] == "front_down" and res.branch[1] == "front_up"
    bad = ref3()
    bad[2] += 0.1
    res = R.compare(bad, "problem3", ik="any_branch")
    assert res.score == pytest.approx(36 / 37) and res.branch[2] is None


def test_ik_task_space_checks_position_and_pitch():
    r = ref3()
    assert R.compare(r, "problem3", ik="task_space")
    s = r.copy()
    s[0, 3] += 0.01  # moves the tip by 0.5 mm and the pitch by 0.01 rad
    res = R.compare(s, "problem3", ik="task_space")
    assert not res and res.score == pytest.approx(36 / 37)
    assert "[0] (row 0): position error" in str(res) and "pitch error 1.0e-02" in str(res)
    p = ac.tip_position(r[5])
    assert R.compare(R.problem2(p, 0.0), "problem2", position=p, pitch=0.0, ik="task_space")


def test_jacobian_hints():
    j = R.problem4("stylus")
    mm = j.copy()
    mm[:, :3, :] *= 1000
    res = R.compare(mm, "problem4_stylus")
    assert not res and any("millimetres" in h for h in res.hints)
    res = R.compare(j[:, [3, 4, 5, 0, 1, 2], :], "problem4_stylus")
    assert not res and any("[w; v]" in h for h in res.hints)


def test_transform_and_sign_hints():
    q = R.problem3()[4]
    res = R.compare(np.linalg.inv(R.problem1(q)), "problem1", q=q)
    assert not res and any("inverse" in h for h in res.hints)
    res = R.compare(-R.problem9(), "problem9")
    assert not res and any("opposite sign" in h for h in res.hints)
    res = R.compare(R.problem9() * 1000, "problem9")
    assert not res and any("N mm" in h for h in res.hints)


def test_hints_do_not_change_the_score():
    s = np.degrees(ref3())
    s[0] = ref3()[0]
    res = R.compare(s, "problem3")
    assert res.score == pytest.approx(1 / 37)


def test_check_raises_an_assertion_error_with_the_result():
    assert R.check(ref3(), "problem3").passed
    s = ref3()
    s[0, 0] += 1
    with pytest.raises(AssertionError) as e:
        R.check(s, "problem3")
    assert isinstance(e.value, R.CheckFailed)
    assert e.value.result.score == pytest.approx(36 / 37)
    assert str(e.value) == e.value.result.message


def test_to_gradescope_entry():
    s = ref3()
    s[0, 0] += 1
    entry = R.compare(s, "problem3").to_gradescope("Problem 3", 37.0, visibility="after_due_date")
    assert entry["score"] == pytest.approx(36.0) and entry["max_score"] == 37.0
    assert entry["status"] == "failed" and entry["name"] == "Problem 3"
    assert entry["visibility"] == "after_due_date"
    json.dumps(entry)


# ------------------------------------------------------- through the graders' packages


def test_gradescope_utils_json_runner(tmp_path):
    from gradescope_utils.autograder_utils.decorators import weight
    from gradescope_utils.autograder_utils.json_test_runner import JSONTestRunner

    student = {"right": ref3(), "wrong": np.degrees(ref3())}

    class Problem3(unittest.TestCase):
        @weight(2)
        def test_right(self):
            R.check(student["right"], "problem3")

        @weight(3)
        def test_wrong(self):
            R.check(student["wrong"], "problem3")

    out = tmp_path / "results.json"
    with open(out, "w") as f:
        JSONTestRunner(stream=f, visibility="visible").run(unittest.defaultTestLoader.loadTestsFromTestCase(Problem3))
    results = json.loads(out.read_text())
    scores = {t["name"].split()[0]: t["score"] for t in results["tests"]}
    assert scores == {"test_right": 2.0, "test_wrong": 0.0}
    wrong = next(t for t in results["tests"] if t["name"].startswith("test_wrong"))
    assert "degrees" in wrong["output"]


def test_otter_exception_test_file():
    # The Otter test file of the wheel's grading example (tests/wheel/grade_otter.py, which
    # runs alone in a clean venv), graded here as well.
    spec = importlib.util.spec_from_file_location("grade_otter", REPO_ROOT / "tests/wheel/grade_otter.py")
    grade_otter = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(grade_otter)
    tf = grade_otter.grade(ref3())
    assert tf.passed_all and tf.grade == 1.0
    s = ref3()
    s[:10] += 0.5
    tf = grade_otter.grade(s)
    assert not tf.passed_all and tf.score == 0
    assert "problem3:" in tf.summary()


def test_nbgrader_scores_check_failures_zero_and_compare_score_as_partial():
    import nbformat
    from nbgrader.utils import determine_grade

    def cell(outputs):
        c = nbformat.v4.new_code_cell(source="...")
        c.metadata["nbgrader"] = {"grade": True, "solution": False, "points": 10, "grade_id": "p3"}
        c.outputs = outputs
        return c

    s = ref3()
    s[0, 0] += 1
    try:
        R.check(s, "problem3")
        outputs = []
    except AssertionError as e:
        outputs = [nbformat.v4.new_output("error", ename=type(e).__name__, evalue=str(e), traceback=[])]
    assert determine_grade(cell(outputs))[0] == 0
    # nbgrader reads a number as the cell's value as points: score * points is partial credit.
    score = R.compare(s, "problem3").score
    res = nbformat.v4.new_output("execute_result", data={"text/plain": repr(score * 10)}, execution_count=1)
    assert determine_grade(cell([res]))[0] == pytest.approx(10 * 36 / 37)
    # Passing: no error, full marks.
    R.check(ref3(), "problem3")
    assert determine_grade(cell([]))[0] == 10
