//! `teach`: show the arm a path by moving it by hand, its torque off, the joint states
//! recorded at a fixed rate, in one or more episodes (each marked on `/episode` with its
//! task text, for `replay` and `export lerobot`). On the simulated arm a scripted hand
//! ([`ScriptedHand`]) moves it; on a real arm a person does, and Enter ends an episode.

use std::ops::ControlFlow;
use std::sync::mpsc;

use anyhow::{Result, bail};
use arm_core::{ArmModel, Joints, forward};
use serde::{Deserialize, Serialize};

use crate::session::{Sampling, Session, Task};
use crate::tasks::hand::ScriptedHand;

/// Who moves the arm while it is taught.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Hand {
    /// The scripted hand on the simulated arm, a person on a real one.
    #[default]
    Auto,
    /// The scripted hand (the simulated arm only).
    Scripted,
    /// Nobody scripted: a person moves the arm (a simulated arm falls limp).
    Person,
    /// A user drags the simulated arm's tip in the live page's 3-D view (`--live`).
    Page,
}

/// The fastest a joint follows the page's hand, rad/s (a brisk hand, well inside an
/// AX-12A's no-load speed of about 6 rad/s).
const PAGE_HAND_SPEED: f64 = 1.5;

/// The page's hand: each pushed tip position becomes a goal (IK at the present stylus
/// pitch, on the branch closest to where the arm is; refused outside the limits or below
/// the table), which the arm is pulled towards at [`PAGE_HAND_SPEED`] at most.
struct PageHand {
    pages: std::sync::Arc<crate::live::Pages>,
    model: ArmModel,
    table_z: f64,
    state: std::cell::RefCell<PageHandState>,
}

struct PageHandState {
    t: f64,
    q: Joints,
    goal: Option<Joints>,
    seen: u64,
}

impl PageHand {
    fn at(&self, t: f64) -> Joints {
        let mut s = self.state.borrow_mut();
        if let Some((n, p)) = self.pages.hand().latest()
            && n != s.seen
        {
            s.seen = n;
            let pitch = forward(&self.model, &s.q).pitch();
            let target = arm_core::ik::TipTarget {
                position: nalgebra::Vector3::new(p[0], p[1], p[2]),
                pitch,
            };
            if let Some(q) = arm_core::ik::ik_closest(&self.model, &target, &s.q)
                .ok()
                .and_then(|sol| sol.valid().ok())
                .filter(|q| {
                    crate::session::check_above_table(&self.model, [(t, *q)], self.table_z, "")
                        .is_ok()
                })
            {
                s.goal = Some(q);
            }
        }
        let step = PAGE_HAND_SPEED * (t - s.t).max(0.0);
        s.t = t;
        if let Some(g) = s.goal {
            let q = s.q;
            s.q = q + (g - q).map(|d| d.clamp(-step, step));
        }
        s.q
    }
}

/// The teach task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TeachTask {
    /// How often the joints are read, Hz.
    pub rate_hz: f64,
    /// Length of each episode, s; 0: until Enter (a person teaching).
    pub seconds: f64,
    /// How many episodes; 0: until `q` + Enter or Ctrl-C.
    pub episodes: usize,
    /// What the demonstration shows (each episode's task text, as LeRobot names it).
    pub task_text: String,
    /// Who moves the arm.
    pub hand: Hand,
    /// How often the camera image is recorded, Hz (0: never; the simulated arm renders
    /// it).
    pub camera_hz: f64,
}

impl Default for TeachTask {
    fn default() -> Self {
        TeachTask {
            rate_hz: 50.0,
            seconds: 10.0,
            episodes: 1,
            task_text: "move the arm by hand".to_owned(),
            hand: Hand::Auto,
            camera_hz: 0.0,
        }
    }
}

/// One taught episode.
#[derive(Debug, Clone, Serialize)]
pub struct TaughtEpisode {
    /// Its number, from 0.
    pub index: usize,
    /// Its task text.
    pub task: String,
    /// Samples read.
    pub samples: usize,
    /// Its length, s.
    pub seconds: f64,
    /// How far the stylus tip travelled, mm.
    pub tip_travel_mm: f64,
    /// The largest joint rate between samples, rad/s.
    pub max_joint_speed: f64,
}

/// What the teaching recorded.
#[derive(Debug, Clone, Serialize)]
pub struct TeachReport {
    /// `simulated` or the port.
    pub target: String,
    /// Who moved the arm: `scripted`, `page` or `person`.
    pub hand: String,
    /// The sampling rate, Hz.
    pub rate_hz: f64,
    /// The episodes.
    pub episodes: Vec<TaughtEpisode>,
    /// The recording.
    pub recording: Option<String>,
}

impl Task for TeachTask {
    const NAME: &'static str = "teach";
    type Plan = ();
    type Output = TeachReport;

    fn validate(&self, _model: &ArmModel) -> Result<()> {
        if !(self.rate_hz.is_finite() && (1.0..=1000.0).contains(&self.rate_hz)) {
            bail!(
                "rate_hz: the sampling rate must be 1 to 1000 Hz, got {}",
                self.rate_hz
            );
        }
        if !(self.seconds.is_finite() && (0.0..=3600.0).contains(&self.seconds)) {
            bail!(
                "seconds: an episode lasts 0 (until Enter) to 3600 s, got {}",
                self.seconds
            );
        }
        if self.episodes > 1000 {
            bail!(
                "episodes: at most 1000 in one recording, got {}",
                self.episodes
            );
        }
        if !(self.camera_hz.is_finite() && (0.0..=self.rate_hz).contains(&self.camera_hz)) {
            bail!(
                "camera_hz: 0 (no camera) up to the sampling rate {} Hz, got {}",
                self.rate_hz,
                self.camera_hz
            );
        }
        if self.hand == Hand::Scripted && self.seconds == 0.0 {
            bail!("seconds: the scripted hand's path needs a length; give seconds > 0");
        }
        if self.task_text.trim().is_empty() {
            bail!("task_text: say what the demonstration shows (LeRobot's task text)");
        }
        Ok(())
    }

    fn run(&self, (): (), session: &mut Session) -> Result<TeachReport> {
        let sim = session.is_simulated();
        let scripted = match self.hand {
            Hand::Auto => sim,
            Hand::Scripted | Hand::Page => true,
            Hand::Person => false,
        };
        let page = if self.hand == Hand::Page {
            let pages = session.open_page_hand()?;
            let q = session.goal()?;
            eprintln!("teach: drag the arm's tip (the red dot) in the live page's 3-D view");
            Some(PageHand {
                pages,
                model: *session.model(),
                table_z: session.table_z,
                state: std::cell::RefCell::new(PageHandState {
                    t: 0.0,
                    q,
                    goal: None,
                    seen: 0,
                }),
            })
        } else {
            None
        };
        // A person (at the arm or at the page) can end episodes with Enter.
        let person = !scripted || self.hand == Hand::Page;
        if !person && self.seconds == 0.0 {
            bail!("seconds: the scripted hand's path needs a length; give seconds > 0");
        }
        if person && self.seconds == 0.0 && !stdin_is_terminal() {
            bail!(
                "seconds: with nobody at a terminal to press Enter an episode needs a length; give --seconds"
            );
        }
        if person && self.episodes == 0 && !stdin_is_terminal() {
            bail!("episodes: with nobody at a terminal to press q, give a number of episodes");
        }
        let keys = (person && stdin_is_terminal()).then(key_lines);
        if !scripted {
            eprintln!(
                "teach: the torque goes off; move the arm by hand. {}",
                if self.seconds > 0.0 {
                    format!(
                        "Each episode lasts {} s; Enter ends one early, q + Enter ends teaching.",
                        self.seconds
                    )
                } else {
                    "Enter ends an episode, q + Enter (or Ctrl-C) ends teaching.".to_owned()
                }
            );
        }
        let model = *session.model();
        let mut episodes = Vec::new();
        let mut finished = false;
        for index in 0.. {
            if finished || (self.episodes > 0 && index >= self.episodes) {
                break;
            }
            let start = session.goal()?;
            let path = ScriptedHand {
                start,
                duration: self.seconds,
            };
            let hand_at = |t: f64| match &page {
                Some(p) => p.at(t),
                None => path.at(t),
            };
            let hand: Option<&dyn Fn(f64) -> Joints> = scripted.then_some(&hand_at as _);
            if !scripted {
                eprintln!("episode {index}: recording");
            }
            let seconds = self.seconds;
            let how = Sampling {
                rate_hz: self.rate_hz,
                camera_hz: self.camera_hz,
                episode: Some((index, self.task_text.clone())),
            };
            let mut first = None;
            let samples = session.sample_by_hand(&how, hand, |t, _| {
                let t0 = *first.get_or_insert(t);
                if seconds > 0.0 && t - t0 >= seconds - 1e-9 {
                    return ControlFlow::Break(());
                }
                match keys.as_ref().and_then(|k| k.try_recv().ok()) {
                    Some(line) if line.trim() == "q" => {
                        finished = true;
                        ControlFlow::Break(())
                    }
                    Some(_) => ControlFlow::Break(()),
                    None => ControlFlow::Continue(()),
                }
            })?;
            let interrupted = crate::tasks::run_circle::interrupt_flag()
                .load(std::sync::atomic::Ordering::Relaxed);
            finished |= interrupted;
            episodes.push(summary(&model, index, &self.task_text, &samples));
        }
        Ok(TeachReport {
            target: session.target_name(),
            hand: match (&page, scripted) {
                (Some(_), _) => "page",
                (None, true) => "scripted",
                (None, false) => "person",
            }
            .to_owned(),
            rate_hz: self.rate_hz,
            episodes,
            recording: session.recording_path(),
        })
    }
}

fn summary(
    model: &ArmModel,
    index: usize,
    task: &str,
    samples: &[(f64, crate::record::JointSample)],
) -> TaughtEpisode {
    let tips: Vec<_> = samples
        .iter()
        .map(|(_, m)| forward(model, &m.position).stylus(model).translation.vector)
        .collect();
    TaughtEpisode {
        index,
        task: task.to_owned(),
        samples: samples.len(),
        seconds: match (samples.first(), samples.last()) {
            (Some(a), Some(b)) => b.0 - a.0,
            _ => 0.0,
        },
        tip_travel_mm: tips.windows(2).map(|w| (w[1] - w[0]).norm()).sum::<f64>() * 1000.0,
        // From the angles (a servo moved by hand reports no speed).
        max_joint_speed: samples
            .windows(2)
            .filter(|w| w[1].0 > w[0].0)
            .map(|w| (w[1].1.position - w[0].1.position).amax() / (w[1].0 - w[0].0))
            .fold(0.0, f64::max),
    }
}

fn stdin_is_terminal() -> bool {
    use std::io::IsTerminal;
    std::io::stdin().is_terminal()
}

/// The lines typed on standard input, as they come.
fn key_lines() -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// Print the report as text.
pub fn print_report(r: &TeachReport) {
    println!(
        "taught on the {} arm ({} hand), {} Hz:",
        r.target, r.hand, r.rate_hz
    );
    for e in &r.episodes {
        println!(
            "  episode {}: {:.1} s, {} samples, tip travelled {:.0} mm, fastest joint {:.2} rad/s  ({})",
            e.index, e.seconds, e.samples, e.tip_travel_mm, e.max_joint_speed, e.task
        );
    }
    if let Some(p) = &r.recording {
        println!("recorded: {p}  (replay it: arm-cli replay {p})");
    }
}
