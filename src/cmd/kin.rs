//! `arm-cli fk`, `arm-cli ik`, `arm-cli jacobian`: one-shot kinematics in human units
//! (millimetres, radians or degrees with `--deg`).

use anyhow::{Result, bail};
use arm_core::ik::{Base, Branch, Elbow, TipTarget, ik_all};
use arm_core::jacobian::{Jacobian, condition_number, jacobian_camera, jacobian_stylus};
use arm_core::{ArmModel, Joints, Pose, forward};
use clap::{Args, ValueEnum};
use serde::Serialize;

/// Angles as typed on the command line, converted to radians.
#[derive(Args, Debug, Clone)]
pub struct AngleUnit {
    /// Angles are in degrees (input and output) instead of radians.
    #[arg(long)]
    pub deg: bool,
}

impl AngleUnit {
    fn parse(&self, v: f64) -> f64 {
        if self.deg { v.to_radians() } else { v }
    }
    fn show(&self, v: f64) -> f64 {
        if self.deg { v.to_degrees() } else { v }
    }
    fn name(&self) -> &'static str {
        if self.deg { "deg" } else { "rad" }
    }
    /// A note on stderr when a value in radians is over a full turn: almost always an
    /// angle typed in degrees without `--deg`.
    fn hint(&self, what: &str, v: f64) {
        if !self.deg && v.abs() > std::f64::consts::TAU {
            eprintln!(
                "note: {what} is {v} rad, more than a full turn; angles are radians unless \
                 --deg is given (did you mean {v} deg? add --deg)"
            );
        }
    }
}

/// Arguments of `arm-cli fk`.
#[derive(Args, Debug)]
#[command(allow_negative_numbers = true)]
pub struct FkArgs {
    /// Joint angles q1 q2 q3 q4 (rad, or deg with --deg).
    #[arg(num_args = 4, value_names = ["Q1", "Q2", "Q3", "Q4"], required = true)]
    pub q: Vec<f64>,
    /// Angle unit.
    #[command(flatten)]
    pub unit: AngleUnit,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `arm-cli ik`.
#[derive(Args, Debug)]
#[command(allow_negative_numbers = true)]
pub struct IkArgs {
    /// Tip position x (mm, base frame).
    pub x: f64,
    /// Tip position y (mm).
    pub y: f64,
    /// Tip position z (mm).
    pub z: f64,
    /// Stylus pitch above the horizontal (rad, or deg with --deg); 0 = horizontal.
    #[arg(long, default_value_t = 0.0)]
    pub pitch: f64,
    /// Only the front-base solution with this elbow.
    #[arg(long, value_enum)]
    pub elbow: Option<ElbowArg>,
    /// Angle unit.
    #[command(flatten)]
    pub unit: AngleUnit,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Elbow choice on the command line.
#[derive(ValueEnum, Debug, Clone, Copy)]
pub enum ElbowArg {
    /// q3 <= 0 (the report's tables).
    Up,
    /// q3 > 0.
    Down,
}

/// Arguments of `arm-cli jacobian`.
#[derive(Args, Debug)]
#[command(allow_negative_numbers = true)]
pub struct JacobianArgs {
    /// Joint angles q1 q2 q3 q4 (rad, or deg with --deg).
    #[arg(num_args = 4, value_names = ["Q1", "Q2", "Q3", "Q4"], required = true)]
    pub q: Vec<f64>,
    /// The camera's Jacobian instead of the stylus tip's.
    #[arg(long)]
    pub camera: bool,
    /// Angle unit.
    #[command(flatten)]
    pub unit: AngleUnit,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

fn joints(values: &[f64], unit: &AngleUnit) -> Result<Joints> {
    if values.len() != 4 {
        bail!("give exactly four joint angles Q1 Q2 Q3 Q4");
    }
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        bail!("joint angle {v} is not a finite number");
    }
    for (i, &v) in values.iter().enumerate() {
        unit.hint(&format!("q{}", i + 1), v);
    }
    Ok(Joints::from_iterator(values.iter().map(|&v| unit.parse(v))))
}

/// A pose as a 4x4 homogeneous matrix, rows, translation in mm.
pub fn pose_rows_mm(p: &Pose) -> [[f64; 4]; 4] {
    let h = p.to_homogeneous();
    let mut rows = [[0.0; 4]; 4];
    for (r, row) in rows.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = if c == 3 && r < 3 {
                h[(r, c)] * 1000.0
            } else {
                h[(r, c)]
            };
        }
    }
    rows
}

fn print_matrix(title: &str, rows: &[[f64; 4]]) {
    println!("{title}");
    for row in rows {
        println!(
            "  [{:>10.4} {:>10.4} {:>10.4} {:>10.4} ]",
            row[0], row[1], row[2], row[3]
        );
    }
}

#[derive(Serialize)]
struct FkOut {
    q_rad: [f64; 4],
    t40_mm: [[f64; 4]; 4],
    t50_mm: [[f64; 4]; 4],
    pitch_rad: f64,
}

/// Run `arm-cli fk`.
pub fn fk(args: &FkArgs) -> Result<()> {
    let model = ArmModel::dtu();
    let q = joints(&args.q, &args.unit)?;
    let k = forward(&model, &q);
    let out = FkOut {
        q_rad: [q[0], q[1], q[2], q[3]],
        t40_mm: pose_rows_mm(&k.stylus(&model)),
        t50_mm: pose_rows_mm(&k.camera(&model)),
        pitch_rad: k.pitch(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    print_matrix("T40 (stylus, mm):", &out.t40_mm);
    print_matrix("T50 (camera, mm):", &out.t50_mm);
    println!(
        "stylus pitch: {:.6} {}",
        args.unit.show(out.pitch_rad),
        args.unit.name()
    );
    if let Err(e) = model.check_limits(&q) {
        println!("warning: {e}");
    }
    Ok(())
}

#[derive(Serialize)]
struct IkRow {
    base: &'static str,
    elbow: &'static str,
    q: [f64; 4],
    unit: &'static str,
    within_limits: bool,
    violation: Option<String>,
    tip_error_mm: f64,
}

fn branch_names(b: Branch) -> (&'static str, &'static str) {
    (
        match b.base {
            Base::Front => "front",
            Base::Flipped => "flipped",
        },
        match b.elbow {
            Elbow::Up => "up",
            Elbow::Down => "down",
        },
    )
}

/// Run `arm-cli ik`.
pub fn ik(args: &IkArgs) -> Result<()> {
    let model = ArmModel::dtu();
    if !args.pitch.is_finite() {
        bail!("--pitch {} is not a finite number", args.pitch);
    }
    args.unit.hint("--pitch", args.pitch);
    let target = TipTarget::new(
        args.x / 1000.0,
        args.y / 1000.0,
        args.z / 1000.0,
        args.unit.parse(args.pitch),
    );
    let sols = ik_all(&model, &target)?;
    let wanted = args.elbow.map(|e| Branch {
        base: Base::Front,
        elbow: match e {
            ElbowArg::Up => Elbow::Up,
            ElbowArg::Down => Elbow::Down,
        },
    });
    let rows: Vec<IkRow> = sols
        .iter()
        .filter(|s| wanted.is_none_or(|b| s.branch == b))
        .map(|s| {
            let (base, elbow) = branch_names(s.branch);
            let tip = forward(&model, &s.q).stylus(&model).translation.vector;
            IkRow {
                base,
                elbow,
                q: [0, 1, 2, 3].map(|i| args.unit.show(s.q[i])),
                unit: args.unit.name(),
                within_limits: s.is_valid(),
                violation: s.valid().err().map(|e| e.to_string()),
                tip_error_mm: (tip - target.position).norm() * 1000.0,
            }
        })
        .collect();
    if rows.is_empty() {
        bail!("that branch cannot reach the target; try the other elbow or leave out --elbow");
    }
    if let Some(b) = wanted
        && let Some(s) = sols.branch(b)
    {
        s.valid()?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "{:<8} {:<6} {:>10} {:>10} {:>10} {:>10}  {:>12}  limits",
        "base", "elbow", "q1", "q2", "q3", "q4", "tip err mm"
    );
    for r in &rows {
        println!(
            "{:<8} {:<6} {:>10.5} {:>10.5} {:>10.5} {:>10.5}  {:>12.3e}  {}",
            r.base,
            r.elbow,
            r.q[0],
            r.q[1],
            r.q[2],
            r.q[3],
            r.tip_error_mm,
            r.violation.as_deref().unwrap_or("ok")
        );
    }
    println!("(angles in {})", args.unit.name());
    Ok(())
}

/// A Jacobian with its linear rows in mm/rad (the report's units).
pub fn jacobian_rows_mm(j: &Jacobian) -> [[f64; 4]; 6] {
    let mut rows = [[0.0; 4]; 6];
    for (r, row) in rows.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = if r < 3 { j[(r, c)] * 1000.0 } else { j[(r, c)] };
        }
    }
    rows
}

#[derive(Serialize)]
struct JacOut {
    point: &'static str,
    q_rad: [f64; 4],
    rows: &'static str,
    jacobian: [[f64; 4]; 6],
    condition_number_mm: f64,
}

/// Run `arm-cli jacobian`.
pub fn jacobian(args: &JacobianArgs) -> Result<()> {
    let model = ArmModel::dtu();
    let q = joints(&args.q, &args.unit)?;
    let k = forward(&model, &q);
    let (point, j) = if args.camera {
        ("camera", jacobian_camera(&model, &k))
    } else {
        ("stylus", jacobian_stylus(&model, &k))
    };
    let rows = jacobian_rows_mm(&j);
    let mut jm = j;
    jm.fixed_view_mut::<3, 4>(0, 0).scale_mut(1000.0);
    let out = JacOut {
        point,
        q_rad: [q[0], q[1], q[2], q[3]],
        rows: "vx vy vz (mm/rad), wx wy wz (rad/rad)",
        jacobian: rows,
        condition_number_mm: condition_number(&jm)?,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!("{point} Jacobian (base frame; rows {}):", out.rows);
    for row in &out.jacobian {
        println!(
            "  [{:>10.4} {:>10.4} {:>10.4} {:>10.4} ]",
            row[0], row[1], row[2], row[3]
        );
    }
    println!(
        "condition number (mm units): {:.4}",
        out.condition_number_mm
    );
    Ok(())
}
