//! One session per run, written once: it opens the arm (simulated or on a port, with its
//! calibration), the recording (`--record`) and the live views (`--live`), drives every
//! motion through one [`Driver`] clock (Ctrl-C obeyed, alarms as [`Session::on_alarm`]
//! says), checks every motion against the table before anything moves, and ends the run
//! (rest pose and torque off, [`end_run`]).
//!
//! A task is a [`Task`]: its settings (serde, unknown fields refused), a name, `validate`
//! and `run` on a session; [`run_task`] is the whole lifecycle. The kit methods
//! ([`Session::move_to`], [`Session::move_tip`], [`Session::touch`], [`Session::look`],
//! [`Session::camera_pose`]) are what a task is made of, from Rust and from Python.

pub mod table;

use anyhow::{Context, Result, bail};
use arm_core::ik::{TipTarget, ik_closest};
use arm_core::{ArmModel, Joints, Pose, forward};
use nalgebra::Vector3;
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::record::{JointSample, Recorder, RunInfo, now_ns};
use crate::tasks::drive::{DriveState, Driver, check_arrival};
use crate::tasks::motion::{Move, move_duration, plan_joint_move, plan_tip_move};
use crate::tasks::spec::{AlarmAction, Outputs, TargetSpec};
use crate::tasks::target::{ArmTarget, end_run, open_target};

pub use table::check_above_table;

/// Height of the table plane in the base frame, m.
pub const TABLE_Z_M: f64 = 0.0;
/// Time each sag-correcting goal at the end of a kit move is held, s.
const SETTLE_S: f64 = 0.3;
/// Distance of a touch's approach point above the table, back along the stylus, m.
const APPROACH_M: f64 = 0.030;
/// A kit move has arrived when every joint is this close to its target, rad.
const ARRIVAL_TOLERANCE_RAD: f64 = 0.02;

/// A task: its settings (serde, `deny_unknown_fields`), checked by `validate` before the
/// arm is opened, then run on a [`Session`].
pub trait Task: Serialize + DeserializeOwned + Default + Clone {
    /// The task's name (the recording's `task`).
    const NAME: &'static str;
    /// What `validate` hands to `run` (the checked settings, a plan).
    type Plan;
    /// What the run returns (to the command line as text or JSON, to Python as objects).
    type Output: Serialize;
    /// Check every setting (the error names the field) and plan what can be planned
    /// before the arm is opened.
    ///
    /// # Errors
    /// The first invalid setting, a plan that cannot be made.
    fn validate(&self, model: &ArmModel) -> Result<Self::Plan>;
    /// Run on the session.
    ///
    /// # Errors
    /// As the task says.
    fn run(&self, plan: Self::Plan, session: &mut Session) -> Result<Self::Output>;
}

/// Validate `task`, open a session on the arm `spec` names with the outputs `out`, run the
/// task, and end the run (whatever the task's result).
///
/// # Errors
/// As [`Task::validate`], [`Session::open`], [`Task::run`] and [`Session::end`].
pub fn run_task<T: Task>(
    model: &ArmModel,
    task: &T,
    spec: &TargetSpec,
    out: &Outputs,
) -> Result<T::Output> {
    let plan = task.validate(model)?;
    let settings = toml::to_string(task).unwrap_or_else(|e| format!("# not serialisable: {e}"));
    let mut session = Session::open(model, spec, out, T::NAME, settings)?;
    let result = task.run(plan, &mut session);
    session.end(result)
}

/// The arm, its recording and live views, and the task's clock, for one run.
pub struct Session {
    model: ArmModel,
    spec: TargetSpec,
    out: Outputs,
    info: RunInfo,
    target: Box<dyn ArmTarget>,
    recorder: Option<Recorder>,
    recording_opened: bool,
    state: Option<DriveState>,
    moved: bool,
    /// What a servo alarm does, during the motions and at the end of the run.
    pub on_alarm: AlarmAction,
    /// Height of the table plane, m: no motion takes any part of the arm below it.
    pub table_z: f64,
    #[cfg(feature = "vision")]
    scene: Vec<arm_vision::scene::Candy>,
    #[cfg(feature = "vision")]
    marks: Vec<arm_vision::marks::Mark>,
}

impl Session {
    /// Open the arm `spec` names (torque on, holding where it is). The recording and the
    /// live views of `out` open with the first motion. `task` and `settings` (TOML) go
    /// into the recording's metadata.
    ///
    /// # Errors
    /// A bad calibration or protocol, a port that cannot be opened, a servo that does not
    /// answer.
    pub fn open(
        model: &ArmModel,
        spec: &TargetSpec,
        out: &Outputs,
        task: &str,
        settings: String,
    ) -> Result<Self> {
        // Before the arm is opened: a recording that would replace a file is refused now.
        if let Some(p) = &out.record {
            crate::record::check_run_path(p, out.force)?;
        }
        let target = open_target(model, spec)?;
        let info = RunInfo {
            task: task.to_owned(),
            command_line: out.command_line.clone(),
            calibration: target.calibration_text(),
            target: target.name(),
            settings,
        };
        Ok(Session {
            model: *model,
            spec: spec.clone(),
            out: out.clone(),
            info,
            target,
            recorder: None,
            recording_opened: false,
            state: None,
            moved: false,
            on_alarm: AlarmAction::default(),
            table_z: TABLE_Z_M,
            #[cfg(feature = "vision")]
            scene: Vec::new(),
            #[cfg(feature = "vision")]
            marks: Vec::new(),
        })
    }

    /// The arm model.
    #[must_use]
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// Whether the arm is the simulator.
    #[must_use]
    pub fn is_simulated(&mut self) -> bool {
        self.target.sim().is_some()
    }

    /// `simulated` or the port.
    #[must_use]
    pub fn target_name(&self) -> String {
        self.target.name()
    }

    /// The recording's file, when the session records.
    #[must_use]
    pub fn recording_path(&self) -> Option<String> {
        self.out.record.as_ref().map(|p| p.display().to_string())
    }

    /// The task's time so far, s (the recording's clock).
    #[must_use]
    pub fn time(&self) -> f64 {
        self.state.map_or(0.0, |s| s.t)
    }

    /// Start the task's clock again at 0 (the recording's stamps start from there).
    pub fn restart_clock(&mut self) {
        if let Some(s) = self.state.as_mut() {
            s.t = 0.0;
        }
    }

    /// The calibration's speed limits, rad/s.
    #[must_use]
    pub fn max_speeds(&self) -> [f64; 4] {
        core::array::from_fn(|j| self.target.calibration().joints[j].max_speed)
    }

    fn start_recording(&mut self) -> Result<()> {
        if self.recording_opened {
            return Ok(());
        }
        self.recording_opened = true;
        let start_ns = now_ns();
        self.recorder = crate::live::recorder(
            self.out.record.as_deref(),
            self.out.force,
            self.out.live.as_deref(),
            &self.model,
            &self.info,
            start_ns,
        )?;
        let d = Driver::new(self.target.as_mut(), None, start_ns, !self.out.fast)?;
        self.state = Some(d.state());
        Ok(())
    }

    /// Run `f` with the session's driver (its clock carried on from the last motion),
    /// its cycles recorded when `record`. The first motion opens the recording.
    ///
    /// # Errors
    /// As `f`; a recording or live view that cannot be opened.
    pub fn drive<R>(
        &mut self,
        record: bool,
        f: impl FnOnce(&mut Driver<'_>) -> Result<R>,
    ) -> Result<R> {
        self.start_recording()?;
        self.moved = true;
        let state = self.state.context("the session's clock is not started")?;
        let rec = if record { self.recorder.as_mut() } else { None };
        let mut d = Driver::resume(self.target.as_mut(), rec, state);
        d.on_alarm = self.on_alarm;
        let r = f(&mut d);
        self.state = Some(d.state());
        r
    }

    /// Bring the arm smoothly to `q` within `duration` s, outside the task's clock and the
    /// recording (the way to a task's start).
    ///
    /// # Errors
    /// The arm cannot be read or moved.
    pub fn go_to(&mut self, q: &Joints, duration: f64) -> Result<()> {
        self.start_recording()?;
        self.moved = true;
        self.target.go_to(q, duration)?;
        if let Some(s) = self.state.as_mut() {
            s.q = *q;
        }
        Ok(())
    }

    /// Put the simulated arm at `q` instantly (an error on a real arm).
    ///
    /// # Errors
    /// A real arm; `q` outside the limits.
    pub fn place(&mut self, q: &Joints) -> Result<()> {
        self.target.place(q)?;
        if let Some(s) = self.state.as_mut() {
            s.q = *q;
        }
        Ok(())
    }

    /// Read the arm's present state.
    ///
    /// # Errors
    /// The arm cannot be read.
    pub fn read(&mut self) -> Result<JointSample> {
        self.target.read()
    }

    /// Where the next motion starts: the last goal sent, or where the arm is.
    ///
    /// # Errors
    /// The arm cannot be read.
    pub fn goal(&mut self) -> Result<Joints> {
        match self.state {
            Some(s) => Ok(s.q),
            None => Ok(self.target.read()?.position),
        }
    }

    /// Refuse `samples` `(t, q)` (named `what`) that take the arm below the table.
    ///
    /// # Errors
    /// The lowest point below the table, named.
    pub fn check_table(
        &self,
        samples: impl IntoIterator<Item = (f64, Joints)>,
        what: &str,
    ) -> Result<()> {
        check_above_table(&self.model, samples, self.table_z, what)
    }

    /// Run a planned move, recorded, then hold its end with the sag taken out; returns
    /// the last measurement.
    ///
    /// # Errors
    /// As [`Driver::run`] and [`Driver::settle`].
    pub fn run_move(&mut self, mv: &Move) -> Result<JointSample> {
        self.check_table(mv.samples.iter().map(|(t, s)| (*t, s.q)), "the move")?;
        let model = self.model;
        let Some(want) = mv.end() else {
            bail!("an empty move");
        };
        self.drive(true, |d| {
            d.run(mv)?;
            d.settle(&model, &want, 2, SETTLE_S).map(|(_, m)| m)
        })
    }

    /// Move to the configuration `q` (rad): a rest-to-rest quintic within the limits,
    /// the calibration's speed limits and above the table, checked before anything moves,
    /// the sag at the end taken out. Returns the measured configuration.
    ///
    /// # Errors
    /// A target outside the limits or a path through the table (nothing moved), a failed
    /// cycle, an arm that did not arrive.
    pub fn move_to(&mut self, q: &Joints) -> Result<Joints> {
        let from = self.goal()?;
        let mv = plan_joint_move(
            &self.model,
            &from,
            q,
            move_duration(&from, q, &self.max_speeds()),
            self.table_z,
        )?;
        self.arrive(&mv)
    }

    fn arrive(&mut self, mv: &Move) -> Result<Joints> {
        let m = self.run_move(mv)?;
        let want = mv.end().unwrap_or(m.position);
        check_arrival(&self.model, &want, &m.position, ARRIVAL_TOLERANCE_RAD)?;
        Ok(m.position)
    }

    /// Move the stylus tip to `point` (m, base frame) with the stylus at `pitch` (rad, 0
    /// horizontal, -pi/2 down), on the IK branch closest to the present goal. Returns the
    /// measured configuration.
    ///
    /// # Errors
    /// A point out of reach or needing a configuration outside the limits, a path through
    /// the table (the reason said; nothing moved), a failed cycle.
    pub fn move_tip(&mut self, point: &Vector3<f64>, pitch: f64) -> Result<Joints> {
        let from = self.goal()?;
        let target = TipTarget {
            position: *point,
            pitch,
        };
        let mv = plan_tip_move(
            &self.model,
            &from,
            &target,
            self.table_z,
            &self.max_speeds(),
        )?;
        self.arrive(&mv)
    }

    /// Touch the table at `(x, y)` (m) with the steepest stylus pitch that reaches it
    /// (straight down to -45 deg): approach from above, down to the table, lift again.
    ///
    /// # Errors
    /// A point out of reach at every pitch, a failed move.
    pub fn touch(&mut self, xy: [f64; 2]) -> Result<Touched> {
        let [x, y] = xy;
        if !(x.is_finite() && y.is_finite()) {
            bail!("touch: the table point must be finite, got ({x}, {y})");
        }
        let from = self.goal()?;
        let z = self.table_z;
        let model = &self.model;
        let az = y.atan2(x);
        let reach = |t: &TipTarget| {
            ik_closest(model, t, &from)
                .ok()
                .and_then(|s| s.valid().ok())
                .is_some()
        };
        let plan = [-90.0f64, -80.0, -70.0, -60.0, -50.0, -45.0]
            .into_iter()
            .find_map(|deg| {
                let pitch = deg.to_radians();
                let axis =
                    Vector3::new(az.cos() * pitch.cos(), az.sin() * pitch.cos(), pitch.sin());
                let down = Vector3::new(x, y, z);
                let touch = TipTarget {
                    position: down,
                    pitch,
                };
                let approach = TipTarget {
                    position: down - axis * APPROACH_M,
                    pitch,
                };
                (reach(&touch) && reach(&approach)).then_some((pitch, touch, approach))
            });
        let Some((pitch, touch, approach)) = plan else {
            bail!(
                "touch: ({:.1}, {:.1}) mm on the table is out of reach with a stylus pitch between -90 and -45 deg; nothing moved",
                x * 1000.0,
                y * 1000.0
            );
        };
        self.move_tip(&approach.position, pitch)?;
        let q = self.move_tip(&touch.position, pitch)?;
        let tip = forward(&self.model, &q)
            .stylus(&self.model)
            .translation
            .vector;
        self.move_tip(&approach.position, pitch)?;
        Ok(Touched {
            pitch_rad: pitch,
            tip_m: [tip.x, tip.y, tip.z],
            error_mm: (tip - touch.position).norm() * 1000.0,
        })
    }

    /// Follow a planned joint path `samples` (`(t, state)` at the control rate, starting
    /// where the arm is or close to it), recorded: the arm settles on the first sample
    /// with its sag taken out, then follows with `tracking`'s lead and sag correction (as
    /// the circle does). Checked against the table before anything moves.
    ///
    /// # Errors
    /// An empty path, a path through the table, a failed cycle, Ctrl-C.
    pub fn follow_path(
        &mut self,
        samples: &[(f64, arm_core::trajectory::JointState)],
        tracking: &crate::tasks::spec::Tracking,
    ) -> Result<crate::tasks::drive::Followed> {
        let Some((_, first)) = samples.first() else {
            bail!("follow_path: an empty path");
        };
        let first = first.q;
        self.check_table(samples.iter().map(|(t, s)| (*t, s.q)), "the path")?;
        let model = self.model;
        let correction = if tracking.gain_per_s > 0.0 {
            let (goal, _) = self
                .drive(true, |d| d.settle(&model, &first, 2, SETTLE_S))
                .context("cannot settle the arm on the path's first point")?;
            goal - first
        } else {
            Joints::zeros()
        };
        let commands: Vec<JointSample> = samples
            .iter()
            .map(|(_, s)| JointSample {
                position: s.q,
                velocity: s.qd,
                effort: Joints::zeros(),
            })
            .collect();
        let tracking = *tracking;
        self.drive(true, |d| {
            let mut opts = d.options(commands.len());
            opts.lead_s = tracking.lead_ms / 1000.0;
            opts.tracking_gain = tracking.gain_per_s;
            opts.max_correction = crate::tasks::run_circle::MAX_CORRECTION_RAD;
            opts.initial_correction = correction;
            opts.max_start_distance = crate::tasks::run_circle::MAX_CORRECTION_RAD + 0.1;
            let f = d.follow(&commands, &opts)?;
            if f.interrupted() {
                bail!("stopped by Ctrl-C; the arm holds its position");
            }
            Ok(f)
        })
    }

    /// Turn the arm's torque off (limp, to be moved by hand) or on, holding where it is.
    ///
    /// # Errors
    /// The servos cannot be written.
    pub fn set_torque(&mut self, on: bool) -> Result<()> {
        self.start_recording()?;
        self.moved = true;
        self.target.set_torque(on)
    }

    /// Open the live page's hand ([`crate::live::HandInbox`]): from now on the page takes
    /// the tip positions a user drags the simulated arm's tip to. Returns the pages.
    ///
    /// # Errors
    /// A real arm, or no live page (`--live`).
    pub fn open_page_hand(&mut self) -> Result<std::sync::Arc<crate::live::Pages>> {
        if self.target.sim().is_none() {
            bail!("the page's hand moves the simulated arm only; move a real arm yourself");
        }
        if self.out.fast {
            bail!("the page's hand moves the arm in real time; leave out --fast");
        }
        self.start_recording()?;
        let Some(pages) = self.recorder.as_ref().and_then(Recorder::live_pages) else {
            bail!("the page's hand needs the live page: add --live");
        };
        pages.open_hand();
        Ok(pages)
    }

    /// Read the limp arm (its torque off) at `how.rate_hz` as a hand moves it, each
    /// sample recorded on `/joint_states` at the task's time (the clock carried on, one
    /// period on from the last motion) and the camera image at `how.camera_hz` (0: none;
    /// rendered on the simulated arm), until `each` says stop or Ctrl-C; then the torque
    /// goes on again, holding where the hand left the arm. `hand` (the simulated arm only)
    /// is where a hand puts the arm at each sample, from this call's start. With
    /// `how.episode` the samples are marked as an episode on `/episode` (start and end
    /// stamped as its first and last sample). Paced on the wall clock unless the session
    /// is fast on the simulator. Returns the samples, `(task time, measured)`.
    ///
    /// # Errors
    /// A bad rate, a hand on a real arm, the arm cannot be read, the recording fails.
    pub fn sample_by_hand(
        &mut self,
        how: &Sampling,
        hand: Option<&dyn Fn(f64) -> Joints>,
        mut each: impl FnMut(f64, &JointSample) -> std::ops::ControlFlow<()>,
    ) -> Result<Vec<(f64, JointSample)>> {
        let rate_hz = how.rate_hz;
        if !(rate_hz.is_finite() && (1.0..=1000.0).contains(&rate_hz)) {
            bail!("the sampling rate must be 1 to 1000 Hz, got {rate_hz}");
        }
        let sim = self.target.sim().is_some();
        if hand.is_some() && !sim {
            bail!("a scripted hand moves the simulated arm only; on a real arm move it yourself");
        }
        self.set_torque(false)?;
        let result = self.sample_loop(how, sim, hand, &mut each);
        let on = self.target.set_torque(true);
        let samples = result?;
        on.context("the demonstration is recorded, but the torque could not be turned on again")?;
        if let (Some(s), Some((_, last))) = (self.state.as_mut(), samples.last()) {
            s.q = last.position;
        }
        Ok(samples)
    }

    fn stamp(&self, t: f64) -> Option<u64> {
        self.state
            .map(|st| st.start_ns + (t.max(0.0) * 1e9).round() as u64)
    }

    fn mark(&mut self, t: f64, event: &str, episode: &(usize, String)) -> Result<()> {
        let stamp = self.stamp(t);
        if let (Some(rec), Some(stamp)) = (self.recorder.as_mut(), stamp) {
            let mark = crate::record::read::EpisodeMark {
                event: event.to_owned(),
                index: episode.0,
                task: episode.1.clone(),
            };
            rec.record_episode(stamp, &mark)
                .context("cannot record the episode's mark")?;
        }
        Ok(())
    }

    fn sample_loop(
        &mut self,
        how: &Sampling,
        sim: bool,
        hand: Option<&dyn Fn(f64) -> Joints>,
        each: &mut dyn FnMut(f64, &JointSample) -> std::ops::ControlFlow<()>,
    ) -> Result<Vec<(f64, JointSample)>> {
        let dt = 1.0 / how.rate_hz;
        let paced = !sim || !self.out.fast;
        let stop = crate::tasks::run_circle::interrupt_flag();
        let t0 = if self.time() > 0.0 {
            self.time() + dt
        } else {
            0.0
        };
        let wall0 = std::time::Instant::now();
        let mut samples = Vec::new();
        for k in 0u64.. {
            if stop.load(std::sync::atomic::Ordering::Relaxed) {
                break;
            }
            let tk = k as f64 * dt;
            if let (Some(h), Some(bus)) = (hand, self.target.sim()) {
                bus.move_by_hand(&h(tk));
            }
            let m = self.target.read()?;
            let t = t0 + tk;
            if let Some(s) = self.state.as_mut() {
                s.t = t;
            }
            if let (0, Some(e)) = (k, &how.episode) {
                self.mark(t, "start", e)?;
            }
            if let (Some(stamp), Some(rec)) = (self.stamp(t), self.recorder.as_mut()) {
                rec.record_measured(stamp, &m)
                    .context("the recording failed; the demonstration so far is lost")?;
            }
            samples.push((t, m));
            // Camera frame n is due at sample k when floor(k * camera_hz / rate) reaches n.
            let frame = |k: f64| (k * how.camera_hz / how.rate_hz + 1e-9).floor();
            if how.camera_hz > 0.0 && (k == 0 || frame(k as f64) != frame(k as f64 - 1.0)) {
                self.look_and_record()?;
            }
            if each(t, &m).is_break() {
                break;
            }
            if sim {
                self.target.wait(dt)?;
            }
            if paced {
                let due = wall0 + std::time::Duration::from_secs_f64(tk + dt);
                if let Some(rest) = due.checked_duration_since(std::time::Instant::now()) {
                    std::thread::sleep(rest);
                }
            }
        }
        if let (Some((t, _)), Some(e)) = (samples.last(), &how.episode) {
            self.mark(*t, "end", e)?;
        }
        Ok(samples)
    }

    #[cfg(feature = "vision")]
    fn look_and_record(&mut self) -> Result<()> {
        self.look().map(|_| ())
    }

    #[cfg(not(feature = "vision"))]
    fn look_and_record(&mut self) -> Result<()> {
        bail!("camera_hz: this build has no camera (the vision part); give camera_hz = 0")
    }

    /// The camera's optical frame at the measured configuration (OpenCV convention).
    ///
    /// # Errors
    /// The arm cannot be read.
    pub fn camera_pose(&mut self) -> Result<Pose> {
        let q = self.target.read()?.position;
        Ok(forward(&self.model, &q).camera_optical(&self.model))
    }

    /// Set the simulated table's candies (the scene [`Session::look`] renders).
    #[cfg(feature = "vision")]
    pub fn set_scene(&mut self, candies: Vec<arm_vision::scene::Candy>) {
        self.scene = candies;
    }

    /// Draw pen marks (lines, rings) on the simulated table (what [`Session::look`]
    /// renders besides the candies).
    ///
    /// # Errors
    /// A mark with a bad number, named.
    #[cfg(feature = "vision")]
    pub fn set_marks(&mut self, marks: Vec<arm_vision::marks::Mark>) -> Result<()> {
        for m in &marks {
            m.validate().context("the marks on the table")?;
        }
        self.marks = marks;
        Ok(())
    }

    /// The camera's image at the present pose: rendered from the session's scene on the
    /// simulated arm (a real camera is not wired into sessions yet); recorded and served
    /// live when the session records or serves.
    ///
    /// # Errors
    /// A real arm; a scene that cannot be rendered.
    #[cfg(feature = "vision")]
    pub fn look(&mut self) -> Result<arm_vision::Image> {
        if self.target.sim().is_none() {
            bail!(
                "look: sessions render the camera image on the simulated arm only; use `arm-cli probe --camera` for a real camera"
            );
        }
        let camera = self.camera_pose()?;
        let mut sc = arm_vision::scene::SceneConfig::new(0, camera);
        sc.table_z = self.table_z;
        sc.candies = Some(self.scene.clone());
        sc.marks.clone_from(&self.marks);
        let image = arm_vision::scene::render_scene(&sc)
            .context("cannot render the camera image")?
            .image;
        // Recorded (and shown live) at the task's time, as the probe records its views.
        if let Some(stamp) = self.state.and_then(|st| self.stamp(st.t))
            && let Some(rec) = self.recorder.as_mut()
        {
            let rgb = crate::tasks::probe::bgr_to_rgb(&image);
            let jpeg = crate::tasks::probe::jpeg(&rgb, image.width, image.height)?;
            rec.record_image(stamp, "jpeg", jpeg)
                .context("cannot record the camera image")?;
        }
        Ok(image)
    }

    /// End the run: close the recording, then (after any motion) send the arm to its rest
    /// pose, torque off ([`end_run`]). Returns `result` unless ending failed.
    ///
    /// # Errors
    /// `result`'s error first, then a recording that cannot be closed, then a failed end.
    pub fn end<R>(mut self, result: Result<R>) -> Result<R> {
        let rec = self.recorder.take().map(Recorder::finish);
        let ended = self
            .moved
            .then(|| end_run(&self.model, self.target.as_mut(), &self.spec, self.on_alarm));
        let r = result?;
        if let Some(rec) = rec {
            rec.context("cannot close the recording")?;
        }
        if let Some(e) = ended {
            e?;
        }
        Ok(r)
    }
}

/// How [`Session::sample_by_hand`] samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Sampling {
    /// How often the joints are read, Hz.
    pub rate_hz: f64,
    /// How often the camera image is recorded, Hz (0: never).
    pub camera_hz: f64,
    /// Mark the samples as this episode (its number and task text) on `/episode`.
    pub episode: Option<(usize, String)>,
}

/// What a touch did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Touched {
    /// The stylus pitch used, rad.
    pub pitch_rad: f64,
    /// The measured tip at the touch, m.
    pub tip_m: [f64; 3],
    /// Distance of the measured tip from the table point, mm.
    pub error_mm: f64,
}

/// Read a task from a TOML file (unknown fields refused, missing ones defaulted): the one
/// place a task file is read.
///
/// # Errors
/// As [`crate::tasks::spec::load`].
pub fn load_task<T: Task>(path: &std::path::Path) -> Result<T> {
    crate::tasks::spec::load(path)
}

/// A camera task's view of the table (from its settings in mm): the configuration over
/// `view_mm` with the camera `camera_height_mm` above the table (lower when out of reach,
/// as [`camera_view`]), the camera's pose there, and how wide a pen of `pen_mm` draws in
/// the C270's image.
#[cfg(feature = "vision")]
#[derive(Debug, Clone, Copy)]
pub struct TableView {
    /// The configuration.
    pub q: Joints,
    /// The camera's optical frame there.
    pub camera: Pose,
    /// The pen's width in the image, px.
    pub pen_px: f64,
}

/// The [`TableView`] of a camera task's settings; the error names them.
///
/// # Errors
/// No configuration sees the point; a pose that does not see the table.
#[cfg(feature = "vision")]
pub fn table_view(
    model: &ArmModel,
    view_mm: [f64; 2],
    camera_height_mm: f64,
    table_z: f64,
    pen_mm: f64,
) -> Result<TableView> {
    let (q, camera) = camera_view(
        model,
        [view_mm[0] / 1000.0, view_mm[1] / 1000.0],
        camera_height_mm / 1000.0,
        table_z,
    )
    .context("view_mm, camera_height_mm, table_z")?;
    let intr = arm_vision::Intrinsics::c270();
    let pen_px = arm_vision::marks::width_px(&intr, &camera, table_z, pen_mm / 1000.0)?;
    Ok(TableView { q, camera, pen_px })
}

/// A configuration (near home) that puts the camera's optical centre at `xy` (m) and
/// `height` above the table `table_z` (m) looking straight down (the stylus vertical), and
/// the camera's pose there; lower heights are tried, down to 80 mm, when out of reach.
///
/// # Errors
/// No such configuration within the limits.
#[cfg(feature = "vision")]
pub fn camera_view(
    model: &ArmModel,
    xy: [f64; 2],
    height: f64,
    table_z: f64,
) -> Result<(Joints, Pose)> {
    let home = crate::tasks::motion::home();
    let mut h = height;
    while h >= 0.08 - 1e-9 {
        let q = crate::tasks::probe::tip_for_camera(
            model,
            (xy[0], xy[1]),
            table_z + h,
            -core::f64::consts::FRAC_PI_2,
            &home,
        );
        if let Some(q) = q {
            return Ok((q, forward(model, &q).camera_optical(model)));
        }
        h -= 0.01;
    }
    bail!(
        "no configuration puts the camera {:.0} mm or lower above ({:.1}, {:.1}) mm looking down",
        height * 1000.0,
        xy[0] * 1000.0,
        xy[1] * 1000.0
    )
}
