"""Vision bindings on synthetic scenes with known ground truth."""

import math

import numpy as np
import pytest

import armcore as ac


@pytest.fixture(scope="module")
def view():
    # Stylus straight down over the probe area; the camera sits beside it.
    q = ac.ik_branch([0.12, 0.0, 0.10], -math.pi / 2)
    return ac.camera_optical_pose(q)


def test_detect_and_back_project_find_the_red_candies(view):
    for seed in (1, 2, 3):
        img, candies = ac.render_scene(view, seed=seed)
        assert img.shape == (960, 1280, 3) and img.dtype == np.uint8
        reds = np.array([c for name, c in candies if name == "red"])
        # Only the red candies that are in the image can be found.
        px = ac.project(reds, view)
        visible = reds[(px[:, 0] > 20) & (px[:, 0] < 1260) & (px[:, 1] > 20) & (px[:, 1] < 940)]
        det = ac.detect(img)
        assert det["centroid"].shape[1] == 2 and det["bbox"].dtype == np.int64
        found = ac.back_project(det["centroid"], view, plane_z=float(reds[0, 2]))
        assert len(found) == len(visible), f"seed {seed}"
        for p in visible:
            # Within 2 mm of the ground truth on the table.
            assert np.min(np.linalg.norm(found - p, axis=1)) < 2e-3


def test_project_and_back_project_are_inverse(view):
    pts = np.array([[0.15, 0.01, 0.0], [0.12, -0.02, 0.0]])
    px = ac.project(pts, view)
    np.testing.assert_allclose(ac.back_project(px, view, plane_z=0.0), pts, atol=1e-9)
    one = ac.back_project(px[0], view)
    assert one.shape == (3,)


def test_colour_mask_and_rgb_input(view):
    img, _ = ac.render_scene(view, seed=4)
    mask = ac.colour_mask(img)
    assert mask.shape == img.shape[:2] and mask.dtype == np.uint8 and mask.max() == 255
    rgb = np.ascontiguousarray(img[:, :, ::-1])
    np.testing.assert_array_equal(ac.detect(rgb, format="rgb")["centroid"], ac.detect(img)["centroid"])


def test_calibrate_recovers_the_intrinsics():
    k = ac.c270_intrinsics()
    images = []
    for i, (ax, ay) in enumerate([(0.0, 0.0), (0.3, 0.0), (-0.3, 0.1), (0.0, 0.35), (0.2, -0.3), (-0.2, -0.2)]):
        r = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]]) @ \
            np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
        t = np.eye(4)
        t[:3, :3] = r
        t[:3, 3] = [-0.1, -0.06, 0.45]
        images.append(ac.render_checkerboard(t, seed=i))
    cal = ac.calibrate(images)
    assert len(cal["used"]) >= 4
    assert cal["rms_reprojection_px"] < 1.0
    assert abs(cal["fx"] - k["fx"]) / k["fx"] < 0.02 and abs(cal["fy"] - k["fy"]) / k["fy"] < 0.02


def test_bad_images_and_arguments(view):
    with pytest.raises(ValueError, match="^image: "):
        ac.detect(np.zeros((10, 10), dtype=np.uint8))
    with pytest.raises(ValueError, match="^image: "):
        ac.detect(np.zeros((10, 10, 3), dtype=np.float64))
    with pytest.raises(ValueError, match="^params: "):
        ac.detect(np.zeros((10, 10, 3), dtype=np.uint8), params="blue")
    with pytest.raises(ValueError, match="^camera: "):
        ac.back_project([[1.0, 2.0]], np.ones((4, 4)))
    with pytest.raises(ValueError, match="^intrinsics: "):
        ac.back_project([[1.0, 2.0]], view, intrinsics={"f": 3})
    assert issubclass(ac.VisionError, ac.ArmError)


def test_custom_detector_settings_as_a_dict(view):
    img, candies = ac.render_scene(view, seed=2)
    # The red preset written out as fields gives the preset's result.
    red = {
        "bands": [
            {"lower": [0, 150, 25], "upper": [4, 255, 255]},
            {"lower": [170, 150, 25], "upper": [180, 255, 255]},
        ]
    }
    np.testing.assert_array_equal(ac.detect(img, params=red)["centroid"], ac.detect(img)["centroid"])
    # A green band finds the green candies instead (the other fields keep their defaults).
    green = {"bands": [{"lower": [35, 100, 40], "upper": [85, 255, 255]}]}
    det = ac.detect(img, params=green)
    truth = np.array([c for name, c in candies if name == "green"])
    px = ac.project(truth, view)
    visible = truth[(px[:, 0] > 20) & (px[:, 0] < 1260) & (px[:, 1] > 20) & (px[:, 1] < 940)]
    found = ac.back_project(det["centroid"], view, plane_z=float(truth[0, 2]))
    assert len(found) == len(visible) > 0
    for p in visible:
        assert np.min(np.linalg.norm(found - p, axis=1)) < 2e-3
    assert ac.colour_mask(img, params=green).max() == 255
    # Mistakes name the field.
    for bad, words in [
        ({"band": []}, "unknown field `band`"),
        ({"bands": [{"lower": [10, 0, 0], "upper": [5, 255, 255]}]}, "HSV band"),
        ({"min_area_px": "big"}, "expected f64"),
        ({"bands": [{"lower": [0, 0, 0], "upper": [1, 2, 3], "x": 1}]}, "unknown field `x`"),
        (3, "preset name or a dict"),
    ]:
        with pytest.raises(ValueError, match="^params: ") as e:
            ac.detect(img, params=bad)
        assert words in str(e.value)
    # The hint lists every setting, the peak checks' included.
    with pytest.raises(ValueError, match="^params: ") as e:
        ac.detect(img, params={"spilt_area": 1.5})
    for field in ["split_area", "split_elongation", "min_part_colour", "peak_separation"]:
        assert field in str(e.value), str(e.value)


def test_triangulate_a_candy_from_two_views():
    # Two stylus-down views from different places; the point is seen in both.
    views = [
        ac.camera_optical_pose(ac.ik_branch([0.12, 0.02, 0.10], -math.pi / 2)),
        ac.camera_optical_pose(ac.ik_branch([0.14, -0.03, 0.11], -math.pi / 2)),
        ac.camera_optical_pose(ac.ik_branch([0.10, 0.00, 0.12], -math.pi / 2)),
    ]
    point = np.array([0.13, -0.005, 0.004])
    pixels = np.array([ac.project(point, v) for v in views])
    t = ac.triangulate(pixels, np.array(views))
    np.testing.assert_allclose(t["point"], point, atol=1e-9)
    assert t["max_residual_m"] < 1e-9 and t["rms_residual_m"] <= t["max_residual_m"]
    # Pixels of different objects leave large residuals.
    wrong = pixels.copy()
    wrong[1] += [40.0, 0.0]
    assert ac.triangulate(wrong, views)["max_residual_m"] > 1e-4
    with pytest.raises(ac.VisionError, match="two or more views"):
        ac.triangulate(pixels[:1], views[:1])
    with pytest.raises(ValueError, match="^cameras: "):
        ac.triangulate(pixels, views[:2])
    with pytest.raises(ValueError, match="^cameras: "):
        ac.triangulate(pixels, 3.0)


def test_detect_reports_every_colour_and_group(view):
    img, candies = ac.render_scene(view, seed=4, n_candies=24)
    det = ac.detect(img, params="all")
    k = len(det["centroid"])
    assert len(det["colour"]) == k and det["group"].shape == (k,) and det["split_from"].shape == (k,)
    names = {"red", "orange", "yellow", "green", "blue", "pink", "purple", "brown"}
    assert set(det["colour"]) <= names
    # The red ones are the red detector's.
    red = ac.detect(img)
    assert sum(c == "red" for c in det["colour"]) == len(red["centroid"])
    assert all(c == "red" for c in red["colour"])
    # Every visible red candy is there; every other colour within one of the scene (the
    # issue's "within one" measure: on this scene one isolated brown near the top edge is
    # taken for shadow, a known weakness of the dark Smarties colours).
    px = ac.project(np.array([c for _, c in candies]), view)
    inside = [n for (n, _), p in zip(candies, px) if 20 < p[0] < 1260 and 20 < p[1] < 940]
    assert sum(c == "red" for c in det["colour"]) == inside.count("red")
    # One candy missed at most, summed over the colours: a swap of two colours (two
    # errors) fails, as a miscount would.
    errors = {n: sum(c == n for c in det["colour"]) - inside.count(n) for n in names}
    assert sum(abs(e) for e in errors.values()) <= 1, errors
    assert sum(c in names for c in det["colour"]) >= len(inside) - 1


def test_the_any_surface_detector_and_a_palette_from_python(view):
    img, candies = ac.render_scene(view, seed=3)
    truth = np.array([c for name, c in candies if name == "red"])
    px = ac.project(truth, view)
    visible = truth[(px[:, 0] > 20) & (px[:, 0] < 1260) & (px[:, 1] > 20) & (px[:, 1] < 940)]
    det = ac.detect(img, params={"method": "any-surface"})
    found = ac.back_project(det["centroid"], view, plane_z=float(truth[0, 2]))
    assert len(found) == len(visible) > 0
    for p in visible:
        assert np.min(np.linalg.norm(found - p, axis=1)) < 2e-3
    # With a palette every candy takes one of its colours.
    det = ac.detect(img, params={"method": "any-surface", "colours": [], "palette": ["red", "green"]})
    assert set(det["colour"]) <= {"red", "green"} and len(det["colour"]) > len(found)
    for bad, words in [
        ({"method": "magic"}, "unknown variant `magic`"),
        ({"palette": ["red"], "colours": ["green"]}, "colours"),
    ]:
        with pytest.raises(ValueError, match="^params: ") as e:
            ac.detect(img, params=bad)
        assert words in str(e.value), str(e.value)
