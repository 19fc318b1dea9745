//! Helpers shared by the test modules: where the shared vectors are, JSON access.

use std::path::PathBuf;

use arm_core::Joints;
use serde_json::Value;

/// The project's `shared/` folder: `$ARM_SHARED_DIR`, else `<repo>/../shared`.
pub fn shared_dir() -> PathBuf {
    if let Ok(dir) = std::env::var("ARM_SHARED_DIR") {
        return PathBuf::from(dir);
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared")
}

/// Parse `shared/vectors/NAME`.
pub fn vectors(name: &str) -> Value {
    let path = shared_dir().join("vectors").join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e} (set ARM_SHARED_DIR)", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A JSON array of numbers as `Vec<f64>`.
pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// A JSON array of arrays of numbers.
pub fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .expect("array of rows")
        .iter()
        .map(floats)
        .collect()
}

/// A JSON array of four numbers as joints.
pub fn joints(v: &Value) -> Joints {
    let f = floats(v);
    assert_eq!(f.len(), 4, "expected four joint values");
    Joints::new(f[0], f[1], f[2], f[3])
}

/// A seeded random generator for property tests.
pub fn rng(seed: u64) -> rand::rngs::StdRng {
    use rand::SeedableRng;
    rand::rngs::StdRng::seed_from_u64(seed)
}

/// Assert that every value of `got` is within `tol` of the same entry of `want` (as many
/// of them), naming entry `i` of a failure `what(i)`.
pub fn assert_each_close(got: &[f64], want: &[f64], tol: f64, what: impl Fn(usize) -> String) {
    assert_eq!(got.len(), want.len(), "{}: how many values", what(0));
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol,
            "{}: {g} vs {w} (tol {tol:e})",
            what(i)
        );
    }
}
