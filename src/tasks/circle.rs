//! Problems 3, 8 and 9 on the assignment's circle: the configurations, how exactly they
//! hit the circle, how well conditioned the arm is along it, and the static torques.

use arm_core::circle::{Circle, circle_configurations};
use arm_core::ik::Branch;
use arm_core::jacobian::{condition_number, jacobian_stylus, static_torques_tip_force};
use arm_core::{ArmModel, Joints, forward};
use nalgebra::Vector3;
use serde::Serialize;

/// Parameters of the circle task (SI units).
#[derive(Debug, Clone, Copy)]
pub struct CircleParams {
    /// The circle.
    pub circle: Circle,
    /// Number of configurations, including the closing one (37 in the assignment).
    pub points: usize,
    /// Stylus pitch, rad (0 = horizontal).
    pub pitch: f64,
    /// Weight at the tip for the statics of problem 9, N (along -z0).
    pub tip_weight: f64,
}

impl Default for CircleParams {
    fn default() -> Self {
        CircleParams {
            circle: Circle::dtu(),
            points: 37,
            pitch: 0.0,
            tip_weight: 1.0,
        }
    }
}

/// One row of the problem-3 table.
#[derive(Debug, Clone, Serialize)]
pub struct CircleRow {
    /// Index j.
    pub j: usize,
    /// Circle angle, rad.
    pub phi: f64,
    /// Joint angles, rad.
    pub q: [f64; 4],
    /// Target tip position, mm.
    pub target_mm: [f64; 3],
    /// |FK(q) - target|, mm.
    pub tip_error_mm: f64,
    /// Condition number of the 6x4 stylus Jacobian with linear rows in mm (as the report).
    pub condition_mm: f64,
    /// Static torques for the tip weight, N mm (problem 9).
    pub static_torque_nmm: [f64; 4],
}

/// The result of the circle task (problems 3, 8, 9).
#[derive(Debug, Clone, Serialize)]
pub struct CircleReport {
    /// One row per configuration.
    pub rows: Vec<CircleRow>,
    /// Largest tip error, mm.
    pub max_tip_error_mm: f64,
    /// Smallest and largest condition number along the path.
    pub condition_range_mm: [f64; 2],
    /// Largest |static torque| per joint, N mm.
    pub peak_static_torque_nmm: [f64; 4],
}

/// Compute problems 3, 8 and 9 on the circle.
pub fn circle_report(
    model: &ArmModel,
    params: &CircleParams,
) -> Result<CircleReport, arm_core::Error> {
    let mut qs = vec![Joints::zeros(); params.points];
    circle_configurations(
        model,
        &params.circle,
        params.pitch,
        Branch::FRONT_UP,
        &mut qs,
    )?;
    let force = Vector3::new(0.0, 0.0, -params.tip_weight);
    let mut rows = Vec::with_capacity(qs.len());
    for (j, q) in qs.iter().enumerate() {
        let phi = Circle::sample_angle(j, params.points);
        let target = params.circle.point(phi);
        let k = forward(model, q);
        let tip = k.stylus(model).translation.vector;
        let mut jm = jacobian_stylus(model, &k);
        jm.fixed_view_mut::<3, 4>(0, 0).scale_mut(1000.0);
        let tau = static_torques_tip_force(model, &k, &force) * 1000.0;
        rows.push(CircleRow {
            j,
            phi,
            q: [q[0], q[1], q[2], q[3]],
            target_mm: [target.x * 1e3, target.y * 1e3, target.z * 1e3],
            tip_error_mm: (tip - target).norm() * 1000.0,
            condition_mm: condition_number(&jm).map_err(|e| e.at(j))?,
            static_torque_nmm: [tau[0], tau[1], tau[2], tau[3]],
        });
    }
    let max_tip_error_mm = rows.iter().map(|r| r.tip_error_mm).fold(0.0, f64::max);
    let cmin = rows
        .iter()
        .map(|r| r.condition_mm)
        .fold(f64::INFINITY, f64::min);
    let cmax = rows.iter().map(|r| r.condition_mm).fold(0.0, f64::max);
    let mut peak = [0.0f64; 4];
    for r in &rows {
        for (p, t) in peak.iter_mut().zip(r.static_torque_nmm) {
            *p = p.max(t.abs());
        }
    }
    Ok(CircleReport {
        rows,
        max_tip_error_mm,
        condition_range_mm: [cmin, cmax],
        peak_static_torque_nmm: peak,
    })
}
