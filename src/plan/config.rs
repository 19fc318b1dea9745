//! The settings of a circle plan.

use arm_core::circle::Circle;
use arm_core::dynamics::AX12A_STALL_TORQUE;
use arm_core::error::{Error, check_finite};
use arm_core::ik::Branch;

use super::MAX_KNOTS;

/// How the joint trajectory passes between the knots.
///
/// Every interpolant but [`Interpolant::Quintic`] separates the path's shape from its
/// timing: the shape is a function of the circle angle phi, the timing a time law phi(t)
/// of quintic segments through the knot angles with the knot speeds (at rest at both ends,
/// zero angular accelerations at the knots). The arm then starts and stops at rest without
/// distorting the shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Interpolant {
    /// Quintic joint segments with the knot velocities from inverse velocity and zero joint
    /// accelerations at every knot (problem 6 as the assignment poses it).
    Quintic,
    /// A C2 cubic spline of the joint angles over phi through the knot configurations,
    /// clamped with the exact `dq/dphi` at both ends; its accelerations come out of the fit.
    JointSpline,
    /// A C2 cubic spline of the tip position over phi through the knot points (task
    /// space), clamped with the circle's tangent at both ends, and IK at every sample.
    TaskSpline,
    /// The exact circle at phi(t) with IK at every sample (the ideal the others approach).
    ExactCircle,
}

/// The inputs of a circle plan. [`PlanConfig::default`] is the assignment's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanConfig {
    /// The circle (problem 3).
    pub circle: Circle,
    /// Stylus pitch along the circle, rad (0 = horizontal).
    pub pitch: f64,
    /// IK branch of the first configuration (later ones follow the closest solution).
    pub branch: Branch,
    /// Number of configurations of problem 3 (37: phi_j = 2 pi j / 36).
    pub configurations: usize,
    /// Number of knots, evenly spaced on the circle from phi = 0 to 2 pi (5 for problem 6:
    /// j = 0, 9, 18, 27, 36), at most [`MAX_KNOTS`].
    pub knots: usize,
    /// Time between knots, s (2 s for problem 6).
    pub segment_time: f64,
    /// Tip speed at the inner knots, m/s, along the circle's tangent (27 mm/s for problem
    /// 6; the arm rests at the first and last knot).
    pub knot_speed: f64,
    /// Number of samples over the whole trajectory, both ends included (problem 7: 100).
    pub samples: usize,
    /// The interpolant.
    pub interpolant: Interpolant,
    /// Weight of a payload at the stylus tip, N, acting along gravity (problem 9: 1 N).
    pub payload: f64,
    /// A sample counts as near-singular when the condition number (mm units, see
    /// [`super::condition_mm`]) exceeds this.
    pub singular_threshold: f64,
    /// Stall torque of the servos, N m.
    pub stall_torque: f64,
}

impl Default for PlanConfig {
    fn default() -> Self {
        PlanConfig {
            circle: Circle::dtu(),
            pitch: 0.0,
            branch: Branch::FRONT_UP,
            configurations: 37,
            knots: 5,
            segment_time: 2.0,
            knot_speed: 0.027,
            samples: 100,
            interpolant: Interpolant::Quintic,
            payload: 1.0,
            singular_threshold: 1.0e3,
            stall_torque: AX12A_STALL_TORQUE,
        }
    }
}

impl PlanConfig {
    /// Check every field; the error says which and what is accepted.
    pub fn validate(&self) -> Result<(), Error> {
        self.circle.validate()?;
        check_finite(
            &[
                self.pitch,
                self.segment_time,
                self.knot_speed,
                self.payload,
                self.singular_threshold,
                self.stall_torque,
            ],
            "plan settings",
        )?;
        if self.knots > MAX_KNOTS {
            return Err(Error::Capacity {
                needed: self.knots,
                capacity: MAX_KNOTS,
            });
        }
        // (holds, what, why not)
        let rules = [
            (
                self.configurations >= 2,
                "number of configurations",
                "at least 2 are needed",
            ),
            (
                self.knots >= 2,
                "number of knots",
                "at least 2 are needed (first and last point)",
            ),
            (
                self.samples >= 2,
                "number of samples",
                "at least 2 are needed (both ends)",
            ),
            (
                self.segment_time > 0.0,
                "segment time",
                "it must be positive (seconds)",
            ),
            (
                self.knot_speed >= 0.0,
                "knot speed",
                "it must not be negative (m/s)",
            ),
            (
                self.payload >= 0.0,
                "payload",
                "it is a weight in newtons and must not be negative",
            ),
            (
                self.singular_threshold > 1.0,
                "singularity threshold",
                "a condition number is >= 1: give a larger one",
            ),
            (
                self.stall_torque > 0.0,
                "stall torque",
                "it must be positive (N m)",
            ),
        ];
        if let Some(&(_, what, reason)) = rules.iter().find(|r| !r.0) {
            return Err(Error::InvalidInput { what, reason });
        }
        Ok(())
    }
}
