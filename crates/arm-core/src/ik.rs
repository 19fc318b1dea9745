//! Closed-form inverse kinematics (problem 2) with every branch.
//!
//! The solver covers the DTU arm's family of models: joint 1 a vertical base rotation
//! (`alpha1 = +-pi/2`, any `d1`, `a1`), joints 2..4 parallel (`alpha = 0`, `d = 0`), and a
//! tool translation in the x4-y4 plane. For a tip position `p` and a stylus pitch `phi`
//! (angle of x4 above the horizontal) there are up to four solutions: the base facing the
//! target or turned half a turn away ("flipped", reaching over the top), each with the
//! elbow up (`q3 <= 0`, as in the report's tables) or down (`q3 > 0`).

use core::f64::consts::{PI, TAU};

use nalgebra::Vector3;

use crate::error::{Error, check_finite};
use crate::math::{angle_diff, asin, atan2, sin_cos, sqrt, wrap_angle};
use crate::model::{ArmModel, Joints};
use crate::planar::{base_twist_sign, parallel_joints};

/// Slack allowed for rounding at the edge of the workspace and at joint limits.
const EDGE_TOL: f64 = 1e-12;

/// Which way the elbow bends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Elbow {
    /// `q3 <= 0`: the elbow above the line from shoulder to wrist (the report's tables).
    Up,
    /// `q3 > 0`.
    Down,
}

/// Which way the base faces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Base {
    /// `q1 = atan2(y, x)`: the arm's plane faces the target.
    Front,
    /// `q1 = atan2(y, x) + pi`: the arm reaches back over the top.
    Flipped,
}

/// One of the closed-form branches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Branch {
    /// Base orientation.
    pub base: Base,
    /// Elbow bend.
    pub elbow: Elbow,
}

impl Branch {
    /// Front base, elbow up: the branch of the report's tables.
    pub const FRONT_UP: Branch = Branch {
        base: Base::Front,
        elbow: Elbow::Up,
    };
    /// The four branches in the order [`ik_all`] returns them.
    pub const ALL: [Branch; 4] = [
        Branch::FRONT_UP,
        Branch {
            base: Base::Front,
            elbow: Elbow::Down,
        },
        Branch {
            base: Base::Flipped,
            elbow: Elbow::Up,
        },
        Branch {
            base: Base::Flipped,
            elbow: Elbow::Down,
        },
    ];
}

/// An IK target: stylus tip position (base frame, m) and stylus pitch (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipTarget {
    /// Tip position in the base frame, m.
    pub position: Vector3<f64>,
    /// Angle of the stylus (x4) above the horizontal, rad; 0 = horizontal, -pi/2 = down.
    pub pitch: f64,
}

impl TipTarget {
    /// Target from coordinates in metres and a pitch in radians.
    #[must_use]
    pub fn new(x: f64, y: f64, z: f64, pitch: f64) -> Self {
        TipTarget {
            position: Vector3::new(x, y, z),
            pitch,
        }
    }
}

/// A joint-limit violation of a solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitViolation {
    /// 1-based joint.
    pub joint: usize,
    /// Its value, rad.
    pub value: f64,
    /// Lower limit, rad.
    pub min: f64,
    /// Upper limit, rad.
    pub max: f64,
}

impl From<LimitViolation> for Error {
    fn from(v: LimitViolation) -> Self {
        Error::JointLimit {
            joint: v.joint,
            value: v.value,
            min: v.min,
            max: v.max,
        }
    }
}

/// One closed-form solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Joint angles, rad, each wrapped into (-pi, pi] (or shifted by a turn when that
    /// brings it inside its limits).
    pub q: Joints,
    /// The branch it belongs to.
    pub branch: Branch,
    /// The stylus pitch it realises, rad.
    pub pitch: f64,
    /// The first joint outside its limits, if any.
    pub violation: Option<LimitViolation>,
}

impl IkSolution {
    /// `true` when the solution is inside every joint limit.
    #[must_use]
    pub fn is_valid(&self) -> bool {
        self.violation.is_none()
    }

    /// The joint angles if inside the limits, the violation as an error otherwise.
    pub fn valid(&self) -> Result<Joints, Error> {
        match self.violation {
            None => Ok(self.q),
            Some(v) => Err(v.into()),
        }
    }
}

/// Up to eight solutions, fixed capacity (four branches for each of up to two pitches);
/// a slice of them (`len`, `iter`, indexing, ...) through `Deref`.
#[derive(Debug, Clone, Copy)]
pub struct IkSolutions {
    items: [IkSolution; 8],
    len: usize,
}

impl IkSolutions {
    fn new() -> Self {
        let empty = IkSolution {
            q: Joints::zeros(),
            branch: Branch::FRONT_UP,
            pitch: 0.0,
            violation: None,
        };
        IkSolutions {
            items: [empty; 8],
            len: 0,
        }
    }

    fn push(&mut self, s: IkSolution) {
        if self.len < self.items.len() {
            self.items[self.len] = s;
            self.len += 1;
        }
    }

    /// The solutions as a slice.
    #[must_use]
    pub fn as_slice(&self) -> &[IkSolution] {
        &self.items[..self.len]
    }

    /// The solution of a branch (the first with that branch).
    #[must_use]
    pub fn branch(&self, branch: Branch) -> Option<&IkSolution> {
        self.iter().find(|s| s.branch == branch)
    }
}

impl core::ops::Deref for IkSolutions {
    type Target = [IkSolution];
    fn deref(&self) -> &[IkSolution] {
        self.as_slice()
    }
}

impl<'a> IntoIterator for &'a IkSolutions {
    type Item = &'a IkSolution;
    type IntoIter = core::slice::Iter<'a, IkSolution>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

/// The model's constants that the closed form needs, after checking the structure.
#[derive(Debug, Clone, Copy)]
struct Geometry {
    d1: f64,
    a1: f64,
    /// +1 for alpha1 = +pi/2, -1 for -pi/2.
    s_alpha1: f64,
    a2: f64,
    a3: f64,
    /// Link 4 plus tool, in the arm plane: along x4 and along y4.
    l4x: f64,
    l4y: f64,
    offsets: [f64; 4],
}

fn geometry(model: &ArmModel) -> Result<Geometry, Error> {
    let dh = &model.dh;
    let s_alpha1 = base_twist_sign(model).ok_or(Error::UnsupportedModel {
        reason: "closed-form IK needs alpha1 = +-pi/2 (a vertical base joint)",
    })?;
    if !parallel_joints(model) {
        return Err(Error::UnsupportedModel {
            reason: "closed-form IK needs joints 2..4 parallel: alpha = 0 and d = 0",
        });
    }
    let t = model.tool.translation.vector;
    if t.z != 0.0 {
        return Err(Error::UnsupportedModel {
            reason: "closed-form IK needs the tool offset in the x4-y4 plane (z = 0)",
        });
    }
    if dh[1].a <= 0.0 || dh[2].a <= 0.0 {
        return Err(Error::UnsupportedModel {
            reason: "closed-form IK needs positive link lengths a2 and a3",
        });
    }
    Ok(Geometry {
        d1: dh[0].d,
        a1: dh[0].a,
        s_alpha1,
        a2: dh[1].a,
        a3: dh[2].a,
        l4x: dh[3].a + t.x,
        l4y: t.y * s_alpha1,
        offsets: [
            dh[0].theta_offset,
            dh[1].theta_offset,
            dh[2].theta_offset,
            dh[3].theta_offset,
        ],
    })
}

/// Distance (m) by which a wrist distance misses the annulus `[|a2-a3|, a2+a3]`.
#[inline]
fn annulus_miss(g: &Geometry, w: f64) -> f64 {
    let outer = g.a2 + g.a3;
    let inner = (g.a2 - g.a3).abs();
    if w > outer {
        w - outer
    } else if w < inner {
        inner - w
    } else {
        0.0
    }
}

/// Apply limits: shift by a turn when that brings a joint inside, snap rounding-level
/// excursions onto the limit, and report the first joint still outside.
fn fit_limits(model: &ArmModel, q: &mut Joints) -> Option<LimitViolation> {
    let mut first = None;
    for i in 0..4 {
        let lim = model.limits[i];
        let mut v = q[i];
        if !lim.contains(v) {
            if lim.contains(v + TAU) {
                v += TAU;
            } else if lim.contains(v - TAU) {
                v -= TAU;
            } else if v < lim.min && lim.min - v <= EDGE_TOL {
                v = lim.min;
            } else if v > lim.max && v - lim.max <= EDGE_TOL {
                v = lim.max;
            }
        }
        q[i] = v;
        if first.is_none() && !lim.contains(v) {
            first = Some(LimitViolation {
                joint: i + 1,
                value: v,
                min: lim.min,
                max: lim.max,
            });
        }
    }
    first
}

/// What every branch of one target shares: computed once.
#[derive(Debug, Clone, Copy)]
struct Prepared {
    rho: f64,
    bearing: f64,
    sp: f64,
    cp: f64,
}

#[inline]
fn prepare(target: &TipTarget) -> Prepared {
    let p = target.position;
    let (sp, cp) = sin_cos(target.pitch);
    Prepared {
        rho: sqrt(p.x * p.x + p.y * p.y),
        bearing: atan2(p.y, p.x),
        sp,
        cp,
    }
}

/// The planar two-link problem of one base orientation.
#[derive(Debug, Clone, Copy)]
struct Planar {
    q1: f64,
    u: f64,
    v: f64,
    c3: f64,
    s3_abs: f64,
}

/// Solve the wrist position for one base orientation; `Err(miss)` when unreachable.
#[inline]
fn solve_base(g: &Geometry, pre: &Prepared, z: f64, base: Base) -> Result<Planar, f64> {
    let (q1, radial) = match base {
        Base::Front => (pre.bearing, pre.rho),
        Base::Flipped => (pre.bearing + PI, -pre.rho),
    };
    // The wrist: the tip pulled back along link 4 (and the tool offset) in the arm plane.
    let u = radial - g.a1 - g.l4x * pre.cp + g.l4y * pre.sp;
    let v = z - g.d1 - g.l4x * pre.sp - g.l4y * pre.cp;
    let w2 = u * u + v * v;
    let miss = annulus_miss(g, sqrt(w2));
    if miss > EDGE_TOL * (g.a2 + g.a3) {
        return Err(miss);
    }
    let c3 = ((w2 - g.a2 * g.a2 - g.a3 * g.a3) / (2.0 * g.a2 * g.a3)).clamp(-1.0, 1.0);
    Ok(Planar {
        q1,
        u,
        v,
        c3,
        s3_abs: sqrt(1.0 - c3 * c3),
    })
}

/// Finish one elbow of a planar solution.
#[inline]
fn solve_elbow(
    model: &ArmModel,
    g: &Geometry,
    pl: &Planar,
    pitch: f64,
    branch: Branch,
) -> IkSolution {
    let s3 = match branch.elbow {
        Elbow::Up => -pl.s3_abs,
        Elbow::Down => pl.s3_abs,
    };
    let t3 = atan2(s3, pl.c3);
    // t2 = atan2(v, u) - atan2(k2, k1), folded into one atan2.
    let (k1, k2) = (g.a2 + g.a3 * pl.c3, g.a3 * s3);
    let t2 = atan2(pl.v * k1 - pl.u * k2, pl.u * k1 + pl.v * k2);
    let t4 = pitch - t2 - t3;
    // Joint variables from DH angles (theta = q + offset); for alpha1 = -pi/2 the planar
    // angles change sign.
    let s = g.s_alpha1;
    let mut q = Joints::new(
        wrap_angle(pl.q1 - g.offsets[0]),
        wrap_angle(s * t2 - g.offsets[1]),
        wrap_angle(s * t3 - g.offsets[2]),
        wrap_angle(s * t4 - g.offsets[3]),
    );
    let violation = fit_limits(model, &mut q);
    IkSolution {
        q,
        branch,
        pitch,
        violation,
    }
}

/// Solve one branch, given the geometry. `Err(miss)` when unreachable.
#[inline]
fn solve_branch(
    model: &ArmModel,
    g: &Geometry,
    target: &TipTarget,
    branch: Branch,
) -> Result<IkSolution, f64> {
    let pre = prepare(target);
    let pl = solve_base(g, &pre, target.position.z, branch.base)?;
    Ok(solve_elbow(model, g, &pl, target.pitch, branch))
}

fn check_target(target: &TipTarget) -> Result<(), Error> {
    check_finite(target.position.as_slice(), "target position")?;
    check_finite(&[target.pitch], "target pitch")
}

/// Every closed-form solution for a tip position and pitch: up to four, in the order of
/// [`Branch::ALL`], each marked valid or not for the joint limits. Branches that cannot
/// reach the target are left out; when none can, the error says by how much the target
/// misses the workspace.
pub fn ik_all(model: &ArmModel, target: &TipTarget) -> Result<IkSolutions, Error> {
    check_target(target)?;
    let g = geometry(model)?;
    let mut out = IkSolutions::new();
    let miss = push_branches(model, &g, target, &mut out);
    if out.is_empty() {
        return Err(Error::Unreachable { miss });
    }
    Ok(out)
}

/// Push every reachable branch; return the smallest miss of the unreachable ones.
fn push_branches(model: &ArmModel, g: &Geometry, target: &TipTarget, out: &mut IkSolutions) -> f64 {
    let pre = prepare(target);
    let mut miss = f64::INFINITY;
    for base in [Base::Front, Base::Flipped] {
        match solve_base(g, &pre, target.position.z, base) {
            Ok(pl) => {
                for elbow in [Elbow::Up, Elbow::Down] {
                    out.push(solve_elbow(
                        model,
                        g,
                        &pl,
                        target.pitch,
                        Branch { base, elbow },
                    ));
                }
            }
            Err(m) => miss = miss.min(m),
        }
    }
    miss
}

/// The solution of one branch. It may lie outside the joint limits: check
/// [`IkSolution::valid`].
pub fn ik_branch(
    model: &ArmModel,
    target: &TipTarget,
    branch: Branch,
) -> Result<IkSolution, Error> {
    check_target(target)?;
    let g = geometry(model)?;
    solve_branch(model, &g, target, branch).map_err(|miss| Error::Unreachable { miss })
}

/// The solution inside the joint limits that is closest to `q_ref` (sum of squared wrapped
/// angle differences). If every reachable solution violates a limit, the error names the
/// violation of the closest one.
pub fn ik_closest(
    model: &ArmModel,
    target: &TipTarget,
    q_ref: &Joints,
) -> Result<IkSolution, Error> {
    check_finite(q_ref.as_slice(), "reference configuration")?;
    let sols = ik_all(model, target)?;
    closest_of(&sols, q_ref)
}

fn distance(a: &Joints, b: &Joints) -> f64 {
    (0..4)
        .map(|i| {
            let d = angle_diff(a[i], b[i]);
            d * d
        })
        .sum()
}

fn closest_of(sols: &IkSolutions, q_ref: &Joints) -> Result<IkSolution, Error> {
    let pick = |valid_only: bool| {
        sols.iter()
            .filter(|s| !valid_only || s.is_valid())
            .min_by(|a, b| distance(&a.q, q_ref).total_cmp(&distance(&b.q, q_ref)))
            .copied()
    };
    match pick(true) {
        Some(s) => Ok(s),
        None => match pick(false).and_then(|s| s.violation) {
            Some(v) => Err(v.into()),
            None => Err(Error::Numerical {
                what: "IK branch selection",
            }),
        },
    }
}

/// The assignment's form of problem 2: the tip position `o4` (m) and only the
/// z-component of the stylus direction x4 (dimensionless, in [-1, 1]). Both pitches with
/// that sine are solved (`asin(x4z)` and `pi - asin(x4z)`, the stylus pointing away from or
/// towards the base), so up to eight solutions come back.
pub fn ik_o4_x4z(model: &ArmModel, o4: &Vector3<f64>, x4z: f64) -> Result<IkSolutions, Error> {
    check_finite(o4.as_slice(), "target position")?;
    check_finite(&[x4z], "x4 z-component")?;
    if !(-1.0..=1.0).contains(&x4z) {
        return Err(Error::InvalidInput {
            what: "x4 z-component",
            reason: "it is a component of a unit vector: give a value in [-1, 1]",
        });
    }
    let g = geometry(model)?;
    let phi = asin(x4z);
    let mut out = IkSolutions::new();
    let mut miss = push_branches(
        model,
        &g,
        &TipTarget {
            position: *o4,
            pitch: phi,
        },
        &mut out,
    );
    let phi2 = wrap_angle(PI - phi);
    if phi2 != phi {
        let m2 = push_branches(
            model,
            &g,
            &TipTarget {
                position: *o4,
                pitch: phi2,
            },
            &mut out,
        );
        miss = miss.min(m2);
    }
    if out.is_empty() {
        return Err(Error::Unreachable { miss });
    }
    Ok(out)
}

/// The pitch range a point can be touched with is not closed-form in general; this helper
/// tells whether a target is reachable at all (some branch inside the limits).
#[must_use]
pub fn reachable(model: &ArmModel, target: &TipTarget) -> bool {
    ik_all(model, target).is_ok_and(|s| s.iter().any(IkSolution::is_valid))
}
