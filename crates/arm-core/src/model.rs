//! The arm as data: Denavit-Hartenberg rows, stylus and camera, limits, inertias.

use core::f64::consts::{FRAC_PI_2, PI};
use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, SVector, Translation3, Vector3};

use crate::error::{Error, check_finite};

/// Joint angles `(q1, q2, q3, q4)` in rad (or their rates, rad/s and rad/s^2).
pub type Joints = SVector<f64, 4>;

/// A rigid transform stored as rotation matrix + translation (metres).
pub type Pose = IsometryMatrix3<f64>;

/// One row of the standard Denavit-Hartenberg table:
/// `T = Rz(q + theta_offset) Tz(d) Tx(a) Rx(alpha)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    /// Offset along the previous z axis, m.
    pub d: f64,
    /// Length along the new x axis, m.
    pub a: f64,
    /// Twist about the new x axis, rad.
    pub alpha: f64,
    /// Constant added to the joint variable, rad.
    pub theta_offset: f64,
}

/// Joint position limits, rad, `min <= q <= max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimit {
    /// Lower limit, rad.
    pub min: f64,
    /// Upper limit, rad.
    pub max: f64,
}

impl JointLimit {
    /// `true` when `q` lies within the limits (inclusive).
    #[must_use]
    pub fn contains(&self, q: f64) -> bool {
        q >= self.min && q <= self.max
    }
}

/// Mass properties of one link, expressed in the link's own DH frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkInertia {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the link's DH frame i, m.
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass, axes of frame i, kg m^2.
    pub inertia: Matrix3<f64>,
}

/// The arm: kinematic, geometric and inertial data. Plain `Copy` data with public fields;
/// [`ArmModel::dtu`] is the course's arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmModel {
    /// DH rows of joints 1..4 (base to wrist).
    pub dh: [DhRow; 4],
    /// The stylus tip in frame 4 (identity for the DTU arm: frame 4 is the tip).
    pub tool: Pose,
    /// Camera frame 5 in frame 4.
    pub camera: Pose,
    /// Orientation of the camera's optical frame (OpenCV convention: z along the optical
    /// axis, x to the image's right, y down the image) in frame 5.
    pub camera_optical: Rotation3<f64>,
    /// Joint limits, rad.
    pub limits: [JointLimit; 4],
    /// Mass properties of links 1..4.
    pub links: [LinkInertia; 4],
    /// Gravity acceleration in the base frame, m/s^2.
    pub gravity: Vector3<f64>,
}

/// The report's estimate of the free inertia parameter I0, kg m^2.
pub const DTU_I0: f64 = 6.515e-5;

impl ArmModel {
    /// The DTU 34753 arm of `spec/ARM.md`, with I0 = [`DTU_I0`].
    #[must_use]
    pub fn dtu() -> Self {
        Self::dtu_with_i0(DTU_I0)
    }

    /// The DTU arm with a chosen inertia scale I0 (kg m^2).
    #[must_use]
    pub fn dtu_with_i0(i0: f64) -> Self {
        let dh = [
            DhRow {
                d: 0.050,
                a: 0.0,
                alpha: FRAC_PI_2,
                theta_offset: 0.0,
            },
            DhRow {
                d: 0.0,
                a: 0.093,
                alpha: 0.0,
                theta_offset: 0.0,
            },
            DhRow {
                d: 0.0,
                a: 0.093,
                alpha: 0.0,
                theta_offset: 0.0,
            },
            DhRow {
                d: 0.0,
                a: 0.050,
                alpha: 0.0,
                theta_offset: 0.0,
            },
        ];
        let diag = |x: f64, y: f64, z: f64| Matrix3::from_diagonal(&(Vector3::new(x, y, z) * i0));
        let links = [
            LinkInertia {
                mass: 0.060,
                com: Vector3::new(0.0, -0.020, 0.0),
                inertia: diag(1.0, 0.4, 0.9),
            },
            LinkInertia {
                mass: 0.080,
                com: Vector3::new(-0.030, 0.0, 0.0),
                inertia: diag(0.45, 1.4, 1.2),
            },
            LinkInertia {
                mass: 0.080,
                com: Vector3::new(-0.030, 0.0, 0.0),
                inertia: diag(0.45, 1.4, 1.2),
            },
            LinkInertia {
                mass: 0.040,
                com: Vector3::new(-0.025, 0.015, 0.0),
                inertia: diag(0.5, 0.5, 0.5),
            },
        ];
        // Optical axis along x5, image "down" along -y5, image "right" along z5.
        let camera_optical = Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 0.0, 1.0, //
            0.0, -1.0, 0.0, //
            1.0, 0.0, 0.0,
        ));
        ArmModel {
            dh,
            tool: Pose::identity(),
            camera: Pose::from_parts(Translation3::new(-0.015, 0.045, 0.0), Rotation3::identity()),
            camera_optical,
            limits: [
                JointLimit {
                    min: -2.6,
                    max: 2.6,
                },
                JointLimit { min: 0.0, max: PI },
                JointLimit {
                    min: -2.2,
                    max: 2.2,
                },
                JointLimit {
                    min: -2.2,
                    max: 2.2,
                },
            ],
            links,
            gravity: Vector3::new(0.0, 0.0, -9.81),
        }
    }

    /// Check a configuration against the joint limits; the first violation is the error.
    pub fn check_limits(&self, q: &Joints) -> Result<(), Error> {
        check_finite(q.as_slice(), "joint angles")?;
        for (i, lim) in self.limits.iter().enumerate() {
            if !lim.contains(q[i]) {
                return Err(Error::JointLimit {
                    joint: i + 1,
                    value: q[i],
                    min: lim.min,
                    max: lim.max,
                });
            }
        }
        Ok(())
    }

    /// Check that every number in the model is finite and the limits are ordered.
    pub fn validate(&self) -> Result<(), Error> {
        for row in &self.dh {
            check_finite(&[row.a, row.d, row.alpha, row.theta_offset], "DH row")?;
        }
        check_finite(self.tool.translation.vector.as_slice(), "tool translation")?;
        check_finite(self.tool.rotation.matrix().as_slice(), "tool rotation")?;
        check_finite(
            self.camera.translation.vector.as_slice(),
            "camera translation",
        )?;
        check_finite(self.camera.rotation.matrix().as_slice(), "camera rotation")?;
        check_finite(
            self.camera_optical.matrix().as_slice(),
            "camera optical rotation",
        )?;
        for lim in &self.limits {
            check_finite(&[lim.min, lim.max], "joint limit")?;
            if lim.min > lim.max {
                return Err(Error::InvalidInput {
                    what: "joint limit",
                    reason: "min is greater than max; swap them",
                });
            }
        }
        for link in &self.links {
            check_finite(&[link.mass], "link mass")?;
            check_finite(link.com.as_slice(), "link centre of mass")?;
            check_finite(link.inertia.as_slice(), "link inertia")?;
            if link.mass < 0.0 {
                return Err(Error::InvalidInput {
                    what: "link mass",
                    reason: "a mass must not be negative",
                });
            }
        }
        check_finite(self.gravity.as_slice(), "gravity")?;
        Ok(())
    }
}

impl Default for ArmModel {
    fn default() -> Self {
        Self::dtu()
    }
}
