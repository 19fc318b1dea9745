//! Soak: an hour of simulated time (the in-process servo bus on its virtual clock, seconds of
//! wall time) of circles, moves and probe touches, planned by the app's own planners, on a
//! bus that drops, flips, delays and loses bytes and replies. Every cycle the simulator's
//! true joint angles are checked: no joint beyond its limits, no stylus (nor elbow or wrist)
//! below the table, and no bus call that hangs on the virtual clock.
//!
//! `ARM_SOAK_HOURS` sets the simulated time (default 1 optimised, 0.02 unoptimised).

use arm::tasks::motion::{MOVE_RATE_HZ, correct_sag, home, plan_joint_move, plan_tip_move};
use arm::tasks::probe::{CANDY_HEIGHT_M, Sector};
use arm_core::ik::TipTarget;
use arm_core::{ArmModel, Joints, forward};
use arm_hw::arm::{Arm, ArmError, Calibration};
use arm_hw::sim::{Faults, SimTransport};
use arm_hw::{Bus, Protocol};
use rand::{Rng, SeedableRng};

/// The table's height, m (the probe task's).
const TABLE_Z: f64 = 0.0;
/// How far a joint may sit past its limit, rad: a goal at the limit rounds to the nearest
/// servo tick (AX-12A: 300 deg / 1024, 5.1 mrad) and the servo's compliance lets the arm's
/// weight push the joint past its goal (the simulator's model sags the elbow by up to about
/// 15 mrad at full reach). The goals themselves must stay inside the limits exactly.
const LIMIT_TOLERANCE_RAD: f64 = 0.02;
/// Longest a control cycle may take on the virtual clock, s: the retries of one cycle span
/// a few tens of ms; more is a hang.
const MAX_CYCLE_S: f64 = 0.25;

#[derive(Debug, Default)]
struct Figures {
    cycles: u64,
    failed_cycles: u64,
    longest_failure_run: u64,
    alarms_cleared: u64,
    circles: u64,
    moves: u64,
    probes: u64,
    refused_plans: u64,
    lowest_point_m: f64,
    worst_limit_excess_rad: f64,
    longest_cycle_s: f64,
}

struct Soak {
    arm: Arm<SimTransport>,
    model: ArmModel,
    /// The last goal sent.
    goal: Joints,
    /// Where the last plan ended.
    planned: Joints,
    /// Added to the planned samples: the sag correction carried by a probe's descent.
    correction: Joints,
    failures_in_a_row: u64,
    f: Figures,
}

impl Soak {
    /// One control cycle: command `goal`, read the arm, let the rest of the period pass; a
    /// failed cycle (after the bus's retries) holds the last goal and counts.
    fn cycle(&mut self, goal: &Joints) -> Option<Joints> {
        let dt = 1.0 / MOVE_RATE_HZ;
        let t0 = self.arm.now();
        self.goal = *goal;
        let measured = self
            .arm
            .command(goal)
            .and_then(|()| self.arm.state())
            .map(|s| s.q);
        match &measured {
            Ok(_) => self.failures_in_a_row = 0,
            Err(e) => {
                // A servo alarm (the faulty bus raises them) stops the arm until it is
                // cleared: the operator's `arm-cli clear-alarms`.
                if matches!(e, ArmError::Health(_)) && self.arm.clear_alarms().is_ok() {
                    self.f.alarms_cleared += 1;
                }
                self.f.failed_cycles += 1;
                self.failures_in_a_row += 1;
                self.f.longest_failure_run = self.f.longest_failure_run.max(self.failures_in_a_row);
            }
        }
        let rest = t0 + dt - self.arm.now();
        if rest > 0.0 {
            self.arm.wait(rest).expect("the virtual clock waits");
        }
        let took = self.arm.now() - t0;
        self.f.longest_cycle_s = self.f.longest_cycle_s.max(took);
        assert!(took < MAX_CYCLE_S, "cycle {} took {took} s", self.f.cycles);
        self.f.cycles += 1;
        self.check_truth();
        measured.ok()
    }

    /// The goal sent inside the limits; the simulator's true pose inside them (to the
    /// servos' resolution and compliance) and above the table.
    fn check_truth(&mut self) {
        if let Some(sent) = self.arm.last_goal() {
            self.model
                .check_limits(&sent)
                .expect("every goal sent is inside the joint limits");
        }
        let q = self.arm.sim().joint_angles().expect("an arm");
        for (j, lim) in self.model.limits.iter().enumerate() {
            let excess = (lim.min - q[j]).max(q[j] - lim.max).max(0.0);
            self.f.worst_limit_excess_rad = self.f.worst_limit_excess_rad.max(excess);
            assert!(
                excess <= LIMIT_TOLERANCE_RAD,
                "cycle {}: joint {} at {:.4} rad, beyond [{}, {}]",
                self.f.cycles,
                j + 1,
                q[j],
                lim.min,
                lim.max
            );
        }
        let kin = forward(&self.model, &q);
        let low = kin
            .frames
            .iter()
            .skip(2)
            .map(|f| f.translation.vector.z)
            .chain(std::iter::once(
                kin.stylus(&self.model).translation.vector.z,
            ))
            .fold(f64::INFINITY, f64::min);
        self.f.lowest_point_m = self.f.lowest_point_m.min(low);
        let planned = forward(&self.model, &self.goal);
        assert!(
            low >= TABLE_Z,
            "cycle {}: {:.2} mm below the table at q = {q:?} (goal {:?}), frames z {:?}, stylus z {} (goal {}) ",
            self.f.cycles,
            (TABLE_Z - low) * 1000.0,
            self.goal,
            kin.frames
                .iter()
                .map(|f| f.translation.vector.z)
                .collect::<Vec<_>>(),
            kin.stylus(&self.model).translation.vector.z,
            planned.stylus(&self.model).translation.vector.z,
        );
    }

    fn run(&mut self, samples: impl IntoIterator<Item = Joints>) {
        for q in samples {
            self.planned = q;
            let goal = q + self.correction;
            self.cycle(&goal);
        }
    }

    /// Plan and drive a move of the tip; a refused plan moves nothing.
    fn go(&mut self, target: &TipTarget) -> bool {
        let cal = Calibration::course(arm_hw::Protocol::V1);
        let max_speed: [f64; 4] = core::array::from_fn(|j| cal.joints[j].max_speed);
        match plan_tip_move(&self.model, &self.planned, target, TABLE_Z, &max_speed) {
            Ok(mv) => {
                self.run(mv.samples.iter().map(|(_, s)| s.q));
                true
            }
            Err(_) => {
                self.f.refused_plans += 1;
                false
            }
        }
    }

    fn hold(&mut self, q: &Joints, seconds: f64) -> Option<Joints> {
        let n = (seconds * MOVE_RATE_HZ).ceil() as usize;
        let mut last = None;
        for _ in 0..n {
            last = self.cycle(q).or(last);
        }
        last
    }

    fn circle(&mut self, plan: &[Joints]) {
        let first = plan[0];
        match plan_joint_move(&self.model, &self.planned, &first, 2.0, TABLE_Z) {
            Ok(mv) => self.run(mv.samples.iter().map(|(_, s)| s.q)),
            Err(_) => {
                self.f.refused_plans += 1;
                return;
            }
        }
        self.run(plan.iter().copied());
        self.f.circles += 1;
    }

    fn random_move(&mut self, rng: &mut impl Rng) {
        let az: f64 = rng.random_range(-1.2..1.2);
        let r: f64 = rng.random_range(0.08..0.22);
        let z: f64 = rng.random_range(0.03..0.22);
        let pitch: f64 = rng.random_range(-1.5..0.3);
        if self.go(&TipTarget::new(r * az.cos(), r * az.sin(), z, pitch)) {
            self.f.moves += 1;
        }
    }

    /// The probe task's touch: approach 30 mm back along the stylus, take the sag out there
    /// (the goal corrected by the encoders, twice) and carry that correction down to the
    /// top of a candy, correct again, retreat. Without the carried correction the servos'
    /// compliance sags the stylus some 4.5 mm on the way down: 0.2-0.5 mm below the table
    /// beside a 4 mm candy.
    fn probe(&mut self, rng: &mut impl Rng) {
        let sector = Sector::course();
        let (x, y) = loop {
            let x = rng.random_range(0.0..0.3);
            let y = rng.random_range(-0.3..0.3);
            if sector.contains(x, y, 0.0) {
                break (x, y);
            }
        };
        let pitch = rng.random_range(-90.0f64..-45.0).to_radians();
        let az = y.atan2(x);
        let axis =
            nalgebra::Vector3::new(az.cos() * pitch.cos(), az.sin() * pitch.cos(), pitch.sin());
        let touch = TipTarget::new(x, y, TABLE_Z + CANDY_HEIGHT_M, pitch);
        let above = touch.position - axis * 0.03;
        let approach = TipTarget::new(above.x, above.y, above.z, pitch);
        if !self.go(&approach) {
            return;
        }
        let want = self.planned;
        let (goal, _) = self.correct_sag(&want);
        self.correction += goal - want;
        if self.go(&touch) {
            let want = self.planned;
            self.correct_sag(&want);
            self.go(&approach);
            self.f.probes += 1;
        }
        // Back up as planned, then drop the correction where the arm stands still.
        self.correction = Joints::zeros();
        let here = self.planned;
        self.hold(&here, 0.2);
    }

    /// The app's sag correction at `want`, on top of the carried correction: the goal and
    /// the last measurement (both without the carried correction).
    fn correct_sag(&mut self, want: &Joints) -> (Joints, Joints) {
        let model = self.model;
        let out = correct_sag(&model, want, 2, |g| {
            let goal = g + self.correction;
            let m = self.hold(&goal, 0.3).unwrap_or(goal) - self.correction;
            Ok(arm::record::JointSample::still(m))
        });
        match out {
            Ok((g, m)) => (g, m.position),
            Err(_) => (*want, *want),
        }
    }
}

/// The assignment's circle: its 37 configurations (front, elbow up, stylus horizontal), a
/// C2 spline through them in 8 s, rest to rest, sampled at the control rate.
fn circle_samples(model: &ArmModel) -> Vec<Joints> {
    let mut knots = [Joints::zeros(); 37];
    arm_core::circle::circle_configurations(
        model,
        &arm_core::circle::Circle::dtu(),
        0.0,
        arm_core::ik::Branch::FRONT_UP,
        &mut knots,
    )
    .expect("the circle is reachable");
    let spline = arm_core::trajectory::CubicSpline::<37>::through(
        &knots,
        8.0 / 36.0,
        arm_core::trajectory::SplineEnds::Clamped {
            start: Joints::zeros(),
            end: Joints::zeros(),
        },
    )
    .expect("the spline fits");
    let n = (spline.duration() * MOVE_RATE_HZ).round() as usize;
    (0..=n)
        .map(|k| spline.eval(k as f64 / MOVE_RATE_HZ).q)
        .collect()
}

#[test]
fn an_hour_of_circles_moves_and_probes_on_a_faulty_bus_stays_safe() {
    // The hour takes about 45 s optimised (`make soak`, part of `make test`); an
    // unoptimised build runs 72 simulated seconds of it.
    let default_hours = if cfg!(debug_assertions) { 0.02 } else { 1.0 };
    let hours: f64 = std::env::var("ARM_SOAK_HOURS")
        .ok()
        .and_then(|h| h.parse().ok())
        .unwrap_or(default_hours);
    let protocol = Protocol::V1;
    let mut transport = SimTransport::course_arm(protocol);
    // About one attempt in five fails; the bus's retries save most cycles, not all.
    transport.sim().set_faults(Faults {
        drop_byte: 2e-3,
        flip_bit: 2e-3,
        late_reply: 0.05,
        late_by_s: 0.005,
        missing_reply: 0.1,
        seed: 34753,
        ..Faults::default()
    });
    let bus = Bus::new(transport, protocol);
    let mut arm = Arm::new(bus, Calibration::course(protocol)).expect("the simulated arm");
    arm.torque_on().expect("torque on");
    let model = ArmModel::dtu();
    let circle = circle_samples(&model);
    let mut soak = Soak {
        arm,
        model,
        goal: home(),
        planned: home(),
        correction: Joints::zeros(),
        failures_in_a_row: 0,
        f: Figures {
            lowest_point_m: f64::INFINITY,
            ..Figures::default()
        },
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(2026);
    let t0 = soak.arm.now();
    while soak.arm.now() - t0 < hours * 3600.0 {
        match rng.random_range(0..4) {
            0 => soak.circle(&circle),
            1 => soak.random_move(&mut rng),
            _ => soak.probe(&mut rng),
        }
    }
    let f = &soak.f;
    println!(
        "soak: {:.2} h simulated, {} cycles ({} failed, at most {} in a row; {} alarms cleared), {} circles, {} moves, {} probes, {} plans refused; lowest point {:.1} mm above the table, worst limit excess {:.4} rad, longest cycle {:.1} ms",
        (soak.arm.now() - t0) / 3600.0,
        f.cycles,
        f.failed_cycles,
        f.longest_failure_run,
        f.alarms_cleared,
        f.circles,
        f.moves,
        f.probes,
        f.refused_plans,
        f.lowest_point_m * 1000.0,
        f.worst_limit_excess_rad,
        f.longest_cycle_s * 1000.0
    );
    // The faults happened and the run rode them out; every task kind ran many times.
    assert!(
        f.failed_cycles > 0,
        "no fault reached a cycle: the test tests nothing"
    );
    assert!(f.cycles as f64 >= hours * 3600.0 * MOVE_RATE_HZ * 0.9);
    // And the arm kept working: no stretch of failed cycles longer than 3 s (an alarm and
    // its clearing take about 1.3 s here), most cycles good.
    assert!(
        f.longest_failure_run <= 3 * MOVE_RATE_HZ as u64,
        "{} failed cycles in a row: {f:?}",
        f.longest_failure_run
    );
    assert!(f.failed_cycles * 10 < f.cycles, "{f:?}");
    let each = (hours * 100.0).max(1.0) as u64;
    assert!(
        f.circles >= each && f.moves >= each && f.probes >= each,
        "{f:?}"
    );
}
