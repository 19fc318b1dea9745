//! The Lagrangian terms of arms in the closed-form family (a base joint with twist
//! `alpha1 = +-pi/2`, then three parallel joints with `alpha = d = 0`, as the DTU arm),
//! computed in frame 1, the plane the last three joints move in.
//!
//! D, C and g do not depend on the base angle q1 (the whole arm turns rigidly about z0), and
//! every quantity they are made of is a dot or cross product, unchanged when all vectors
//! are expressed in frame 1 instead of the base frame. There the joint axes 2..4 are all
//! `e_z`, the base axis is the constant `(0, s, 0)` (`s = sin alpha1`), the links turn by
//! the plane angles `phi2 = theta2`, `phi3 = theta2 + theta3`, `phi4 = theta2 + theta3 +
//! theta4`, and the CoM Jacobian columns of joints 2..4 lie in the plane. Each entry of D
//! becomes a short closed form in the centres of mass and three components of each rotated
//! inertia, and its partial derivatives (for the Christoffel symbols) follow from
//! `d p / d theta_k = e_z x (p - o_k)` and `d phi / d theta_k = 1`. Only the sines and
//! cosines of the three plane angles are needed (none of q1 unless gravity has a horizontal
//! component).
//!
//! [`crate::dynamics::general`] computes the same terms for any DH chain; tests hold the two
//! to rounding on random models of the family.

use core::f64::consts::FRAC_PI_2;

use nalgebra::{Matrix4, Vector3};

use crate::fk::Kinematics;
use crate::math::{Lanes, sin_cos};
use crate::model::{ArmModel, Joints};

/// The geometry of a model of the family; `None` from [`Family::of`] for other models.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Family {
    /// `sin alpha1`, +-1.
    pub(crate) s: f64,
    a1: f64,
    /// a2, a3 (a4 is not needed: the last origin carries no joint).
    a: [f64; 2],
}

impl Family {
    #[inline]
    pub(crate) fn of(model: &ArmModel) -> Option<Family> {
        let dh = &model.dh;
        let s = if dh[0].alpha == FRAC_PI_2 {
            1.0
        } else if dh[0].alpha == -FRAC_PI_2 {
            -1.0
        } else {
            return None;
        };
        if dh[1..].iter().any(|r| r.alpha != 0.0 || r.d != 0.0) {
            return None;
        }
        Some(Family {
            s,
            a1: dh[0].a,
            a: [dh[1].a, dh[2].a],
        })
    }
}

/// Cosines and sines of the plane angles phi2, phi3, phi4 (the rotations of frames 2..4
/// about z1, relative to frame 1).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlaneAngles {
    pub(crate) c: [f64; 3],
    pub(crate) s: [f64; 3],
}

impl PlaneAngles {
    /// From the joint angles (three `sin_cos` calls).
    #[inline]
    pub(crate) fn from_q(model: &ArmModel, q: &Joints) -> PlaneAngles {
        let mut phi = 0.0;
        let mut c = [0.0; 3];
        let mut s = [0.0; 3];
        for k in 0..3 {
            phi += q[k + 1] + model.dh[k + 1].theta_offset;
            (s[k], c[k]) = sin_cos(phi);
        }
        PlaneAngles { c, s }
    }

    /// From the joints' sines and cosines (offsets included), by angle addition.
    #[inline]
    pub(crate) fn from_joint_trig(t: &[(f64, f64); 4]) -> PlaneAngles {
        let (c, s) = plane_trig(t);
        PlaneAngles { c, s }
    }

    /// From computed frames: `cos phi_i = x1 . x_i`, `sin phi_i = y1 . x_i`.
    #[inline]
    pub(crate) fn from_kinematics(kin: &Kinematics) -> PlaneAngles {
        let r1 = kin.frames[1].rotation.matrix();
        let x1 = r1.column(0);
        let y1 = r1.column(1);
        let mut c = [0.0; 3];
        let mut s = [0.0; 3];
        for k in 0..3 {
            let xi = kin.frames[k + 2].rotation.matrix().column(0);
            c[k] = x1.dot(&xi);
            s[k] = y1.dot(&xi);
        }
        PlaneAngles { c, s }
    }
}

/// The cosines and sines of the plane angles from the joints' `(sin, cos)` by angle
/// addition, of one point or of several in lanes.
#[inline(always)]
pub(crate) fn plane_trig<T: Lanes>(t: &[(T, T); 4]) -> ([T; 3], [T; 3]) {
    let mut c = [t[1].1; 3];
    let mut s = [t[1].0; 3];
    for k in 1..3 {
        let (sk, ck) = t[k + 1];
        c[k] = c[k - 1] * ck - s[k - 1] * sk;
        s[k] = s[k - 1] * ck + c[k - 1] * sk;
    }
    (c, s)
}

/// The components of a link's inertia tensor about its CoM, in frame 1 axes, that the
/// terms use.
#[derive(Clone, Copy, Default)]
struct PlaneInertia<T = f64> {
    xy: T,
    xz: T,
    yy: T,
    yz: T,
    zz: T,
}

impl<T: Lanes> PlaneInertia<T> {
    /// The components of `Rz(phi) I Rz(phi)^T` for `cos phi = c`, `sin phi = s` (the
    /// tensor's off-diagonal pairs averaged).
    #[inline(always)]
    fn of(i: &nalgebra::Matrix3<f64>, c: T, s: T) -> PlaneInertia<T> {
        let (ixx, iyy, ixy) = (i[(0, 0)], i[(1, 1)], 0.5 * (i[(0, 1)] + i[(1, 0)]));
        let (ixz, iyz) = (0.5 * (i[(0, 2)] + i[(2, 0)]), 0.5 * (i[(1, 2)] + i[(2, 1)]));
        let (cc, ss, cs) = (c * c, s * s, c * s);
        PlaneInertia {
            xy: cs * (ixx - iyy) + (cc - ss) * ixy,
            xz: c * ixz - s * iyz,
            yy: ss * ixx + cs * 2.0 * ixy + cc * iyy,
            yz: s * ixz + c * iyz,
            zz: T::splat(i[(2, 2)]),
        }
    }
}

/// Every link's CoM (frame 1), its levers and rotated inertia.
#[derive(Clone, Copy)]
struct Terms {
    /// CoM x + a1 (distance from the base axis along x1) and z of each link.
    px_a1: [f64; 4],
    pz: [f64; 4],
    /// `r[l][j]`: in-plane vector from the origin of frame j (on joint j+1's axis) to link
    /// l's CoM, for 1 <= j <= l.
    r: [[[f64; 2]; 4]; 4],
    inertia: [PlaneInertia; 4],
    mass: [f64; 4],
}

/// The origins o1 = 0, o2, o3 and frame 4's, in the plane (`o[k]` is frame k+1's).
#[inline(always)]
pub(crate) fn origins(f: &Family, model: &ArmModel, a: &PlaneAngles) -> [[f64; 2]; 4] {
    origins_of(f, model, &a.c, &a.s)
}

/// Link l's CoM in the plane (x, y; its z is the CoM's own z).
#[inline(always)]
fn centre(model: &ArmModel, a: &PlaneAngles, o: &[[f64; 2]; 4], l: usize) -> (f64, f64) {
    let (c, s) = if l == 0 {
        (1.0, 0.0)
    } else {
        (a.c[l - 1], a.s[l - 1])
    };
    let com = &model.links[l].com;
    (
        o[l][0] + c * com.x - s * com.y,
        o[l][1] + s * com.x + c * com.y,
    )
}

#[inline(always)]
fn terms(f: &Family, model: &ArmModel, a: &PlaneAngles) -> Terms {
    let o = origins(f, model, a);
    let mut t = Terms {
        px_a1: [0.0; 4],
        pz: [0.0; 4],
        r: [[[0.0; 2]; 4]; 4],
        inertia: [PlaneInertia::default(); 4],
        mass: [0.0; 4],
    };
    for l in 0..4 {
        let link = &model.links[l];
        let (c, s) = if l == 0 {
            (1.0, 0.0)
        } else {
            (a.c[l - 1], a.s[l - 1])
        };
        let (px, py) = centre(model, a, &o, l);
        t.px_a1[l] = px + f.a1;
        t.pz[l] = link.com.z;
        for j in 1..=l {
            let oj = if j == 1 { [0.0, 0.0] } else { o[j - 1] };
            t.r[l][j] = [px - oj[0], py - oj[1]];
        }
        t.inertia[l] = PlaneInertia::of(&link.inertia, c, s);
        t.mass[l] = link.mass;
    }
    t
}

#[inline(always)]
fn dot2<T: Lanes>(a: &[T; 2], b: &[T; 2]) -> T {
    a[0] * b[0] + a[1] * b[1]
}

/// `a_x b_y - a_y b_x = (e_z x a) . b`.
#[inline(always)]
fn cross2<T: Lanes>(a: &[T; 2], b: &[T; 2]) -> T {
    a[0] * b[1] - a[1] * b[0]
}

#[inline]
fn upper_to_matrix(u: &[[f64; 4]; 4]) -> Matrix4<f64> {
    Matrix4::from_fn(|a, b| if a <= b { u[a][b] } else { u[b][a] })
}

/// The upper triangle of D: link l adds
/// `D11 = m ((px + a1)^2 + pz^2) + Iyy`, `D1j = s (Iyz - m pz r_j,y)`,
/// `Djk = m r_j . r_k + Izz` (j, k >= 2).
#[inline]
fn mass_upper(f: &Family, t: &Terms) -> [[f64; 4]; 4] {
    let mut d = [[0.0; 4]; 4];
    for l in 0..4 {
        let m = t.mass[l];
        let i = &t.inertia[l];
        let r = &t.r[l];
        d[0][0] += m * (t.px_a1[l] * t.px_a1[l] + t.pz[l] * t.pz[l]) + i.yy;
        for j in 1..=l {
            d[0][j] += f.s * (i.yz - m * t.pz[l] * r[j][1]);
            for k in j..=l {
                d[j][k] += m * dot2(&r[j], &r[k]) + i.zz;
            }
        }
    }
    d
}

/// `dD/dtheta_k` for k = 2..4 (index k - 1 here; `dD/dq1 = 0`), upper triangles.
/// With `d p / d theta_k = e_z x r_k` and `d r_j / d theta_k = e_z x r_max(j,k)`:
/// `dD11 = 2 (Ixy - m (px + a1) r_k,y)`, `dD1j = s (Ixz - m pz r_max(j,k),x)`,
/// `dDjl = m ((e_z x r_max(j,k)) . r_l + r_j . (e_z x r_max(l,k)))`.
#[inline]
fn mass_derivatives_upper(f: &Family, t: &Terms) -> [[[f64; 4]; 4]; 3] {
    let mut dd = [[[0.0; 4]; 4]; 3];
    for l in 1..4 {
        let m = t.mass[l];
        let i = &t.inertia[l];
        let r = &t.r[l];
        for k in 1..=l {
            let dk = &mut dd[k - 1];
            dk[0][0] += 2.0 * (i.xy - m * t.px_a1[l] * r[k][1]);
            for j in 1..=l {
                let rjk = &r[j.max(k)];
                dk[0][j] += f.s * (i.xz - m * t.pz[l] * rjk[0]);
                for n in j..=l {
                    dk[j][n] += m * (cross2(rjk, &r[n]) + cross2(&r[n.max(k)], &r[j]));
                }
            }
        }
    }
    dd
}

/// D(q), kg m^2.
#[inline]
pub(crate) fn mass_matrix(f: &Family, model: &ArmModel, a: &PlaneAngles) -> Matrix4<f64> {
    upper_to_matrix(&mass_upper(f, &terms(f, model, a)))
}

/// The Christoffel form `c_kj = 1/2 sum_i (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k) q'_i`
/// from the analytic derivatives, contracted with q' first:
/// `C = 1/2 (D' + H - H^T)` with `D' = sum_i dD/dq_i q'_i`, `H[k][j] = (dD/dq_j q')_k`.
#[inline]
fn coriolis_of(dd: &[[[f64; 4]; 4]; 3], qd: &Joints) -> Matrix4<f64> {
    let full: [Matrix4<f64>; 3] = core::array::from_fn(|k| upper_to_matrix(&dd[k]));
    let mut ddot = Matrix4::zeros();
    let mut h = Matrix4::zeros();
    for k in 0..3 {
        ddot += full[k] * qd[k + 1];
        h.set_column(k + 1, &(full[k] * qd));
    }
    (ddot + h - h.transpose()) * 0.5
}

/// C(q, q'), N m s.
#[inline]
pub(crate) fn coriolis_matrix(
    f: &Family,
    model: &ArmModel,
    a: &PlaneAngles,
    qd: &Joints,
) -> Matrix4<f64> {
    coriolis_of(&mass_derivatives_upper(f, &terms(f, model, a)), qd)
}

/// A base-frame vector `v` in frame 1, `R01^T v`, given `(sin, cos)` of joint 1's angle
/// (offset included): `Rx(alpha1)^T Rz(theta1)^T v` with `cos alpha1 = 0`.
#[inline(always)]
pub(crate) fn in_plane_frame(f: &Family, v: &Vector3<f64>, trig: (f64, f64)) -> Vector3<f64> {
    Vector3::from(in_plane(f, [v.x, v.y, v.z], trig))
}

/// [`in_plane_frame`] of one vector or of several in lanes.
#[inline(always)]
pub(crate) fn in_plane<T: Lanes>(f: &Family, v: [T; 3], (s1, c1): (T, T)) -> [T; 3] {
    let (u, w) = (c1 * v[0] + s1 * v[1], c1 * v[1] - s1 * v[0]);
    [u, v[2] * f.s, -(w * f.s)]
}

/// Gravity in frame 1: `R01^T gravity`. Needs q1 only for a horizontal component.
#[inline]
fn plane_gravity(f: &Family, model: &ArmModel, q1: f64) -> Vector3<f64> {
    let g = &model.gravity;
    let trig = if g.x == 0.0 && g.y == 0.0 {
        (0.0, 1.0)
    } else {
        sin_cos(q1 + model.dh[0].theta_offset)
    };
    in_plane_frame(f, g, trig)
}

/// `g_j = -z_j . (W_j x gravity)` with `W_j = sum_{l >= j} m_l (p_l - o_j)`, in frame 1:
/// for joints 2..4 the in-plane components of the mass moments, accumulated from the tip.
#[inline]
pub(crate) fn gravity(f: &Family, model: &ArmModel, a: &PlaneAngles, q1: f64) -> Joints {
    gravity_in_plane(f, model, a, &plane_gravity(f, model, q1))
}

/// [`gravity`] with gravity already in frame 1 (`gp`).
#[inline]
pub(crate) fn gravity_in_plane(
    f: &Family,
    model: &ArmModel,
    a: &PlaneAngles,
    gp: &Vector3<f64>,
) -> Joints {
    let o = origins(f, model, a);
    let mut tau = Joints::zeros();
    let (mut sx, mut sy, mut mass) = (0.0, 0.0, 0.0);
    for j in (1..4).rev() {
        let m = model.links[j].mass;
        let (px, py) = centre(model, a, &o, j);
        sx += m * px;
        sy += m * py;
        mass += m;
        let (wx, wy) = (sx - mass * o[j - 1][0], sy - mass * o[j - 1][1]);
        tau[j] = wy * gp.x - wx * gp.y;
    }
    // Joint 1 about z0 = (0, s, 0) through (-a1, ., 0): only a horizontal gravity component
    // acts on it.
    if gp.x != 0.0 || gp.z != 0.0 {
        let m0 = model.links[0].mass;
        let (px0, _) = centre(model, a, &o, 0);
        let w0x = sx + m0 * px0 + (mass + m0) * f.a1;
        let w0z = model.links.iter().map(|l| l.mass * l.com.z).sum::<f64>();
        tau[0] = -f.s * (w0z * gp.x - w0x * gp.z);
    }
    tau
}

/// D, C and g sharing one pass over the links.
#[inline]
pub(crate) fn lagrangian(
    f: &Family,
    model: &ArmModel,
    a: &PlaneAngles,
    q: &Joints,
    qd: &Joints,
) -> (Matrix4<f64>, Matrix4<f64>, Joints) {
    let t = terms(f, model, a);
    (
        upper_to_matrix(&mass_upper(f, &t)),
        coriolis_of(&mass_derivatives_upper(f, &t), qd),
        gravity(f, model, a, q[0]),
    )
}

/// Recursive Newton-Euler inverse dynamics with every vector in frame 1 (the same
/// recursion as [`crate::rnea`], without a rotation per link): link l turns with
/// `w = (0, s q1', phi_l')` and `w' = (s q1' phi_l', s q1'', phi_l'')`, its origins and
/// centre of mass lie at known points of the plane (z = the CoM's own z), and only the
/// z components of the moments about the parallel axes (joints 2..4) and the y components
/// about the base axis `(0, s, 0)` are needed. `gp` is gravity in frame 1.
#[inline]
pub(crate) fn inverse_dynamics(
    f: &Family,
    model: &ArmModel,
    a: &PlaneAngles,
    gp: &Vector3<f64>,
    qd: &Joints,
    qdd: &Joints,
) -> Joints {
    let state = Motion {
        qd: [qd[0], qd[1], qd[2], qd[3]],
        qdd: [qdd[0], qdd[1], qdd[2], qdd[3]],
        gravity: [gp.x, gp.y, gp.z],
    };
    let (tau, _) = newton_euler::<false, f64>(f, model, &a.c, &a.s, &state);
    Joints::from(tau)
}

/// The joint rates and accelerations and gravity in frame 1 of one point (or, in SIMD
/// lanes, of several).
#[derive(Clone, Copy)]
pub(crate) struct Motion<T> {
    pub(crate) qd: [T; 4],
    pub(crate) qdd: [T; 4],
    pub(crate) gravity: [T; 3],
}

/// Inverse dynamics and the gravity torques g(q) of [`gravity_in_plane`] in one pass (the
/// links' weights `-m gp` are a part of the forces the recursion computes anyway), for
/// the plane angles' cosines `c` and sines `s`; lanes side by side when `T` is a SIMD
/// vector. Returns `(tau, g)`, `g` zero unless `G`.
#[inline(always)]
pub(crate) fn newton_euler<const G: bool, T: Lanes>(
    f: &Family,
    model: &ArmModel,
    c: &[T; 3],
    sn: &[T; 3],
    m: &Motion<T>,
) -> ([T; 4], [T; 4]) {
    let s = f.s;
    let zero = T::splat(0.0);
    let o = origins_of(f, model, c, sn);
    let (wy, dwy) = (m.qd[0] * s, m.qdd[0] * s);
    let mut ne = NewtonEuler {
        wy,
        dwy,
        wz: zero,
        dwz: zero,
        acc: [-m.gravity[0], -m.gravity[1], -m.gravity[2]],
        pivot: [T::splat(-f.a1), T::splat(-s * model.dh[0].d)],
        a1: f.a1,
        gravity: m.gravity,
    };
    // Written out link by link (a loop keeps its arrays on the stack).
    let l1 = ne.link::<G>(model, &o, 0, (T::splat(1.0), zero), o[0]);
    ne.turn(m.qd[1], m.qdd[1]);
    let l2 = ne.link::<G>(model, &o, 1, (c[0], sn[0]), o[1]);
    ne.turn(m.qd[2], m.qdd[2]);
    let l3 = ne.link::<G>(model, &o, 2, (c[1], sn[1]), o[2]);
    ne.turn(m.qd[3], m.qdd[3]);
    let l4 = ne.link::<G>(model, &o, 3, (c[2], sn[2]), o[3]);
    // Back from the tip: about the axis through o_j, subtract o_j x (the forces beyond).
    let about = |oj: [T; 2], (fx, fy, mz): (T, T, T)| mz - (oj[0] * fy - oj[1] * fx);
    let sum = |x: (T, T, T), y: (T, T, T)| (x.0 + y.0, x.1 + y.1, x.2 + y.2);
    let torques = |l: [&LinkShare<T>; 4], pick: fn(&LinkShare<T>) -> Share<T>| {
        let beyond3 = pick(l[3]).0;
        let beyond2 = sum(beyond3, pick(l[2]).0);
        let beyond1 = sum(beyond2, pick(l[1]).0);
        [
            (pick(l[0]).1 + pick(l[1]).1 + pick(l[2]).1 + pick(l[3]).1) * s,
            beyond1.2,
            about(o[1], beyond2),
            about(o[2], beyond3),
        ]
    };
    let links = [&l1, &l2, &l3, &l4];
    let tau = torques(links, |l| (l.plane, l.base));
    let g = if G {
        torques(links, |l| (l.weight_plane, l.weight_base))
    } else {
        [zero; 4]
    };
    (tau, g)
}

/// [`origins`] for the cosines and sines of the plane angles in lanes.
#[inline(always)]
pub(crate) fn origins_of<T: Lanes>(
    f: &Family,
    model: &ArmModel,
    c: &[T; 3],
    s: &[T; 3],
) -> [[T; 2]; 4] {
    let zero = T::splat(0.0);
    let mut o = [[zero; 2]; 4];
    for k in 0..2 {
        o[k + 1] = [o[k][0] + c[k] * f.a[k], o[k][1] + s[k] * f.a[k]];
    }
    let last = model.dh[3].a;
    o[3] = [o[2][0] + c[2] * last, o[2][1] + s[2] * last];
    o
}

/// The outward recursion of [`newton_euler`]: the angular velocity `(0, wy, wz)` and
/// acceleration `(wy wz, dwy, dwz)` of the current link, and the acceleration of its
/// pivot (the point of its joint's axis in the plane).
struct NewtonEuler<T> {
    wy: T,
    dwy: T,
    wz: T,
    dwz: T,
    acc: [T; 3],
    pivot: [T; 2],
    a1: f64,
    /// Gravity in frame 1.
    gravity: [T; 3],
}

/// A link's `(force x, force y, moment about z through o1)` and moment about the base axis.
type Share<T> = ((T, T, T), T);

/// One link's share of the torques: `plane` = (force x, force y, moment about the z axis
/// through o1), `base` = its moment about the base axis (before the sign `s`).
struct LinkShare<T> {
    plane: (T, T, T),
    base: T,
    /// The same for the link's weight alone (with `G`).
    weight_plane: (T, T, T),
    weight_base: T,
}

impl<T: Lanes> NewtonEuler<T> {
    /// `dw x r + w x (w x r)`; with `w_x = 0` and `dw_x = w_y w_z` it is
    /// `(-(wy^2 + wz^2) rx - dwz ry + dwy rz, dwz rx - wz^2 ry,
    /// -dwy rx + 2 wy wz ry - wy^2 rz)`.
    #[inline(always)]
    fn rigid(&self, r: [T; 3]) -> [T; 3] {
        let (wy, wz) = (self.wy, self.wz);
        let (wy2, wz2) = (wy * wy, wz * wz);
        [
            -(wy2 + wz2) * r[0] - self.dwz * r[1] + self.dwy * r[2],
            self.dwz * r[0] - wz2 * r[1],
            wy * wz * r[1] * 2.0 - self.dwy * r[0] - wy2 * r[2],
        ]
    }

    /// The next joint (parallel, about e_z) turns at `qd` with `qdd`.
    #[inline(always)]
    fn turn(&mut self, qd: T, qdd: T) {
        self.wz = self.wz + qd;
        self.dwz = self.dwz + qdd;
    }

    /// Link `l`, turned by `(cos, sin)` of its plane angle, with its far origin at `next`;
    /// moves the pivot there.
    #[inline(always)]
    fn link<const G: bool>(
        &mut self,
        model: &ArmModel,
        o: &[[T; 2]; 4],
        l: usize,
        (c, sn): (T, T),
        next: [T; 2],
    ) -> LinkShare<T> {
        let link = &model.links[l];
        let com = &link.com;
        let (px, py) = (
            o[l][0] + c * com.x - sn * com.y,
            o[l][1] + sn * com.x + c * com.y,
        );
        let pz = T::splat(com.z);
        let r = self.rigid([px - self.pivot[0], py - self.pivot[1], pz]);
        let m = link.mass;
        let acc = self.acc;
        let force = [
            (acc[0] + r[0]) * m,
            (acc[1] + r[1]) * m,
            (acc[2] + r[2]) * m,
        ];
        // N = I dw + w x (I w) with dw_x = wy wz: its y and z components.
        let i = PlaneInertia::of(&link.inertia, c, sn);
        let (wy, wz) = (self.wy, self.wz);
        let ny = (i.xy * wy * 2.0 + i.xz * wz) * wz + i.yy * self.dwy + i.yz * self.dwz;
        let nz = i.zz * self.dwz + i.yz * self.dwy - i.xy * wy * wy;
        if l < 3 {
            let r = self.rigid([
                next[0] - self.pivot[0],
                next[1] - self.pivot[1],
                T::splat(0.0),
            ]);
            self.acc = [acc[0] + r[0], acc[1] + r[1], acc[2] + r[2]];
            self.pivot = next;
        }
        let zero = T::splat(0.0);
        let (weight_plane, weight_base) = if G {
            // The force that holds the weight up: -m g.
            let w = [
                self.gravity[0] * -m,
                self.gravity[1] * -m,
                self.gravity[2] * -m,
            ];
            (
                (w[0], w[1], px * w[1] - py * w[0]),
                pz * w[0] - (px + self.a1) * w[2],
            )
        } else {
            ((zero, zero, zero), zero)
        };
        LinkShare {
            plane: (force[0], force[1], nz + px * force[1] - py * force[0]),
            base: ny + pz * force[0] - (px + self.a1) * force[2],
            weight_plane,
            weight_base,
        }
    }
}

/// The stylus tip of an arm of the family in frame 1 and its levers about the joint axes:
/// enough for the tip's position, the Gram matrix of the stylus Jacobian and `J^T F`
/// without the frames or the 6x4 Jacobian. In frame 1 the Jacobian's columns are
/// `(s Z, 0, -s X; 0, s, 0)` for the base joint (X, Z: the tip from the base axis) and
/// `(-r_y, r_x, 0; 0, 0, 1)` for joints 2..4 (r: the tip from the joint's axis, in the
/// plane); rotating all rows alike leaves `J^T J` and `J^T F` unchanged.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StylusLevers<T = f64> {
    s: f64,
    /// The tip in frame 1.
    p: [T; 3],
    /// The tip's x from the base axis (`p_x + a1`).
    x0: T,
    /// In-plane vectors from the axes of joints 2..4 (through o1, o2, o3) to the tip.
    r: [[T; 2]; 3],
}

impl<T: Lanes> StylusLevers<T> {
    /// The levers for the plane angles' cosines `c` and sines `sn`, with the origins of
    /// frames 1..4 (in the plane) given; one point or several in lanes.
    #[inline(always)]
    pub(crate) fn with_origins(
        f: &Family,
        model: &ArmModel,
        c: &[T; 3],
        sn: &[T; 3],
        o: &[[T; 2]; 4],
    ) -> StylusLevers<T> {
        let t = &model.tool.translation.vector;
        let (c, s) = (c[2], sn[2]);
        let p = [
            o[3][0] + c * t.x - s * t.y,
            o[3][1] + s * t.x + c * t.y,
            T::splat(t.z),
        ];
        StylusLevers {
            s: f.s,
            p,
            x0: p[0] + f.a1,
            r: core::array::from_fn(|k| [p[0] - o[k][0], p[1] - o[k][1]]),
        }
    }

    /// The tip in the base frame: `o1 + R01 p` with `(sin, cos)` of joint 1's angle
    /// (offset included), `R01`'s columns `(c1, s1, 0)`, `(0, 0, s)`, `(s s1, -s c1, 0)`.
    #[inline(always)]
    pub(crate) fn tip_in_base(&self, model: &ArmModel, (s1, c1): (T, T)) -> [T; 3] {
        let sz = self.p[2] * self.s;
        [
            self.x0 * c1 + sz * s1,
            self.x0 * s1 - sz * c1,
            self.p[1] * self.s + model.dh[0].d,
        ]
    }

    /// `J^T J` with the linear rows in millimetres (see [`crate::plan::condition_mm`]).
    #[inline(always)]
    pub(crate) fn gram_mm(&self) -> crate::plan::Gram<T> {
        let r = &self.r;
        let pz = self.p[2];
        let g = |j: usize, k: usize| dot2(&r[j], &r[k]) * 1.0e6 + 1.0;
        crate::plan::Gram {
            g00: (self.x0 * self.x0 + pz * pz) * 1.0e6 + 1.0,
            off: core::array::from_fn(|k| pz * (-1.0e6 * self.s) * r[k][1]),
            block: [g(0, 0), g(0, 1), g(0, 2), g(1, 1), g(1, 2), g(2, 2)],
        }
    }

    /// `J^T F` of the linear rows for a force given in frame 1, N m.
    #[inline(always)]
    pub(crate) fn transpose_times(&self, force: &[T; 3]) -> [T; 4] {
        let fp = [force[0], force[1]];
        let r = &self.r;
        [
            (self.p[2] * force[0] - self.x0 * force[2]) * self.s,
            cross2(&r[0], &fp),
            cross2(&r[1], &fp),
            cross2(&r[2], &fp),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fk::{forward, joint_trig};
    use crate::jacobian::jacobian_stylus;
    use crate::model::Pose;
    use nalgebra::{Rotation3, Translation3};
    use rand::{Rng, SeedableRng, rngs::StdRng};

    fn close(what: &str, got: &[f64], want: &[f64], rel: f64) {
        let scale = want.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() <= rel * scale, "{what}: {got:?} vs {want:?}");
        }
    }

    /// A random arm of the family: either base twist (by `n`), random base offsets, joint
    /// offsets, lengths, centres of mass, full inertia tensors and a tool off the plane.
    fn random_arm(r: &mut StdRng, n: usize) -> ArmModel {
        let mut m = ArmModel::dtu();
        m.dh[0].alpha = if n % 2 == 0 { FRAC_PI_2 } else { -FRAC_PI_2 };
        m.dh[0].a = r.random_range(-0.05..0.05);
        m.dh[0].d = r.random_range(0.0..0.1);
        for row in &mut m.dh {
            row.theta_offset = r.random_range(-1.0..1.0);
            row.a = r.random_range(0.02..0.2);
        }
        for link in &mut m.links {
            link.com = Vector3::from_fn(|_, _| r.random_range(-0.05..0.05));
            let a = nalgebra::Matrix3::from_fn(|_, _| r.random_range(-0.01..0.01));
            link.inertia = a * a.transpose();
        }
        let t = Vector3::from_fn(|_, _| r.random_range(-0.03..0.03));
        m.tool = Pose::from_parts(Translation3::from(t), Rotation3::identity());
        m
    }

    /// Four states in SIMD lanes give each state's scalar results bit for bit, and the
    /// fused gravity torques equal [`gravity_in_plane`].
    #[test]
    fn lanes_equal_one_state_at_a_time() {
        use wide::f64x4;
        let mut r = StdRng::seed_from_u64(42);
        for n in 0..100 {
            let m = random_arm(&mut r, n);
            let f = Family::of(&m).unwrap();
            let states: [(PlaneAngles, Motion<f64>); 4] = core::array::from_fn(|_| {
                let q = Joints::from_fn(|_, _| r.random_range(-3.0..3.0));
                let a = PlaneAngles::from_q(&m, &q);
                let g = Vector3::from_fn(|_, _| r.random_range(-10.0..10.0));
                let motion = Motion {
                    qd: core::array::from_fn(|_| r.random_range(-5.0..5.0)),
                    qdd: core::array::from_fn(|_| r.random_range(-20.0..20.0)),
                    gravity: [g.x, g.y, g.z],
                };
                (a, motion)
            });
            let lane = |get: &dyn Fn(usize) -> f64| f64x4::new(core::array::from_fn(get));
            let c = core::array::from_fn(|k| lane(&|i| states[i].0.c[k]));
            let sn = core::array::from_fn(|k| lane(&|i| states[i].0.s[k]));
            let motion = Motion {
                qd: core::array::from_fn(|j| lane(&|i| states[i].1.qd[j])),
                qdd: core::array::from_fn(|j| lane(&|i| states[i].1.qdd[j])),
                gravity: core::array::from_fn(|k| lane(&|i| states[i].1.gravity[k])),
            };
            let (tau4, g4) = newton_euler::<true, f64x4>(&f, &m, &c, &sn, &motion);
            for (i, (a, mo)) in states.iter().enumerate() {
                let (tau, g) = newton_euler::<true, f64>(&f, &m, &a.c, &a.s, mo);
                for j in 0..4 {
                    assert_eq!(tau4[j].to_array()[i].to_bits(), tau[j].to_bits());
                    assert_eq!(g4[j].to_array()[i].to_bits(), g[j].to_bits());
                }
                let gp = Vector3::from(mo.gravity);
                let want = gravity_in_plane(&f, &m, a, &gp);
                close("fused gravity", &g, want.as_slice(), 1e-12);
            }
        }
    }

    /// The levers' tip, Gram matrix and `J^T F` equal those of the frames and the 6x4
    /// stylus Jacobian, for random arms of the family with tools off the arm's plane.
    #[test]
    fn stylus_levers_equal_the_frames_and_the_jacobian() {
        let mut r = StdRng::seed_from_u64(41);
        for n in 0..300 {
            let m = random_arm(&mut r, n);
            let f = Family::of(&m).unwrap();
            let q = Joints::from_fn(|_, _| r.random_range(-3.0..3.0));
            let trig = joint_trig(&m, &q);
            let a = PlaneAngles::from_joint_trig(&trig);
            let lev = StylusLevers::with_origins(&f, &m, &a.c, &a.s, &origins(&f, &m, &a));
            let kin = forward(&m, &q);
            let tip = kin.stylus(&m).translation.vector;
            close("tip", &lev.tip_in_base(&m, trig[0]), tip.as_slice(), 1e-14);
            let j = jacobian_stylus(&m, &kin);
            let want = crate::plan::Gram::of_jacobian(&j);
            let got = lev.gram_mm();
            let flat = |g: &crate::plan::Gram| {
                let mut v = [0.0; 10];
                v[0] = g.g00;
                v[1..4].copy_from_slice(&g.off);
                v[4..].copy_from_slice(&g.block);
                v
            };
            close("Gram", &flat(&got), &flat(&want), 1e-13);
            let force = Vector3::from_fn(|_, _| r.random_range(-2.0..2.0));
            let want = j.fixed_view::<3, 4>(0, 0).transpose() * force;
            let got = lev.transpose_times(&in_plane_frame(&f, &force, trig[0]).into());
            close("J^T F", &got, want.as_slice(), 1e-13);
        }
    }
}
