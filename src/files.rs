//! Every file the app reads comes through here: bounded in size (a larger file, or an
//! endless one such as `/dev/zero`, is refused after the bound with the bound named,
//! instead of filling memory), and TOML read strictly (a fixed-length array given with
//! more values than it holds is refused naming the field; the toml crate alone keeps the
//! first values and drops the rest without a word).

use std::io::Read;
use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

/// The largest settings file read (task, detector settings, labels, model), bytes.
pub const MAX_SETTINGS_BYTES: u64 = 1 << 20;

/// The largest recording `view` reads, bytes.
pub const MAX_RECORDING_BYTES: u64 = 1 << 30;

/// The most JSON read from standard input, bytes.
pub const MAX_STDIN_BYTES: u64 = 16 << 20;

fn too_large(limit: u64) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::FileTooLarge,
        format!("longer than {limit} bytes; is it the right file?"),
    )
}

/// At most `limit` bytes of `reader`; more is an error naming the bound. Reads at most
/// `limit + 1` bytes whatever the source.
///
/// # Errors
/// The reader's error, or [`std::io::ErrorKind::FileTooLarge`].
pub fn read_limited(reader: impl Read, limit: u64) -> std::io::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    reader
        .take(limit.saturating_add(1))
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_large(limit));
    }
    Ok(bytes)
}

/// The bytes of the file at `path`, at most `limit` of them; a folder is named as one.
///
/// # Errors
/// The operating system's error, a folder, or a file over `limit` bytes.
pub fn read_bytes(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    if path.is_dir() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "it is a folder, not a file; give the path of a file",
        ));
    }
    read_limited(std::fs::File::open(path)?, limit)
}

fn utf8(bytes: Vec<u8>) -> std::io::Result<String> {
    String::from_utf8(bytes).map_err(|_| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "not UTF-8 text; is it the right file?",
        )
    })
}

/// The text of the file at `path`, at most `limit` bytes (as [`read_bytes`]).
///
/// # Errors
/// As [`read_bytes`], or text that is not UTF-8.
pub fn read_text(path: &Path, limit: u64) -> std::io::Result<String> {
    utf8(read_bytes(path, limit)?)
}

/// Standard input as text, at most `limit` bytes.
///
/// # Errors
/// As [`read_limited`], or text that is not UTF-8.
pub fn read_stdin(limit: u64) -> std::io::Result<String> {
    utf8(read_limited(std::io::stdin().lock(), limit)?)
}

/// Why TOML text is not a `T`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TomlError {
    /// The parser's message (it names the line and the key).
    #[error("{0}")]
    Syntax(String),
    /// An array longer than the field it fills.
    #[error("{field}: {got} values; it takes exactly {want}")]
    Length {
        /// Dotted path of the array, e.g. `camera.translation_mm` or `link[2].com_m`.
        field: String,
        /// Values given.
        got: usize,
        /// Values the field holds.
        want: usize,
    },
}

/// Parse TOML into `T`, refusing every array whose length differs from the one `T`
/// keeps (serde refuses a shorter fixed-length array; a longer one the toml crate cuts
/// silently, so each array of the text is compared with the same array of `T` written
/// back).
///
/// # Errors
/// [`TomlError::Syntax`] with the parser's message, [`TomlError::Length`] naming the
/// field.
pub fn from_toml<T: DeserializeOwned + Serialize>(text: &str) -> Result<T, TomlError> {
    let syntax = |e: toml::de::Error| TomlError::Syntax(e.to_string().trim_end().to_owned());
    let value: T = toml::from_str(text).map_err(syntax)?;
    let given: toml::Table = toml::from_str(text).map_err(syntax)?;
    // A value that cannot be written back as TOML has nothing to compare with; the
    // types read here all can.
    if let Ok(toml::Value::Table(kept)) = toml::Value::try_from(&value) {
        compare_tables(&given, &kept, "")?;
    }
    Ok(value)
}

fn compare_tables(given: &toml::Table, kept: &toml::Table, path: &str) -> Result<(), TomlError> {
    for (key, g) in given {
        if let Some(k) = kept.get(key) {
            let field = if path.is_empty() {
                key.clone()
            } else {
                format!("{path}.{key}")
            };
            compare(g, k, &field)?;
        }
    }
    Ok(())
}

fn compare(given: &toml::Value, kept: &toml::Value, path: &str) -> Result<(), TomlError> {
    match (given, kept) {
        (toml::Value::Table(g), toml::Value::Table(k)) => compare_tables(g, k, path),
        (toml::Value::Array(g), toml::Value::Array(k)) => {
            if g.len() != k.len() {
                return Err(TomlError::Length {
                    field: path.to_owned(),
                    got: g.len(),
                    want: k.len(),
                });
            }
            for (i, (g, k)) in g.iter().zip(k).enumerate() {
                compare(g, k, &format!("{path}[{i}]"))?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize, Serialize, PartialEq)]
    struct Doc {
        centre_mm: [f64; 3],
        #[serde(default)]
        rows: Vec<Row>,
        #[serde(default)]
        list: Vec<f64>,
    }

    #[derive(Debug, serde::Deserialize, Serialize, PartialEq)]
    struct Row {
        m: [[f64; 2]; 2],
    }

    #[test]
    fn a_longer_fixed_array_is_refused_naming_the_field() {
        let e = from_toml::<Doc>("centre_mm = [150.0, 0.0, 1.0, 2.0]").unwrap_err();
        assert_eq!(e.to_string(), "centre_mm: 4 values; it takes exactly 3");
        let e = from_toml::<Doc>("centre_mm = [150, 0, 120, 9e9, \"x\"]").unwrap_err();
        assert!(e.to_string().starts_with("centre_mm: 5 values"), "{e}");
    }

    #[test]
    fn nested_arrays_are_checked_with_their_path() {
        let t = "centre_mm = [1.0, 2.0, 3.0]\n[[rows]]\nm = [[1.0, 2.0], [3.0, 4.0]]\n\
                 [[rows]]\nm = [[1.0, 2.0], [3.0, 4.0, 5.0]]\n";
        let e = from_toml::<Doc>(t).unwrap_err();
        assert_eq!(e.to_string(), "rows[1].m[1]: 3 values; it takes exactly 2");
        let t = "centre_mm = [1.0, 2.0, 3.0]\n[[rows]]\nm = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]\n";
        let e = from_toml::<Doc>(t).unwrap_err();
        assert_eq!(e.to_string(), "rows[0].m: 3 values; it takes exactly 2");
    }

    #[test]
    fn exact_and_open_lengths_pass_and_a_shorter_array_is_refused() {
        let d: Doc =
            from_toml("centre_mm = [1.0, 2.0, 3.0]\nlist = [1.0, 2.0, 3.0, 4.0, 5.0]").unwrap();
        assert_eq!(d.centre_mm, [1.0, 2.0, 3.0]);
        assert_eq!(d.list.len(), 5);
        assert!(matches!(
            from_toml::<Doc>("centre_mm = [1.0, 2.0]"),
            Err(TomlError::Syntax(_))
        ));
    }

    #[test]
    fn an_endless_file_is_refused_after_the_bound() {
        let t = std::time::Instant::now();
        let e = read_text(Path::new("/dev/zero"), 4096).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::FileTooLarge);
        assert!(e.to_string().contains("4096 bytes"), "{e}");
        assert!(t.elapsed().as_secs() < 2);
        let e = read_limited(std::io::repeat(b'x'), 10).unwrap_err();
        assert!(e.to_string().contains("10 bytes"), "{e}");
        assert_eq!(read_limited(&b"0123456789"[..], 10).unwrap().len(), 10);
    }
}
