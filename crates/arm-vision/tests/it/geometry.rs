//! Pinhole model, back-projection, triangulation, arm-core's camera pose convention.

use arm_core::{ArmModel, Joints, forward};
use arm_vision::Error;
use arm_vision::camera::{
    CANDY_CENTRE_HEIGHT_M, Intrinsics, camera_ray, intersect_plane_z, look_at, pixels_to_plane,
    triangulate, world_to_pixels,
};
use arm_vision::detect::{DetectorParams, detect};
use arm_vision::scene::{Candy, CandyColour, SceneConfig, render_scene};
use nalgebra::{Point2, Point3, Vector3};

fn down_at(x: f64, y: f64, h: f64) -> arm_core::Pose {
    look_at(Point3::new(x, y, h), Point3::new(x, y, 0.0), Vector3::x()).unwrap()
}

#[test]
fn defaults_are_the_reports_c270() {
    let i = Intrinsics::default();
    assert_eq!((i.width, i.height), (1280, 960));
    assert_eq!((i.fx, i.fy, i.cx, i.cy), (1415.0, 1429.0, 683.0, 522.0));
}

#[test]
fn hand_computed_back_projection() {
    // 200 mm above (150, 0) looking down, image up = +x0: image right = -y0.
    let intr = Intrinsics::c270();
    let cam = down_at(0.15, 0.0, 0.2);
    // 141.5 px right of the principal point = 0.1 rad = 20 mm at 200 mm.
    let px = Point2::new(683.0 + 141.5, 522.0);
    let p = pixels_to_plane(&intr, &cam, &[px], 0.0).unwrap()[0];
    assert!((p - Point3::new(0.15, -0.02, 0.0)).norm() < 1e-12, "{p}");
    // 142.9 px down = 20 mm towards -x0; a plane 2 mm up is 198 mm away.
    let px = Point2::new(683.0, 522.0 + 142.9);
    let p = pixels_to_plane(&intr, &cam, &[px], 0.002).unwrap()[0];
    assert!(
        (p - Point3::new(0.15 - 0.0198, 0.0, 0.002)).norm() < 1e-12,
        "{p}"
    );
}

#[test]
fn project_and_back_project_round_trip_with_distortion() {
    let mut intr = Intrinsics::c270();
    intr.distortion = [-0.12, 0.08, 0.001, -0.0015, 0.0];
    let cam = look_at(
        Point3::new(0.08, 0.05, 0.25),
        Point3::new(0.16, -0.02, 0.0),
        Vector3::z(),
    )
    .unwrap();
    let pts: Vec<Point3<f64>> = (0..25)
        .map(|k| {
            let (i, j) = (f64::from(k % 5), f64::from(k / 5));
            Point3::new(0.12 + 0.02 * i, -0.06 + 0.02 * j, 0.004)
        })
        .collect();
    let px = world_to_pixels(&intr, &cam, &pts).unwrap();
    let back = pixels_to_plane(&intr, &cam, &px, 0.004).unwrap();
    for (a, b) in pts.iter().zip(&back) {
        assert!((a - b).norm() < 1e-6, "{a} vs {b}");
    }
    // Distortion moves pixels: the ideal model would put them elsewhere.
    let ideal = world_to_pixels(&Intrinsics::c270(), &cam, &pts).unwrap();
    assert!(px.iter().zip(&ideal).any(|(a, b)| (a - b).norm() > 1.0));
}

#[test]
fn parallel_and_away_rays_are_errors() {
    let intr = Intrinsics::c270();
    // Looking at the horizon: the centre ray is horizontal.
    let level = look_at(
        Point3::new(0.0, 0.0, 0.1),
        Point3::new(1.0, 0.0, 0.1),
        Vector3::z(),
    )
    .unwrap();
    let e = pixels_to_plane(&intr, &level, &[Point2::new(683.0, 522.0)], 0.0).unwrap_err();
    assert!(matches!(e, Error::RayParallel { .. }), "{e}");
    // Above the horizon the rays point away from the table.
    let e = pixels_to_plane(&intr, &level, &[Point2::new(683.0, 100.0)], 0.0).unwrap_err();
    assert!(matches!(e, Error::RayAway { .. }), "{e}");
    assert!(e.to_string().contains("away"));
    // Looking up from below the plane.
    let up = look_at(
        Point3::new(0.0, 0.0, 0.1),
        Point3::new(0.0, 0.0, 0.5),
        Vector3::x(),
    )
    .unwrap();
    let r = camera_ray(&intr, &up, Point2::new(683.0, 522.0)).unwrap();
    assert!(matches!(
        intersect_plane_z(&r, 0.0, Point2::new(683.0, 522.0)),
        Err(Error::RayAway { .. })
    ));
}

#[test]
fn non_finite_intrinsics_and_points_are_errors() {
    let cam = down_at(0.15, 0.0, 0.2);
    let px = [Point2::new(600.0, 500.0)];
    for f in [
        |i: &mut Intrinsics| i.fx = f64::NAN,
        |i: &mut Intrinsics| i.fy = -3.0,
        |i: &mut Intrinsics| i.cx = f64::INFINITY,
        |i: &mut Intrinsics| i.distortion[1] = f64::NAN,
        |i: &mut Intrinsics| i.width = 0,
    ] {
        let mut intr = Intrinsics::c270();
        f(&mut intr);
        assert!(matches!(
            pixels_to_plane(&intr, &cam, &px, 0.0),
            Err(Error::InvalidParameter { .. })
        ));
    }
    let intr = Intrinsics::c270();
    let bad = [Point2::new(f64::NAN, 1.0)];
    assert!(matches!(
        pixels_to_plane(&intr, &cam, &bad, 0.0),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        world_to_pixels(&intr, &cam, &[Point3::new(0.15, 0.0, 0.5)]),
        Err(Error::BehindCamera { .. })
    ));
}

#[test]
fn triangulation_needs_no_table_height() {
    let intr = Intrinsics::c270();
    let p = Point3::new(0.14, 0.03, 0.0123);
    let poses = [
        down_at(0.12, 0.0, 0.2),
        look_at(
            Point3::new(0.2, 0.05, 0.18),
            Point3::new(0.15, 0.0, 0.0),
            Vector3::x(),
        )
        .unwrap(),
        look_at(
            Point3::new(0.1, 0.1, 0.25),
            Point3::new(0.15, 0.0, 0.0),
            Vector3::y(),
        )
        .unwrap(),
    ];
    let views: Vec<_> = poses
        .iter()
        .map(|c| (*c, world_to_pixels(&intr, c, &[p]).unwrap()[0]))
        .collect();
    let t = triangulate(&intr, &views).unwrap();
    assert!((t.point - p).norm() < 1e-9, "{}", t.point);
    assert!(t.rms_residual_m < 1e-9);
    // Half a pixel off in one view: a small, honest residual.
    let mut noisy = views.clone();
    noisy[1].1.x += 0.5;
    let t = triangulate(&intr, &noisy).unwrap();
    assert!(t.rms_residual_m > 1e-6 && t.max_residual_m < 1e-4, "{t:?}");
    assert!((t.point - p).norm() < 3e-4);
    assert!(matches!(
        triangulate(&intr, &views[..1]),
        Err(Error::Triangulation { views: 1, .. })
    ));
    // The same view twice: parallel rays.
    let same = vec![views[0], views[0]];
    assert!(matches!(
        triangulate(&intr, &same),
        Err(Error::Triangulation { .. })
    ));
}

#[test]
fn arm_core_camera_pose_looks_along_the_stylus() {
    let model = ArmModel::dtu();
    // Stylus straight down (pitch -90 deg): q2 + q3 + q4 = -pi/2.
    let q = Joints::new(0.2, 1.2, -1.0, -0.5 * std::f64::consts::PI - 0.2);
    let k = forward(&model, &q);
    let cam = k.camera_optical(&model);
    let z = cam.rotation * Vector3::z();
    assert!(
        (z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9,
        "optical axis {z}"
    );
    let c = cam.translation.vector;
    assert!(c.z > 0.05, "camera above the table: {c}");
    // The principal point sees the table straight below the camera.
    let intr = Intrinsics::c270();
    let p = pixels_to_plane(&intr, &cam, &[Point2::new(intr.cx, intr.cy)], 0.0).unwrap()[0];
    assert!((p.xy().coords - c.xy()).norm() < 1e-9);

    // A candy rendered from that pose is found where it lies.
    let candy = Point3::new(c.x + 0.01, c.y - 0.015, CANDY_CENTRE_HEIGHT_M);
    let mut cfg = SceneConfig::new(3, cam);
    cfg.candies = Some(vec![
        Candy {
            colour: CandyColour::Red,
            centre: candy,
        },
        Candy {
            colour: CandyColour::Pink,
            centre: candy + Vector3::new(-0.02, 0.0, 0.0),
        },
    ]);
    let scene = render_scene(&cfg).unwrap();
    let blobs = detect(&scene.image.view().unwrap(), &DetectorParams::default()).unwrap();
    assert_eq!(blobs.len(), 1);
    let found =
        pixels_to_plane(&intr, &cam, &[blobs[0].centroid_px], CANDY_CENTRE_HEIGHT_M).unwrap()[0];
    assert!((found - candy).norm() < 5e-4, "{found} vs {candy}");
}
