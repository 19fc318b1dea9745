//! `arm-cli setup`: bring factory-fresh (or unknown) servos into the arm, one at a time.

use anyhow::{Context, Result};
use arm_hw::Transport;
use arm_hw::arm::Calibration;
use arm_hw::setup::{self, Outcome, Question, ServoInfo};
use arm_hw::sim::ServoBus;
use arm_hw::transport::SerialTransport;

use crate::cmd::args::ask;
use crate::cmd::doctor::ArmArgs;
use crate::profile;

/// `arm-cli setup`.
#[derive(clap::Args, Debug)]
pub struct SetupArgs {
    /// The arm: its port or the simulator, its profile (made if missing).
    #[command(flatten)]
    pub arm: ArmArgs,
    /// Set up only this joint's servo (1-4); default: all four in turn.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=4))]
    pub joint: Option<u8>,
    /// Answer yes to every question (EEPROM writes, the centring move).
    #[arg(long, conflicts_with = "dry_run")]
    pub yes: bool,
    /// Answer no to every write: only show what would change.
    #[arg(long)]
    pub dry_run: bool,
    /// Offer a factory reset of each servo first.
    #[arg(long)]
    pub factory_reset: bool,
    /// Do not move the servo to its centre at the end.
    #[arg(long)]
    pub no_centre: bool,
}

fn describe(i: &ServoInfo) -> String {
    format!(
        "{} (model {}) firmware {}, ID {} at {} bps on {}, return delay {} us, position limits {}..={}",
        i.model,
        i.model.model_number(),
        i.firmware,
        i.id,
        i.baud,
        i.protocol,
        i.return_delay_us(),
        i.min_ticks,
        i.max_ticks
    )
}

/// Set up joint `j` on `t`, asking as the flags say; prints what it does.
fn one<T: Transport>(t: T, cal: &Calibration, j: usize, args: &SetupArgs) -> Result<(T, Outcome)> {
    let mut failed = None;
    let mut shown = false;
    let r = setup::set_up_joint(t, cal, j, args.factory_reset, |q, info| {
        if !shown {
            println!("joint {}: found {}", j + 1, describe(info));
            shown = true;
        }
        let prompt = match q {
            Question::FactoryReset { id } => {
                format!("  factory-reset servo ID {id} (every setting back to the factory's)?")
            }
            Question::Write(c) => format!(
                "  write {} = {} (now {}) to EEPROM?",
                c.register.name, c.to, c.from
            ),
            Question::Centre { ticks } => {
                if args.no_centre {
                    return false;
                }
                format!(
                    "  turn the torque on and move to the centre ({ticks} ticks) to fit the horn?"
                )
            }
        };
        let yes = if args.yes {
            true
        } else if args.dry_run {
            false
        } else {
            match ask(&prompt, "answer with --yes or --dry-run") {
                Ok(y) => y,
                Err(e) => {
                    failed.get_or_insert(e);
                    false
                }
            }
        };
        if args.yes || args.dry_run {
            println!("{prompt} {}", if yes { "yes" } else { "no" });
        }
        yes
    });
    if let Some(e) = failed {
        return Err(e);
    }
    let (t, out) = r.with_context(|| format!("setting up joint {}", j + 1))?;
    let n = out.written.len();
    println!(
        "joint {}: {} EEPROM write(s){}; now {}",
        j + 1,
        n,
        if out.declined.is_empty() {
            String::new()
        } else {
            format!(", {} declined", out.declined.len())
        },
        describe(&out.now)
    );
    if let Some(at) = out.centred_at {
        println!(
            "joint {}: at its centre ({at} ticks), torque on: fit the horn with its marks aligned",
            j + 1
        );
    }
    Ok((t, out))
}

/// Run `arm-cli setup`.
///
/// # Errors
/// No servo, several servos, a port that cannot be opened, a closed stdin.
pub fn run(args: &SetupArgs) -> Result<()> {
    let loaded = profile::load(
        args.arm.profile.arm.as_deref(),
        args.arm.profile.calibration.as_deref(),
    );
    let cal = match (loaded, &args.arm.profile.arm) {
        (Ok(Some((_, c))), _) => c,
        (Ok(None), _) => Calibration::course(args.arm.profile.protocol.into()),
        // A new arm: its profile starts from the defaults.
        (Err(_), Some(name)) if !profile::path(name)?.exists() => {
            let p = profile::path(name)?;
            let mut c = Calibration::course(args.arm.profile.protocol.into());
            c.port = args.arm.port.clone().filter(|p| p != "auto");
            profile::save(&p, &c)?;
            println!("made the arm profile {} ({name})", p.display());
            c
        }
        (Err(e), _) => return Err(e),
    };
    let joints: Vec<usize> = match args.joint {
        Some(k) => vec![usize::from(k) - 1],
        None => (0..4).collect(),
    };
    let (mut total, mut declined) = (0, 0);
    if args.arm.sim {
        let model = cal.joints[0].model;
        let mut habits = args.arm.habits.clone();
        habits.factory_fresh.get_or_insert(4);
        let mut t = habits.transport(cal.protocol, ServoBus::new(model.protocol()), 1_000_000)?;
        for &j in &joints {
            let n = t.sim_ref().servos().len();
            t.sim().plug_only(Some(j.min(n - 1)));
            let (back, out) = one(t, &cal, j, args)?;
            t = back;
            total += out.written.len();
            declined += out.declined.len();
        }
    } else {
        let port = crate::cmd::ports::resolve(args.arm.port.as_deref(), &cal)?.context(
            "say where the servo is: --port DEV (or `auto`, or set ARM_PORT), or --sim for simulated servos",
        )?;
        let mut t = SerialTransport::open(&port, 1_000_000)?;
        for w in t.warnings() {
            eprintln!("warning: {w}");
        }
        for &j in &joints {
            if args.joint.is_none() {
                crate::cmd::hw::wait_enter(
                    "setup",
                    &format!(
                        "Plug in only the servo of joint {} (it becomes ID {}).",
                        j + 1,
                        cal.joints[j].id
                    ),
                )?;
            }
            let (back, out) = one(t, &cal, j, args)?;
            t = back;
            total += out.written.len();
            declined += out.declined.len();
        }
    }
    let note = match (total, declined) {
        (0, 0) => " (nothing differed)".to_owned(),
        (_, 0) => String::new(),
        (_, d) => format!("; {d} declined: those cells still differ from the profile"),
    };
    println!("set-up done: {total} EEPROM write(s) in all{note}");
    Ok(())
}

/// On connect: report (once, on stderr) where the servos' EEPROM differs from the profile,
/// and how to write it with consent; nothing is written here.
pub fn warn_eeprom_differences<T: Transport>(arm: &mut arm_hw::arm::Arm<T>) {
    let cal = arm.calibration().clone();
    match setup::eeprom_differences(arm.bus_mut(), &cal) {
        Ok(d) if d.is_empty() => {}
        Ok(d) => {
            for (j, c) in &d {
                eprintln!(
                    "warning: joint {}: servo EEPROM {} is {}, the profile wants {}",
                    j + 1,
                    c.register.name,
                    c.from,
                    c.to
                );
            }
            eprintln!(
                "warning: nothing was written; `arm-cli setup --joint N` writes these after asking (or add --write-eeprom to the run)"
            );
        }
        Err(e) => eprintln!("warning: cannot compare the servos' EEPROM with the profile: {e}"),
    }
}
