"""Notebook views: the HTML of the model, the plan and a grading result, the plan's figure."""

import io

import numpy as np

import armcore
from armcore import reference as R


def test_the_model_shows_its_dh_rows_in_mm_and_changes_with_the_model():
    m = armcore.ArmModel.dtu()
    page = m._repr_html_()
    assert page.count("<table") == 2
    for a in m.dh[:, 1]:
        assert f"<td>{a * 1e3:.4g}</td>" in page
    dh = m.dh.copy()
    dh[1, 1] += 0.0123
    other = armcore.ArmModel(base=m, dh=dh)._repr_html_()
    assert other != page
    assert f"<td>{dh[1, 1] * 1e3:.4g}</td>" in other


def test_the_plan_shows_its_figures_and_a_figure():
    p = armcore.plan()
    page = p._repr_html_()
    assert f"{p.deviation_max * 1e3:.4g}" in page
    assert f"{p.condition.max():.4g}" in page
    png = p._repr_png_()
    # matplotlib is in requirements-dev.txt: this path always runs in `make test`.
    assert png is not None, "no PNG: is matplotlib installed?"
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    from matplotlib.image import imread

    img = imread(io.BytesIO(png))
    assert img.shape[0] > 100 and img.shape[1] > 300
    # The three panels are not blank: some pixels differ from the background.
    assert np.ptp(img[..., :3]) > 0.5


def test_a_grading_result_shows_the_verdict_and_hides_hidden_references():
    right = R.problem3()
    assert "passed" in R.compare(right, "problem3")._repr_html_()
    wrong = right.copy()
    wrong[3, 2] += 0.4
    shown = R.compare(wrong, "problem3")
    page = shown._repr_html_()
    assert "failed" in page and shown.mismatches[0].label in page
    assert f"{right[3, 2]:.4g}" in page
    hidden = R.compare(wrong, "problem3", show_expected=False)._repr_html_()
    assert "hidden" in hidden and f"{right[3, 2]:.4g}" not in hidden
    # Text is escaped, never markup.
    assert "<script" not in page


def test_the_vision_functions_are_there_in_a_source_build():
    # The source build (this test suite) has the vision part; the wheel's stand-ins are
    # exercised by tests/wheel/run.sh.
    assert armcore.HAS_VISION
    assert armcore.detect.__module__ != "armcore._no_vision"
