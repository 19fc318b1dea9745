//! Lagrangian dynamics (problem 10): the mass matrix D(q) from the centre-of-mass
//! Jacobians and the rotated inertias, the Coriolis matrix C(q, q') from the Christoffel
//! symbols of D with analytic derivatives, the gravity vector g(q) from the potential
//! energy, inverse and forward dynamics, energies, and a fixed-step RK4 integrator.
//!
//! The equation of motion is `D(q) q'' + C(q, q') q' + g(q) = tau`, all in SI units (rad,
//! rad/s, rad/s^2, kg m^2, N m). The recursive Newton-Euler algorithm in [`crate::rnea`] is
//! independent code for the same left-hand side; the two agree to rounding.
//!
//! ```
//! use arm_core::{ArmModel, Joints, forward, dynamics::{gravity, inverse_dynamics}};
//! let m = ArmModel::dtu();
//! let q = Joints::new(0.2, 1.4, -1.6, 0.2);
//! let kin = forward(&m, &q);
//! let tau = inverse_dynamics(&m, &kin, &Joints::zeros(), &Joints::zeros());
//! // At rest the joints carry the weight of the arm only.
//! assert!((tau - gravity(&m, &kin)).norm() < 1e-15);
//! ```

use nalgebra::{Cholesky, Matrix4, Vector3};

use crate::error::{Error, check_finite};
use crate::fk::{Kinematics, forward};
use crate::model::{ArmModel, Joints};
use crate::planar::{self, Family, PlaneAngles};
use crate::rnea::{dynamics_trig, rnea, rnea_trig};

/// The 4x4 mass (inertia) matrix D(q), kg m^2; symmetric positive definite.
pub type MassMatrix = Matrix4<f64>;

/// The AX-12A's stall torque at 12 V, N m (`spec/ARM.md`).
pub const AX12A_STALL_TORQUE: f64 = 1.5;

/// Per-link quantities the Lagrangian terms share: CoM positions and Jacobians, rotated
/// inertias, all in the base frame.
#[derive(Clone, Copy)]
struct ComTerms {
    /// Joint axes z0..z3 (joint j turns about `z[j]`).
    z: [Vector3<f64>; 4],
    /// Joint origins o0..o3.
    o: [Vector3<f64>; 4],
    /// Centres of mass of links 1..4, m.
    pc: [Vector3<f64>; 4],
    /// `jv[i][j]`: linear CoM Jacobian column j of link i (zero for j > i).
    jv: [[Vector3<f64>; 4]; 4],
    /// `iz[i][j] = inertia[i] * z[j]`.
    iz: [[Vector3<f64>; 4]; 4],
    mass: [f64; 4],
}

/// The joint axes z0..z3 and origins o0..o3 (joint j turns about `z[j]` through `o[j]`).
#[inline]
fn axes(kin: &Kinematics) -> ([Vector3<f64>; 4], [Vector3<f64>; 4]) {
    let z = core::array::from_fn(|j| kin.frames[j].rotation.matrix().column(2).into_owned());
    let o = core::array::from_fn(|j| kin.frames[j].translation.vector);
    (z, o)
}

#[inline]
fn com_terms(model: &ArmModel, kin: &Kinematics) -> ComTerms {
    let (z, o) = axes(kin);
    let mut pc = [Vector3::zeros(); 4];
    let mut jv = [[Vector3::zeros(); 4]; 4];
    let mut iz = [[Vector3::zeros(); 4]; 4];
    let mut mass = [0.0; 4];
    for i in 0..4 {
        let link = &model.links[i];
        let f = &kin.frames[i + 1];
        let r = f.rotation.matrix();
        pc[i] = f.translation.vector + r * link.com;
        let inertia = r * link.inertia * r.transpose();
        mass[i] = link.mass;
        for j in 0..=i {
            jv[i][j] = z[j].cross(&(pc[i] - o[j]));
            iz[i][j] = inertia * z[j];
        }
    }
    ComTerms {
        z,
        o,
        pc,
        jv,
        iz,
        mass,
    }
}

#[inline]
fn mass_matrix_of(t: &ComTerms) -> MassMatrix {
    let mut d = MassMatrix::zeros();
    for i in 0..4 {
        let m = t.mass[i];
        for a in 0..=i {
            for b in a..=i {
                d[(a, b)] += m * t.jv[i][a].dot(&t.jv[i][b]) + t.z[a].dot(&t.iz[i][b]);
            }
        }
    }
    symmetrize_upper(&mut d);
    d
}

#[inline]
fn symmetrize_upper(d: &mut MassMatrix) {
    for a in 0..4 {
        for b in 0..a {
            d[(a, b)] = d[(b, a)];
        }
    }
}

/// The mass matrix `D(q) = sum_i m_i Jv_i^T Jv_i + Jw_i^T R_i I_i R_i^T Jw_i`, kg m^2, with
/// `Jv_i`, `Jw_i` the Jacobians of link i's centre of mass. Arms of the closed-form family
/// (as the DTU arm) take the plane route (every term in frame 1, the plane of joints 2..4); [`general::mass_matrix`]
/// is the same for any DH chain.
#[must_use]
pub fn mass_matrix(model: &ArmModel, kin: &Kinematics) -> MassMatrix {
    match Family::of(model) {
        Some(f) => planar::mass_matrix(&f, model, &PlaneAngles::from_kinematics(kin)),
        None => mass_matrix_general(model, kin),
    }
}

/// [`mass_matrix`] from the joint angles (rad), with the forward kinematics it needs
/// (three `sin_cos` calls for arms of the closed-form family: D does not depend on q1).
#[must_use]
pub fn mass_matrix_at(model: &ArmModel, q: &Joints) -> MassMatrix {
    match Family::of(model) {
        Some(f) => planar::mass_matrix(&f, model, &PlaneAngles::from_q(model, q)),
        None => mass_matrix_general(model, &forward(model, q)),
    }
}

#[inline]
fn mass_matrix_general(model: &ArmModel, kin: &Kinematics) -> MassMatrix {
    // The rotational part in each link's own axes, z_a . R I R^T z_b = (R^T z_a) . I (R^T z_b):
    // no rotated inertia tensors to form.
    let (z, o) = axes(kin);
    let mut d = MassMatrix::zeros();
    for i in 0..4 {
        let link = &model.links[i];
        let f = &kin.frames[i + 1];
        let r = f.rotation.matrix();
        let pc = f.translation.vector + r * link.com;
        let mut lever = [Vector3::zeros(); 4];
        let mut local = [Vector3::zeros(); 4];
        let mut i_local = [Vector3::zeros(); 4];
        for j in 0..=i {
            lever[j] = z[j].cross(&(pc - o[j]));
            local[j] = r.tr_mul(&z[j]);
            i_local[j] = link.inertia * local[j];
        }
        for a in 0..=i {
            for b in a..=i {
                d[(a, b)] += link.mass * lever[a].dot(&lever[b]) + local[a].dot(&i_local[b]);
            }
        }
    }
    symmetrize_upper(&mut d);
    d
}

/// The partial derivatives `dD/dq_k`, k = 0..3 (kg m^2/rad), analytic: the CoM Jacobian
/// columns and the rotated inertias differentiated by the joint axes' cross products.
#[must_use]
pub fn mass_matrix_derivatives(model: &ArmModel, kin: &Kinematics) -> [MassMatrix; 4] {
    mass_matrix_derivatives_of(&com_terms(model, kin))
}

#[inline]
fn mass_matrix_derivatives_of(t: &ComTerms) -> [MassMatrix; 4] {
    let mut dd = [MassMatrix::zeros(); 4];
    for i in 0..4 {
        let m = t.mass[i];
        let jv = &t.jv[i];
        let iz = &t.iz[i];
        for (k, ddk) in dd.iter_mut().enumerate().take(i + 1) {
            let zk = t.z[k];
            // d(Jv column j)/dq_k: a joint before (or at) j turns the whole lever arm;
            // a joint after j only moves the centre of mass.
            let mut djv = [Vector3::zeros(); 4];
            // d(Jw column j)/dq_k = z_k x z_j for k < j, else 0.
            let mut djw = [Vector3::zeros(); 4];
            for j in 0..=i {
                if k <= j {
                    djv[j] = zk.cross(&jv[j]);
                    djw[j] = zk.cross(&t.z[j]);
                } else {
                    djv[j] = t.z[j].cross(&jv[k]);
                }
            }
            // d(I z_b)/dq_k = z_k x (I z_b) - I (z_k x z_b) + I djw_b, of which the
            // contributions to d(z_a . I z_b) are collected term by term below.
            let mut zk_x_iz = [Vector3::zeros(); 4];
            for b in 0..=i {
                zk_x_iz[b] = zk.cross(&iz[b]);
            }
            for a in 0..=i {
                for b in a..=i {
                    let lin = m * (djv[a].dot(&jv[b]) + jv[a].dot(&djv[b]));
                    // d(z_a^T I z_b) = dz_a . I z_b + z_a . I dz_b + z_a . dI z_b, with
                    // dI = [z_k]x I - I [z_k]x.
                    let rot = djw[a].dot(&iz[b])
                        + iz[a].dot(&djw[b])
                        + t.z[a].dot(&zk_x_iz[b])
                        + zk_x_iz[a].dot(&t.z[b]);
                    ddk[(a, b)] += lin + rot;
                }
            }
        }
    }
    for d in &mut dd {
        symmetrize_upper(d);
    }
    dd
}

/// The Christoffel form from the full derivative tensor:
/// `c_kj = 1/2 sum_i (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k) q'_i`, with `dd[i] = dD/dq_i`
/// (from [`mass_matrix_derivatives`]). [`coriolis_matrix`] computes the same matrix
/// without forming the tensor.
#[must_use]
pub fn christoffel_coriolis(dd: &[MassMatrix; 4], qd: &Joints) -> Matrix4<f64> {
    let mut c = Matrix4::zeros();
    for k in 0..4 {
        for j in 0..4 {
            let mut s = 0.0;
            for i in 0..4 {
                s += (dd[i][(k, j)] + dd[j][(k, i)] - dd[k][(i, j)]) * qd[i];
            }
            c[(k, j)] = 0.5 * s;
        }
    }
    c
}

/// The Christoffel sum contracted with `q'` before it is formed:
/// `C = 1/2 (D' + G - G^T)` with `D' = sum_i dD/dq_i q'_i` and `G_kj = d(D q')_k / dq_j`
/// (q' held fixed), both from the same analytic derivatives of the CoM Jacobians and the
/// rotated inertias as [`mass_matrix_derivatives`], but as directional derivatives: per
/// link a few prefix sums of joint axes and velocities replace the 4x4x4 tensor.
#[inline]
fn coriolis_of(t: &ComTerms, qd: &Joints) -> Matrix4<f64> {
    let z = &t.z;
    // w_lt[j] = sum_{l<j} z_l qd_l: angular velocity of the link that carries axis j.
    let mut w_lt = [Vector3::zeros(); 5];
    for j in 0..4 {
        w_lt[j + 1] = w_lt[j] + z[j] * qd[j];
    }
    // dz_j/dt
    let zd: [Vector3<f64>; 4] = core::array::from_fn(|k| w_lt[k].cross(&z[k]));
    let mut ddot = Matrix4::zeros(); // D', upper triangle
    let mut g = Matrix4::zeros(); // G
    for i in 0..4 {
        let n = i + 1;
        let m = t.mass[i];
        let jv = &t.jv[i];
        let iz = &t.iz[i];
        // v_ge[j] = sum_{j<=l<=i} Jv_l qd_l (v_ge[0] is the CoM velocity)
        let mut v_ge = [Vector3::zeros(); 5];
        for j in (0..n).rev() {
            v_ge[j] = v_ge[j + 1] + jv[j] * qd[j];
        }
        let v = v_ge[0];
        let omega = w_lt[n];
        let mut i_omega = Vector3::zeros();
        for l in 0..n {
            i_omega += iz[l] * qd[l];
        }
        let mut jvd = [Vector3::zeros(); 4]; // d(Jv_k)/dt
        let mut jxv = [Vector3::zeros(); 4]; // Jv_k x v
        let mut dv = [Vector3::zeros(); 4]; // dv/dq_j
        let mut zx_io = [Vector3::zeros(); 4]; // z_j x I omega
        let mut zx_w = [Vector3::zeros(); 4]; // z_j x omega_(<=j)
        let mut w_x_iz = [Vector3::zeros(); 4]; // omega x I z_k
        let mut w_x_z = [Vector3::zeros(); 4]; // omega x z_k
        for k in 0..n {
            jvd[k] = w_lt[k + 1].cross(&jv[k]) + z[k].cross(&v_ge[k + 1]);
            jxv[k] = jv[k].cross(&v);
            dv[k] = z[k].cross(&v_ge[k]) + w_lt[k].cross(&jv[k]);
            zx_io[k] = z[k].cross(&i_omega);
            zx_w[k] = z[k].cross(&w_lt[k + 1]);
            w_x_iz[k] = omega.cross(&iz[k]);
            w_x_z[k] = omega.cross(&z[k]);
        }
        for k in 0..n {
            for j in k..n {
                // d/dt (m Jv_k . Jv_j + z_k . I z_j), with dI/dt = [w]x I - I [w]x
                ddot[(k, j)] += m * (jvd[k].dot(&jv[j]) + jv[k].dot(&jvd[j]))
                    + zd[k].dot(&iz[j])
                    + iz[k].dot(&zd[j])
                    + z[k].dot(&w_x_iz[j])
                    - iz[k].dot(&w_x_z[j]);
            }
            for j in 0..n {
                // d/dq_j of (m Jv_k . v + z_k . I omega)
                let djv_v = if j <= k {
                    z[j].dot(&jxv[k])
                } else {
                    z[k].dot(&jxv[j])
                };
                let mut r =
                    m * (djv_v + jv[k].dot(&dv[j])) + z[k].dot(&zx_io[j]) - iz[k].dot(&zx_w[j]);
                if j < k {
                    r += z[j].dot(&zx_io[k]);
                }
                g[(k, j)] += r;
            }
        }
    }
    symmetrize_upper(&mut ddot);
    (ddot + g - g.transpose()) * 0.5
}

/// The Coriolis and centrifugal matrix C(q, q') from the Christoffel symbols of the first
/// kind, `c_kj = 1/2 sum_i (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k) q'_i`, N m s, with the
/// analytic derivatives of D (no finite differences), summed in the contracted form
/// `1/2 (D' + G - G^T)`, `G = d(D q')/dq`. With this choice `D' - 2C` is skew-symmetric.
/// Arms of the closed-form family take the plane route (every term in frame 1, the plane of joints 2..4);
/// [`general::coriolis_matrix`] is the same for any DH chain.
#[must_use]
pub fn coriolis_matrix(model: &ArmModel, kin: &Kinematics, qd: &Joints) -> Matrix4<f64> {
    match Family::of(model) {
        Some(f) => planar::coriolis_matrix(&f, model, &PlaneAngles::from_kinematics(kin), qd),
        None => coriolis_of(&com_terms(model, kin), qd),
    }
}

/// [`coriolis_matrix`] from the joint angles (rad) and velocities (rad/s).
#[must_use]
pub fn coriolis_matrix_at(model: &ArmModel, q: &Joints, qd: &Joints) -> Matrix4<f64> {
    match Family::of(model) {
        Some(f) => planar::coriolis_matrix(&f, model, &PlaneAngles::from_q(model, q), qd),
        None => coriolis_of(&com_terms(model, &forward(model, q)), qd),
    }
}

#[inline]
fn gravity_of(model: &ArmModel, t: &ComTerms) -> Joints {
    gravity_from(model, &t.z, &t.o, &t.pc)
}

/// `g_j = dP/dq_j` with `P = -sum_i m_i g . pc_i`, i.e.
/// `-g . sum_{i>=j} m_i z_j x (pc_i - o_j)`.
#[inline]
fn gravity_from(
    model: &ArmModel,
    z: &[Vector3<f64>; 4],
    o: &[Vector3<f64>; 4],
    pc: &[Vector3<f64>; 4],
) -> Joints {
    let mut g = Joints::zeros();
    let mut moment = Vector3::zeros(); // sum_{i>=j} m_i pc_i
    let mut mass = 0.0;
    for j in (0..4).rev() {
        let m = model.links[j].mass;
        moment += pc[j] * m;
        mass += m;
        let w = moment - o[j] * mass;
        g[j] = -z[j].dot(&w.cross(&model.gravity));
    }
    g
}

/// The gravity vector `g(q) = dP/dq`, N m, with the potential energy
/// `P = -sum_i m_i gravity . pc_i`. Arms of the closed-form family take the plane route
/// (every term in frame 1); [`general::gravity`] is the same for any DH chain.
#[must_use]
pub fn gravity(model: &ArmModel, kin: &Kinematics) -> Joints {
    match Family::of(model) {
        Some(f) => planar::gravity(&f, model, &PlaneAngles::from_kinematics(kin), kin.q[0]),
        None => gravity_general(model, kin),
    }
}

/// [`gravity`] from the joint angles (rad); q1 matters only when gravity has a component
/// across the base axis.
#[must_use]
pub fn gravity_at(model: &ArmModel, q: &Joints) -> Joints {
    match Family::of(model) {
        Some(f) => planar::gravity(&f, model, &PlaneAngles::from_q(model, q), q[0]),
        None => gravity_general(model, &forward(model, q)),
    }
}

#[inline]
fn gravity_general(model: &ArmModel, kin: &Kinematics) -> Joints {
    // Only the centres of mass are needed: skip the Jacobians.
    let (z, o) = axes(kin);
    let pc = core::array::from_fn(|j| {
        let n = &kin.frames[j + 1];
        n.translation.vector + n.rotation.matrix() * model.links[j].com
    });
    gravity_from(model, &z, &o, &pc)
}

/// All Lagrangian terms at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lagrangian {
    /// Mass matrix D(q), kg m^2.
    pub d: MassMatrix,
    /// Coriolis matrix C(q, q'), N m s.
    pub c: Matrix4<f64>,
    /// Gravity vector g(q), N m.
    pub g: Joints,
}

impl Lagrangian {
    /// `tau = D q'' + C q' + g`, N m.
    #[must_use]
    pub fn torques(&self, qd: &Joints, qdd: &Joints) -> Joints {
        self.d * qdd + self.c * qd + self.g
    }
}

/// D, C and g at once (sharing the centre-of-mass terms).
#[must_use]
pub fn lagrangian(model: &ArmModel, kin: &Kinematics, qd: &Joints) -> Lagrangian {
    match Family::of(model) {
        Some(f) => {
            let (d, c, g) =
                planar::lagrangian(&f, model, &PlaneAngles::from_kinematics(kin), &kin.q, qd);
            Lagrangian { d, c, g }
        }
        None => lagrangian_general(model, kin, qd),
    }
}

/// [`lagrangian`] from the joint angles (rad) and velocities (rad/s).
#[must_use]
pub fn lagrangian_at(model: &ArmModel, q: &Joints, qd: &Joints) -> Lagrangian {
    match Family::of(model) {
        Some(f) => {
            let (d, c, g) = planar::lagrangian(&f, model, &PlaneAngles::from_q(model, q), q, qd);
            Lagrangian { d, c, g }
        }
        None => lagrangian_general(model, &forward(model, q), qd),
    }
}

#[inline]
fn lagrangian_general(model: &ArmModel, kin: &Kinematics, qd: &Joints) -> Lagrangian {
    let t = com_terms(model, kin);
    Lagrangian {
        d: mass_matrix_of(&t),
        c: coriolis_of(&t, qd),
        g: gravity_of(model, &t),
    }
}

/// Inverse dynamics in the Lagrangian form, `tau = D(q) q'' + C(q, q') q' + g(q)`, N m.
/// [`crate::rnea::rnea`] computes the same torques recursively, faster.
#[must_use]
pub fn inverse_dynamics(model: &ArmModel, kin: &Kinematics, qd: &Joints, qdd: &Joints) -> Joints {
    lagrangian(model, kin, qd).torques(qd, qdd)
}

/// The time derivative `D'(q, q') = sum_k dD/dq_k q'_k` (chain rule), kg m^2/s.
#[must_use]
pub fn mass_matrix_rate(model: &ArmModel, kin: &Kinematics, qd: &Joints) -> MassMatrix {
    let dd = mass_matrix_derivatives(model, kin);
    dd.iter()
        .zip(qd.iter())
        .fold(MassMatrix::zeros(), |acc, (d, v)| acc + d * *v)
}

/// Kinetic energy `1/2 q'^T D q'`, J.
#[must_use]
pub fn kinetic_energy(model: &ArmModel, kin: &Kinematics, qd: &Joints) -> f64 {
    0.5 * qd.dot(&(mass_matrix(model, kin) * qd))
}

/// Potential energy `-sum_i m_i gravity . pc_i`, J, zero at the base origin's height.
#[must_use]
pub fn potential_energy(model: &ArmModel, kin: &Kinematics) -> f64 {
    let mut p = 0.0;
    for i in 0..4 {
        let link = &model.links[i];
        let f = &kin.frames[i + 1];
        let pc = f.translation.vector + f.rotation.matrix() * link.com;
        p -= link.mass * model.gravity.dot(&pc);
    }
    p
}

/// Total mechanical energy (kinetic + potential), J.
#[must_use]
pub fn total_energy(model: &ArmModel, q: &Joints, qd: &Joints) -> f64 {
    let kin = forward(model, q);
    kinetic_energy(model, &kin, qd) + potential_energy(model, &kin)
}

/// Solve `D x = b` with an allocation-free Cholesky factorisation (fixed 4x4).
pub fn solve_mass_matrix(d: &MassMatrix, b: &Joints) -> Result<Joints, Error> {
    check_finite(d.as_slice(), "mass matrix")?;
    let chol = Cholesky::new(*d).ok_or(Error::Numerical {
        what: "Cholesky factorisation of the mass matrix (not positive definite: check the link masses and inertias)",
    })?;
    Ok(chol.solve(b))
}

/// Forward dynamics `q'' = D^-1 (tau - C q' - g)`, rad/s^2: the bias `C q' + g` by the
/// recursive Newton-Euler algorithm, D by the Lagrangian form, then a Cholesky solve.
pub fn forward_dynamics(
    model: &ArmModel,
    q: &Joints,
    qd: &Joints,
    tau: &Joints,
) -> Result<Joints, Error> {
    check_finite(q.as_slice(), "joint angles")?;
    check_finite(qd.as_slice(), "joint velocities")?;
    check_finite(tau.as_slice(), "joint torques")?;
    // One set of sines and cosines serves both D and the bias.
    let trig = dynamics_trig(model, q, &model.gravity);
    let d = match Family::of(model) {
        Some(f) => planar::mass_matrix(&f, model, &PlaneAngles::from_joint_trig(&trig)),
        None => mass_matrix_general(model, &forward(model, q)),
    };
    let bias = rnea_trig(model, &trig, qd, &Joints::zeros(), &model.gravity);
    solve_mass_matrix(&d, &(tau - bias))
}

/// The state of the arm for simulation: positions (rad) and velocities (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState {
    /// Joint angles, rad.
    pub q: Joints,
    /// Joint velocities, rad/s.
    pub qd: Joints,
}

/// One classical Runge-Kutta (RK4) step of length `dt` (s) with the torques `tau` (N m)
/// held constant over the step.
pub fn rk4_step(
    model: &ArmModel,
    state: &ArmState,
    tau: &Joints,
    dt: f64,
) -> Result<ArmState, Error> {
    check_finite(&[dt], "time step")?;
    if dt <= 0.0 {
        return Err(Error::InvalidInput {
            what: "time step",
            reason: "it must be positive (seconds)",
        });
    }
    let f = |s: &ArmState| forward_dynamics(model, &s.q, &s.qd, tau);
    let k1v = state.qd;
    let k1a = f(state)?;
    let s2 = ArmState {
        q: state.q + k1v * (dt / 2.0),
        qd: state.qd + k1a * (dt / 2.0),
    };
    let k2v = s2.qd;
    let k2a = f(&s2)?;
    let s3 = ArmState {
        q: state.q + k2v * (dt / 2.0),
        qd: state.qd + k2a * (dt / 2.0),
    };
    let k3v = s3.qd;
    let k3a = f(&s3)?;
    let s4 = ArmState {
        q: state.q + k3v * dt,
        qd: state.qd + k3a * dt,
    };
    let k4v = s4.qd;
    let k4a = f(&s4)?;
    Ok(ArmState {
        q: state.q + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0),
        qd: state.qd + (k1a + k2a * 2.0 + k3a * 2.0 + k4a) * (dt / 6.0),
    })
}

/// Simulate `steps` RK4 steps of `dt` seconds from `state`, with the torques given by
/// `tau(t, state)` at the start of each step (zero-order hold). Returns the final state.
pub fn simulate<F>(
    model: &ArmModel,
    state: &ArmState,
    dt: f64,
    steps: usize,
    mut tau: F,
) -> Result<ArmState, Error>
where
    F: FnMut(f64, &ArmState) -> Joints,
{
    let mut s = *state;
    for n in 0..steps {
        let t = n as f64 * dt;
        let u = tau(t, &s);
        s = rk4_step(model, &s, &u, dt).map_err(|e| e.at(n))?;
    }
    Ok(s)
}

/// Inverse dynamics by RNEA at a configuration, a convenience that matches
/// [`inverse_dynamics`] without a [`Kinematics`].
#[must_use]
pub fn inverse_dynamics_rnea(model: &ArmModel, q: &Joints, qd: &Joints, qdd: &Joints) -> Joints {
    rnea(model, q, qd, qdd)
}

/// D, C and g computed for any DH chain, by the centre-of-mass Jacobians in the base frame.
/// The functions of [`crate::dynamics`] give the same (to rounding) and take a faster
/// route for arms of the closed-form family.
pub mod general {
    use nalgebra::Matrix4;

    use super::{Lagrangian, MassMatrix, com_terms, coriolis_of};
    use crate::fk::Kinematics;
    use crate::model::{ArmModel, Joints};

    /// The mass matrix D(q), kg m^2, for any DH chain.
    #[must_use]
    pub fn mass_matrix(model: &ArmModel, kin: &Kinematics) -> MassMatrix {
        super::mass_matrix_general(model, kin)
    }

    /// The Coriolis matrix C(q, q'), N m s, for any DH chain.
    #[must_use]
    pub fn coriolis_matrix(model: &ArmModel, kin: &Kinematics, qd: &Joints) -> Matrix4<f64> {
        coriolis_of(&com_terms(model, kin), qd)
    }

    /// The gravity vector g(q), N m, for any DH chain.
    #[must_use]
    pub fn gravity(model: &ArmModel, kin: &Kinematics) -> Joints {
        super::gravity_general(model, kin)
    }

    /// D, C and g at once, for any DH chain.
    #[must_use]
    pub fn lagrangian(model: &ArmModel, kin: &Kinematics, qd: &Joints) -> Lagrangian {
        super::lagrangian_general(model, kin, qd)
    }
}
