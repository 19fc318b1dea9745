//! Forward kinematics (problem 1): every DH frame, the stylus and the camera.

use crate::math::{sin_cos, sin_cos_exact};
use crate::model::{ArmModel, DhRow, Joints, Pose};
use nalgebra::{Matrix3, Rotation3, Translation3};

/// The transform of one DH row at joint value `q`: `Rz(q + offset) Tz(d) Tx(a) Rx(alpha)`.
#[inline]
#[must_use]
pub fn dh_transform(row: &DhRow, q: f64) -> Pose {
    dh_transform_trig(row, sin_cos(q + row.theta_offset))
}

/// [`dh_transform`] with `(sin, cos)` of the joint angle (offset included) given.
#[inline]
fn dh_transform_trig(row: &DhRow, (st, ct): (f64, f64)) -> Pose {
    let (sa, ca) = sin_cos_exact(row.alpha);
    let r = Matrix3::new(
        ct,
        -st * ca,
        st * sa, //
        st,
        ct * ca,
        -ct * sa, //
        0.0,
        sa,
        ca,
    );
    Pose::from_parts(
        Translation3::new(row.a * ct, row.a * st, row.d),
        Rotation3::from_matrix_unchecked(r),
    )
}

/// Every frame of the arm at one configuration: `frames[i]` is T0i (frame i in the base
/// frame), i = 0..4, with `frames[0]` the identity. Compute once, then pass to the
/// Jacobian and statics functions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// The configuration, rad.
    pub q: Joints,
    /// T00..T04.
    pub frames: [Pose; 5],
}

impl Kinematics {
    /// T04, the pose of DH frame 4 (the stylus tip of the DTU arm).
    #[must_use]
    pub fn tip(&self) -> &Pose {
        &self.frames[4]
    }

    /// The stylus pose T0,tool = T04 * tool.
    #[must_use]
    pub fn stylus(&self, model: &ArmModel) -> Pose {
        self.frames[4] * model.tool
    }

    /// The camera pose T05 = T04 * T45.
    #[must_use]
    pub fn camera(&self, model: &ArmModel) -> Pose {
        self.frames[4] * model.camera
    }

    /// The camera's optical frame in the base frame (OpenCV convention: z along the
    /// optical axis, x right, y down the image).
    #[must_use]
    pub fn camera_optical(&self, model: &ArmModel) -> Pose {
        let mut p = self.camera(model);
        p.rotation *= model.camera_optical;
        p
    }

    /// The stylus pitch in the arm's vertical plane, rad, in (-pi, pi]: the angle of x4
    /// from the plane's horizontal axis x1 towards the vertical z0 (`q2 + q3 + q4` for the
    /// DTU arm). For a base turned half a turn the plane's x1 points away from the target,
    /// so the same pitch then means a stylus pointing back towards the base.
    #[must_use]
    pub fn pitch(&self) -> f64 {
        let x4 = self.frames[4].rotation.matrix().column(0);
        let x1 = self.frames[1].rotation.matrix().column(0);
        crate::math::atan2(x4[2], x4.dot(&x1))
    }
}

/// `(sin, cos)` of each joint angle, offsets included.
pub(crate) type JointTrig = [(f64, f64); 4];

/// The sines and cosines of all four joint angles (offsets included).
#[inline]
pub(crate) fn joint_trig(model: &ArmModel, q: &Joints) -> JointTrig {
    core::array::from_fn(|i| sin_cos(q[i] + model.dh[i].theta_offset))
}

/// Forward kinematics of every frame.
#[must_use]
pub fn forward(model: &ArmModel, q: &Joints) -> Kinematics {
    forward_trig(model, q, &joint_trig(model, q))
}

/// [`forward`] with the joints' sines and cosines given (shared with the dynamics).
#[inline]
pub(crate) fn forward_trig(model: &ArmModel, q: &Joints, trig: &JointTrig) -> Kinematics {
    let mut frames = [Pose::identity(); 5];
    frames[1] = dh_transform_trig(&model.dh[0], trig[0]);
    for i in 1..4 {
        frames[i + 1] = compose_dh(&frames[i], &model.dh[i], trig[i]);
    }
    Kinematics { q: *q, frames }
}

/// `parent * dh_transform(row, q)`, column by column: rotating about the parent's z axis
/// mixes only its first two columns, and the twist only the last two, which is about half
/// the work of a general product (and exact for a zero twist).
#[inline(always)]
fn compose_dh(parent: &Pose, row: &DhRow, (st, ct): (f64, f64)) -> Pose {
    let r = parent.rotation.matrix();
    let x = [r[(0, 0)], r[(1, 0)], r[(2, 0)]];
    let y = [r[(0, 1)], r[(1, 1)], r[(2, 1)]];
    let z = [r[(0, 2)], r[(1, 2)], r[(2, 2)]];
    let xn = [0, 1, 2].map(|k| x[k] * ct + y[k] * st);
    let yr = [0, 1, 2].map(|k| y[k] * ct - x[k] * st);
    let (yn, zn) = if row.alpha == 0.0 {
        (yr, z)
    } else {
        let (sa, ca) = sin_cos_exact(row.alpha);
        (
            [0, 1, 2].map(|k| yr[k] * ca + z[k] * sa),
            [0, 1, 2].map(|k| z[k] * ca - yr[k] * sa),
        )
    };
    let p = parent.translation.vector;
    let t = [0, 1, 2].map(|k| p[k] + xn[k] * row.a + z[k] * row.d);
    Pose::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        Rotation3::from_matrix_unchecked(Matrix3::new(
            xn[0], yn[0], zn[0], //
            xn[1], yn[1], zn[1], //
            xn[2], yn[2], zn[2],
        )),
    )
}

/// T04 alone, composed in place without keeping the intermediate frames.
#[inline]
fn frame4(model: &ArmModel, q: &Joints) -> Pose {
    let mut t = dh_transform(&model.dh[0], q[0]);
    for i in 1..4 {
        t = compose_dh(&t, &model.dh[i], sin_cos(q[i] + model.dh[i].theta_offset));
    }
    t
}

/// The stylus pose T40 of problem 1 (with the model's tool transform applied). The same
/// as `forward(model, q).stylus(model)`, without keeping the other frames.
#[must_use]
pub fn stylus_pose(model: &ArmModel, q: &Joints) -> Pose {
    let t = frame4(model, q);
    if model.tool == Pose::identity() {
        t
    } else {
        t * model.tool
    }
}

/// The camera pose T50 of problem 1.
#[must_use]
pub fn camera_pose(model: &ArmModel, q: &Joints) -> Pose {
    frame4(model, q) * model.camera
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::FRAC_PI_2;

    #[test]
    fn stretched_out_along_x0() {
        let m = ArmModel::dtu();
        let k = forward(&m, &Joints::zeros());
        let t = k.tip().translation.vector;
        assert!((t.x - 0.236).abs() < 1e-15 && t.y.abs() < 1e-15 && (t.z - 0.05).abs() < 1e-15);
        assert_eq!(k.pitch(), 0.0);
    }

    #[test]
    fn single_pose_functions_equal_the_frames() {
        let mut m = ArmModel::dtu();
        m.tool = Pose::from_parts(Translation3::new(0.01, -0.002, 0.0), Rotation3::identity());
        let q = Joints::new(0.3, 1.1, -0.7, 0.4);
        let k = forward(&m, &q);
        assert_eq!(stylus_pose(&m, &q), k.stylus(&m));
        assert_eq!(camera_pose(&m, &q), k.camera(&m));
    }

    #[test]
    fn drawn_pose_points_up_and_camera_sits_beside_stylus() {
        let m = ArmModel::dtu();
        let k = forward(&m, &Joints::new(0.0, FRAC_PI_2, 0.0, 0.0));
        assert!((k.pitch() - FRAC_PI_2).abs() < 1e-12);
        let cam = k.camera(&m).translation.vector;
        // x4 is up, y4 points back along -x0: camera 15 mm lower and 45 mm behind.
        assert!((cam.z - (0.286 - 0.015)).abs() < 1e-12);
        assert!((cam.x + 0.045).abs() < 1e-12);
    }
}
