//! A scripted hand for the simulator: what a person moving the arm with its torque off
//! does, as a smooth path through a few configurations (cosine ease between them, so the
//! hand starts and stops at rest). `teach` and `follow` use it to move a simulated arm.

use arm_core::Joints;

/// Configurations the hand passes through after the start, rad: a reach to the left and
/// down, across to the right, up and back (tip 60 mm or more above the table; the unit
/// test checks the whole path against the table and the course calibration's limits).
const WAYPOINTS: [[f64; 4]; 3] = [
    [0.5, 1.25, -0.55, -0.6],
    [-0.45, 1.05, -0.8, -0.35],
    [0.2, 1.6, -1.0, 0.25],
];

/// The hand's path: from `start` through [`WAYPOINTS`] and back to `start` in `duration`
/// seconds; holds `start` outside `[0, duration]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptedHand {
    /// Where the hand takes the arm from (and back to), rad.
    pub start: Joints,
    /// The path's length, s.
    pub duration: f64,
}

impl ScriptedHand {
    /// Where the hand holds the arm at `t` s.
    #[must_use]
    pub fn at(&self, t: f64) -> Joints {
        let pts: Vec<Joints> = std::iter::once(self.start)
            .chain(
                WAYPOINTS
                    .iter()
                    .map(|w| Joints::new(w[0], w[1], w[2], w[3])),
            )
            .chain(std::iter::once(self.start))
            .collect();
        let segments = (pts.len() - 1) as f64;
        if self.duration.is_nan() || self.duration <= 0.0 || !t.is_finite() || t <= 0.0 {
            return self.start;
        }
        let u = (t / self.duration).min(1.0) * segments;
        let k = (u.floor() as usize).min(pts.len() - 2);
        let s = u - k as f64;
        let ease = 0.5 - 0.5 * (core::f64::consts::PI * s).cos();
        pts[k] + (pts[k + 1] - pts[k]) * ease
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arm_core::ArmModel;
    use arm_hw::Protocol;
    use arm_hw::arm::Calibration;

    #[test]
    fn the_path_is_smooth_within_the_limits_and_above_the_table() {
        let cal = Calibration::course(Protocol::V1);
        let hand = ScriptedHand {
            start: cal.rest_pose(),
            duration: 10.0,
        };
        let samples: Vec<(f64, Joints)> = (0..=1000)
            .map(|i| (i as f64 * 0.01, hand.at(i as f64 * 0.01)))
            .collect();
        crate::session::check_above_table(
            &ArmModel::dtu(),
            samples.iter().copied(),
            0.05,
            "the hand",
        )
        .unwrap();
        for (t, q) in &samples {
            cal.check(q, Some(*t)).unwrap();
        }
        // Starts and ends at the start, at rest; no step between samples.
        assert_eq!(hand.at(0.0), hand.start);
        assert!((hand.at(10.0) - hand.start).amax() < 1e-12);
        assert!((hand.at(0.01) - hand.start).amax() < 1e-3);
        let step = samples
            .windows(2)
            .map(|w| (w[1].1 - w[0].1).amax())
            .fold(0.0, f64::max);
        assert!(step < 0.02, "largest step {step} rad in 10 ms");
        // It moves: every joint leaves the start by more than 0.3 rad.
        for j in 0..4 {
            let far = samples
                .iter()
                .map(|(_, q)| (q[j] - hand.start[j]).abs())
                .fold(0.0, f64::max);
            assert!(far > 0.3, "joint {j} moves {far} rad");
        }
    }
}
