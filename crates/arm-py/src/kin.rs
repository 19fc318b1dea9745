//! Kinematics: forward kinematics, Jacobians, inverse velocity, conditioning, statics,
//! inverse kinematics and the circle of problem 3. Every per-configuration function takes
//! one configuration `(4,)` or a batch `(N, 4)` and returns `(...)` or `(N, ...)`.

use arm_core::circle::circle_configurations as core_circle;
use arm_core::ik::{self, Base, Branch, Elbow, IkSolution, TipTarget};
use arm_core::jacobian as jac;
use arm_core::{ArmModel, Circle, Jacobian, Joints, TaskJacobian, forward};
use nalgebra::{Vector3, Vector6};
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::convert::{
    PerRow, PerRowView, Rows, View, check_angles, map_rows, map_rows_into, new_array, one_or_batch,
    one_row, out_shape, per_row, row_buffer, rows, rows_for, small_array, try_vec,
};
use crate::errors::{bad_arg, to_py};
use crate::model::{PyArmModel, model_or_dtu, pose_into};

type Model<'a, 'py> = Option<&'a Bound<'py, PyArmModel>>;

#[inline]
fn q_of(data: &[f64], i: usize) -> Joints {
    Joints::new(
        data[i * 4],
        data[i * 4 + 1],
        data[i * 4 + 2],
        data[i * 4 + 3],
    )
}

/// Run an infallible per-configuration function over `(4,)` / `(N, 4)` input.
fn per_q<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    inner: &[usize],
    out: Option<&Bound<'py, PyAny>>,
    f: impl Fn(&Joints, &mut [f64]) + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    if let Some(o) = out {
        return per_q_into(py, q, inner, o, f);
    }
    let width: usize = inner.iter().product();
    // One configuration: a float, or a small array of shape `inner`.
    let single = |q: &Joints| {
        let mut buf = [0.0f64; 96];
        f(q, &mut buf[..width]);
        if inner.is_empty() {
            return Ok(pyo3::types::PyFloat::new(py, buf[0]).into_any());
        }
        small_array(py, inner, &buf[..width])
    };
    if let Some(one) = crate::convert::single_row::<4>(q, "q") {
        let one = one?;
        check_angles("q", &one, false)?;
        return single(&Joints::from(one));
    }
    let r = rows::<4>(q, "q")?;
    check_angles("q", &r.arg.data, r.batched)?;
    if !r.batched {
        return single(&q_of(&r.arg.data, 0));
    }
    let data = &r.arg.data;
    let buf = row_buffer(r.n, width)?;
    let out = py.detach(|| {
        map_rows(buf, |i, o| {
            f(&q_of(data, i), o);
            Ok::<(), ()>(())
        })
    });
    let out = out.unwrap_or_default();
    new_array(py, &out_shape(r.n, true, inner), out)
}

/// [`per_q`] writing into a caller's array `out` (C-contiguous float64 of exactly the
/// output shape), which is returned. Reusing `out` saves the allocation and page faults of
/// a fresh result on long batches.
fn per_q_into<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    inner: &[usize],
    out: &Bound<'py, PyAny>,
    f: impl Fn(&Joints, &mut [f64]) + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let r = rows::<4>(q, "q")?;
    check_angles("q", &r.arg.data, r.batched)?;
    let want = out_shape(r.n, r.batched, inner);
    let arr = out
        .cast::<numpy::PyArrayDyn<f64>>()
        .map_err(|_| bad_arg("out", "expected a float64 numpy array"))?;
    let mut rw = arr
        .try_readwrite()
        .map_err(|_| bad_arg("out", "is not writeable, or is in use"))?;
    if rw.shape() != want.as_slice() || !rw.is_c_contiguous() {
        return Err(bad_arg(
            "out",
            format!(
                "expected a C-contiguous array of shape {want:?}, got shape {:?}",
                rw.shape()
            ),
        ));
    }
    let dst = rw
        .as_slice_mut()
        .map_err(|_| bad_arg("out", "expected a C-contiguous array"))?;
    let width: usize = inner.iter().product();
    let data: &[f64] = &r.arg.data;
    py.detach(|| {
        map_rows_into(dst, width, |i, o| {
            f(&q_of(data, i), o);
            Ok::<(), ()>(())
        })
    })
    .ok();
    drop(rw);
    Ok(out.clone())
}

/// Defines `#[pyfunction] name(q, *, model=None, out=None)`, which runs the closure
/// `|m, q, o|` (model, one configuration, its output row of shape `inner`) through
/// [`per_q`].
macro_rules! per_q_fn {
    ($(#[$doc:meta])* $name:ident, $inner:expr, |$m:ident, $q:ident, $o:ident| $body:expr) => {
        $(#[$doc])*
        #[pyfunction]
        #[pyo3(signature = (q, *, model=None, out=None))]
        pub fn $name<'py>(
            py: Python<'py>,
            q: &Bound<'py, PyAny>,
            model: Model<'_, 'py>,
            out: Option<&Bound<'py, PyAny>>,
        ) -> PyResult<Bound<'py, PyAny>> {
            let $m = model_or_dtu(model);
            per_q(py, q, &$inner, out, |$q, $o| $body)
        }
    };
}

#[inline]
fn mat_into<const R: usize>(m: &nalgebra::SMatrix<f64, R, 4>, out: &mut [f64]) {
    for r in 0..R {
        for c in 0..4 {
            out[r * 4 + c] = m[(r, c)];
        }
    }
}

per_q_fn! {
    /// All frames T00..T04 of `q` (rad): shape (5, 4, 4) or (N, 5, 4, 4), metres.
    frames, [5, 4, 4], |m, q, o| {
        let k = forward(&m, q);
        for (i, f) in k.frames.iter().enumerate() {
            pose_into(f, &mut o[i * 16..i * 16 + 16]);
        }
    }
}

per_q_fn! {
    /// Stylus pose T40 (problem 1): (4, 4) or (N, 4, 4) homogeneous transform, metres.
    stylus_pose, [4, 4], |m, q, o| {
        // The lean product (no intermediate frames kept): the same values bit for bit.
        pose_into(&arm_core::fk::stylus_pose(&m, q), o)
    }
}

per_q_fn! {
    /// Camera pose T50 (problem 1): (4, 4) or (N, 4, 4), metres.
    camera_pose, [4, 4], |m, q, o| {
        pose_into(&arm_core::fk::camera_pose(&m, q), o)
    }
}

per_q_fn! {
    /// Camera optical frame (OpenCV: z along the optical axis, x right, y down the image) in
    /// the base frame: (4, 4) or (N, 4, 4), metres.
    camera_optical_pose, [4, 4], |m, q, o| {
        pose_into(&forward(&m, q).camera_optical(&m), o)
    }
}

per_q_fn! {
    /// Stylus tip position in the base frame: (3,) or (N, 3), metres.
    tip_position, [3], |m, q, o| {
        let t = forward(&m, q).stylus(&m).translation.vector;
        o.copy_from_slice(t.as_slice());
    }
}

per_q_fn! {
    /// Stylus pitch (angle of x4 above the horizontal): float or (N,), rad.
    pitch, [], |m, q, o| o[0] = forward(&m, q).pitch()
}

per_q_fn! {
    /// Geometric Jacobian of the stylus tip (problem 4), base frame: (6, 4) or (N, 6, 4); rows
    /// vx, vy, vz (m/s per rad/s) then wx, wy, wz.
    jacobian_stylus, [6, 4], |m, q, o| {
        mat_into(&jac::jacobian_stylus(&m, &forward(&m, q)), o)
    }
}

per_q_fn! {
    /// Geometric Jacobian of the camera origin (frame 5): (6, 4) or (N, 6, 4).
    jacobian_camera, [6, 4], |m, q, o| {
        mat_into(&jac::jacobian_camera(&m, &forward(&m, q)), o)
    }
}

/// Geometric Jacobian of a point fixed to the last link, `point` (3,) in frame 4, m:
/// (6, 4) or (N, 6, 4).
#[pyfunction]
#[pyo3(signature = (q, point, *, model=None, out=None))]
pub fn jacobian_point<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    point: &Bound<'py, PyAny>,
    model: Model<'_, 'py>,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let m = model_or_dtu(model);
    let pv = Vector3::from(one_row::<3>(
        point,
        "point",
        "expected shape (3,): one point in frame 4, m",
    )?);
    per_q(py, q, &[6, 4], out, |q, o| {
        mat_into(&jac::jacobian_point(&forward(&m, q), &pv), o)
    })
}

per_q_fn! {
    /// Task Jacobian (tip velocity rows vx, vy, vz in m/s per rad/s, then the pitch rate):
    /// (4, 4) or (N, 4, 4).
    task_jacobian, [4, 4], |m, q, o| {
        mat_into(&jac::task_jacobian(&m, &forward(&m, q)), o)
    }
}

/// Joint velocities (rad/s) giving tip velocity `v` (m/s, base frame, (3,) or (N, 3)) and
/// stylus pitch rate `pitch_rate` (rad/s, float or (N,)) at `q` (problem 5): (4,) or
/// (N, 4). Raises `SingularError` at a singularity.
#[pyfunction]
#[pyo3(signature = (q, v, pitch_rate=None, *, model=None))]
pub fn inverse_velocity<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    v: &Bound<'py, PyAny>,
    pitch_rate: Option<&Bound<'py, PyAny>>,
    model: Model<'_, 'py>,
) -> PyResult<Bound<'py, PyAny>> {
    let m = model_or_dtu(model);
    let qr = rows::<4>(q, "q")?;
    check_angles("q", &qr.arg.data, qr.batched)?;
    let vr = rows_for::<3>(v, "v", qr.n, qr.batched)?;
    let pr = match pitch_rate {
        Some(o) => per_row(o, "pitch_rate", qr.n, qr.batched)?,
        None => PerRow::Scalar(0.0),
    };
    let data: &[f64] = &qr.arg.data;
    let (vr, pr) = (vr.view(), pr.view());
    let buf = row_buffer(qr.n, 4)?;
    let out = py.detach(|| {
        map_rows(buf, |i, o| {
            let k = forward(&m, &q_of(data, i));
            let qd = jac::inverse_velocity(&m, &k, &Vector3::from(vr.row::<3>(i)), pr.get(i))?;
            o.copy_from_slice(qd.as_slice());
            Ok(())
        })
    });
    finish(py, out, qr.n, qr.batched, &[4])
}

fn finish<'py>(
    py: Python<'py>,
    out: Result<Vec<f64>, (usize, arm_core::Error)>,
    n: usize,
    batched: bool,
    inner: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    match out {
        Ok(v) if inner.is_empty() && !batched => Ok(pyo3::types::PyFloat::new(py, v[0]).into_any()),
        Ok(v) => new_array(py, &out_shape(n, batched, inner), v),
        Err((i, e)) => Err(to_py(py, e, batched.then_some(i))),
    }
}

/// A geometric (6, 4) or task (4, 4) Jacobian input, single or batched.
enum JacIn<'py> {
    Geo(Rows<'py>),
    Task(Rows<'py>),
}

fn jac_arg<'py>(j: &Bound<'py, PyAny>) -> PyResult<JacIn<'py>> {
    let a = crate::convert::float_arg(j, "j")?;
    let last: Vec<usize> = a.shape.iter().rev().take(2).rev().copied().collect();
    drop(a);
    if last == [4, 4] {
        Ok(JacIn::Task(one_or_batch(j, "j", &[4, 4])?))
    } else {
        one_or_batch(j, "j", &[6, 4]).map(JacIn::Geo).map_err(|_| {
            bad_arg("j", "expected a geometric (6, 4) or task (4, 4) Jacobian, or a batch (N, 6, 4) / (N, 4, 4)")
        })
    }
}

fn geo_of(data: &[f64], i: usize) -> Jacobian {
    Jacobian::from_row_slice(&data[i * 24..i * 24 + 24])
}

fn task_of(data: &[f64], i: usize) -> TaskJacobian {
    TaskJacobian::from_row_slice(&data[i * 16..i * 16 + 16])
}

fn sv_map<'py>(
    py: Python<'py>,
    j: &Bound<'py, PyAny>,
    width: usize,
    f: impl Fn(&nalgebra::Vector4<f64>, &mut [f64]) + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let inner: &[usize] = if width == 1 { &[] } else { &[4] };
    // Row `i`'s singular values, for either kind of Jacobian.
    type Sv = fn(&[f64], usize) -> Result<nalgebra::Vector4<f64>, arm_core::Error>;
    let (r, sv): (Rows<'_>, Sv) = match jac_arg(j)? {
        JacIn::Geo(r) => (r, |d, i| jac::singular_values(&geo_of(d, i))),
        JacIn::Task(r) => (r, |d, i| jac::singular_values_task(&task_of(d, i))),
    };
    let d: &[f64] = &r.arg.data;
    let buf = row_buffer(r.n, width)?;
    let out = py.detach(|| {
        map_rows(buf, |i, o| {
            f(&sv(d, i)?, o);
            Ok(())
        })
    });
    finish(py, out, r.n, r.batched, inner)
}

/// Singular values, largest first, of a (6, 4) or (4, 4) Jacobian (or a batch): (4,) or
/// (N, 4), in the Jacobian's units.
#[pyfunction]
pub fn singular_values<'py>(py: Python<'py>, j: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    sv_map(py, j, 4, |s, o| o.copy_from_slice(s.as_slice()))
}

/// Condition number sigma_max / sigma_min (problem 8), inf at an exact singularity: float
/// or (N,). It depends on the units of the Jacobian's rows (SI here; the report's figures
/// use mm for the linear rows).
#[pyfunction]
pub fn condition_number<'py>(
    py: Python<'py>,
    j: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    sv_map(py, j, 1, |s, o| o[0] = jac::condition_from(s))
}

/// Yoshikawa manipulability, the product of the singular values: float or (N,).
#[pyfunction]
pub fn manipulability<'py>(py: Python<'py>, j: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    sv_map(py, j, 1, |s, o| o[0] = s.iter().product())
}

/// Static joint torques tau = J^T F (problem 9), N m: `j` (6, 4) / (N, 6, 4), `wrench`
/// (6,) / (N, 6) as (fx, fy, fz, nx, ny, nz) in N and N m, base frame. Returns (4,) / (N, 4).
#[pyfunction]
pub fn static_torques<'py>(
    py: Python<'py>,
    j: &Bound<'py, PyAny>,
    wrench: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let r = one_or_batch(j, "j", &[6, 4])?;
    let w = rows_for::<6>(wrench, "wrench", r.n, r.batched)?;
    let d: &[f64] = &r.arg.data;
    let w = w.view();
    let buf = row_buffer(r.n, 4)?;
    let out = py.detach(|| {
        map_rows(buf, |i, o| {
            let t = jac::static_torques(&geo_of(d, i), &Vector6::from(w.row::<6>(i)));
            o.copy_from_slice(t.as_slice());
            Ok::<(), arm_core::Error>(())
        })
    });
    finish(py, out, r.n, r.batched, &[4])
}

/// Static torques (N m) balancing a force `force` (N, base frame, default a 1 N weight
/// (0, 0, -1)) at the stylus tip: (4,) or (N, 4).
#[pyfunction]
#[pyo3(signature = (q, force=None, *, model=None, out=None))]
pub fn static_torques_tip_force<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    force: Option<&Bound<'py, PyAny>>,
    model: Model<'_, 'py>,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let m = model_or_dtu(model);
    let f = match force {
        Some(o) => Vector3::from(one_row::<3>(o, "force", "expected shape (3,), N")?),
        None => Vector3::new(0.0, 0.0, -1.0),
    };
    per_q(py, q, &[4], out, |q, o| {
        let t = jac::static_torques_tip_force(&m, &forward(&m, q), &f);
        o.copy_from_slice(t.as_slice());
    })
}

// ---------------------------------------------------------------- inverse kinematics

/// The name of a branch: "front_up", "front_down", "flipped_up", "flipped_down".
pub fn branch_name(b: Branch) -> &'static str {
    match (b.base, b.elbow) {
        (Base::Front, Elbow::Up) => "front_up",
        (Base::Front, Elbow::Down) => "front_down",
        (Base::Flipped, Elbow::Up) => "flipped_up",
        (Base::Flipped, Elbow::Down) => "flipped_down",
    }
}

pub fn branch_from(name: &str) -> PyResult<Branch> {
    Branch::ALL
        .into_iter()
        .find(|b| branch_name(*b) == name)
        .ok_or_else(|| {
            bad_arg(
                "branch",
                format!("unknown branch {name:?}; use \"front_up\", \"front_down\", \"flipped_up\" or \"flipped_down\""),
            )
        })
}

/// One closed-form inverse-kinematics solution.
#[pyclass(frozen, name = "IkSolution", module = "armcore._armcore")]
pub struct PyIkSolution {
    sol: IkSolution,
}

#[pymethods]
impl PyIkSolution {
    /// Joint angles, shape (4,), rad.
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        small_array(py, &[4], self.sol.q.as_slice())
    }
    /// The branch: "front_up", "front_down", "flipped_up" or "flipped_down".
    #[getter]
    fn branch(&self) -> &'static str {
        branch_name(self.sol.branch)
    }
    /// The stylus pitch this solution realises, rad.
    #[getter]
    fn pitch(&self) -> f64 {
        self.sol.pitch
    }
    /// `True` when inside every joint limit.
    #[getter]
    fn valid(&self) -> bool {
        self.sol.is_valid()
    }
    /// The first limit violation as (joint 1-based, value, min, max) in rad, or None.
    #[getter]
    fn violation(&self) -> Option<(usize, f64, f64, f64)> {
        self.sol.violation.map(|v| (v.joint, v.value, v.min, v.max))
    }
    fn __repr__(&self) -> String {
        let q = self.sol.q;
        format!(
            "IkSolution(branch={:?}, q=[{:.6}, {:.6}, {:.6}, {:.6}], pitch={:.6}, valid={})",
            branch_name(self.sol.branch),
            q[0],
            q[1],
            q[2],
            q[3],
            self.sol.pitch,
            if self.sol.is_valid() { "True" } else { "False" }
        )
    }
}

/// The tip targets of the IK functions: `position` ((3,) or (N, 3), m) with `pitch` (a
/// number, or (N,) for a batch; rad).
struct Targets<'py> {
    position: Rows<'py>,
    pitch: PerRow<'py>,
}

impl Targets<'_> {
    /// A plain view for use without the GIL.
    fn view(&self) -> TargetsView<'_> {
        TargetsView {
            position: self.position.view(),
            pitch: self.pitch.view(),
        }
    }
}

fn targets<'py>(position: &Bound<'py, PyAny>, pitch: &Bound<'py, PyAny>) -> PyResult<Targets<'py>> {
    let position = rows::<3>(position, "position")?;
    let pitch = per_row(pitch, "pitch", position.n, position.batched)?;
    Ok(Targets { position, pitch })
}

/// The values of [`Targets`] without the Python objects.
#[derive(Clone, Copy)]
struct TargetsView<'a> {
    position: View<'a>,
    pitch: PerRowView<'a>,
}

impl TargetsView<'_> {
    /// The target of row `i`.
    fn get(&self, i: usize) -> TipTarget {
        let [x, y, z] = self.position.row::<3>(i);
        TipTarget::new(x, y, z, self.pitch.get(i))
    }
}

fn sol_list<'py>(py: Python<'py>, sols: &ik::IkSolutions) -> PyResult<Bound<'py, PyList>> {
    PyList::new(py, sols.iter().map(|s| PyIkSolution { sol: *s }))
}

/// Defines `#[pyfunction] name(position, pitch, *, model=None)` whose body `body` (the
/// function's own: `?` and `return` leave it) sees the model as `m` and the tip targets
/// ([`targets`]) as `t`.
macro_rules! target_fn {
    ($(#[$doc:meta])* $name:ident, |$py:ident, $m:ident, $t:ident| $body:block) => {
        $(#[$doc])*
        #[pyfunction]
        #[pyo3(signature = (position, pitch, *, model=None))]
        pub fn $name<'py>(
            $py: Python<'py>,
            position: &Bound<'py, PyAny>,
            pitch: &Bound<'py, PyAny>,
            model: Model<'_, 'py>,
        ) -> PyResult<Bound<'py, PyAny>> {
            let $m = &model_or_dtu(model);
            let $t = targets(position, pitch)?;
            $body
        }
    };
}

target_fn! {
    /// Every closed-form IK solution (problem 2) for the tip at `position` (m, base frame) with
    /// stylus pitch `pitch` (rad). One target (3,): a list of `IkSolution`, branches in the
    /// order front_up, front_down, flipped_up, flipped_down (unreachable ones left out; raises
    /// `UnreachableError` when none reaches). A batch (N, 3): a tuple `(q, reachable, valid)`
    /// of shapes (N, 4, 4) rad, (N, 4) bool, (N, 4) bool, indexed by branch in that order
    /// (q is 0 where not reachable); never raises for an unreachable row.
    ik_all, |py, m, t| {
        let (n, tv) = (t.position.n, t.view());
        if !t.position.batched {
            let sols = ik::ik_all(m, &tv.get(0)).map_err(|e| to_py(py, e, None))?;
            return Ok(sol_list(py, &sols)?.into_any());
        }
        let buf = row_buffer(n, 24)?;
        let out = py.detach(|| {
            map_rows(buf, |i, o| match ik::ik_all(m, &tv.get(i)) {
                Ok(sols) => {
                    for s in &sols {
                        let b = Branch::ALL.iter().position(|b| *b == s.branch).unwrap_or(0);
                        o[b * 4..b * 4 + 4].copy_from_slice(s.q.as_slice());
                        o[16 + b] = 1.0;
                        o[20 + b] = if s.is_valid() { 1.0 } else { 0.0 };
                    }
                    Ok(())
                }
                Err(arm_core::Error::Unreachable { .. }) => Ok(()),
                Err(e) => Err(e),
            })
        });
        let buf = match out {
            Ok(v) => v,
            Err((i, e)) => return Err(to_py(py, e, Some(i))),
        };
        let mut q = try_vec(n, 16)?;
        let mut reach = try_vec(n, 4)?;
        let mut valid = try_vec(n, 4)?;
        for row in buf.chunks_exact(24) {
            q.extend_from_slice(&row[..16]);
            reach.extend(row[16..20].iter().map(|v| *v != 0.0));
            valid.extend(row[20..24].iter().map(|v| *v != 0.0));
        }
        let qa = new_array(py, &[n, 4, 4], q)?;
        let (ra, va) = (by_branch(py, reach, n)?, by_branch(py, valid, n)?);
        Ok((qa, ra, va).into_pyobject(py)?.into_any())
    }
}

/// An (n, 4) bool array of `flags`, n rows of one flag per branch.
fn by_branch(py: Python<'_>, flags: Vec<bool>, n: usize) -> PyResult<Bound<'_, PyArray2<bool>>> {
    Ok(Array1::from_vec(flags)
        .into_shape_with_order((n, 4))
        .map_err(internal)?
        .into_pyarray(py))
}

fn internal(e: impl core::fmt::Display) -> PyErr {
    pyo3::exceptions::PyRuntimeError::new_err(format!("internal error: {e}"))
}

/// The solution of one branch (default "front_up", the report's) for tip `position` (m)
/// and `pitch` (rad): (4,) or (N, 4), rad. Raises `UnreachableError`, and
/// `JointLimitError` when `check_limits` and the solution leaves the limits (with `index`
/// for a batch row).
#[pyfunction]
#[pyo3(signature = (position, pitch, branch="front_up", *, check_limits=true, model=None))]
pub fn ik_branch<'py>(
    py: Python<'py>,
    position: &Bound<'py, PyAny>,
    pitch: &Bound<'py, PyAny>,
    branch: &str,
    check_limits: bool,
    model: Model<'_, 'py>,
) -> PyResult<Bound<'py, PyAny>> {
    let m = model_or_dtu(model);
    let b = branch_from(branch)?;
    let t = targets(position, pitch)?;
    let tv = t.view();
    let buf = row_buffer(t.position.n, 4)?;
    let out = py.detach(|| {
        map_rows(buf, |i, o| {
            let s = ik::ik_branch(&m, &tv.get(i), b)?;
            let q = if check_limits { s.valid()? } else { s.q };
            o.copy_from_slice(q.as_slice());
            Ok(())
        })
    });
    finish(py, out, t.position.n, t.position.batched, &[4])
}

/// The solution inside the limits closest to `q_ref` ((4,) or (N, 4), rad) for tip
/// `position` (m) and `pitch` (rad): (4,) or (N, 4), rad.
#[pyfunction]
#[pyo3(signature = (position, pitch, q_ref, *, model=None))]
pub fn ik_closest<'py>(
    py: Python<'py>,
    position: &Bound<'py, PyAny>,
    pitch: &Bound<'py, PyAny>,
    q_ref: &Bound<'py, PyAny>,
    model: Model<'_, 'py>,
) -> PyResult<Bound<'py, PyAny>> {
    let m = model_or_dtu(model);
    let t = targets(position, pitch)?;
    let (n, batched, tv) = (t.position.n, t.position.batched, t.view());
    let qr = rows_for::<4>(q_ref, "q_ref", n, batched)?;
    let qr = qr.view();
    let buf = row_buffer(n, 4)?;
    let out = py.detach(|| {
        map_rows(buf, |i, o| {
            let s = ik::ik_closest(&m, &tv.get(i), &Joints::from(qr.row::<4>(i)))?;
            o.copy_from_slice(s.q.as_slice());
            Ok(())
        })
    });
    finish(py, out, n, batched, &[4])
}

/// The assignment's form of problem 2: tip position `o4` ((3,), m) and only the
/// z-component `x4z` of the stylus direction (in [-1, 1]). Both pitches with that sine are
/// solved: a list of up to eight `IkSolution`.
#[pyfunction]
#[pyo3(signature = (o4, x4z, *, model=None))]
pub fn ik_o4_x4z<'py>(
    py: Python<'py>,
    o4: &Bound<'py, PyAny>,
    x4z: f64,
    model: Model<'_, 'py>,
) -> PyResult<Bound<'py, PyList>> {
    let m = model_or_dtu(model);
    let p = Vector3::from(one_row::<3>(o4, "o4", "expected shape (3,), m")?);
    if !(x4z.is_finite() && (-1.0..=1.0).contains(&x4z)) {
        return Err(bad_arg(
            "x4z",
            format!("{x4z} is not a component of a unit vector; pass a number in [-1, 1]"),
        ));
    }
    let sols = ik::ik_o4_x4z(&m, &p, x4z).map_err(|e| to_py(py, e, None))?;
    sol_list(py, &sols)
}

target_fn! {
    /// `True` where some branch reaches the tip `position` (m) with `pitch` (rad) inside the
    /// joint limits: bool or (N,) bool.
    reachable, |py, m, t| {
        let tv = t.view();
        let buf = row_buffer(t.position.n, 1)?;
        let out = py.detach(|| {
            map_rows(buf, |i, o| {
                o[0] = if ik::reachable(m, &tv.get(i)) {
                    1.0
                } else {
                    0.0
                };
                Ok::<(), ()>(())
            })
        });
        let v = out.unwrap_or_default();
        if !t.position.batched {
            return Ok(pyo3::types::PyBool::new(py, v[0] != 0.0)
                .to_owned()
                .into_any());
        }
        let b: Vec<bool> = v.iter().map(|x| *x != 0.0).collect();
        Ok(Array1::from_vec(b).into_pyarray(py).into_any())
    }
}

fn circle_from(centre: Option<&Bound<'_, PyAny>>, radius: f64) -> PyResult<Circle> {
    let mut c = Circle::dtu();
    if let Some(o) = centre {
        c.centre = Vector3::from(one_row::<3>(o, "centre", "expected shape (3,), m")?);
    }
    if !(radius.is_finite() && radius > 0.0) {
        return Err(bad_arg("radius", "must be a positive number of metres"));
    }
    c.radius = radius;
    Ok(c)
}

/// Problem 3: configurations at `n` angles phi_j = 2 pi j / (n - 1) around the circle
/// p = centre + radius (0, cos phi, sin phi) (defaults: the assignment's, centre
/// (0.15, 0, 0.12) m, radius 0.032 m), stylus pitch `pitch` (rad, 0 = horizontal), one
/// `branch`: shape (n, 4), rad. Errors name the path point (`index`).
#[pyfunction]
#[pyo3(signature = (n=37, *, centre=None, radius=0.032, pitch=0.0, branch="front_up", model=None))]
pub fn circle_configurations<'py>(
    py: Python<'py>,
    n: usize,
    centre: Option<&Bound<'py, PyAny>>,
    radius: f64,
    pitch: f64,
    branch: &str,
    model: Model<'_, 'py>,
) -> PyResult<Bound<'py, PyAny>> {
    let m: ArmModel = model_or_dtu(model);
    let c = circle_from(centre, radius)?;
    let b = branch_from(branch)?;
    if n < 2 {
        return Err(bad_arg("n", "at least 2 samples are needed"));
    }
    if !pitch.is_finite() {
        return Err(bad_arg("pitch", "is not finite"));
    }
    let mut qs = try_vec(n, 1)?;
    qs.resize(n, Joints::zeros());
    let mut flat = try_vec(n, 4)?;
    let res = py.detach(|| core_circle(&m, &c, pitch, b, &mut qs));
    res.map_err(|e| to_py(py, e, None))?;
    flat.extend(qs.iter().flat_map(|q| q.iter().copied()));
    new_array(py, &[n, 4], flat)
}

/// The `n` circle points p(phi_j), phi_j = 2 pi j / (n - 1): shape (n, 3), m.
#[pyfunction]
#[pyo3(signature = (n=37, *, centre=None, radius=0.032))]
pub fn circle_points<'py>(
    py: Python<'py>,
    n: usize,
    centre: Option<&Bound<'py, PyAny>>,
    radius: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let c = circle_from(centre, radius)?;
    if n < 2 {
        return Err(bad_arg("n", "at least 2 samples are needed"));
    }
    let mut flat = try_vec(n, 3)?;
    flat.extend((0..n).flat_map(|j| {
        let p = c.point(Circle::sample_angle(j, n));
        [p.x, p.y, p.z]
    }));
    new_array(py, &[n, 3], flat)
}

/// Register the functions and classes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyIkSolution>()?;
    add_functions!(
        m,
        frames,
        stylus_pose,
        camera_pose,
        camera_optical_pose,
        tip_position,
        pitch,
        jacobian_stylus,
        jacobian_camera,
        jacobian_point,
        task_jacobian,
        inverse_velocity,
        singular_values,
        condition_number,
        manipulability,
        static_torques,
        static_torques_tip_force,
        ik_all,
        ik_branch,
        ik_closest,
        ik_o4_x4z,
        reachable,
        circle_configurations,
        circle_points
    );
    Ok(())
}
