//! Trajectories (problems 6 and 7): quintic segments, multi-knot piecewise-quintic
//! trajectories, C2 cubic splines, and the conversion of tip knots (position, pitch and
//! their rates) into joint knots by inverse kinematics and inverse velocity.
//!
//! Everything is generic over the dimension `D` (4 joints by default; 1 for a scalar time
//! law) and has a fixed capacity `N` of knots or segments: going past it is an
//! [`Error::Capacity`], never an allocation.
//!
//! ```
//! use arm_core::{Joints, trajectory::{Quintic, State}};
//! let a = State::rest(Joints::zeros());
//! let b = State::rest(Joints::repeat(1.0));
//! let seg = Quintic::new(&a, &b, 2.0).unwrap();
//! let mid = seg.eval(1.0);
//! assert!((mid.q[0] - 0.5).abs() < 1e-15); // symmetric rest-to-rest move
//! ```

use nalgebra::{Matrix4, SVector, Vector3, Vector4};

use crate::error::{Error, check_finite};
use crate::fk::forward;
use crate::ik::{Branch, TipTarget, ik_branch, ik_closest};
use crate::jacobian::{SINGULAR_RCOND, task_jacobian};
use crate::model::{ArmModel, Joints};

/// Position, velocity and acceleration of a `D`-dimensional trajectory at one instant
/// (rad, rad/s, rad/s^2 for joints).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State<const D: usize = 4> {
    /// Position.
    pub q: SVector<f64, D>,
    /// Velocity.
    pub qd: SVector<f64, D>,
    /// Acceleration.
    pub qdd: SVector<f64, D>,
}

/// A joint-space state (rad, rad/s, rad/s^2).
pub type JointState = State<4>;

impl<const D: usize> State<D> {
    /// At rest at `q`.
    #[must_use]
    pub fn rest(q: SVector<f64, D>) -> Self {
        State {
            q,
            qd: SVector::zeros(),
            qdd: SVector::zeros(),
        }
    }

    fn check(&self, what: &'static str) -> Result<(), Error> {
        check_finite(self.q.as_slice(), what)?;
        check_finite(self.qd.as_slice(), what)?;
        check_finite(self.qdd.as_slice(), what)
    }
}

/// One quintic segment `q(t) = c0 + c1 t + ... + c5 t^5` on `0 <= t <= duration` (local
/// time, s), fixed by position, velocity and acceleration at both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quintic<const D: usize = 4> {
    /// Coefficients `c0..c5`, each a vector over the dimensions (units of q per s^k).
    pub coeffs: [SVector<f64, D>; 6],
    /// Duration, s.
    pub duration: f64,
}

fn check_duration(t: f64) -> Result<(), Error> {
    check_finite(&[t], "segment duration")?;
    if t <= 0.0 {
        return Err(Error::InvalidInput {
            what: "segment duration",
            reason: "it must be positive (seconds)",
        });
    }
    Ok(())
}

impl<const D: usize> Quintic<D> {
    /// The quintic from `start` to `end` in `duration` seconds.
    pub fn new(start: &State<D>, end: &State<D>, duration: f64) -> Result<Self, Error> {
        start.check("segment start state")?;
        end.check("segment end state")?;
        check_duration(duration)?;
        let t = duration;
        let (t2, t3) = (t * t, t * t * t);
        let (t4, t5) = (t3 * t, t3 * t2);
        let h = end.q - start.q;
        let (v0, v1) = (start.qd, end.qd);
        let (a0, a1) = (start.qdd, end.qdd);
        let c3 = (h * 20.0 - (v1 * 8.0 + v0 * 12.0) * t - (a0 * 3.0 - a1) * t2) / (2.0 * t3);
        let c4 =
            (h * -30.0 + (v1 * 14.0 + v0 * 16.0) * t + (a0 * 3.0 - a1 * 2.0) * t2) / (2.0 * t4);
        let c5 = (h * 12.0 - (v1 + v0) * (6.0 * t) + (a1 - a0) * t2) / (2.0 * t5);
        Ok(Quintic {
            coeffs: [start.q, v0, a0 * 0.5, c3, c4, c5],
            duration,
        })
    }

    /// Position, velocity and acceleration at local time `t` (s). The polynomial is
    /// evaluated as is: outside `[0, duration]` it extrapolates.
    #[inline]
    #[must_use]
    pub fn eval(&self, t: f64) -> State<D> {
        let c = &self.coeffs;
        let q = c[0] + (c[1] + (c[2] + (c[3] + (c[4] + c[5] * t) * t) * t) * t) * t;
        let qd = c[1] + (c[2] * 2.0 + (c[3] * 3.0 + (c[4] * 4.0 + c[5] * (5.0 * t)) * t) * t) * t;
        let qdd = c[2] * 2.0 + (c[3] * 6.0 + (c[4] * 12.0 + c[5] * (20.0 * t)) * t) * t;
        State { q, qd, qdd }
    }

    /// The six coefficients `c0..c5` of one dimension (joint), lowest power first.
    #[must_use]
    pub fn coefficients(&self, dim: usize) -> [f64; 6] {
        core::array::from_fn(|k| self.coeffs[k][dim])
    }
}

fn check_time(t: f64, total: f64) -> Result<(), Error> {
    check_finite(&[t], "sample time")?;
    if t < 0.0 || t > total * (1.0 + 1e-12) {
        return Err(Error::InvalidInput {
            what: "sample time",
            reason: "it lies outside the trajectory: use 0 <= t <= duration()",
        });
    }
    Ok(())
}

/// Index of the segment of length `h` that holds time `t`, clamped to `0..n`.
#[inline]
fn segment_index(t: f64, h: f64, n: usize) -> usize {
    let k = (t / h) as usize; // t >= 0 checked; `as` saturates
    k.min(n - 1)
}

/// A piecewise-quintic trajectory of up to `N` segments of equal duration, through knots
/// with given positions, velocities and accelerations (problem 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuinticTrajectory<const N: usize, const D: usize = 4> {
    segments: [Quintic<D>; N],
    len: usize,
    segment_time: f64,
}

impl<const N: usize, const D: usize> QuinticTrajectory<N, D> {
    /// A trajectory of no segments (a placeholder; it evaluates to zero).
    #[must_use]
    pub fn empty() -> Self {
        let zero = Quintic {
            coeffs: [SVector::zeros(); 6],
            duration: 0.0,
        };
        QuinticTrajectory {
            segments: [zero; N],
            len: 0,
            segment_time: 0.0,
        }
    }

    /// Quintic segments between consecutive `knots`, `segment_time` seconds each. Needs
    /// 2..=N+1 knots.
    pub fn through(knots: &[State<D>], segment_time: f64) -> Result<Self, Error> {
        let mut t = Self::empty();
        t.refill(knots, segment_time)?;
        Ok(t)
    }

    /// [`QuinticTrajectory::through`] into this trajectory, in place (with many segments
    /// a trajectory is kilobytes: refill one rather than build and move a new one). On an
    /// error it is left without segments.
    pub fn refill(&mut self, knots: &[State<D>], segment_time: f64) -> Result<(), Error> {
        self.len = 0;
        self.segment_time = 0.0;
        check_duration(segment_time)?;
        if knots.len() < 2 {
            return Err(Error::InvalidInput {
                what: "number of knots",
                reason: "a trajectory needs at least 2 knots",
            });
        }
        let n = knots.len() - 1;
        if n > N {
            return Err(Error::Capacity {
                needed: n,
                capacity: N,
            });
        }
        for (k, seg) in self.segments.iter_mut().enumerate() {
            *seg = if k < n {
                Quintic::new(&knots[k], &knots[k + 1], segment_time).map_err(|e| e.at(k))?
            } else {
                Quintic {
                    coeffs: [SVector::zeros(); 6],
                    duration: segment_time,
                }
            };
        }
        self.len = n;
        self.segment_time = segment_time;
        Ok(())
    }

    /// The segments, in order (A, B, C, D for problem 6).
    #[must_use]
    pub fn segments(&self) -> &[Quintic<D>] {
        &self.segments[..self.len]
    }

    /// Duration of each segment, s.
    #[must_use]
    pub fn segment_time(&self) -> f64 {
        self.segment_time
    }

    /// Total duration, s.
    #[must_use]
    pub fn duration(&self) -> f64 {
        self.segment_time * self.len as f64
    }

    /// The state at time `t` (s, from the first knot), `0 <= t <= duration()`.
    pub fn sample(&self, t: f64) -> Result<State<D>, Error> {
        check_time(t, self.duration())?;
        Ok(self.eval(t))
    }

    /// The state at time `t` without the range check (clamped to the trajectory).
    #[inline]
    #[must_use]
    pub fn eval(&self, t: f64) -> State<D> {
        if self.len == 0 {
            return State::rest(SVector::zeros());
        }
        let t = t.clamp(0.0, self.duration());
        let k = segment_index(t, self.segment_time, self.len);
        self.segments[k].eval(t - k as f64 * self.segment_time)
    }
}

/// End conditions of a cubic spline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SplineEnds<const D: usize = 4> {
    /// Given first derivatives at both ends ("clamped"); zero for rest-to-rest.
    Clamped {
        /// Velocity at the first knot.
        start: SVector<f64, D>,
        /// Velocity at the last knot.
        end: SVector<f64, D>,
    },
    /// Zero second derivative at both ends.
    Natural,
}

/// A C2 cubic spline through up to `N` knots at equal time steps. Its accelerations are
/// continuous and come out of the fit: no artificial zero at the knots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubicSpline<const N: usize, const D: usize = 4> {
    q: [SVector<f64, D>; N],
    /// Second derivatives at the knots.
    m: [SVector<f64, D>; N],
    len: usize,
    step: f64,
}

impl<const N: usize, const D: usize> CubicSpline<N, D> {
    /// The spline through `points`, one every `step` seconds, with the given end
    /// conditions. Needs 2..=N points.
    pub fn through(
        points: &[SVector<f64, D>],
        step: f64,
        ends: SplineEnds<D>,
    ) -> Result<Self, Error> {
        check_duration(step)?;
        let n = points.len();
        if n < 2 {
            return Err(Error::InvalidInput {
                what: "number of spline points",
                reason: "a spline needs at least 2 points",
            });
        }
        if n > N {
            return Err(Error::Capacity {
                needed: n,
                capacity: N,
            });
        }
        for (k, p) in points.iter().enumerate() {
            check_finite(p.as_slice(), "spline point").map_err(|e| e.at(k))?;
        }
        let h = step;
        let mut q = [SVector::zeros(); N];
        q[..n].copy_from_slice(points);
        // Tridiagonal system sub * m[k-1] + diag * m[k] + sup * m[k+1] = rhs[k], solved by
        // the Thomas algorithm (diagonally dominant, so no pivoting).
        let mut diag = [0.0; N];
        let mut sup = [0.0; N];
        let mut sub = [0.0; N];
        let mut rhs = [SVector::<f64, D>::zeros(); N];
        for k in 1..n - 1 {
            sub[k] = 1.0;
            diag[k] = 4.0;
            sup[k] = 1.0;
            rhs[k] = (q[k + 1] - q[k] * 2.0 + q[k - 1]) * (6.0 / (h * h));
        }
        match ends {
            SplineEnds::Clamped { start, end } => {
                check_finite(start.as_slice(), "spline start velocity")?;
                check_finite(end.as_slice(), "spline end velocity")?;
                diag[0] = 2.0;
                sup[0] = 1.0;
                rhs[0] = ((q[1] - q[0]) / h - start) * (6.0 / h);
                sub[n - 1] = 1.0;
                diag[n - 1] = 2.0;
                rhs[n - 1] = (end - (q[n - 1] - q[n - 2]) / h) * (6.0 / h);
            }
            SplineEnds::Natural => {
                diag[0] = 1.0;
                diag[n - 1] = 1.0;
            }
        }
        for k in 1..n {
            let w = sub[k] / diag[k - 1];
            diag[k] -= w * sup[k - 1];
            let prev = rhs[k - 1];
            rhs[k] -= prev * w;
        }
        let mut m = [SVector::zeros(); N];
        m[n - 1] = rhs[n - 1] / diag[n - 1];
        for k in (0..n - 1).rev() {
            m[k] = (rhs[k] - m[k + 1] * sup[k]) / diag[k];
        }
        Ok(CubicSpline { q, m, len: n, step })
    }

    /// Number of knots.
    #[must_use]
    pub fn len(&self) -> usize {
        self.len
    }

    /// `true` when there are no knots (never, for a constructed spline).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Total duration, s.
    #[must_use]
    pub fn duration(&self) -> f64 {
        self.step * (self.len - 1) as f64
    }

    /// The knot second derivatives (accelerations at the knots).
    #[must_use]
    pub fn knot_accelerations(&self) -> &[SVector<f64, D>] {
        &self.m[..self.len]
    }

    /// The state at time `t`, `0 <= t <= duration()`.
    pub fn sample(&self, t: f64) -> Result<State<D>, Error> {
        check_time(t, self.duration())?;
        Ok(self.eval(t))
    }

    /// The state at time `t` without the range check (clamped to the spline).
    #[inline]
    #[must_use]
    pub fn eval(&self, t: f64) -> State<D> {
        let h = self.step;
        let t = t.clamp(0.0, self.duration());
        let k = segment_index(t, h, self.len - 1);
        let (m0, m1) = (self.m[k], self.m[k + 1]);
        let (q0, q1) = (self.q[k], self.q[k + 1]);
        let b = t - k as f64 * h; // time since knot k
        let a = h - b; // time to knot k+1
        let q = (m0 * (a * a * a) + m1 * (b * b * b)) / (6.0 * h)
            + (q0 / h - m0 * (h / 6.0)) * a
            + (q1 / h - m1 * (h / 6.0)) * b;
        let qd = (m1 * (b * b) - m0 * (a * a)) / (2.0 * h) + (q1 - q0) / h - (m1 - m0) * (h / 6.0);
        let qdd = (m0 * a + m1 * b) / h;
        State { q, qd, qdd }
    }
}

/// A knot given in task space: tip position and stylus pitch, and their rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipKnot {
    /// Tip position (m, base frame) and pitch (rad).
    pub target: TipTarget,
    /// Tip velocity, m/s, base frame.
    pub velocity: Vector3<f64>,
    /// Pitch rate, rad/s.
    pub pitch_rate: f64,
}

/// Convert tip knots into joint knots (problem 6): IK on `branch` for the first knot, then
/// the solution closest to the previous knot (so the arm does not jump between branches),
/// inverse velocity for the joint rates, zero joint accelerations. `out` must be at least
/// as long as `knots`; the error names the first knot that fails.
pub fn joint_knots(
    model: &ArmModel,
    knots: &[TipKnot],
    branch: Branch,
    out: &mut [JointState],
) -> Result<(), Error> {
    if out.len() < knots.len() {
        return Err(Error::Capacity {
            needed: knots.len(),
            capacity: out.len(),
        });
    }
    let mut prev: Option<Joints> = None;
    for (k, (knot, slot)) in knots.iter().zip(out.iter_mut()).enumerate() {
        let sol = match prev {
            None => ik_branch(model, &knot.target, branch),
            Some(p) => ik_closest(model, &knot.target, &p),
        }
        .map_err(|e| e.at(k))?;
        let q = sol.valid().map_err(|e| e.at(k))?;
        let kin = forward(model, &q);
        let qd = TaskSolver::new(model, &kin)
            .and_then(|t| t.solve(&knot.velocity, knot.pitch_rate))
            .map_err(|e| e.at(k))?;
        *slot = JointState {
            q,
            qd,
            qdd: Joints::zeros(),
        };
        prev = Some(q);
    }
    Ok(())
}

/// The joint accelerations (rad/s^2) that give the tip acceleration `a` (m/s^2, base
/// frame) and the pitch acceleration `pitch_acc` (rad/s^2) at the configuration `kin`
/// moving with `qd` (rad/s): `T q'' = [a; pitch_acc] - T' q'`, with `T` the task Jacobian
/// of [`crate::jacobian::task_jacobian`] and its rate term `T' q'` computed analytically.
pub fn inverse_acceleration(
    model: &ArmModel,
    kin: &crate::fk::Kinematics,
    qd: &Joints,
    a: &Vector3<f64>,
    pitch_acc: f64,
) -> Result<Joints, Error> {
    check_finite(qd.as_slice(), "joint velocities")?;
    check_finite(a.as_slice(), "tip acceleration")?;
    check_finite(&[pitch_acc], "pitch acceleration")?;
    TaskSolver::new(model, kin)?.acceleration(model, kin, qd, a, pitch_acc)
}

/// The velocity-product terms `T'(q, q') q'` of the task: tip acceleration (m/s^2) and
/// pitch acceleration (rad/s^2) when `q'' = 0`.
#[must_use]
pub fn task_bias(
    model: &ArmModel,
    kin: &crate::fk::Kinematics,
    qd: &Joints,
) -> (Vector3<f64>, f64) {
    let p = kin.frames[4]
        .transform_point(&model.tool.translation.vector.into())
        .coords;
    let mut z = [Vector3::zeros(); 4];
    let mut o = [Vector3::zeros(); 4];
    for j in 0..4 {
        z[j] = kin.frames[j].rotation.matrix().column(2).into_owned();
        o[j] = kin.frames[j].translation.vector;
    }
    // Angular velocity of the link carrying axis j, and the velocity of origin j.
    let mut w = Vector3::zeros();
    let mut pd = Vector3::zeros();
    for j in 0..4 {
        pd += z[j].cross(&(p - o[j])) * qd[j];
    }
    let mut acc = Vector3::zeros();
    let mut w_dot_sum = Vector3::zeros();
    let mut zd = [Vector3::zeros(); 4];
    for j in 0..4 {
        let mut od = Vector3::zeros();
        for k in 0..j {
            od += z[k].cross(&(o[j] - o[k])) * qd[k];
        }
        zd[j] = w.cross(&z[j]);
        acc += (zd[j].cross(&(p - o[j])) + z[j].cross(&(pd - od))) * qd[j];
        w_dot_sum += zd[j] * qd[j];
        w += z[j] * qd[j];
    }
    let pitch = zd[1].dot(&w) + z[1].dot(&w_dot_sum);
    (acc, pitch)
}

/// The task Jacobian of one configuration, inverted once for several right-hand sides
/// (joint rates, then accelerations). A (near-)singular Jacobian is refused: the
/// reciprocal condition number in the 1-norm, `1 / (|T|_1 |T^-1|_1)`, must exceed
/// [`SINGULAR_RCOND`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSolver {
    inverse: Matrix4<f64>,
}

fn norm1(m: &Matrix4<f64>) -> f64 {
    (0..4)
        .map(|c| m.column(c).iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

impl TaskSolver {
    /// Invert the task Jacobian of [`crate::jacobian::task_jacobian`] at `kin`.
    pub fn new(model: &ArmModel, kin: &crate::fk::Kinematics) -> Result<Self, Error> {
        let t = task_jacobian(model, kin);
        check_finite(t.as_slice(), "Jacobian")?;
        let inverse = t.try_inverse().ok_or(Error::Singular { rcond: 0.0 })?;
        let rcond = 1.0 / (norm1(&t) * norm1(&inverse));
        if rcond.is_nan() || rcond <= SINGULAR_RCOND {
            return Err(Error::Singular { rcond });
        }
        Ok(TaskSolver { inverse })
    }

    /// Joint rates (rad/s) for the tip velocity `v` (m/s) and the pitch rate (rad/s).
    pub fn solve(&self, v: &Vector3<f64>, pitch_rate: f64) -> Result<Joints, Error> {
        check_finite(v.as_slice(), "tip velocity")?;
        check_finite(&[pitch_rate], "pitch rate")?;
        Ok(self.inverse * Vector4::new(v.x, v.y, v.z, pitch_rate))
    }

    /// Joint accelerations (rad/s^2) for the tip acceleration `a` (m/s^2) and the pitch
    /// acceleration (rad/s^2) when moving with `qd` (see [`inverse_acceleration`]).
    pub fn acceleration(
        &self,
        model: &ArmModel,
        kin: &crate::fk::Kinematics,
        qd: &Joints,
        a: &Vector3<f64>,
        pitch_acc: f64,
    ) -> Result<Joints, Error> {
        check_finite(qd.as_slice(), "joint velocities")?;
        let (bias, pitch_bias) = task_bias(model, kin, qd);
        self.solve(&(a - bias), pitch_acc - pitch_bias)
    }
}
