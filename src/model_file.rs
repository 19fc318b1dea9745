//! Arm model files (TOML): read, validate and write an [`ArmModel`].
//!
//! Every key names its unit, so a file can never be read in the wrong one:
//!
//! | quantity | keys (pick one of each pair) |
//! |---|---|
//! | DH lengths `d`, `a` | `d_mm` / `d_m`, `a_mm` / `a_m` |
//! | DH angles `alpha`, `theta_offset` | `alpha_rad` / `alpha_deg`, `theta_offset_rad` / `theta_offset_deg` (default 0) |
//! | joint limits | `min_rad` / `min_deg`, `max_rad` / `max_deg` |
//! | tool and camera offsets | `translation_mm` / `translation_m` (3 numbers, in frame 4) |
//! | rotations | `rotation` (3x3 rows, unitless; default identity) |
//! | camera optical frame | `optical_rotation` (3x3 rows: the optical frame's axes in frame 5) |
//! | link mass | `mass_kg` |
//! | centre of mass | `com_m` / `com_mm` (3 numbers, in the link's DH frame) |
//! | inertia at the CoM | `inertia_kg_m2` (3x3 rows, axes of the link's DH frame) |
//! | gravity | `gravity_m_s2` (3 numbers, base frame) |
//!
//! A file has four `[[joint]]` tables (base to wrist), `[tool]`, `[camera]`, four `[[link]]`
//! tables and `gravity_m_s2`; `name` is an optional description. `models/dtu.toml` is the
//! built-in [`ArmModel::dtu`] written out. [`write_model`] writes lengths in mm when that
//! round-trips exactly, in metres otherwise, so `read(write(m)) == m` bit for bit.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use arm_core::{ArmModel, DhRow, JointLimit, LinkInertia, Pose};
use nalgebra::{Matrix3, Rotation3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

/// What is wrong with a model file. `field` is a dotted path such as `joint[2].a_mm`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelFileError {
    /// The file could not be read.
    #[error("cannot read model file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// The TOML does not parse or does not fit the schema (unknown key, wrong type, ...).
    #[error("{origin}: {message}")]
    Syntax {
        /// The file, or `<text>`.
        origin: String,
        /// The parser's message, with the line and the key.
        message: String,
    },
    /// A value parses but is wrong.
    #[error("{origin}: {field}: {reason}")]
    Field {
        /// The file, or `<text>`.
        origin: String,
        /// Dotted path of the field, e.g. `joint[2].min_rad`.
        field: String,
        /// Why it is wrong and what to do.
        reason: String,
    },
}

/// The file as written on disk (every unit explicit).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelDoc {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    gravity_m_s2: Option<[f64; 3]>,
    #[serde(default)]
    joint: Vec<JointDoc>,
    tool: Option<FrameDoc>,
    camera: Option<FrameDoc>,
    #[serde(default)]
    link: Vec<LinkDoc>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointDoc {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    d_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    d_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    a_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    a_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    alpha_rad: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    alpha_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    theta_offset_rad: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    theta_offset_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    min_rad: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    min_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max_rad: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max_deg: Option<f64>,
}

/// `[tool]` and `[camera]`: a frame in frame 4; the camera's also has its optical frame.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FrameDoc {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    translation_mm: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    translation_m: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rotation: Option<[[f64; 3]; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    optical_rotation: Option<[[f64; 3]; 3]>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LinkDoc {
    mass_kg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    com_m: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    com_mm: Option<[f64; 3]>,
    inertia_kg_m2: Option<[[f64; 3]; 3]>,
}

/// Collects the checks of one file, naming each field by its dotted path.
struct Checker<'a> {
    origin: &'a str,
}

impl Checker<'_> {
    fn err(&self, field: impl Into<String>, reason: impl Into<String>) -> ModelFileError {
        ModelFileError::Field {
            origin: self.origin.to_owned(),
            field: field.into(),
            reason: reason.into(),
        }
    }

    fn finite(&self, field: &str, x: f64) -> Result<f64, ModelFileError> {
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(
                field,
                format!("{x} is not a finite number; write a real value"),
            ))
        }
    }

    /// The one of `<key>_<a>` / `<key>_<b>` that is given, with its field name and whether
    /// it is `a`; `None` for neither; an error for both.
    fn one_of(
        &self,
        at: &str,
        key: &str,
        (a, va): (&str, Option<f64>),
        (b, vb): (&str, Option<f64>),
    ) -> Result<Option<(String, f64, bool)>, ModelFileError> {
        match (va, vb) {
            (Some(_), Some(_)) => Err(self.err(
                format!("{at}.{key}"),
                format!("both {key}_{a} and {key}_{b} are given; keep one"),
            )),
            (None, None) => Ok(None),
            (Some(v), None) => {
                let f = format!("{at}.{key}_{a}");
                Ok(Some((f.clone(), self.finite(&f, v)?, true)))
            }
            (None, Some(v)) => {
                let f = format!("{at}.{key}_{b}");
                Ok(Some((f.clone(), self.finite(&f, v)?, false)))
            }
        }
    }

    /// Exactly one of `<key>_mm` / `<key>_m`; returns metres.
    fn length(
        &self,
        at: &str,
        key: &str,
        mm: Option<f64>,
        m: Option<f64>,
    ) -> Result<f64, ModelFileError> {
        let Some((f, v, in_mm)) = self.one_of(at, key, ("mm", mm), ("m", m))? else {
            return Err(self.err(
                format!("{at}.{key}_mm"),
                format!("missing; give {key}_mm (millimetres) or {key}_m (metres)"),
            ));
        };
        if in_mm && v != 0.0 && v.abs() < 0.5 {
            return Err(self.err(
                f,
                format!("{v} mm is implausibly small: is it in metres? then write {key}_m"),
            ));
        }
        if !in_mm && v.abs() > 2.0 {
            return Err(self.err(
                f,
                format!(
                    "{v} m is longer than any arm link: is it in millimetres? then write {key}_mm"
                ),
            ));
        }
        Ok(if in_mm { v / 1000.0 } else { v })
    }

    /// Exactly one of `<key>_rad` / `<key>_deg` (or neither when `default` is given); returns rad.
    fn angle(
        &self,
        at: &str,
        key: &str,
        rad: Option<f64>,
        deg: Option<f64>,
        default: Option<f64>,
    ) -> Result<f64, ModelFileError> {
        let Some((f, v, in_rad)) = self.one_of(at, key, ("rad", rad), ("deg", deg))? else {
            return default.ok_or_else(|| {
                self.err(
                    format!("{at}.{key}_rad"),
                    format!("missing; give {key}_rad (radians) or {key}_deg (degrees)"),
                )
            });
        };
        if in_rad && v.abs() > 2.0 * std::f64::consts::PI + 1e-9 {
            return Err(self.err(
                f,
                format!("{v} rad is more than a full turn: is it in degrees? then write {key}_deg"),
            ));
        }
        if !in_rad && v.abs() > 360.0 {
            return Err(self.err(f, format!("{v} deg is more than a full turn")));
        }
        Ok(if in_rad { v } else { v.to_radians() })
    }

    fn vec3(&self, field: &str, v: [f64; 3]) -> Result<Vector3<f64>, ModelFileError> {
        for (i, x) in v.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), *x)?;
        }
        Ok(Vector3::from(v))
    }

    fn translation(
        &self,
        at: &str,
        mm: Option<[f64; 3]>,
        m: Option<[f64; 3]>,
        default: Option<Vector3<f64>>,
    ) -> Result<Vector3<f64>, ModelFileError> {
        match (mm, m) {
            (Some(_), Some(_)) => Err(self.err(
                format!("{at}.translation"),
                "both translation_mm and translation_m are given; keep one",
            )),
            (None, None) => default.ok_or_else(|| {
                self.err(
                    format!("{at}.translation_mm"),
                    "missing; give translation_mm (millimetres) or translation_m (metres)",
                )
            }),
            (Some(v), None) => Ok(self.vec3(&format!("{at}.translation_mm"), v)? / 1000.0),
            (None, Some(v)) => {
                let f = format!("{at}.translation_m");
                let t = self.vec3(&f, v)?;
                if t.amax() > 2.0 {
                    return Err(self.err(
                        f,
                        "an offset of more than 2 m: is it in millimetres? then write translation_mm",
                    ));
                }
                Ok(t)
            }
        }
    }

    fn matrix(&self, field: &str, rows: [[f64; 3]; 3]) -> Result<Matrix3<f64>, ModelFileError> {
        for (i, row) in rows.iter().enumerate() {
            for (j, x) in row.iter().enumerate() {
                self.finite(&format!("{field}[{i}][{j}]"), *x)?;
            }
        }
        Ok(Matrix3::from_fn(|i, j| rows[i][j]))
    }

    fn rotation(
        &self,
        field: &str,
        rows: Option<[[f64; 3]; 3]>,
    ) -> Result<Rotation3<f64>, ModelFileError> {
        let Some(rows) = rows else {
            return Ok(Rotation3::identity());
        };
        let m = self.matrix(field, rows)?;
        let orth = (m.transpose() * m - Matrix3::identity()).amax();
        if orth > 1e-9 {
            return Err(self.err(
                field,
                format!(
                    "not a rotation: its rows are not orthonormal (R^T R differs from I by {orth:.2e}); give an exact rotation matrix, rows first"
                ),
            ));
        }
        if m.determinant() < 0.0 {
            return Err(self.err(
                field,
                "a reflection, not a rotation (determinant -1); flip the sign of one axis",
            ));
        }
        Ok(Rotation3::from_matrix_unchecked(m))
    }

    /// The DH row and limits of `[[joint]]` number `i` (0-based).
    fn joint(&self, i: usize, j: &JointDoc) -> Result<(DhRow, JointLimit), ModelFileError> {
        let at = format!("joint[{}]", i + 1);
        let dh = DhRow {
            d: self.length(&at, "d", j.d_mm, j.d_m)?,
            a: self.length(&at, "a", j.a_mm, j.a_m)?,
            alpha: self.angle(&at, "alpha", j.alpha_rad, j.alpha_deg, None)?,
            theta_offset: self.angle(
                &at,
                "theta_offset",
                j.theta_offset_rad,
                j.theta_offset_deg,
                Some(0.0),
            )?,
        };
        let min = self.angle(&at, "min", j.min_rad, j.min_deg, None)?;
        let max = self.angle(&at, "max", j.max_rad, j.max_deg, None)?;
        if min > max {
            return Err(self.err(
                format!("{at}.min"),
                format!("limits inverted: min {min} rad > max {max} rad; swap them"),
            ));
        }
        Ok((dh, JointLimit { min, max }))
    }

    /// The mass, centre of mass and inertia of `[[link]]` number `i` (0-based).
    fn link(&self, i: usize, l: &LinkDoc) -> Result<LinkInertia, ModelFileError> {
        let at = format!("link[{}]", i + 1);
        let mass_field = format!("{at}.mass_kg");
        let mass = self.finite(
            &mass_field,
            l.mass_kg
                .ok_or_else(|| self.err(&mass_field, "missing; give the link's mass in kg"))?,
        )?;
        let com = match (l.com_m, l.com_mm) {
            (Some(_), Some(_)) => {
                return Err(self.err(
                    format!("{at}.com"),
                    "both com_m and com_mm are given; keep one",
                ));
            }
            (None, None) => {
                return Err(self.err(
                    format!("{at}.com_m"),
                    "missing; give com_m (metres) or com_mm (millimetres), in the link's DH frame",
                ));
            }
            (Some(v), None) => {
                let f = format!("{at}.com_m");
                let v = self.vec3(&f, v)?;
                if v.amax() > 2.0 {
                    return Err(self.err(
                        f,
                        "more than 2 m from the frame: is it in millimetres? then write com_mm",
                    ));
                }
                v
            }
            (None, Some(v)) => self.vec3(&format!("{at}.com_mm"), v)? / 1000.0,
        };
        let f = format!("{at}.inertia_kg_m2");
        let inertia = self.matrix(
            &f,
            l.inertia_kg_m2.ok_or_else(|| {
                self.err(
                    &f,
                    "missing; give the 3x3 inertia tensor at the CoM, rows first",
                )
            })?,
        )?;
        Ok(LinkInertia { mass, com, inertia })
    }

    /// The camera's pose in frame 4 and its optical frame, from `[camera]`.
    fn camera(&self, camera: Option<FrameDoc>) -> Result<(Pose, Rotation3<f64>), ModelFileError> {
        let cam = camera.ok_or_else(|| {
            self.err(
                "camera",
                "missing [camera] table (translation_mm, optical_rotation)",
            )
        })?;
        let camera = Pose::from_parts(
            Translation3::from(self.translation(
                "camera",
                cam.translation_mm,
                cam.translation_m,
                None,
            )?),
            self.rotation("camera.rotation", cam.rotation)?,
        );
        let optical = match cam.optical_rotation {
            Some(r) => self.rotation("camera.optical_rotation", Some(r))?,
            None => {
                return Err(self.err(
                "camera.optical_rotation",
                "missing; give the optical frame's axes (z = optical axis) in frame 5, rows first",
            ));
            }
        };
        Ok((camera, optical))
    }
}

/// Parse and validate a model from TOML text. `origin` names the source in errors.
pub fn parse_model(text: &str, origin: &str) -> Result<ArmModel, ModelFileError> {
    let doc: ModelDoc = crate::files::from_toml(text).map_err(|e| match e {
        crate::files::TomlError::Length { field, got, want } => ModelFileError::Field {
            origin: origin.to_owned(),
            field,
            reason: format!("{got} values; it takes exactly {want}"),
        },
        e => ModelFileError::Syntax {
            origin: origin.to_owned(),
            message: e.to_string(),
        },
    })?;
    let c = Checker { origin };
    for (table, n) in [("joint", doc.joint.len()), ("link", doc.link.len())] {
        if n != 4 {
            let why = format!("{n} [[{table}]] tables; the arm has 4 (base to wrist)");
            return Err(c.err(table, why));
        }
    }
    let mut dh = [DhRow {
        d: 0.0,
        a: 0.0,
        alpha: 0.0,
        theta_offset: 0.0,
    }; 4];
    let mut limits = [JointLimit { min: 0.0, max: 0.0 }; 4];
    for (i, j) in doc.joint.iter().enumerate() {
        (dh[i], limits[i]) = c.joint(i, j)?;
    }
    let tool = doc.tool.unwrap_or_default();
    if tool.optical_rotation.is_some() {
        return Err(c.err(
            "tool.optical_rotation",
            "only the camera has an optical frame; move it to [camera] or remove it",
        ));
    }
    let tool = Pose::from_parts(
        Translation3::from(c.translation(
            "tool",
            tool.translation_mm,
            tool.translation_m,
            Some(Vector3::zeros()),
        )?),
        c.rotation("tool.rotation", tool.rotation)?,
    );
    let (camera, camera_optical) = c.camera(doc.camera)?;
    let mut links = [LinkInertia {
        mass: 0.0,
        com: Vector3::zeros(),
        inertia: Matrix3::zeros(),
    }; 4];
    for (i, l) in doc.link.iter().enumerate() {
        links[i] = c.link(i, l)?;
    }
    let gravity = c.vec3(
        "gravity_m_s2",
        doc.gravity_m_s2.ok_or_else(|| {
            c.err(
                "gravity_m_s2",
                "missing; e.g. gravity_m_s2 = [0.0, 0.0, -9.81]",
            )
        })?,
    )?;
    let model = ArmModel {
        dh,
        tool,
        camera,
        camera_optical,
        limits,
        links,
        gravity,
    };
    // The checks every entry point shares (arm-core's), named by the file's fields.
    model
        .validate()
        .map_err(|e| c.err(field_of_check(&e), e.to_string()))?;
    Ok(model)
}

/// The file's field for what [`ArmModel::validate`] refused.
fn field_of_check(e: &arm_core::Error) -> String {
    let what = match e {
        arm_core::Error::InvalidInput { what, .. } | arm_core::Error::NonFinite { what } => *what,
        _ => return "model".to_owned(),
    };
    let index = |prefix: &str| {
        what.strip_prefix(prefix)
            .and_then(|n| n.trim().parse::<usize>().ok())
    };
    if let Some(n) = index("DH row") {
        format!("joint[{n}]")
    } else if let Some(n) = index("link") {
        format!("link[{n}]")
    } else if what == "gravity" {
        "gravity_m_s2".to_owned()
    } else if what.starts_with("tool") {
        "tool".to_owned()
    } else if what.starts_with("camera") {
        "camera".to_owned()
    } else {
        "model".to_owned()
    }
}

/// Read and validate a model file.
pub fn read_model(path: &Path) -> Result<ArmModel, ModelFileError> {
    let io = |source| ModelFileError::Io {
        path: path.to_owned(),
        source,
    };
    let text = crate::files::read_text(path, MAX_MODEL_FILE_BYTES).map_err(io)?;
    parse_model(&text, &path.display().to_string())
}

/// The largest model file read, bytes (a model file is about 3 KB).
pub const MAX_MODEL_FILE_BYTES: u64 = 1 << 20;

/// The model of `--model FILE` when given, else the built-in DTU arm.
pub fn load_model(path: Option<&Path>) -> Result<ArmModel, ModelFileError> {
    match path {
        Some(p) => read_model(p),
        None => Ok(ArmModel::dtu()),
    }
}

/// Millimetres when `x_m` round-trips exactly through `mm / 1000`, else `None`.
fn exact_mm(x_m: f64) -> Option<f64> {
    let mm = x_m * 1000.0;
    for digits in [0, 3, 6, 9] {
        let scale = 10f64.powi(digits);
        let candidate = (mm * scale).round() / scale;
        if candidate / 1000.0 == x_m {
            return Some(candidate);
        }
    }
    None
}

fn vec_mm(v: &Vector3<f64>) -> Option<[f64; 3]> {
    Some([exact_mm(v.x)?, exact_mm(v.y)?, exact_mm(v.z)?])
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]])
}

fn rotation_doc(r: &Rotation3<f64>) -> Option<[[f64; 3]; 3]> {
    if *r == Rotation3::identity() {
        None
    } else {
        Some(rows(r.matrix()))
    }
}

/// Write a model as TOML (with a header comment on units). `read(write(m)) == m` exactly.
pub fn write_model(model: &ArmModel, name: Option<&str>) -> String {
    let joint = (0..4)
        .map(|i| {
            let r = &model.dh[i];
            let (d_mm, d_m) = split_mm(r.d);
            let (a_mm, a_m) = split_mm(r.a);
            JointDoc {
                d_mm,
                d_m,
                a_mm,
                a_m,
                alpha_rad: Some(r.alpha),
                theta_offset_rad: Some(r.theta_offset),
                min_rad: Some(model.limits[i].min),
                max_rad: Some(model.limits[i].max),
                ..JointDoc::default()
            }
        })
        .collect();
    let frame_t = |p: &Pose| match vec_mm(&p.translation.vector) {
        Some(mm) => (Some(mm), None),
        None => (None, Some(p.translation.vector.into())),
    };
    let (tool_mm, tool_m) = frame_t(&model.tool);
    let (cam_mm, cam_m) = frame_t(&model.camera);
    let link = model
        .links
        .iter()
        .map(|l| LinkDoc {
            mass_kg: Some(l.mass),
            com_m: Some(l.com.into()),
            com_mm: None,
            inertia_kg_m2: Some(rows(&l.inertia)),
        })
        .collect();
    let doc = ModelDoc {
        name: name.map(str::to_owned),
        gravity_m_s2: Some(model.gravity.into()),
        joint,
        tool: Some(FrameDoc {
            translation_mm: tool_mm,
            translation_m: tool_m,
            rotation: rotation_doc(&model.tool.rotation),
            optical_rotation: None,
        }),
        camera: Some(FrameDoc {
            translation_mm: cam_mm,
            translation_m: cam_m,
            rotation: rotation_doc(&model.camera.rotation),
            optical_rotation: Some(rows(model.camera_optical.matrix())),
        }),
        link,
    };
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Arm model (arm-cli model show). Units are in the keys: _mm/_m lengths, _rad/_deg\n\
         # angles, kg, kg m^2, m/s^2. Joints and links base to wrist; DH is standard:\n\
         # T = Rz(q + theta_offset) Tz(d) Tx(a) Rx(alpha). Rotations are 3x3, rows first.\n"
    );
    // Serialising plain structs of numbers and strings cannot fail; keep the error visible anyway.
    match toml::to_string(&doc) {
        Ok(s) => out.push_str(&s),
        Err(e) => {
            let _ = writeln!(out, "# cannot serialise the model: {e}");
        }
    }
    out
}

fn split_mm(x_m: f64) -> (Option<f64>, Option<f64>) {
    match exact_mm(x_m) {
        Some(mm) => (Some(mm), None),
        None => (None, Some(x_m)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dtu_text() -> String {
        write_model(&ArmModel::dtu(), Some("test"))
    }

    fn field_of(e: ModelFileError) -> (String, String) {
        match e {
            ModelFileError::Field { field, reason, .. } => (field, reason),
            other => panic!("expected a field error, got {other}"),
        }
    }

    /// The field and reason of the refusal of the DTU model's text with `from` put as `to`.
    fn refusal(from: &str, to: &str) -> (String, String) {
        let t = dtu_text().replacen(from, to, 1);
        assert_ne!(t, dtu_text(), "{from:?} is not in the model's text");
        field_of(parse_model(&t, "t").unwrap_err())
    }

    #[test]
    fn round_trip_is_exact() {
        let m = parse_model(&dtu_text(), "t").unwrap();
        assert_eq!(m, ArmModel::dtu());
    }

    #[test]
    fn unknown_key_is_named() {
        let t = dtu_text().replacen("a_mm =", "a =", 1);
        let e = parse_model(&t, "t").unwrap_err().to_string();
        assert!(e.contains("unknown field `a`"), "{e}");
    }

    #[test]
    fn wrong_values_are_refused_naming_the_field() {
        // (from, to, field, words of the reason), one case a line
        #[rustfmt::skip]
        let cases = [
            ("min_rad = -2.6", "min_rad = 2.7", "joint[1].min", "swap"),
            ("a_mm = 93.0", "a_mm = 0.093", "joint[2].a_mm", "metres"),
            ("max_rad = 2.6", "max_rad = 150.0", "joint[1].max_rad", "degrees"),
            ("mass_kg = 0.06", "mass_kg = nan", "link[1].mass_kg", ""),
            ("mass_kg = 0.08", "mass_kg = inf", "link[2].mass_kg", "finite"),
            ("min_rad = -2.2", "min_rad = 2.3", "joint[3].min", "swap"),
            ("[0.0, -1.0, 0.0]", "[0.0, -2.0, 0.0]", "camera.optical_rotation", ""),
            // lengths every command would refuse
            ("a_mm = 93.0", "a_mm = -93.0", "joint[2]", "length a"),
            ("a_mm = 93.0", "a_mm = 0.0", "joint[2]", "length a"),
            ("a_mm = 93.0", "a_mm = 93000000.0", "joint[2]", ""),
        ];
        for (from, to, field, words) in cases {
            let (got, reason) = refusal(from, to);
            assert_eq!(got, field, "{to}");
            assert!(reason.contains(words), "{to}: {reason}");
        }
    }

    #[test]
    fn an_optical_frame_for_the_tool_is_refused() {
        let t = dtu_text();
        let at = t.find("[camera]").unwrap();
        let line = "optical_rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n";
        let t = format!("{}{line}{}", &t[..at], &t[at..]);
        let (field, reason) = field_of(parse_model(&t, "t").unwrap_err());
        assert_eq!(field, "tool.optical_rotation");
        assert!(reason.contains("only the camera"), "{reason}");
    }

    #[test]
    fn degrees_are_accepted() {
        let t = dtu_text().replacen("max_rad = 2.6", "max_deg = 90.0", 1);
        let m = parse_model(&t, "t").unwrap();
        assert!((m.limits[0].max - core::f64::consts::FRAC_PI_2).abs() < 1e-15);
    }

    #[test]
    fn inertias_no_body_of_the_link_mass_can_have_are_refused() {
        let m = ArmModel::dtu();
        let mut huge = m;
        huge.links[2].inertia *= 1e30 / m.links[2].inertia.amax();
        let (field, reason) = field_of(parse_model(&write_model(&huge, None), "t").unwrap_err());
        assert_eq!(field, "link[3]");
        assert!(
            reason.contains("larger than a body of this mass"),
            "{reason}"
        );
        let mut negative = m;
        negative.links[0].inertia[(1, 1)] = -1e-5;
        let (field, reason) =
            field_of(parse_model(&write_model(&negative, None), "t").unwrap_err());
        assert_eq!(field, "link[1]");
        assert!(reason.contains("negative principal moment"), "{reason}");
    }

    #[test]
    fn endless_and_folder_inputs_are_refused_at_once() {
        if Path::new("/dev/zero").exists() {
            let e = read_model(Path::new("/dev/zero")).unwrap_err().to_string();
            assert!(e.contains("longer than 1048576 bytes"), "{e}");
        }
        let e = read_model(&std::env::temp_dir()).unwrap_err().to_string();
        assert!(e.contains("a folder, not a file"), "{e}");
    }

    #[test]
    fn exact_mm_round_trips() {
        for x in [0.093, 0.05, -0.015, 0.045, 0.1234567, 1e-7] {
            if let Some(mm) = exact_mm(x) {
                assert_eq!(mm / 1000.0, x);
            }
        }
        assert_eq!(exact_mm(0.093), Some(93.0));
    }
}
