//! Recursive Newton-Euler inverse dynamics, independent of the Lagrangian code in
//! [`crate::dynamics`]: velocities and accelerations run out from the base in each link's
//! own DH frame, forces and moments run back from the tip.
//!
//! ```
//! use arm_core::{ArmModel, Joints, rnea::rnea};
//! let m = ArmModel::dtu();
//! // Stylus straight up: no joint carries a gravity torque.
//! let q = Joints::new(0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0);
//! let tau = rnea(&m, &q, &Joints::zeros(), &Joints::zeros());
//! assert!(tau[1].abs() < 0.01);
//! ```

use nalgebra::{Matrix3, Vector3};

use crate::fk::dh_transform;
use crate::model::{ArmModel, Joints};

/// Joint torques (N m) for positions `q` (rad), velocities `qd` (rad/s) and accelerations
/// `qdd` (rad/s^2), gravity included: the left-hand side of the equation of motion.
#[must_use]
pub fn rnea(model: &ArmModel, q: &Joints, qd: &Joints, qdd: &Joints) -> Joints {
    rnea_with_gravity(model, q, qd, qdd, &model.gravity)
}

/// [`rnea`] with a chosen gravity vector (base frame, m/s^2); zero gravity gives the
/// inertial and velocity terms alone.
#[must_use]
pub fn rnea_with_gravity(
    model: &ArmModel,
    q: &Joints,
    qd: &Joints,
    qdd: &Joints,
    gravity: &Vector3<f64>,
) -> Joints {
    // Per link i (frame i): rotation from frame i-1, the joint axis in frame i, the vector
    // from origin i-1 to origin i in frame i, and the link's net force and moment.
    let mut rot = [Matrix3::identity(); 4];
    let mut axis = [Vector3::zeros(); 4];
    let mut r = [Vector3::zeros(); 4];
    let mut force = [Vector3::zeros(); 4];
    let mut moment = [Vector3::zeros(); 4];

    let mut w = Vector3::zeros();
    let mut dw = Vector3::zeros();
    // The base accelerates upwards at -gravity: gravity acts on every link this way.
    let mut a = -gravity;
    for i in 0..4 {
        let t = dh_transform(&model.dh[i], q[i]);
        let ri = *t.rotation.matrix();
        let rt = ri.transpose();
        let b = Vector3::new(ri[(2, 0)], ri[(2, 1)], ri[(2, 2)]); // z_{i-1} in frame i
        let p = rt * t.translation.vector;
        let w_prev = rt * w;
        w = w_prev + b * qd[i];
        dw = rt * dw + b * qdd[i] + w_prev.cross(&b) * qd[i];
        a = rt * a + dw.cross(&p) + w.cross(&w.cross(&p));
        let link = &model.links[i];
        let c = link.com;
        let ac = a + dw.cross(&c) + w.cross(&w.cross(&c));
        let iw = link.inertia * w;
        force[i] = ac * link.mass;
        moment[i] = link.inertia * dw + w.cross(&iw);
        rot[i] = ri;
        axis[i] = b;
        r[i] = p;
    }

    let mut tau = Joints::zeros();
    let mut f = Vector3::zeros(); // force of link i+1's parent joint, frame i+1
    let mut n = Vector3::zeros(); // moment about origin i, frame i+1 (see below)
    for i in (0..4).rev() {
        // Bring the child's wrench into frame i (the child's rotation maps i+1 -> i).
        let (f_child, n_child) = if i < 3 {
            (rot[i + 1] * f, rot[i + 1] * n)
        } else {
            (Vector3::zeros(), Vector3::zeros())
        };
        let c = model.links[i].com;
        let s = r[i] + c; // CoM from origin i-1
        let fi = f_child + force[i];
        // Moment about origin i-1 (a point on joint i's axis).
        let ni = n_child + s.cross(&force[i]) + r[i].cross(&f_child) + moment[i];
        tau[i] = axis[i].dot(&ni);
        f = fi;
        n = ni;
    }
    tau
}

/// `C(q, q') q' + g(q)`, N m: inverse dynamics with zero acceleration (the bias of forward
/// dynamics).
#[must_use]
pub fn bias_torques(model: &ArmModel, q: &Joints, qd: &Joints) -> Joints {
    rnea(model, q, qd, &Joints::zeros())
}
