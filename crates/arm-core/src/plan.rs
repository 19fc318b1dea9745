//! The whole circle plan of problems 3 and 6-10 in one allocation-free call: the circle's
//! configurations, knots, the interpolated joint trajectory, its samples with the tip's
//! deviation from the exact circle, condition numbers, and static and dynamic torques.
//!
//! ```
//! use arm_core::{ArmModel, plan::{DefaultPlan, PlanConfig, plan}};
//! let p: DefaultPlan = plan(&ArmModel::dtu(), &PlanConfig::default()).unwrap();
//! // Problem 6 as given (5 knots, zero knot accelerations) misses the circle by mm.
//! assert!(p.deviation.max > 1e-3 && p.deviation.max < 5e-3);
//! ```

use nalgebra::{Matrix3, Vector3};

use crate::circle::{Circle, circle_configurations_trig};
use crate::dynamics::{AX12A_STALL_TORQUE, gravity};
use crate::error::{Error, check_finite};
use crate::fk::{JointTrig, forward, forward_trig, joint_trig};
use crate::ik::{Branch, TipTarget, ik_branch, ik_closest};
use crate::jacobian::{Jacobian, jacobian_stylus};
use crate::math::{Lanes, sqrt};
use crate::model::{ArmModel, Joints};
use crate::planar::{self, Family, Motion, PlaneAngles, StylusLevers};
use crate::rnea::rnea_trig;
use crate::trajectory::{
    CubicSpline, JointState, QuinticTrajectory, SplineEnds, State, TaskSolver, TipKnot, joint_knots,
};
use wide::f64x4;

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
    /// j = 0, 9, 18, 27, 36).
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
    /// [`condition_mm`]) exceeds this.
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
        let bad = |what, reason| Err(Error::InvalidInput { what, reason });
        if self.configurations < 2 {
            return bad("number of configurations", "at least 2 are needed");
        }
        if self.knots < 2 {
            return bad(
                "number of knots",
                "at least 2 are needed (first and last point)",
            );
        }
        if self.samples < 2 {
            return bad("number of samples", "at least 2 are needed (both ends)");
        }
        if self.segment_time <= 0.0 {
            return bad("segment time", "it must be positive (seconds)");
        }
        if self.knot_speed < 0.0 {
            return bad("knot speed", "it must not be negative (m/s)");
        }
        if self.payload < 0.0 {
            return bad(
                "payload",
                "it is a weight in newtons and must not be negative",
            );
        }
        if self.singular_threshold <= 1.0 {
            return bad(
                "singularity threshold",
                "a condition number is >= 1: give a larger one",
            );
        }
        if self.stall_torque <= 0.0 {
            return bad("stall torque", "it must be positive (N m)");
        }
        Ok(())
    }
}

/// Condition number and smallest singular value of the stylus Jacobian with its linear
/// rows in millimetres (the report's units), so that the linear and angular rows weigh
/// alike for this arm. The singular values are the square roots of the extreme eigenvalues
/// of the 4x4 Gram matrix `J^T J`. When the base joint is decoupled from the others (the
/// off-diagonal entries of its row of `J^T J` vanish, as for every arm with a vertical base
/// and parallel joints 2..4), the 3x3 block's extreme eigenvalues come from its
/// characteristic polynomial (Newton's method, see below); otherwise from nalgebra's
/// symmetric eigensolver. Either way the relative error is about `1e-16 * condition^2` (1e-11 for
/// this arm's condition numbers of about 350).
pub fn condition_mm(j: &Jacobian) -> Result<(f64, f64), Error> {
    check_finite(j.as_slice(), "Jacobian")?;
    Ok(Gram::of_jacobian(j).condition())
}

/// The Gram matrix `J^T J` of a stylus Jacobian with its linear rows in mm:
/// `1e6 Jv_a . Jv_b + Jw_a . Jw_b`, kept as the base joint's diagonal entry, the rest of
/// its row, and the upper triangle of the block of joints 2..4.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Gram<T = f64> {
    pub(crate) g00: T,
    pub(crate) off: [T; 3],
    /// `(1,1) (1,2) (1,3) (2,2) (2,3) (3,3)`.
    pub(crate) block: [T; 6],
}

/// Points computed before their condition numbers (see [`plan_into`]).
const CHUNK: usize = 8;

impl Gram {
    const ZERO: Gram = Gram {
        g00: 0.0,
        off: [0.0; 3],
        block: [0.0; 6],
    };

    pub(crate) fn of_jacobian(j: &Jacobian) -> Gram {
        let gram = |a: usize, b: usize| {
            let lin = j[(0, a)] * j[(0, b)] + j[(1, a)] * j[(1, b)] + j[(2, a)] * j[(2, b)];
            let ang = j[(3, a)] * j[(3, b)] + j[(4, a)] * j[(4, b)] + j[(5, a)] * j[(5, b)];
            1.0e6 * lin + ang
        };
        Gram {
            g00: gram(0, 0),
            off: [gram(0, 1), gram(0, 2), gram(0, 3)],
            block: [
                gram(1, 1),
                gram(1, 2),
                gram(1, 3),
                gram(2, 2),
                gram(2, 3),
                gram(3, 3),
            ],
        }
    }

    /// `Err(NonFinite)` when an entry is NaN or infinite.
    fn checked(self) -> Result<Gram, Error> {
        let sum = self.g00 + self.off.iter().sum::<f64>() + self.block.iter().sum::<f64>();
        if !sum.is_finite() {
            let mut all = [0.0; 10];
            all[0] = self.g00;
            all[1..4].copy_from_slice(&self.off);
            all[4..].copy_from_slice(&self.block);
            check_finite(&all, "Jacobian")?;
        }
        Ok(self)
    }

    /// Condition number and smallest singular value (see [`condition_mm`]).
    fn condition(&self) -> (f64, f64) {
        let b = &self.block;
        let g00 = self.g00;
        let (lo, hi) = if self.decoupled() {
            let (l, h) = sym3_extreme_eigenvalues(b);
            (if g00 < l { g00 } else { l }, if g00 > h { g00 } else { h })
        } else {
            self.coupled_extreme_eigenvalues()
        };
        condition_of_extremes(lo, hi)
    }

    /// `true` when the base joint's row of `J^T J` vanishes beside the diagonal (to
    /// rounding): its column is an eigenvector.
    #[inline(always)]
    fn decoupled(&self) -> bool {
        let b = &self.block;
        let lim = 1e-13 * self.g00.max(b[0]).max(b[3]).max(b[5]);
        (self.off[0].abs() <= lim) & (self.off[1].abs() <= lim) & (self.off[2].abs() <= lim)
    }

    /// [`Gram::condition`] of four matrices side by side: the usual case (a decoupled
    /// base joint, a well separated smallest root) in SIMD lanes; a lane off that path
    /// takes [`Gram::condition`]. The operations are the same, so are the results, bit
    /// for bit.
    fn conditions(g: &[Gram; 4]) -> [(f64, f64); 4] {
        let lane = |get: &dyn Fn(&Gram) -> f64| f64x4::new(core::array::from_fn(|l| get(&g[l])));
        let block: [f64x4; 6] = core::array::from_fn(|k| lane(&|x| x.block[k]));
        let (t, s, d) = sym3_invariants(&block);
        // Two Newton steps, as `smallest_root_near` takes before its first test.
        let x0 = d / s;
        let (x1, _, dp0) = newton_step(x0, t, s, d);
        let (x2, step, dp1) = newton_step(x1, t, s, d);
        let h = largest_of_the_other_two(t, s, x2);
        let (sa, da, dp0, dp1) = (s.to_array(), d.to_array(), dp0.to_array(), dp1.to_array());
        let (xa, sta, ha) = (x2.to_array(), step.to_array(), h.to_array());
        let mut fast = [false; 4];
        let mut lo = [0.0; 4];
        let mut hi = [0.0; 4];
        for l in 0..4 {
            let g00 = g[l].g00;
            fast[l] = g[l].decoupled()
                & (da[l] > 0.0)
                & (sa[l] > 0.0)
                & (dp0[l] > 0.0)
                & (dp1[l] > 0.0)
                & (sta[l] <= 1e-8 * xa[l]);
            lo[l] = if g00 < xa[l] { g00 } else { xa[l] };
            hi[l] = if g00 > ha[l] { g00 } else { ha[l] };
        }
        let mut out = [(0.0, 0.0); 4];
        let (sl, sh) = (
            f64x4::new(lo).sqrt().to_array(),
            f64x4::new(hi).sqrt().to_array(),
        );
        for l in 0..4 {
            // As `condition_of_extremes`, whose roots and division these are.
            out[l] = if fast[l] && lo[l] > 0.0 {
                (sh[l] / sl[l], sl[l])
            } else {
                g[l].condition()
            };
        }
        out
    }
}

/// Condition number `sqrt(hi / lo)` and smallest singular value `sqrt(lo)` from the
/// extreme eigenvalues of `J^T J`.
#[inline(always)]
fn condition_of_extremes(lo: f64, hi: f64) -> (f64, f64) {
    if lo > 0.0 {
        // Both roots at once, then one division (shorter than a root of the ratio).
        let (sl, sh) = (sqrt(lo), sqrt(hi));
        (sh / sl, sl)
    } else {
        (f64::INFINITY, 0.0)
    }
}

/// The condition numbers of `grams` into `out` (same length), [`Gram::conditions`] four
/// at a time.
fn conditions_into(grams: &[Gram], out: &mut [(f64, f64)]) {
    let mut gs = grams.chunks_exact(4);
    let mut os = out.chunks_exact_mut(4);
    for (g, o) in (&mut gs).zip(&mut os) {
        if let Ok(g) = <&[Gram; 4]>::try_from(g) {
            o.copy_from_slice(&Gram::conditions(g));
        }
    }
    for (g, o) in gs.remainder().iter().zip(os.into_remainder()) {
        *o = g.condition();
    }
}

impl Gram {
    /// The extreme eigenvalues of the whole 4x4 matrix (nalgebra's symmetric
    /// eigensolver), for a base joint coupled to the others.
    #[cold]
    #[inline(never)]
    fn coupled_extreme_eigenvalues(&self) -> (f64, f64) {
        let mut g = nalgebra::Matrix4::zeros();
        g[(0, 0)] = self.g00;
        for k in 0..3 {
            g[(0, k + 1)] = self.off[k];
            g[(k + 1, 0)] = self.off[k];
        }
        g.fixed_view_mut::<3, 3>(1, 1).copy_from(&sym3(&self.block));
        let eig = g.symmetric_eigenvalues();
        (eig.min(), eig.max())
    }
}

/// The symmetric matrix of an upper triangle `(0,0) (0,1) (0,2) (1,1) (1,2) (2,2)`.
fn sym3(b: &[f64; 6]) -> Matrix3<f64> {
    #[rustfmt::skip]
    let m = Matrix3::new(
        b[0], b[1], b[2],
        b[1], b[3], b[4],
        b[2], b[4], b[5],
    );
    m
}

/// Smallest and largest eigenvalue of a symmetric positive semi-definite 3x3 matrix (its
/// upper triangle, as [`sym3`] takes it), from its characteristic polynomial
/// `p(x) = x^3 - t x^2 + s x - d`: the smallest root by Newton's method from 0 (p is
/// increasing and concave below it, so the iterates rise monotonically onto it; two steps
/// after the first when it is well separated, as for a Jacobian's Gram matrix), the
/// largest from the remaining quadratic. A smallest root that is nearly repeated (slow
/// convergence) goes to the trigonometric closed form instead.
fn sym3_extreme_eigenvalues(b: &[f64; 6]) -> (f64, f64) {
    let (t, s, d) = sym3_invariants(b);
    if d <= 0.0 || s <= 0.0 {
        // Singular (or rank <= 1): the smallest eigenvalue is 0.
        return (0.0, sym3_largest_eigenvalue(&sym3(b)));
    }
    if let Some(x) = smallest_root_near(t, s, d) {
        return (x, largest_of_the_other_two(t, s, x));
    }
    sym3_extremes_by_angle(b, t, d)
}

/// The trace t, the sum of the principal 2x2 minors s and the determinant d of a symmetric
/// 3x3 matrix (upper triangle), of one matrix or several in lanes.
#[inline(always)]
fn sym3_invariants<T: Lanes>(b: &[T; 6]) -> (T, T, T) {
    let [a00, a01, a02, a11, a12, a22] = *b;
    let t = a00 + a11 + a22;
    let m0 = a11 * a22 - a12 * a12;
    let s = m0 + (a00 * a22 - a02 * a02) + (a00 * a11 - a01 * a01);
    let d = a00 * m0 - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02);
    (t, s, d)
}

/// With the smallest root x known, the other two have the sum `u = t - x` and the product
/// `v = s - x u` (no division); the larger, without cancellation.
#[inline(always)]
fn largest_of_the_other_two<T: Lanes>(t: T, s: T, x: T) -> T {
    let u = t - x;
    let v = s - x * u;
    (u + (u * u - v * 4.0).max0().sqrt()) * 0.5
}

/// One Newton step on `x^3 - t x^2 + s x - d`: the new x, the step, and the derivative
/// (the step means something when it is positive).
#[inline(always)]
fn newton_step<T: Lanes>(x: T, t: T, s: T, d: T) -> (T, T, T) {
    let p = ((x - t) * x + s) * x - d;
    let dp = (x * 3.0 - t * 2.0) * x + s;
    let step = -p / dp;
    (x + step, step, dp)
}

/// The smallest root of `x^3 - t x^2 + s x - d` by Newton's method from 0 when it
/// converges quadratically within eight steps, else `None`.
#[inline(always)]
fn smallest_root_near(t: f64, s: f64, d: f64) -> Option<f64> {
    // The first Newton step from 0 is d / s.
    let mut x = d / s;
    for i in 0..8 {
        let (next, step, dp) = newton_step(x, t, s, d);
        if dp <= 0.0 {
            break;
        }
        x = next;
        // After the second step, one this small means quadratic convergence (a nearly
        // repeated root converges linearly, halving its steps, and ends in the fallback):
        // the error left is about step^2 / x, below the rounding of x.
        if i >= 1 && step <= 1e-8 * x {
            return Some(x);
        }
    }
    None
}

/// [`sym3_extreme_eigenvalues`] for a nearly repeated smallest root: the largest root by
/// the trigonometric closed form, the other two from their sum and product.
#[cold]
#[inline(never)]
fn sym3_extremes_by_angle(b: &[f64; 6], t: f64, d: f64) -> (f64, f64) {
    let hi = sym3_largest_eigenvalue(&sym3(b));
    let sum = t - hi;
    let prod = if hi > 0.0 { d / hi } else { 0.0 };
    let disc = sqrt((sum * sum - 4.0 * prod).max(0.0));
    let big = 0.5 * (sum + disc);
    (if big > 0.0 { prod / big } else { 0.0 }, hi)
}

/// The largest eigenvalue of a symmetric 3x3 matrix by the trigonometric closed form.
fn sym3_largest_eigenvalue(a: &Matrix3<f64>) -> f64 {
    let p1 = a[(0, 1)] * a[(0, 1)] + a[(0, 2)] * a[(0, 2)] + a[(1, 2)] * a[(1, 2)];
    let q = a.trace() / 3.0;
    let d = a.diagonal().add_scalar(-q);
    let p2 = d.norm_squared() + 2.0 * p1;
    if p2 <= 0.0 {
        return q;
    }
    let p = sqrt(p2 / 6.0);
    let b = (a - Matrix3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    q + 2.0 * p * libm::cos(libm::acos(r) / 3.0)
}

/// Distance (m) from a point to a circle: the in-plane radial miss and the out-of-plane
/// offset combined.
#[must_use]
pub fn circle_distance(circle: &Circle, p: &Vector3<f64>) -> f64 {
    distance_to_circle(circle, [p.x, p.y, p.z])
}

/// [`circle_distance`] of one point or of several in lanes (same operations).
#[inline(always)]
fn distance_to_circle<T: Lanes>(circle: &Circle, p: [T; 3]) -> T {
    let (c, u, v) = (&circle.centre, &circle.u, &circle.v);
    let d = [p[0] - c.x, p[1] - c.y, p[2] - c.z];
    let dot = |w: &Vector3<f64>| d[0] * w.x + d[1] * w.y + d[2] * w.z;
    let (a, b) = (dot(u), dot(v));
    let n: [T; 3] = core::array::from_fn(|i| d[i] - a * u[i] - b * v[i]);
    let radial = (a * a + b * b).sqrt() - circle.radius;
    (radial * radial + (n[0] * n[0] + n[1] * n[1] + n[2] * n[2])).sqrt()
}

/// The distances of the tips of `samples` from the circle, four at a time in lanes.
fn sample_distances(circle: &Circle, samples: &mut [Sample]) {
    let mut groups = samples.chunks_exact_mut(4);
    for ss in &mut groups {
        let lane = |k: usize| f64x4::new(core::array::from_fn(|l| ss[l].tip[k]));
        let d = distance_to_circle(circle, [lane(0), lane(1), lane(2)]).to_array();
        for (s, d) in ss.iter_mut().zip(d) {
            s.deviation = d;
        }
    }
    for s in groups.into_remainder() {
        s.deviation = circle_distance(circle, &s.tip);
    }
}

/// One configuration of problem 3 with its conditioning (problem 8) and statics (problem 9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfigPoint {
    /// Circle angle, rad.
    pub phi: f64,
    /// Joint angles, rad.
    pub q: Joints,
    /// Condition number of the stylus Jacobian (mm units).
    pub condition: f64,
    /// Its smallest singular value (mm/rad for the linear part).
    pub sigma_min: f64,
    /// `J^T F` for the payload weight F at the tip (problem 9's convention), N m.
    pub tau_payload: Joints,
    /// Gravity torques of the arm's own links, N m.
    pub tau_gravity: Joints,
}

/// One sample of the interpolated trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t: f64,
    /// Joint state.
    pub state: JointState,
    /// Tip position, m, base frame.
    pub tip: Vector3<f64>,
    /// Distance of the tip from the exact circle, m.
    pub deviation: f64,
    /// Condition number of the stylus Jacobian (mm units).
    pub condition: f64,
    /// Its smallest singular value.
    pub sigma_min: f64,
    /// Inverse dynamics `D q'' + C q' + g` of the arm itself, N m.
    pub tau: Joints,
    /// The gravity part g(q), N m.
    pub tau_gravity: Joints,
    /// `J^T F` of the payload weight (problem 9's convention), N m.
    pub tau_payload: Joints,
}

impl Sample {
    /// The torque the servos must give to follow the sample while holding the payload:
    /// `tau - J^T F`, N m.
    #[must_use]
    pub fn tau_total(&self) -> Joints {
        self.tau - self.tau_payload
    }
}

const ZERO_STATE: JointState = State {
    q: Joints::new(0.0, 0.0, 0.0, 0.0),
    qd: Joints::new(0.0, 0.0, 0.0, 0.0),
    qdd: Joints::new(0.0, 0.0, 0.0, 0.0),
};

const ZERO_SAMPLE: Sample = Sample {
    t: 0.0,
    state: ZERO_STATE,
    tip: Vector3::new(0.0, 0.0, 0.0),
    deviation: 0.0,
    condition: 0.0,
    sigma_min: 0.0,
    tau: Joints::new(0.0, 0.0, 0.0, 0.0),
    tau_gravity: Joints::new(0.0, 0.0, 0.0, 0.0),
    tau_payload: Joints::new(0.0, 0.0, 0.0, 0.0),
};

const ZERO_CONFIG: ConfigPoint = ConfigPoint {
    phi: 0.0,
    q: Joints::new(0.0, 0.0, 0.0, 0.0),
    condition: 0.0,
    sigma_min: 0.0,
    tau_payload: Joints::new(0.0, 0.0, 0.0, 0.0),
    tau_gravity: Joints::new(0.0, 0.0, 0.0, 0.0),
};

/// The deviation of the sampled tip path from the exact circle (problem 7), m.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Deviation {
    /// Largest distance, m.
    pub max: f64,
    /// Root mean square over the samples, m.
    pub rms: f64,
    /// Index of the sample with the largest distance.
    pub worst_sample: usize,
}

/// Conditioning along a set of configurations (problem 8).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Conditioning {
    /// Smallest condition number.
    pub min_condition: f64,
    /// Largest condition number.
    pub max_condition: f64,
    /// Smallest singular value met.
    pub min_sigma: f64,
    /// Number of points above the threshold.
    pub near_singular: usize,
}

impl Conditioning {
    fn new() -> Self {
        Conditioning {
            min_condition: f64::INFINITY,
            max_condition: 0.0,
            min_sigma: f64::INFINITY,
            near_singular: 0,
        }
    }

    fn add(&mut self, condition: f64, sigma_min: f64, threshold: f64) {
        self.min_condition = self.min_condition.min(condition);
        self.max_condition = self.max_condition.max(condition);
        self.min_sigma = self.min_sigma.min(sigma_min);
        if condition > threshold || condition.is_nan() {
            self.near_singular += 1;
        }
    }

    /// `true` when some point is above the threshold.
    #[must_use]
    pub fn singular(&self) -> bool {
        self.near_singular > 0
    }
}

/// Peak torques (absolute values per joint, N m) and the stall margin (problems 9, 10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorquePeaks {
    /// Largest |g(q)| along the samples: the arm holding itself still.
    pub gravity: Joints,
    /// Largest |J^T F| of the payload along the samples.
    pub payload: Joints,
    /// Largest |D q'' + C q' + g| along the samples: the arm moving.
    pub dynamic: Joints,
    /// Largest |tau - J^T F|: moving and holding the payload.
    pub total: Joints,
    /// The joint (1-based) with the largest total peak.
    pub worst_joint: usize,
    /// The stall torque divided by the largest total peak (how many times over the servos
    /// could carry the load); above 1 the servos can hold it.
    pub stall_ratio: f64,
    /// Stall torque minus the largest total peak, N m.
    pub stall_margin: f64,
}

/// The path between the knots, by interpolant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointPath<const K: usize> {
    /// Quintic joint segments ([`Interpolant::Quintic`]).
    Quintic(QuinticTrajectory<K>),
    /// Joint angles over phi, and the time law phi(t) ([`Interpolant::JointSpline`]).
    JointSpline(CubicSpline<K>, QuinticTrajectory<K, 1>),
    /// Tip position over phi, and the time law ([`Interpolant::TaskSpline`]).
    TaskSpline(CubicSpline<K, 3>, QuinticTrajectory<K, 1>),
    /// The time law alone ([`Interpolant::ExactCircle`]).
    ExactCircle(QuinticTrajectory<K, 1>),
}

impl<const K: usize> JointPath<K> {
    /// Total duration, s.
    #[must_use]
    pub fn duration(&self) -> f64 {
        match self {
            JointPath::Quintic(t) => t.duration(),
            JointPath::JointSpline(_, law)
            | JointPath::TaskSpline(_, law)
            | JointPath::ExactCircle(law) => law.duration(),
        }
    }
}

/// A whole circle plan with room for `K` knots and configurations and `S` samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CirclePlan<const K: usize, const S: usize> {
    /// The settings it was made with.
    pub config: PlanConfig,
    configs: [ConfigPoint; K],
    n_configs: usize,
    knots: [JointState; K],
    n_knots: usize,
    /// The interpolated path.
    pub path: JointPath<K>,
    samples: [Sample; S],
    n_samples: usize,
    /// Deviation of the sampled tip path from the circle (problem 7).
    pub deviation: Deviation,
    /// Conditioning along the configurations of problem 3.
    pub circle_conditioning: Conditioning,
    /// Conditioning along the samples.
    pub path_conditioning: Conditioning,
    /// Peak torques along the samples.
    pub torques: TorquePeaks,
}

/// Room for the default plan: 37 configurations, up to 37 knots, 100 samples.
pub type DefaultPlan = CirclePlan<37, 100>;

impl<const K: usize, const S: usize> CirclePlan<K, S> {
    /// The configurations of problem 3.
    #[must_use]
    pub fn configurations(&self) -> &[ConfigPoint] {
        &self.configs[..self.n_configs]
    }

    /// The joint knots (positions, rates, accelerations).
    #[must_use]
    pub fn knots(&self) -> &[JointState] {
        &self.knots[..self.n_knots]
    }

    /// The samples.
    #[must_use]
    pub fn samples(&self) -> &[Sample] {
        &self.samples[..self.n_samples]
    }

    /// The quintic segments (A, B, C, D for problem 6) when the interpolant is quintic.
    #[must_use]
    pub fn segments(&self) -> Option<&[crate::trajectory::Quintic]> {
        match &self.path {
            JointPath::Quintic(t) => Some(t.segments()),
            _ => None,
        }
    }
}

fn capacity(needed: usize, capacity: usize) -> Result<(), Error> {
    if needed > capacity {
        Err(Error::Capacity { needed, capacity })
    } else {
        Ok(())
    }
}

/// The payload's weight as a force (N, base frame): `payload` newtons along gravity.
fn payload_force(model: &ArmModel, payload: f64) -> Vector3<f64> {
    let gn = model.gravity.norm();
    if gn > 0.0 {
        model.gravity * (payload / gn)
    } else {
        Vector3::zeros()
    }
}

/// What a configuration or sample needs of its kinematics.
struct PointStatics {
    /// The stylus tip, base frame.
    tip: Vector3<f64>,
    gram: Gram,
    /// `J^T F` of the payload.
    tau_payload: Joints,
}

/// [`PointStatics`] at `q`: for arms of the closed-form family straight from the plane
/// angles (see [`crate::planar`]), for other arms from the frames and the stylus
/// Jacobian. `trig` holds the sines and cosines of `q`, shared with the dynamics.
fn point_statics(
    model: &ArmModel,
    family: Option<&Family>,
    q: &Joints,
    trig: &JointTrig,
    payload: &Vector3<f64>,
) -> Result<PointStatics, Error> {
    if let Some(f) = family {
        let a = PlaneAngles::from_joint_trig(trig);
        let o = planar::origins(f, model, &a);
        let levers = StylusLevers::with_origins(f, model, &a.c, &a.s, &o);
        let load = planar::in_plane(f, [payload.x, payload.y, payload.z], trig[0]);
        return Ok(PointStatics {
            tip: Vector3::from(levers.tip_in_base(model, trig[0])),
            gram: levers.gram_mm().checked()?,
            tau_payload: Joints::from(levers.transpose_times(&load)),
        });
    }
    let kin = forward_trig(model, q, trig);
    // The stylus tip: frame 4 applied to the tool's origin.
    let tip = (kin.tip() * nalgebra::Point3::from(model.tool.translation.vector)).coords;
    let jac = jacobian_stylus(model, &kin);
    check_finite(jac.as_slice(), "Jacobian")?;
    Ok(PointStatics {
        tip,
        gram: Gram::of_jacobian(&jac),
        tau_payload: jac.fixed_view::<3, 4>(0, 0).transpose() * payload,
    })
}

/// g(q) at a configuration.
fn point_gravity(
    model: &ArmModel,
    family: Option<&Family>,
    q: &Joints,
    trig: &JointTrig,
) -> Joints {
    match family {
        Some(f) => {
            let gp = planar::in_plane_frame(f, &model.gravity, trig[0]);
            planar::gravity_in_plane(f, model, &PlaneAngles::from_joint_trig(trig), &gp)
        }
        None => gravity(model, &forward_trig(model, q, trig)),
    }
}

/// The samples' inverse dynamics `tau` and gravity torques (their states and `trig`, the
/// sines and cosines of their angles, given). Arms of the family run the frame-1
/// recursion four samples at a time in SIMD lanes (the same operations as one at a time,
/// so the same results); other arms the any-chain RNEA and gravity one by one.
fn samples_dynamics(
    model: &ArmModel,
    family: Option<&Family>,
    trig: &[JointTrig],
    samples: &mut [Sample],
) {
    let Some(f) = family else {
        for (s, t) in samples.iter_mut().zip(trig) {
            let st = &s.state;
            s.tau = rnea_trig(model, t, &st.qd, &st.qdd, &model.gravity);
            s.tau_gravity = point_gravity(model, None, &st.q, t);
        }
        return;
    };
    let mut groups = samples.chunks_exact_mut(4);
    let mut trigs = trig.chunks_exact(4);
    for (ss, ts) in (&mut groups).zip(&mut trigs) {
        let mut c = [[0.0; 4]; 3];
        let mut sn = [[0.0; 4]; 3];
        let mut qd = [[0.0; 4]; 4];
        let mut qdd = [[0.0; 4]; 4];
        let mut gp = [[0.0; 4]; 3];
        for (lane, (s, t)) in ss.iter().zip(ts).enumerate() {
            let a = PlaneAngles::from_joint_trig(t);
            let g = planar::in_plane_frame(f, &model.gravity, t[0]);
            for k in 0..3 {
                c[k][lane] = a.c[k];
                sn[k][lane] = a.s[k];
                gp[k][lane] = g[k];
            }
            for j in 0..4 {
                qd[j][lane] = s.state.qd[j];
                qdd[j][lane] = s.state.qdd[j];
            }
        }
        let m = Motion {
            qd: qd.map(f64x4::new),
            qdd: qdd.map(f64x4::new),
            gravity: gp.map(f64x4::new),
        };
        let (tau, g) = planar::newton_euler::<true, f64x4>(
            f,
            model,
            &c.map(f64x4::new),
            &sn.map(f64x4::new),
            &m,
        );
        let (tau, g) = (tau.map(|x| x.to_array()), g.map(|x| x.to_array()));
        for (lane, s) in ss.iter_mut().enumerate() {
            s.tau = Joints::from_fn(|j, _| tau[j][lane]);
            s.tau_gravity = Joints::from_fn(|j, _| g[j][lane]);
        }
    }
    for (s, t) in groups.into_remainder().iter_mut().zip(trigs.remainder()) {
        let a = PlaneAngles::from_joint_trig(t);
        let g = planar::in_plane_frame(f, &model.gravity, t[0]);
        let st = &s.state;
        let m = Motion {
            qd: [st.qd[0], st.qd[1], st.qd[2], st.qd[3]],
            qdd: [st.qdd[0], st.qdd[1], st.qdd[2], st.qdd[3]],
            gravity: [g.x, g.y, g.z],
        };
        let (tau, g) = planar::newton_euler::<true, f64>(f, model, &a.c, &a.s, &m);
        s.tau = Joints::from(tau);
        s.tau_gravity = Joints::from(g);
    }
}

/// Compute the whole plan. Fails with [`Error::Capacity`] when the configuration, knot or
/// sample count exceeds `K` or `S`, and with an [`Error::AtPoint`] naming the first point
/// (configuration, knot or sample) that cannot be reached or inverted.
#[inline(always)]
pub fn plan<const K: usize, const S: usize>(
    model: &ArmModel,
    cfg: &PlanConfig,
) -> Result<CirclePlan<K, S>, Error> {
    // Inlined, the plan is built where the caller keeps it (tens of kilobytes, not worth
    // copying).
    let mut out = CirclePlan::empty(cfg);
    plan_into(model, cfg, &mut out)?;
    Ok(out)
}

impl<const K: usize, const S: usize> CirclePlan<K, S> {
    /// A plan with no configurations, knots or samples, to fill with [`plan_into`].
    #[must_use]
    #[inline(always)]
    pub fn empty(cfg: &PlanConfig) -> Self {
        CirclePlan {
            config: *cfg,
            configs: [ZERO_CONFIG; K],
            n_configs: 0,
            knots: [ZERO_STATE; K],
            n_knots: 0,
            // The variant the settings will fill (refilled in place when quintic).
            path: if cfg.interpolant == Interpolant::Quintic {
                JointPath::Quintic(QuinticTrajectory::empty())
            } else {
                JointPath::ExactCircle(QuinticTrajectory::empty())
            },
            samples: [ZERO_SAMPLE; S],
            n_samples: 0,
            deviation: Deviation::default(),
            circle_conditioning: Conditioning::new(),
            path_conditioning: Conditioning::new(),
            torques: torque_peaks(&[], 0.0),
        }
    }
}

/// [`plan`] into a plan the caller owns (a `CirclePlan` is tens of kilobytes: reuse one
/// across calls, e.g. on the heap, without copying it). On an error `out` is left with no
/// configurations, knots or samples.
pub fn plan_into<const K: usize, const S: usize>(
    model: &ArmModel,
    cfg: &PlanConfig,
    out: &mut CirclePlan<K, S>,
) -> Result<(), Error> {
    out.config = *cfg;
    out.n_configs = 0;
    out.n_knots = 0;
    out.n_samples = 0;
    model.validate()?;
    cfg.validate()?;
    capacity(cfg.configurations, K)?;
    capacity(cfg.knots, K)?;
    capacity(cfg.samples, S)?;
    let circle = &cfg.circle;

    // Problem 3, 8, 9 on the circle's configurations.
    let mut qs = [Joints::zeros(); K];
    // The closed form's own sines and cosines of the configurations' angles.
    let mut config_trig = [[(0.0, 1.0); 4]; K];
    let nc = cfg.configurations;
    circle_configurations_trig(
        model,
        circle,
        cfg.pitch,
        cfg.branch,
        &mut qs[..nc],
        &mut config_trig[..nc],
    )?;
    let family = Family::of(model);
    let payload = payload_force(model, cfg.payload);
    let mut circle_conditioning = Conditioning::new();
    let mut grams = [Gram::ZERO; CHUNK];
    let mut conds = [(0.0, 0.0); CHUNK];
    let mut trig = [[(0.0, 1.0); 4]; CHUNK];
    for (c, ((chunk, qs), trig)) in out.configs[..nc]
        .chunks_mut(CHUNK)
        .zip(qs[..nc].chunks(CHUNK))
        .zip(config_trig[..nc].chunks(CHUNK))
        .enumerate()
    {
        for (k, (slot, q)) in chunk.iter_mut().zip(qs).enumerate() {
            let j = c * CHUNK + k;
            let pt = point_statics(model, family.as_ref(), q, &trig[k], &payload)
                .map_err(|e| e.at(j))?;
            grams[k] = pt.gram;
            *slot = ConfigPoint {
                phi: Circle::sample_angle(j, nc),
                q: *q,
                condition: 0.0,
                sigma_min: 0.0,
                tau_payload: pt.tau_payload,
                tau_gravity: point_gravity(model, family.as_ref(), q, &trig[k]),
            };
        }
        conditions_into(&grams[..chunk.len()], &mut conds[..chunk.len()]);
        for (slot, &(condition, sigma_min)) in chunk.iter_mut().zip(&conds) {
            (slot.condition, slot.sigma_min) = (condition, sigma_min);
            circle_conditioning.add(condition, sigma_min, cfg.singular_threshold);
        }
    }

    // Knots: evenly spaced on the circle, tangent velocity, at rest at both ends.
    let nk = cfg.knots;
    let mut tip_knots = [TipKnot {
        target: TipTarget::new(0.0, 0.0, 0.0, 0.0),
        velocity: Vector3::zeros(),
        pitch_rate: 0.0,
    }; K];
    let phi_rate = cfg.knot_speed / circle.radius;
    let mut phi_knots = [State::<1>::rest(nalgebra::Vector1::zeros()); K];
    for (k, slot) in tip_knots.iter_mut().take(nk).enumerate() {
        let phi = Circle::sample_angle(k, nk);
        let rate = if k == 0 || k == nk - 1 { 0.0 } else { phi_rate };
        *slot = TipKnot {
            target: TipTarget {
                position: circle.point(phi),
                pitch: cfg.pitch,
            },
            velocity: circle.tangent(phi) * rate,
            pitch_rate: 0.0,
        };
        phi_knots[k] = State {
            q: nalgebra::Vector1::new(phi),
            qd: nalgebra::Vector1::new(rate),
            qdd: nalgebra::Vector1::zeros(),
        };
    }
    let knots = &mut out.knots;
    joint_knots(model, &tip_knots[..nk], cfg.branch, &mut knots[..nk])?;

    let step = Circle::sample_angle(1, nk);
    let law = || QuinticTrajectory::<K, 1>::through(&phi_knots[..nk], cfg.segment_time);
    match cfg.interpolant {
        Interpolant::Quintic => {
            // Refilled in place: 37 segments are 7 KB, not worth building and moving.
            if !matches!(out.path, JointPath::Quintic(_)) {
                out.path = JointPath::Quintic(QuinticTrajectory::empty());
            }
            if let JointPath::Quintic(t) = &mut out.path {
                t.refill(&knots[..nk], cfg.segment_time)?;
            }
        }
        Interpolant::JointSpline => {
            let mut pts = [Joints::zeros(); K];
            for (p, k) in pts.iter_mut().zip(knots.iter()).take(nk) {
                *p = k.q;
            }
            // dq/dphi at the ends: the joint rates for the unit-rate tangent.
            let slope = |q: &Joints, phi: f64| {
                TaskSolver::new(model, &forward(model, q))?.solve(&circle.tangent(phi), 0.0)
            };
            let ends = SplineEnds::Clamped {
                start: slope(&pts[0], 0.0).map_err(|e| e.at(0))?,
                end: slope(&pts[nk - 1], Circle::sample_angle(nk - 1, nk))
                    .map_err(|e| e.at(nk - 1))?,
            };
            out.path =
                JointPath::JointSpline(CubicSpline::through(&pts[..nk], step, ends)?, law()?);
        }
        Interpolant::TaskSpline => {
            let mut pts = [Vector3::zeros(); K];
            for (p, k) in pts.iter_mut().zip(tip_knots.iter()).take(nk) {
                *p = k.target.position;
            }
            let ends = SplineEnds::Clamped {
                start: circle.tangent(0.0),
                end: circle.tangent(Circle::sample_angle(nk - 1, nk)),
            };
            out.path = JointPath::TaskSpline(CubicSpline::through(&pts[..nk], step, ends)?, law()?);
        }
        Interpolant::ExactCircle => out.path = JointPath::ExactCircle(law()?),
    }

    // Samples (problems 7, 8, 10).
    let ns = cfg.samples;
    let path = &out.path;
    let total = path.duration();
    let mut path_conditioning = Conditioning::new();
    let mut deviation = Deviation::default();
    let mut sum_sq = 0.0;
    let mut prev_q = knots[0].q;
    for (c, chunk) in out.samples[..ns].chunks_mut(CHUNK).enumerate() {
        for (k, slot) in chunk.iter_mut().enumerate() {
            let i = c * CHUNK + k;
            let t = total * (i as f64) / ((ns - 1) as f64);
            let state = match path {
                JointPath::Quintic(traj) => traj.eval(t),
                JointPath::JointSpline(sp, law) => {
                    let phi = law.eval(t);
                    let g = sp.eval(phi.q[0]);
                    let (pd, pdd) = (phi.qd[0], phi.qdd[0]);
                    State {
                        q: g.q,
                        qd: g.qd * pd,
                        qdd: g.qdd * (pd * pd) + g.qd * pdd,
                    }
                }
                JointPath::TaskSpline(sp, law) => {
                    let phi = law.eval(t);
                    let g = sp.eval(phi.q[0]);
                    let (pd, pdd) = (phi.qd[0], phi.qdd[0]);
                    let tip = State {
                        q: g.q,
                        qd: g.qd * pd,
                        qdd: g.qdd * (pd * pd) + g.qd * pdd,
                    };
                    task_space_state(model, cfg, &tip, &prev_q).map_err(|e| e.at(i))?
                }
                JointPath::ExactCircle(law) => {
                    let phi = law.eval(t);
                    let (p, pd, pdd) = (phi.q[0], phi.qd[0], phi.qdd[0]);
                    let tip = State {
                        q: circle.point(p),
                        qd: circle.tangent(p) * pd,
                        qdd: circle.tangent(p) * pdd + circle.curvature_vector(p) * (pd * pd),
                    };
                    task_space_state(model, cfg, &tip, &prev_q).map_err(|e| e.at(i))?
                }
            };
            prev_q = state.q;
            slot.t = t;
            slot.state = state;
        }
        for (t, slot) in trig.iter_mut().zip(chunk.iter()) {
            *t = joint_trig(model, &slot.state.q);
        }
        // The passes over a chunk keep each one's chains of dependent operations short
        // and independent from point to point, which the processor overlaps.
        for (k, slot) in chunk.iter_mut().enumerate() {
            let pt = point_statics(model, family.as_ref(), &slot.state.q, &trig[k], &payload)
                .map_err(|e| e.at(c * CHUNK + k))?;
            grams[k] = pt.gram;
            slot.tip = pt.tip;
            slot.tau_payload = pt.tau_payload;
        }
        samples_dynamics(model, family.as_ref(), &trig[..chunk.len()], chunk);
        conditions_into(&grams[..chunk.len()], &mut conds[..chunk.len()]);
        sample_distances(circle, chunk);
        for (k, slot) in chunk.iter_mut().enumerate() {
            (slot.condition, slot.sigma_min) = conds[k];
            path_conditioning.add(slot.condition, slot.sigma_min, cfg.singular_threshold);
            let dev = slot.deviation;
            sum_sq += dev * dev;
            if dev > deviation.max {
                deviation.max = dev;
                deviation.worst_sample = c * CHUNK + k;
            }
        }
    }
    deviation.rms = sqrt(sum_sq / ns as f64);
    out.torques = torque_peaks(&out.samples[..ns], cfg.stall_torque);
    out.deviation = deviation;
    out.circle_conditioning = circle_conditioning;
    out.path_conditioning = path_conditioning;
    out.n_configs = nc;
    out.n_knots = nk;
    out.n_samples = ns;
    Ok(())
}

/// The joint state for a tip state (position, velocity, acceleration; m, m/s, m/s^2) at
/// the plan's pitch: IK (the solution closest to the previous sample), inverse velocity,
/// inverse acceleration.
fn task_space_state(
    model: &ArmModel,
    cfg: &PlanConfig,
    tip: &State<3>,
    prev: &Joints,
) -> Result<JointState, Error> {
    let target = TipTarget {
        position: tip.q,
        pitch: cfg.pitch,
    };
    let sol = match ik_closest(model, &target, prev) {
        Ok(s) => s,
        Err(_) => ik_branch(model, &target, cfg.branch)?,
    };
    let q = sol.valid()?;
    let kin = forward(model, &q);
    let solver = TaskSolver::new(model, &kin)?;
    let qd = solver.solve(&tip.qd, 0.0)?;
    let qdd = solver.acceleration(model, &kin, &qd, &tip.qdd, 0.0)?;
    Ok(State { q, qd, qdd })
}

fn torque_peaks(samples: &[Sample], stall: f64) -> TorquePeaks {
    // The four joints side by side in one SIMD vector.
    let v = |j: &Joints| f64x4::new([j[0], j[1], j[2], j[3]]);
    let zero = f64x4::ZERO;
    let (mut gravity, mut payload, mut dynamic, mut total) = (zero, zero, zero, zero);
    // `fast_max` (one instruction; the torques are finite, `plan_into` checks its inputs).
    for s in samples {
        let (tau, load) = (v(&s.tau), v(&s.tau_payload));
        gravity = gravity.fast_max(v(&s.tau_gravity).abs());
        payload = payload.fast_max(load.abs());
        dynamic = dynamic.fast_max(tau.abs());
        total = total.fast_max((tau - load).abs());
    }
    let j = |x: f64x4| Joints::from(x.to_array());
    let (gravity, payload, dynamic, total) = (j(gravity), j(payload), j(dynamic), j(total));
    let (worst, max) = total.argmax();
    TorquePeaks {
        gravity,
        payload,
        dynamic,
        total,
        worst_joint: worst + 1,
        stall_ratio: if max > 0.0 {
            stall / max
        } else {
            f64::INFINITY
        },
        stall_margin: stall - max,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jacobian::Jacobian;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    /// The lanes give the scalar path's results bit for bit, whichever path each lane
    /// takes (decoupled and well separated, coupled, singular, repeated roots).
    #[test]
    fn conditions_in_lanes_equal_one_at_a_time() {
        let m = ArmModel::dtu();
        let mut r = StdRng::seed_from_u64(77);
        let mut grams = [Gram::ZERO; 11];
        for round in 0..200 {
            for (k, g) in grams.iter_mut().enumerate() {
                let j = match (round + k) % 4 {
                    0 | 1 => {
                        let q = Joints::from_fn(|i, _| {
                            r.random_range(m.limits[i].min..m.limits[i].max)
                        });
                        jacobian_stylus(&m, &forward(&m, &q))
                    }
                    2 => Jacobian::from_fn(|_, _| r.random_range(-0.2..0.2)),
                    _ => {
                        // A decoupled base column and an angular block with a repeated
                        // (or zero) singular value.
                        let mut j = Jacobian::zeros();
                        j[(0, 0)] = 1e-3;
                        let sv = [1.0, 1.0, [0.0, 2.0, 1.0][k % 3]];
                        for c in 0..3 {
                            j[(3 + c, 1 + c)] = sv[c];
                        }
                        j
                    }
                };
                *g = Gram::of_jacobian(&j);
            }
            let n = round % 12;
            let mut out = [(0.0, 0.0); 11];
            conditions_into(&grams[..n], &mut out[..n]);
            for (g, got) in grams[..n].iter().zip(&out) {
                let want = g.condition();
                assert!(
                    got.0.to_bits() == want.0.to_bits() && got.1.to_bits() == want.1.to_bits(),
                    "{got:?} vs {want:?}"
                );
            }
        }
    }
}
