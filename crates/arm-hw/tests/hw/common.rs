//! Shared helpers: the shared reference folder and hex parsing.

use std::path::PathBuf;

/// `<repo root>/../shared`, or `$ARM_SHARED_DIR`.
pub fn shared_dir() -> PathBuf {
    if let Ok(d) = std::env::var("ARM_SHARED_DIR") {
        return PathBuf::from(d);
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared")
}

pub fn vectors() -> serde_json::Value {
    let p = shared_dir().join("vectors/dynamixel.json");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("read {}: {e}", p.display()));
    serde_json::from_str(&text).expect("dynamixel.json parses")
}

pub fn hex(s: &str) -> Vec<u8> {
    let s: String = s.chars().filter(|c| !c.is_whitespace()).collect();
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

pub fn vector(v: &serde_json::Value, group: &str, name: &str) -> Vec<u8> {
    hex(v[group][name]
        .as_str()
        .unwrap_or_else(|| panic!("vector {group}.{name} missing")))
}
