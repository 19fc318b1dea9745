//! Checkerboard calibration of the intrinsics (OpenCV's `findChessboardCorners`,
//! `cornerSubPix`, `calibrateCamera`).

use nalgebra::Point2;
use opencv::core::{self as cvcore, Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;
use opencv::{calib3d, imgproc};

use crate::camera::Intrinsics;
use crate::error::{Error, Result};
use crate::image::ImageView;
use crate::scene::Checkerboard;

/// The outcome of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The fitted intrinsics (distortion `k1, k2, p1, p2, k3`).
    pub intrinsics: Intrinsics,
    /// Root-mean-square reprojection error over all corners, px.
    pub rms_reprojection_px: f64,
    /// Indices of the images in which the board was found and used.
    pub used: Vec<usize>,
}

/// Finds the inner corners of `board` in an image, refined to sub-pixel accuracy; `None`
/// when the board is not (wholly) visible.
///
/// # Errors
/// [`Error::EmptyImage`]-like errors of the image, OpenCV errors.
pub fn find_corners(
    image: &ImageView<'_>,
    board: &Checkerboard,
) -> Result<Option<Vec<Point2<f64>>>> {
    check_board(board)?;
    let gray = image.to_gray_mat()?;
    #[allow(clippy::cast_possible_wrap, reason = "checked small in check_board")]
    let pattern = Size::new(board.cols as i32, board.rows as i32);
    let mut corners = Vector::<Point2f>::new();
    let found = calib3d::find_chessboard_corners(
        &gray,
        pattern,
        &mut corners,
        calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE,
    )?;
    if !found || corners.len() != (board.cols * board.rows) as usize {
        return Ok(None);
    }
    imgproc::corner_sub_pix(
        &gray,
        &mut corners,
        Size::new(5, 5),
        Size::new(-1, -1),
        TermCriteria::new(
            cvcore::TermCriteria_Type::COUNT as i32 | cvcore::TermCriteria_Type::EPS as i32,
            50,
            1e-4,
        )?,
    )?;
    Ok(Some(
        corners
            .iter()
            .map(|p| Point2::new(f64::from(p.x), f64::from(p.y)))
            .collect(),
    ))
}

fn check_board(board: &Checkerboard) -> Result<()> {
    if board.cols < 2
        || board.rows < 2
        || board.cols > 100
        || board.rows > 100
        || !(board.square_m.is_finite() && board.square_m > 0.0)
    {
        return Err(Error::InvalidParameter {
            what: "checkerboard",
            value: format!("{board:?}"),
            hint: "need 2..100 inner corners each way and a square size > 0 m",
        });
    }
    Ok(())
}

/// Calibrates from images of `board` (all of one size): finds the corners in each, then
/// fits fx, fy, cx, cy and distortion (`k1, k2, p1, p2`; k3 held at 0).
///
/// # Errors
/// [`Error::Calibration`] when images differ in size or the board is found in fewer than
/// three of them.
pub fn calibrate(images: &[ImageView<'_>], board: &Checkerboard) -> Result<Calibration> {
    check_board(board)?;
    let Some(first) = images.first() else {
        return Err(Error::Calibration {
            reason: "no images given: take 10-20 photos of the board at different angles".into(),
        });
    };
    let (w, h) = (first.width(), first.height());
    let mut views = Vec::new();
    let mut used = Vec::new();
    for (i, img) in images.iter().enumerate() {
        if img.width() != w || img.height() != h {
            return Err(Error::Calibration {
                reason: format!(
                    "image {i} is {}x{} but image 0 is {w}x{h}: use one resolution",
                    img.width(),
                    img.height()
                ),
            });
        }
        if let Some(c) = find_corners(img, board)? {
            views.push(c);
            used.push(i);
        }
    }
    let mut cal = calibrate_corners(&views, board, w, h)?;
    cal.used = used;
    Ok(cal)
}

/// Calibrates from corners already found (one list per view, OpenCV's order).
///
/// # Errors
/// [`Error::Calibration`] for fewer than three views or lists of the wrong length.
pub fn calibrate_corners(
    views: &[Vec<Point2<f64>>],
    board: &Checkerboard,
    width: usize,
    height: usize,
) -> Result<Calibration> {
    check_board(board)?;
    if views.len() < 3 {
        return Err(Error::Calibration {
            reason: format!(
                "the board was found in {} image(s), need at least 3 (10-20 is better): \
                 show the whole board, tilted in different directions",
                views.len()
            ),
        });
    }
    let (Ok(wi), Ok(hi)) = (i32::try_from(width), i32::try_from(height)) else {
        return Err(Error::Calibration {
            reason: format!("image size {width}x{height} too large"),
        });
    };
    let n = (board.cols * board.rows) as usize;
    #[allow(
        clippy::cast_possible_truncation,
        reason = "board sizes in metres fit f32"
    )]
    let obj_one: Vector<Point3f> = board
        .object_points()
        .iter()
        .map(|p| Point3f::new(p.x as f32, p.y as f32, 0.0))
        .collect();
    let mut obj = Vector::<Vector<Point3f>>::new();
    let mut img = Vector::<Vector<Point2f>>::new();
    for (i, v) in views.iter().enumerate() {
        if v.len() != n || v.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(Error::Calibration {
                reason: format!(
                    "view {i} has {} corners (or non-finite ones), the board has {n}",
                    v.len()
                ),
            });
        }
        obj.push(obj_one.clone());
        #[allow(clippy::cast_possible_truncation, reason = "pixel coordinates fit f32")]
        img.push(
            v.iter()
                .map(|p| Point2f::new(p.x as f32, p.y as f32))
                .collect(),
        );
    }
    let mut k = Mat::default();
    let mut dist = Mat::default();
    let mut rvecs = Vector::<Mat>::new();
    let mut tvecs = Vector::<Mat>::new();
    let rms = calib3d::calibrate_camera(
        &obj,
        &img,
        Size::new(wi, hi),
        &mut k,
        &mut dist,
        &mut rvecs,
        &mut tvecs,
        calib3d::CALIB_FIX_K3,
        TermCriteria::new(
            cvcore::TermCriteria_Type::COUNT as i32 | cvcore::TermCriteria_Type::EPS as i32,
            100,
            f64::EPSILON,
        )?,
    )?;
    let g = |r: i32, c: i32| -> Result<f64> { Ok(*k.at_2d::<f64>(r, c)?) };
    let mut d = [0.0; 5];
    let dflat = dist.reshape(1, 1)?;
    for (i, slot) in d.iter_mut().enumerate() {
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_possible_wrap,
            reason = "i < 5"
        )]
        let ii = i as i32;
        if ii < dflat.cols() {
            *slot = *dflat.at_2d::<f64>(0, ii)?;
        }
    }
    #[allow(clippy::cast_possible_truncation, reason = "checked to fit i32 above")]
    let intrinsics = Intrinsics {
        width: width as u32,
        height: height as u32,
        fx: g(0, 0)?,
        fy: g(1, 1)?,
        cx: g(0, 2)?,
        cy: g(1, 2)?,
        distortion: d,
    };
    intrinsics.validate().map_err(|e| Error::Calibration {
        reason: format!("the fit diverged ({e}): use more and more varied views"),
    })?;
    Ok(Calibration {
        intrinsics,
        rms_reprojection_px: rms,
        used: (0..views.len()).collect(),
    })
}
