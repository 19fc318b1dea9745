//! Checkerboard calibration on synthetic views; intrinsics files; capture.

use arm_vision::Error;
use arm_vision::calib::{calibrate, calibrate_corners, find_corners};
use arm_vision::camera::{Intrinsics, look_at};
use arm_vision::capture::{Capture, Source};
use arm_vision::image::{ImageView, PixelFormat, save_image};
use arm_vision::scene::{Checkerboard, render_checkerboard};
use nalgebra::{Point3, Rotation3, Translation3, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const BOARD: Checkerboard = Checkerboard {
    cols: 9,
    rows: 6,
    square_m: 0.012,
};

/// Board poses in the optical frame: 180..300 mm away, tilted up to 35 deg.
fn board_pose(rng: &mut StdRng) -> arm_core::Pose {
    let w = f64::from(BOARD.cols - 1) * BOARD.square_m;
    let h = f64::from(BOARD.rows - 1) * BOARD.square_m;
    let dist = rng.random_range(0.18..0.30);
    let rot = Rotation3::from_euler_angles(
        rng.random_range(-0.6..0.6),
        rng.random_range(-0.6..0.6),
        rng.random_range(-0.5..0.5),
    );
    let centre = Vector3::new(
        rng.random_range(-0.03..0.03),
        rng.random_range(-0.02..0.02),
        dist,
    );
    // Put the board's centre at `centre`.
    let t = centre - rot * Vector3::new(w / 2.0, h / 2.0, 0.0);
    arm_core::Pose::from_parts(Translation3::from(t), rot)
}

#[test]
fn fifteen_views_recover_the_intrinsics_within_one_percent() {
    let mut truth = Intrinsics::c270();
    truth.distortion = [0.05, -0.1, 0.0, 0.0, 0.0];
    let mut rng = StdRng::seed_from_u64(42);
    let images: Vec<_> = (0..15)
        .map(|k| render_checkerboard(&truth, &BOARD, &board_pose(&mut rng), 2.0, k).unwrap())
        .collect();
    let views: Vec<ImageView<'_>> = images.iter().map(|i| i.view().unwrap()).collect();
    let cal = calibrate(&views, &BOARD).unwrap();
    assert!(
        cal.used.len() >= 13,
        "board found in {} of 15",
        cal.used.len()
    );
    let c = cal.intrinsics;
    eprintln!(
        "calibration from {} views: fx {:.2} fy {:.2} cx {:.2} cy {:.2} k1 {:.4} k2 {:.4}, rms {:.3} px",
        cal.used.len(),
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.distortion[0],
        c.distortion[1],
        cal.rms_reprojection_px
    );
    for (name, got, want) in [
        ("fx", c.fx, truth.fx),
        ("fy", c.fy, truth.fy),
        ("cx", c.cx, truth.cx),
        ("cy", c.cy, truth.cy),
    ] {
        let rel = (got / want - 1.0).abs();
        assert!(rel < 0.01, "{name}: {got} vs {want} ({:.3} %)", rel * 100.0);
    }
    assert!(
        cal.rms_reprojection_px < 0.5,
        "rms {} px",
        cal.rms_reprojection_px
    );
    assert!(
        (c.distortion[0] - 0.05).abs() < 0.03,
        "k1 {}",
        c.distortion[0]
    );
}

#[test]
fn corners_are_found_where_they_project() {
    let intr = Intrinsics::c270();
    let mut rng = StdRng::seed_from_u64(7);
    let pose = board_pose(&mut rng);
    let img = render_checkerboard(&intr, &BOARD, &pose, 1.0, 1).unwrap();
    let corners = find_corners(&img.view().unwrap(), &BOARD)
        .unwrap()
        .expect("board visible");
    let truth: Vec<Point3<f64>> = BOARD.object_points().iter().map(|p| pose * p).collect();
    let px = intr.project(&truth).unwrap();
    // OpenCV may start from either end of the board.
    let fwd: f64 = corners
        .iter()
        .zip(&px)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    let rev: f64 = corners
        .iter()
        .rev()
        .zip(&px)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(fwd.min(rev) < 0.3, "worst corner {} px", fwd.min(rev));
    // A blank image holds no board.
    let blank = vec![255u8; 320 * 240];
    let v = ImageView::new(&blank, 320, 240, 320, PixelFormat::Gray).unwrap();
    assert_eq!(find_corners(&v, &BOARD).unwrap(), None);
}

#[test]
fn calibration_with_too_few_views_says_so() {
    let e = calibrate(&[], &BOARD).unwrap_err();
    assert!(matches!(e, Error::Calibration { .. }));
    let e = calibrate_corners(&[vec![]], &BOARD, 1280, 960).unwrap_err();
    assert!(e.to_string().contains("at least 3"), "{e}");
    let bad = Checkerboard {
        cols: 1,
        rows: 6,
        square_m: 0.01,
    };
    assert!(matches!(
        calibrate(&[], &bad),
        Err(Error::InvalidParameter { .. })
    ));
}

#[test]
fn intrinsics_files_round_trip() {
    let dir = std::env::temp_dir().join(format!("arm-vision-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut i = Intrinsics::c270();
    i.fx = 1400.5;
    i.distortion = [0.1, -0.2, 0.001, 0.002, 0.0];
    for name in ["cam.toml", "cam.json"] {
        let p = dir.join(name);
        i.save(&p).unwrap();
        assert_eq!(Intrinsics::load(&p).unwrap(), i);
    }
    let wrapped = dir.join("wrapped.toml");
    std::fs::write(
        &wrapped,
        "[camera]\nwidth = 640\nheight = 480\nfx = 700.0\nfy = 700.0\ncx = 320.0\ncy = 240.0\n",
    )
    .unwrap();
    let w = Intrinsics::load(&wrapped).unwrap();
    assert_eq!((w.width, w.fx, w.distortion), (640, 700.0, [0.0; 5]));
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "width = 640\nheight = 480\nfx = -1.0\nfy = 700.0\ncx = 320.0\ncy = 240.0\n",
    )
    .unwrap();
    assert!(matches!(Intrinsics::load(&bad), Err(Error::Format { .. })));
    assert!(matches!(
        Intrinsics::load(dir.join("missing.toml")),
        Err(Error::Io { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn capture_without_a_camera_is_a_clear_error() {
    let e = Capture::open(&Source::Device(63), None).unwrap_err();
    assert!(matches!(e, Error::NoCamera { .. }), "{e}");
    assert!(e.to_string().contains("/dev/video63"));
    let e = Capture::open(&Source::Path("/nonexistent/video9".into()), None).unwrap_err();
    assert!(matches!(e, Error::NoCamera { .. }));
    assert!(matches!(
        Capture::open(&Source::Files(vec![]), None),
        Err(Error::NoCamera { .. })
    ));
    assert_eq!(Source::parse("2"), Source::Device(2));
}

#[test]
fn capture_from_files_reads_them_in_order() {
    let dir = std::env::temp_dir().join(format!("arm-vision-cap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (k, v) in [10u8, 200].iter().enumerate() {
        let px = vec![*v; 16 * 8 * 3];
        let img = ImageView::new(&px, 16, 8, 48, PixelFormat::Bgr).unwrap();
        save_image(dir.join(format!("f{k}.png")), &img).unwrap();
    }
    std::fs::write(dir.join("notes.txt"), "not an image").unwrap();
    let src = Source::parse(dir.to_str().unwrap());
    let mut cap = Capture::open(&src, None).unwrap();
    let a = cap.frame().unwrap().unwrap();
    let b = cap.frame().unwrap().unwrap();
    assert_eq!((a.width, a.height, a.data[0], b.data[0]), (16, 8, 10, 200));
    assert!(cap.frame().unwrap().is_none());
    let bogus = dir.join("bogus.png");
    std::fs::write(&bogus, "garbage").unwrap();
    assert!(matches!(
        arm_vision::image::load_image(&bogus),
        Err(Error::ImageRead { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
    // A camera pose from look_at is a proper rotation.
    let p = look_at(Point3::new(0.0, 0.0, 1.0), Point3::origin(), Vector3::x()).unwrap();
    assert!((p.rotation.matrix().determinant() - 1.0).abs() < 1e-12);
}

#[test]
fn intrinsics_with_six_distortion_coefficients_are_refused() {
    let p = std::env::temp_dir().join(format!("arm-vision-intr6-{}.toml", std::process::id()));
    let mut v = toml::Value::try_from(Intrinsics::c270()).unwrap();
    v["distortion"]
        .as_array_mut()
        .unwrap()
        .push(toml::Value::Float(0.1));
    std::fs::write(&p, toml::to_string(&v).unwrap()).unwrap();
    let e = Intrinsics::load(&p).unwrap_err().to_string();
    assert!(e.contains("6 values") && e.contains("exactly 5"), "{e}");
    std::fs::remove_file(&p).ok();
}
