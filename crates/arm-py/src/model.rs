//! `armcore.ArmModel`: the arm as data.

use std::sync::LazyLock;

use arm_core::model::{DTU_I0, Pose};
use arm_core::{ArmModel, Joints};
use nalgebra::{Matrix3, Rotation3, Translation3, Vector3};
use pyo3::prelude::*;

use crate::convert::{float_arg, one_row, rows, small_array};
use crate::errors::{bad_arg, to_py};

/// The built-in DTU arm, built once.
pub static DTU: LazyLock<ArmModel> = LazyLock::new(ArmModel::dtu);

/// The arm model: DH rows, stylus and camera transforms, joint limits, link inertias and
/// gravity, all SI (m, rad, kg, kg m^2, m/s^2). Immutable; build a changed copy with
/// `ArmModel(base=..., field=...)`.
#[pyclass(frozen, name = "ArmModel", module = "armcore._armcore", eq)]
#[derive(Clone, PartialEq)]
pub struct PyArmModel {
    /// The Rust model.
    pub inner: ArmModel,
}

/// A (4, W) argument, one row per joint; `expected` is the message for another shape.
fn per_joint<const W: usize>(
    obj: &Bound<'_, PyAny>,
    name: &str,
    expected: &str,
) -> PyResult<[[f64; W]; 4]> {
    let r = rows::<W>(obj, name)?;
    if !r.batched || r.n != 4 {
        return Err(bad_arg(name, expected));
    }
    Ok(core::array::from_fn(|i| r.row::<W>(i)))
}

/// A (4, W) array of one row `row(x)` per joint's `x` (the reverse of [`per_joint`]).
fn per_joint_array<'py, T, const W: usize>(
    py: Python<'py>,
    joints: &[T; 4],
    row: impl Fn(&T) -> [f64; W],
) -> PyResult<Bound<'py, PyAny>> {
    let d: Vec<f64> = joints.iter().flat_map(row).collect();
    small_array(py, &[4, W], &d)
}

/// The model an optional `model=` argument means: the given one or the DTU arm.
pub fn model_or_dtu(m: Option<&Bound<'_, PyArmModel>>) -> ArmModel {
    match m {
        Some(b) => b.get().inner,
        None => *DTU,
    }
}

/// A (4, 4) homogeneous transform argument: its rotation block and its 16 values, row
/// after row (finite; whether the block is a rotation is the caller's check).
pub fn transform_parts(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Matrix3<f64>, Vec<f64>)> {
    let a = float_arg(obj, name)?;
    if a.shape != [4, 4] {
        return Err(bad_arg(
            name,
            format!(
                "expected a (4, 4) homogeneous transform, got shape {:?}",
                a.shape
            ),
        ));
    }
    crate::convert::check_finite(name, &a.data, 16, false)?;
    let d = &a.data;
    let r = Matrix3::new(d[0], d[1], d[2], d[4], d[5], d[6], d[8], d[9], d[10]);
    Ok((r, d.to_vec()))
}

/// The pose of rotation block `r` and the translation column of the row-major 4x4 `d`.
pub fn pose_of(r: Matrix3<f64>, d: &[f64]) -> Pose {
    Pose::from_parts(
        Translation3::new(d[3], d[7], d[11]),
        Rotation3::from_matrix_unchecked(r),
    )
}

fn pose_from(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Pose> {
    let (r, d) = transform_parts(obj, name)?;
    let ortho =
        (r.transpose() * r - Matrix3::identity()).abs().max() < 1e-9 && r.determinant() > 0.0;
    if !ortho || d[12] != 0.0 || d[13] != 0.0 || d[14] != 0.0 || d[15] != 1.0 {
        return Err(bad_arg(
            name,
            "not a rigid transform: the rotation block must be orthonormal with det +1 and the last row (0, 0, 0, 1)",
        ));
    }
    Ok(pose_of(r, &d))
}

/// Write a pose as a row-major 4x4 homogeneous matrix.
#[inline]
pub fn pose_into(p: &Pose, out: &mut [f64]) {
    let r = p.rotation.matrix();
    let t = &p.translation.vector;
    for i in 0..3 {
        out[i * 4] = r[(i, 0)];
        out[i * 4 + 1] = r[(i, 1)];
        out[i * 4 + 2] = r[(i, 2)];
        out[i * 4 + 3] = t[i];
    }
    out[12] = 0.0;
    out[13] = 0.0;
    out[14] = 0.0;
    out[15] = 1.0;
}

fn pose_array<'py>(py: Python<'py>, p: &Pose) -> PyResult<Bound<'py, PyAny>> {
    let mut buf = [0.0; 16];
    pose_into(p, &mut buf);
    small_array(py, &[4, 4], &buf)
}

#[pymethods]
impl PyArmModel {
    /// Build a model: start from `base` (default: the DTU arm) and replace the fields given.
    /// `dh` (4, 4) rows of (d m, a m, alpha rad, theta_offset rad); `tool`, `camera` (4, 4)
    /// transforms in frame 4; `limits` (4, 2) rad (min, max); `masses` (4,) kg; `coms`
    /// (4, 3) m in each link's DH frame; `inertias` (4, 3, 3) kg m^2 at the CoM; `gravity`
    /// (3,) m/s^2 in the base frame.
    #[new]
    #[pyo3(signature = (*, base=None, dh=None, tool=None, camera=None, limits=None, masses=None, coms=None, inertias=None, gravity=None))]
    #[allow(
        clippy::too_many_arguments,
        reason = "one keyword per model field, as Python users expect"
    )]
    fn py_new(
        base: Option<&Bound<'_, PyArmModel>>,
        dh: Option<&Bound<'_, PyAny>>,
        tool: Option<&Bound<'_, PyAny>>,
        camera: Option<&Bound<'_, PyAny>>,
        limits: Option<&Bound<'_, PyAny>>,
        masses: Option<&Bound<'_, PyAny>>,
        coms: Option<&Bound<'_, PyAny>>,
        inertias: Option<&Bound<'_, PyAny>>,
        gravity: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let mut m = model_or_dtu(base);
        if let Some(o) = dh {
            let rows = per_joint::<4>(
                o,
                "dh",
                "expected shape (4, 4): one (d, a, alpha, theta_offset) row per joint",
            )?;
            for (i, [d, a, alpha, off]) in rows.into_iter().enumerate() {
                m.dh[i].d = d;
                m.dh[i].a = a;
                m.dh[i].alpha = alpha;
                m.dh[i].theta_offset = off;
            }
        }
        if let Some(o) = tool {
            m.tool = pose_from(o, "tool")?;
        }
        if let Some(o) = camera {
            m.camera = pose_from(o, "camera")?;
        }
        if let Some(o) = limits {
            let rows = per_joint::<2>(
                o,
                "limits",
                "expected shape (4, 2): (min, max) per joint, rad",
            )?;
            for (i, [lo, hi]) in rows.into_iter().enumerate() {
                m.limits[i].min = lo;
                m.limits[i].max = hi;
            }
        }
        if let Some(o) = masses {
            let masses = one_row::<4>(o, "masses", "expected shape (4,), kg")?;
            for (link, mass) in m.links.iter_mut().zip(masses) {
                link.mass = mass;
            }
        }
        if let Some(o) = coms {
            let rows = per_joint::<3>(o, "coms", "expected shape (4, 3), m")?;
            for (link, com) in m.links.iter_mut().zip(rows) {
                link.com = Vector3::from(com);
            }
        }
        if let Some(o) = inertias {
            let a = float_arg(o, "inertias")?;
            if a.shape != [4, 3, 3] {
                return Err(bad_arg(
                    "inertias",
                    format!("expected shape (4, 3, 3), kg m^2, got {:?}", a.shape),
                ));
            }
            crate::convert::check_finite("inertias", &a.data, 9, true)?;
            for i in 0..4 {
                let d = &a.data[i * 9..i * 9 + 9];
                m.links[i].inertia =
                    Matrix3::new(d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], d[8]);
            }
        }
        if let Some(o) = gravity {
            m.gravity = Vector3::from(one_row::<3>(o, "gravity", "expected shape (3,), m/s^2")?);
        }
        Python::attach(|py| m.validate().map_err(|e| to_py(py, e, None)))?;
        Ok(PyArmModel { inner: m })
    }

    /// The DTU 34753 arm of the course, with inertia scale `i0` (kg m^2, default the
    /// report's 6.515e-5).
    #[staticmethod]
    #[pyo3(signature = (i0=None))]
    fn dtu(i0: Option<f64>) -> PyResult<Self> {
        let i0 = i0.unwrap_or(DTU_I0);
        if !i0.is_finite() || i0 < 0.0 {
            return Err(bad_arg(
                "i0",
                "must be a finite, non-negative inertia in kg m^2",
            ));
        }
        let m = ArmModel::dtu_with_i0(i0);
        Python::attach(|py| m.validate().map_err(|e| to_py(py, e, None)))?;
        Ok(PyArmModel { inner: m })
    }

    /// DH table, shape (4, 4): rows of (d m, a m, alpha rad, theta_offset rad).
    #[getter]
    fn dh<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        per_joint_array(py, &self.inner.dh, |r| [r.d, r.a, r.alpha, r.theta_offset])
    }

    /// Stylus tip in frame 4, (4, 4) homogeneous transform (m).
    #[getter]
    fn tool<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        pose_array(py, &self.inner.tool)
    }

    /// Camera frame 5 in frame 4, (4, 4) homogeneous transform (m).
    #[getter]
    fn camera<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        pose_array(py, &self.inner.camera)
    }

    /// Joint limits, shape (4, 2): (min, max) per joint, rad.
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        per_joint_array(py, &self.inner.limits, |l| [l.min, l.max])
    }

    /// Link masses, shape (4,), kg.
    #[getter]
    fn masses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let d: Vec<f64> = self.inner.links.iter().map(|l| l.mass).collect();
        small_array(py, &[4], &d)
    }

    /// Centres of mass, shape (4, 3), m, each in its link's DH frame.
    #[getter]
    fn coms<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        per_joint_array(py, &self.inner.links, |l| [l.com.x, l.com.y, l.com.z])
    }

    /// Inertia tensors at the centres of mass, shape (4, 3, 3), kg m^2, link DH axes.
    #[getter]
    fn inertias<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut d = Vec::with_capacity(36);
        for l in &self.inner.links {
            for r in 0..3 {
                for c in 0..3 {
                    d.push(l.inertia[(r, c)]);
                }
            }
        }
        small_array(py, &[4, 3, 3], &d)
    }

    /// Gravity acceleration in the base frame, shape (3,), m/s^2.
    #[getter]
    fn gravity<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let g = self.inner.gravity;
        small_array(py, &[3], &[g.x, g.y, g.z])
    }

    /// Raise `JointLimitError` (with `index` for a batch) unless every configuration
    /// `q` ((4,) or (N, 4), rad) is inside the joint limits.
    fn check_limits(&self, py: Python<'_>, q: &Bound<'_, PyAny>) -> PyResult<()> {
        let r = rows::<4>(q, "q")?;
        let m = self.inner;
        let data = &r.arg.data;
        let res = py.detach(|| {
            for i in 0..r.n {
                let q = Joints::from_column_slice(&data[i * 4..i * 4 + 4]);
                m.check_limits(&q).map_err(|e| (i, e))?;
            }
            Ok::<(), (usize, arm_core::Error)>(())
        });
        res.map_err(|(i, e)| to_py(py, e, r.batched.then_some(i)))
    }

    fn __repr__(&self) -> String {
        if self.inner == *DTU {
            "ArmModel.dtu()".to_string()
        } else {
            let d: Vec<String> = self
                .inner
                .dh
                .iter()
                .map(|r| format!("(d={}, a={}, alpha={:.6})", r.d, r.a, r.alpha))
                .collect();
            format!("ArmModel(dh=[{}], ...)", d.join(", "))
        }
    }
}
