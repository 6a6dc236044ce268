//! Run directories and result files: created up front (so an unwritable DIR fails before any
//! work), written atomically (write a temporary file, then rename) so an interrupted run never
//! leaves a half-written result that looks complete.

use anyhow::{Context, Result, anyhow, bail};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A transition's name in every result file and figure: "AtoB" for labels 0 and 1.
pub fn transition_name(from: u8, to: u8) -> String {
    use rollover_core::states::label_char;
    format!("{}to{}", label_char(from), label_char(to))
}

/// Creates `dir` (and parents) and checks that a file can be written in it.
pub fn prepare_dir(dir: &Path) -> Result<PathBuf> {
    if dir.exists() && !dir.is_dir() {
        bail!("output path {} exists and is not a directory", dir.display());
    }
    fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))?;
    // A fresh probe file: a stale one (or a link of that name) is removed, never written.
    let probe = dir.join(".rollover-write-test");
    if fs::symlink_metadata(&probe).is_ok_and(|m| !m.is_dir()) {
        let _ = fs::remove_file(&probe);
    }
    fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .with_context(|| format!("output directory {} is not writable", dir.display()))?;
    let _ = fs::remove_file(&probe);
    Ok(dir.to_path_buf())
}

/// Refuses an output path that exists and is not a regular file (a symlink, FIFO, device
/// node, socket or directory): result files only ever replace regular files, so writing a
/// result never turns `/dev/null` or a FIFO into a file, nor follows a link elsewhere.
pub fn check_target(path: &Path) -> Result<()> {
    match fs::symlink_metadata(path) {
        Ok(m) if !m.file_type().is_file() => {
            let ft = m.file_type();
            let what = if ft.is_symlink() {
                "a symbolic link"
            } else if ft.is_dir() {
                "a directory"
            } else {
                "a device, FIFO or socket"
            };
            bail!("refusing to write {}: it is {what}, not a regular file", path.display())
        }
        _ => Ok(()),
    }
}

/// [`check_target`], then creates the directory `path` goes in (and its parents).
pub fn prepare_file(path: &Path) -> Result<()> {
    check_target(path)?;
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent)
            .with_context(|| format!("cannot create directory {}", parent.display()))?;
    }
    Ok(())
}

/// A fresh sibling temporary file of `path` (`.NAME.partial`, or `.NAME.partial.EXT` with
/// `ext`), created exclusively: a stale one is removed first, and a link there is never
/// followed.
pub fn create_partial(path: &Path, ext: Option<&str>) -> Result<(PathBuf, fs::File)> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let tmp = match ext {
        Some(ext) => path.with_file_name(format!(".{name}.partial.{ext}")),
        None => path.with_file_name(format!(".{name}.partial")),
    };
    if fs::symlink_metadata(&tmp).is_ok_and(|m| !m.is_dir()) {
        let _ = fs::remove_file(&tmp);
    }
    let f = fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    Ok((tmp, f))
}

/// Writes `bytes` to `path` atomically: a sibling temporary file, flushed and synced, then
/// renamed over `path`. A `path` that exists and is not a regular file is refused
/// ([`check_target`]); on failure the temporary file is removed and `path` is untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    check_target(path)?;
    let (tmp, mut f) = create_partial(path, None)?;
    let result = (|| {
        f.write_all(bytes).with_context(|| format!("cannot write {}", path.display()))?;
        f.sync_all().with_context(|| format!("cannot write {}", path.display()))?;
        drop(f);
        fs::rename(&tmp, path).with_context(|| format!("cannot move {} into place", path.display()))
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Removes a temporary file when dropped, unless [`RemoveOnDrop::disarm`]ed (the file was
/// moved into place).
pub struct RemoveOnDrop {
    path: Option<PathBuf>,
}

impl RemoveOnDrop {
    /// Guards `path`.
    pub fn new(path: &Path) -> Self {
        Self { path: Some(path.to_path_buf()) }
    }

    /// Keeps the file.
    pub fn disarm(mut self) {
        self.path = None;
    }
}

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        if let Some(p) = &self.path {
            let _ = fs::remove_file(p);
        }
    }
}

/// Name of the checksum field [`write_json`] adds to every result object.
pub const CHECKSUM_FIELD: &str = "checksum";

static CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// `"crc32:xxxxxxxx"` of the compact JSON of `value` (an object without its checksum field;
/// serde_json keeps keys sorted, so the text is canonical).
fn checksum_of(value: &serde_json::Value) -> Result<String> {
    let text = serde_json::to_vec(value).context("cannot serialise JSON")?;
    Ok(format!("crc32:{:08x}", CRC32.checksum(&text)))
}

/// Serialises `value` (a struct or map) as pretty JSON with a `checksum` field over its
/// contents, and writes it atomically to `path`. [`read_json`] verifies the checksum.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut v = serde_json::to_value(value).context("cannot serialise JSON")?;
    let sum = checksum_of(&v)?;
    match v.as_object_mut() {
        Some(map) => {
            map.insert(CHECKSUM_FIELD.into(), serde_json::Value::String(sum));
        }
        None => bail!("{}: a result file must hold a JSON object", path.display()),
    }
    let mut text = serde_json::to_vec_pretty(&v).context("cannot serialise JSON")?;
    text.push(b'\n');
    write_atomic(path, &text)
}

/// Reads a file written by [`write_json`], checks its checksum and deserialises it into `T`
/// (one of [`crate::results`]): a truncated, edited or corrupt file is an error naming the
/// file, and so is one that does not match `T` (naming the field too).
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    read_checked(path, true)
}

/// [`read_json`] that also takes a file without a checksum field (JSON written by hand or by
/// another program), unverified; one with a checksum is verified.
pub fn read_json_or_plain<T: DeserializeOwned>(path: &Path) -> Result<T> {
    read_checked(path, false)
}

fn read_checked<T: DeserializeOwned>(path: &Path, require_checksum: bool) -> Result<T> {
    let bytes = fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut v: serde_json::Value = serde_json::from_slice(&bytes)
        .with_context(|| format!("{} is not valid JSON (truncated?)", path.display()))?;
    let has_checksum = v.as_object().is_some_and(|m| m.contains_key(CHECKSUM_FIELD));
    if require_checksum || has_checksum {
        let stored = v
            .as_object_mut()
            .and_then(|m| m.remove(CHECKSUM_FIELD))
            .and_then(|s| s.as_str().map(str::to_owned))
            .with_context(|| format!("{} has no checksum", path.display()))?;
        if checksum_of(&v)? != stored {
            bail!("{} is corrupt: its checksum does not match its contents", path.display());
        }
    }
    serde_json::from_value(v).map_err(|e| {
        // The value's error has no position; the same error read from the text has its line,
        // hence the field.
        let e = serde_json::from_slice::<T>(&bytes).err().unwrap_or(e);
        let field = field_at(&String::from_utf8_lossy(&bytes), e.line())
            .map(|(k, own)| if own { format!("field `{k}`: ") } else { format!("in `{k}`: ") })
            .unwrap_or_default();
        anyhow!("{} does not match its format: {field}{e}", path.display())
    })
}

/// The key of the field at 1-based `line` of pretty JSON `text` (`(key, true)`), or else of
/// the innermost field that encloses the line (`(key, false)`: an array element, or the end
/// of an object that misses a field).
fn field_at(text: &str, line: usize) -> Option<(String, bool)> {
    let lines: Vec<&str> = text.lines().collect();
    let here = *lines.get(line.checked_sub(1)?)?;
    let indent = |l: &str| l.len() - l.trim_start().len();
    let key = |l: &str| {
        let (k, _) = l.trim_start().strip_prefix('"')?.split_once("\":")?;
        Some(k.to_string())
    };
    if let Some(k) = key(here) {
        return Some((k, true));
    }
    // A closing bracket is enclosed by its opening line, at the same indentation.
    let closing = here.trim_start().starts_with(['}', ']']);
    let mut below = indent(here) + usize::from(closing);
    for l in lines[..line - 1].iter().rev() {
        if !l.trim().is_empty() && indent(l) < below {
            if let Some(k) = key(l) {
                return Some((k, false));
            }
            below = indent(l);
        }
    }
    None
}

/// An f32 parameter as the decimal it was written as (0.9f32 is 0.899999976... as f64): the
/// shortest decimal that round-trips to the same f32, for result files.
pub fn decimal(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(f64::from(x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_partial() {
        let dir = std::env::temp_dir().join(format!("rollover-output-{}", std::process::id()));
        prepare_dir(&dir).unwrap();
        let p = dir.join("a.json");
        write_json(&p, &serde_json::json!({"x": 1})).unwrap();
        write_json(&p, &serde_json::json!({"x": 2})).unwrap();
        let v: serde_json::Value = read_json(&p).unwrap();
        assert_eq!(v["x"], 2);
        assert!(v.get(CHECKSUM_FIELD).is_none());
        // An edit that keeps the JSON valid is caught by the checksum; a cut by the parser.
        let text = fs::read_to_string(&p).unwrap();
        fs::write(&p, text.replace("2", "3")).unwrap();
        assert!(read_json::<serde_json::Value>(&p).unwrap_err().to_string().contains("corrupt"));
        fs::write(&p, &text[..text.len() / 2]).unwrap();
        assert!(read_json::<serde_json::Value>(&p).is_err());
        assert!(!dir.join(".a.json.partial").exists());
        fs::remove_dir_all(&dir).unwrap();
    }

    /// A file that verifies but does not match its type names the file and the field.
    #[test]
    fn a_mismatch_names_the_file_and_the_field() {
        #[derive(serde::Deserialize, Debug)]
        #[allow(dead_code)]
        struct Level {
            contribution: f64,
            starts: u32,
        }
        #[derive(serde::Deserialize, Debug)]
        #[allow(dead_code)]
        struct Run {
            levels: Vec<Level>,
            seed: u64,
        }
        let dir = std::env::temp_dir().join(format!("rollover-typed-{}", std::process::id()));
        prepare_dir(&dir).unwrap();
        let p = dir.join("run.json");
        let levels = serde_json::json!([{"contribution": 0.9, "starts": 5}]);
        write_json(&p, &serde_json::json!({"levels": levels, "seed": 1})).unwrap();
        assert_eq!(read_json::<Run>(&p).unwrap().levels[0].starts, 5);
        // A retyped field, a renamed one, a missing one inside a list.
        write_json(&p, &serde_json::json!({"levels": levels, "seed": "one"})).unwrap();
        let e = read_json::<Run>(&p).unwrap_err().to_string();
        assert!(
            e.contains("run.json does not match its format: field `seed`: invalid type"),
            "{e}"
        );
        write_json(&p, &serde_json::json!({"levels": levels, "seeds": 1})).unwrap();
        let e = read_json::<Run>(&p).unwrap_err().to_string();
        assert!(e.contains("run.json") && e.contains("missing field `seed`"), "{e}");
        let levels = serde_json::json!([{"contribution": 0.9, "started": 5}]);
        write_json(&p, &serde_json::json!({"levels": levels, "seed": 1})).unwrap();
        let e = read_json::<Run>(&p).unwrap_err().to_string();
        assert!(e.contains("in `levels`: missing field `starts`"), "{e}");
        // Without a checksum: refused, unless plain JSON is accepted.
        fs::write(&p, br#"{"levels": [], "seed": 2}"#).unwrap();
        assert!(read_json::<Run>(&p).unwrap_err().to_string().contains("has no checksum"));
        assert_eq!(read_json_or_plain::<Run>(&p).unwrap().seed, 2);
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Issue 16, finding 1: a symlink, FIFO or device at the output path is refused, and
    /// left as it was.
    #[test]
    fn non_regular_targets_are_refused() {
        let dir = std::env::temp_dir().join(format!("rollover-nonreg-{}", std::process::id()));
        prepare_dir(&dir).unwrap();
        let target = dir.join("target.txt");
        fs::write(&target, b"keep").unwrap();
        let link = dir.join("link.json");
        let _ = fs::remove_file(&link);
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let e = write_atomic(&link, b"new").unwrap_err().to_string();
        assert!(e.contains("symbolic link"), "{e}");
        assert!(fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(fs::read(&target).unwrap(), b"keep");
        let fifo = dir.join("fifo.json");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status().unwrap();
        assert!(made.success());
        let e = write_atomic(&fifo, b"x").unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        assert!(!fs::symlink_metadata(&fifo).unwrap().file_type().is_file());
        // A stale link where the temporary file goes is not followed.
        let partial = dir.join(".out.json.partial");
        std::os::unix::fs::symlink(&target, &partial).unwrap();
        write_atomic(&dir.join("out.json"), b"fresh").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"keep");
        assert_eq!(fs::read(dir.join("out.json")).unwrap(), b"fresh");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_file_is_not_a_directory() {
        let f = std::env::temp_dir().join(format!("rollover-notdir-{}", std::process::id()));
        fs::write(&f, b"x").unwrap();
        assert!(prepare_dir(&f).is_err());
        fs::remove_file(&f).unwrap();
    }
}
