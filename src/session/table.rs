//! The table check every motion of a session passes before anything moves: no commanded
//! tip point and no link of the arm below the table plane.

use anyhow::{Result, bail};
use arm_core::{ArmModel, Joints, forward};
use nalgebra::Vector3;

/// The parts of the arm checked against the table: the stylus tip (first, so that it is
/// named when a link end is as low), then [`arm_core::Kinematics::frames`] from frame 2 on.
const PARTS: [&str; 4] = [
    "the stylus tip",
    "the elbow",
    "the wrist",
    "the end of link 4",
];

/// The lowest checked point of the arm at `q`: which part, and where (m, base frame).
#[must_use]
pub fn lowest_point(model: &ArmModel, q: &Joints) -> (&'static str, Vector3<f64>) {
    let kin = forward(model, q);
    let points = std::iter::once(kin.stylus(model).translation.vector)
        .chain(kin.frames.iter().skip(2).map(|f| f.translation.vector));
    PARTS
        .into_iter()
        .zip(points)
        .min_by(|a, b| a.1.z.total_cmp(&b.1.z))
        .unwrap_or(("the stylus tip", Vector3::zeros()))
}

/// Refuse a motion (`what`, e.g. "the circle") whose samples `(t, q)` put any part of the
/// arm below `table_z`; the message names the lowest point, where and when.
///
/// # Errors
/// The lowest sample below the table.
pub fn check_above_table(
    model: &ArmModel,
    samples: impl IntoIterator<Item = (f64, Joints)>,
    table_z: f64,
    what: &str,
) -> Result<()> {
    let mut lowest: Option<(f64, &'static str, Vector3<f64>)> = None;
    for (t, q) in samples {
        let (part, p) = lowest_point(model, &q);
        if !p.z.is_finite() {
            bail!("{what}: the configuration at t = {t:.2} s is not finite; nothing moved");
        }
        if lowest.is_none_or(|(_, _, l)| p.z < l.z) {
            lowest = Some((t, part, p));
        }
    }
    if let Some((t, part, p)) = lowest {
        if p.z < table_z - 1e-9 {
            bail!(
                "{what} goes {:.1} mm below the table at t = {t:.2} s (lowest point: {part} at ({:.1}, {:.1}, {:.1}) mm, table at z = {:.1} mm); nothing moved (pick another target or go through a higher point)",
                (table_z - p.z) * 1000.0,
                p.x * 1000.0,
                p.y * 1000.0,
                p.z * 1000.0,
                table_z * 1000.0
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lowest_point_is_named() {
        let m = ArmModel::dtu();
        // Home is well above the table.
        let home = Joints::new(0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0);
        check_above_table(&m, [(0.0, home)], 0.0, "the move").unwrap();
        // Stretched out horizontally, stylus pointing down: the tip is under the table.
        let down = Joints::new(0.0, 0.0, -0.2, -1.2);
        let e = check_above_table(&m, [(0.0, home), (0.5, down)], 0.0, "the move")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("the stylus tip") && e.contains("t = 0.50 s"),
            "{e}"
        );
        let (_, p) = lowest_point(&m, &down);
        assert!(p.z < 0.0, "{p:?}");
    }
}
