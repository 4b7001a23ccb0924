//! Batch runs split over many processes by an existing engine (Kubernetes
//! Indexed Jobs, Slurm job arrays): which items a shard owns, how an item's
//! files are written and recognised as done, and the check that a whole
//! run is complete.
//!
//! Conventions:
//! - A run is a list of items numbered 0, 1, … in an order fixed by its
//!   spec alone. Shard `index` of `count` owns the items with
//!   `item % count == index` (round robin, so that neighbouring items,
//!   which tend to cost alike, spread over the shards). An item's output
//!   depends on the item only, never on the shard layout.
//! - Item `k` writes its files, each atomically (a temporary file beside
//!   it, then a rename), and last a record `<stem>.json` that names each
//!   file with its SHA-256 (FIPS 180-4) and the item's parameters. An item
//!   is done when its record exists, its parameters are the item's and
//!   every file it names has that checksum: a process killed half-way
//!   leaves at most files without a record, which the next run redoes.
//! - [`verify`] reads every record of a run and writes the run's combined
//!   `index.json`, or names what is missing or wrong.

use crate::OpticsError;
use serde_json::{Value, json};
use sha2::{Digest, Sha256};
use std::path::Path;

/// The environment variable a Kubernetes Indexed Job gives each pod.
pub const KUBERNETES_INDEX_VAR: &str = "JOB_COMPLETION_INDEX";
/// The environment variable a Slurm job array gives each task.
pub const SLURM_INDEX_VAR: &str = "SLURM_ARRAY_TASK_ID";
/// The first task id of a Slurm array (`--array=1-4` starts at 1).
pub const SLURM_MIN_VAR: &str = "SLURM_ARRAY_TASK_MIN";

/// One process's part of a run: the items `item % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0-based, below `count`.
    pub index: usize,
    /// Shards in the run, ≥ 1.
    pub count: usize,
}

impl Shard {
    /// The whole run in one process.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Checks `index < count` and `count ≥ 1`; `name` is what the user
    /// typed (a flag or an environment variable).
    pub fn try_new(index: usize, count: usize, name: &'static str) -> Result<Self, OpticsError> {
        if count == 0 || count > 1_000_000 {
            return Err(OpticsError::BadSize { name: "shard count", value: count, valid: "between 1 and 1000000" });
        }
        if index >= count {
            return Err(OpticsError::BadSize {
                name,
                value: index,
                valid: "below the shard count (indices are 0-based)",
            });
        }
        Ok(Self { index, count })
    }

    /// Parses `INDEX/COUNT`, e.g. `2/8`.
    pub fn parse(text: &str) -> Result<Self, OpticsError> {
        let bad = || OpticsError::File {
            path: format!("--shard {text}"),
            reason: "must be INDEX/COUNT with 0 <= INDEX < COUNT, e.g. 2/8".into(),
        };
        let (i, c) = text.split_once('/').ok_or_else(bad)?;
        let (i, c) = (i.trim().parse().map_err(|_| bad())?, c.trim().parse().map_err(|_| bad())?);
        Self::try_new(i, c, "--shard index")
    }

    /// The shard from the command line's `--shard INDEX/COUNT` if given,
    /// else from the engine's index variable and `count` (`--shard-count`),
    /// else the whole run. `env` reads a variable (`std::env::var` in a
    /// process; a map in a test).
    pub fn resolve(
        shard: Option<&str>,
        count: Option<usize>,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, OpticsError> {
        if let Some(text) = shard {
            if count.is_some() {
                return Err(OpticsError::File {
                    path: "--shard-count".into(),
                    reason:
                        "give either --shard INDEX/COUNT or --shard-count (with the index from the engine), not both"
                            .into(),
                });
            }
            return Self::parse(text);
        }
        let Some(count) = count else {
            return Ok(Self::WHOLE);
        };
        let parse_var = |name: &'static str| -> Result<Option<usize>, OpticsError> {
            match env(name) {
                None => Ok(None),
                Some(v) => v.trim().parse().map(Some).map_err(|_| OpticsError::File {
                    path: name.into(),
                    reason: format!("= {v:?} is not a non-negative integer"),
                }),
            }
        };
        if let Some(i) = parse_var(KUBERNETES_INDEX_VAR)? {
            return Self::try_new(i, count, KUBERNETES_INDEX_VAR);
        }
        if let Some(i) = parse_var(SLURM_INDEX_VAR)? {
            let min = parse_var(SLURM_MIN_VAR)?.unwrap_or(0);
            let i = i.checked_sub(min).ok_or(OpticsError::BadSize {
                name: SLURM_INDEX_VAR,
                value: i,
                valid: "at least SLURM_ARRAY_TASK_MIN",
            })?;
            return Self::try_new(i, count, SLURM_INDEX_VAR);
        }
        Err(OpticsError::File {
            path: "--shard-count".into(),
            reason: format!(
                "needs the shard's index: set {KUBERNETES_INDEX_VAR} (Kubernetes Indexed Job) or {SLURM_INDEX_VAR} (Slurm array), or give --shard INDEX/COUNT"
            ),
        })
    }

    /// Whether this shard owns item `item`.
    pub fn owns(&self, item: usize) -> bool {
        item % self.count == self.index
    }
}

/// The SHA-256 of `bytes`, lower-case hex (what `sha256sum` prints).
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// The record's file name for an item's `stem`.
pub fn record_name(stem: &str) -> String {
    format!("{stem}.json")
}

fn file_err(path: &Path, reason: impl Into<String>) -> OpticsError {
    OpticsError::File { path: path.display().to_string(), reason: reason.into() }
}

/// The item's record in `dir` if the item is done: the record parses, its
/// parameters equal `params`, and every file it names has its checksum.
pub fn done_record(dir: &Path, stem: &str, params: &Value) -> Option<Value> {
    let text = std::fs::read(dir.join(record_name(stem))).ok()?;
    let record: Value = serde_json::from_slice(&text).ok()?;
    if record.get("params")? != params {
        return None;
    }
    for f in record.get("files")?.as_array()? {
        let (name, sum) = (f.get("file")?.as_str()?, f.get("sha256")?.as_str()?);
        if name.contains('/') || name.contains('\\') || sha256_hex(&std::fs::read(dir.join(name)).ok()?) != sum {
            return None;
        }
    }
    Some(record)
}

/// Writes an item: each `(file name, bytes)` atomically, then its record
/// naming them with their checksums, the parameters and `extra` (what the
/// item measured, e.g. its angular pitch). Returns the record.
pub fn write_item(
    dir: &Path,
    stem: &str,
    item: usize,
    params: &Value,
    files: &[(String, Vec<u8>)],
    extra: Value,
) -> Result<Value, OpticsError> {
    let mut listed = Vec::with_capacity(files.len());
    for (name, bytes) in files {
        crate::npy::write_atomic(&dir.join(name), bytes)?;
        listed.push(json!({ "file": name, "sha256": sha256_hex(bytes), "bytes": bytes.len() }));
    }
    let record = json!({ "item": item, "params": params, "files": listed, "result": extra });
    let text = serde_json::to_string_pretty(&record).expect("a JSON value serialises");
    crate::npy::write_atomic(&dir.join(record_name(stem)), text.as_bytes())?;
    Ok(record)
}

/// Writes `text` as `dir/name`, or checks that the file there already holds
/// exactly `text` (several shards start at once, each writing the same
/// spec): a run never mixes items of two specs in one folder.
pub fn write_or_match(dir: &Path, name: &str, text: &str) -> Result<(), OpticsError> {
    let path = dir.join(name);
    match std::fs::read_to_string(&path) {
        Ok(old) if old == text => Ok(()),
        Ok(_) => Err(file_err(
            &path,
            "holds another spec: this folder was started with different settings (use a new --out folder)",
        )),
        Err(_) => crate::npy::write_atomic(&path, text.as_bytes()),
    }
}

/// Checks a whole run in `dir`: every item of `items` (its stem and
/// parameters) done, with its checksums. On success writes
/// `dir/index.json` (`header` with the records in item order added as
/// `items`) and returns it; otherwise names every missing or damaged item.
pub fn verify(dir: &Path, items: &[(String, Value)], mut header: Value) -> Result<Value, OpticsError> {
    let mut records = Vec::with_capacity(items.len());
    let mut missing = Vec::new();
    for (stem, params) in items {
        match done_record(dir, stem, params) {
            Some(r) => records.push(r),
            None => missing.push(explain(dir, stem, params)),
        }
    }
    if !missing.is_empty() {
        let shown: Vec<_> = missing.iter().take(8).cloned().collect();
        let more = if missing.len() > 8 { format!(" and {} more", missing.len() - 8) } else { String::new() };
        return Err(file_err(
            dir,
            format!("{} of {} items missing or damaged: {}{more}", missing.len(), items.len(), shown.join("; ")),
        ));
    }
    header["items"] = Value::Array(records);
    let text = serde_json::to_string_pretty(&header).expect("a JSON value serialises");
    crate::npy::write_atomic(&dir.join("index.json"), text.as_bytes())?;
    Ok(header)
}

/// Why item `stem` is not done, naming the file.
fn explain(dir: &Path, stem: &str, params: &Value) -> String {
    let record_file = record_name(stem);
    let Ok(text) = std::fs::read(dir.join(&record_file)) else {
        return format!("{record_file} is missing");
    };
    let Ok(record) = serde_json::from_slice::<Value>(&text) else {
        return format!("{record_file} is not valid JSON");
    };
    if record.get("params") != Some(params) {
        return format!("{record_file} was made with other parameters");
    }
    for f in record.get("files").and_then(Value::as_array).into_iter().flatten() {
        let name = f.get("file").and_then(Value::as_str).unwrap_or("?");
        match std::fs::read(dir.join(name)) {
            Err(_) => return format!("{name} is missing"),
            Ok(bytes) if Some(sha256_hex(&bytes).as_str()) != f.get("sha256").and_then(Value::as_str) => {
                return format!("{name} does not match its checksum");
            }
            Ok(_) => {}
        }
    }
    format!("{record_file} is damaged")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = vars.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn sha256_of_the_standard_examples() {
        // FIPS 180-4's examples (NIST CSRC example values): "abc" and "".
        assert_eq!(sha256_hex(b"abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
        assert_eq!(sha256_hex(b""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    }

    #[test]
    fn shards_partition_the_items() {
        for count in 1..6 {
            let mut owners = vec![0; 23];
            for index in 0..count {
                let s = Shard::try_new(index, count, "t").unwrap();
                for (item, o) in owners.iter_mut().enumerate() {
                    *o += s.owns(item) as usize;
                }
            }
            assert!(owners.iter().all(|&o| o == 1), "each item owned once for {count} shards");
        }
    }

    #[test]
    fn shard_from_flag_or_engine() {
        let none = env(&[]);
        assert_eq!(Shard::resolve(None, None, &none).unwrap(), Shard::WHOLE);
        assert_eq!(Shard::resolve(Some("2/4"), None, &none).unwrap(), Shard { index: 2, count: 4 });
        let k8s = env(&[("JOB_COMPLETION_INDEX", "3")]);
        assert_eq!(Shard::resolve(None, Some(4), &k8s).unwrap(), Shard { index: 3, count: 4 });
        let slurm = env(&[("SLURM_ARRAY_TASK_ID", "4"), ("SLURM_ARRAY_TASK_MIN", "1")]);
        assert_eq!(Shard::resolve(None, Some(4), &slurm).unwrap(), Shard { index: 3, count: 4 });
        for (flag, count, vars, needle) in [
            (Some("4/4"), None, env(&[]), "--shard index"),
            (Some("1"), None, env(&[]), "INDEX/COUNT"),
            (Some("0/0"), None, env(&[]), "shard count"),
            (None, Some(4), env(&[("JOB_COMPLETION_INDEX", "4")]), "JOB_COMPLETION_INDEX"),
            (None, Some(4), env(&[("JOB_COMPLETION_INDEX", "x")]), "JOB_COMPLETION_INDEX"),
            (None, Some(4), env(&[]), "SLURM_ARRAY_TASK_ID"),
            (Some("0/2"), Some(2), env(&[]), "not both"),
        ] {
            let e = Shard::resolve(flag, count, &vars).unwrap_err().to_string();
            assert!(e.contains(needle), "{flag:?} {count:?}: {e}");
        }
    }

    #[test]
    fn an_item_is_done_only_with_its_record_and_checksums() {
        let dir = std::env::temp_dir().join(format!("wo-batch-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let params = json!({"x": 1});
        assert!(done_record(&dir, "a", &params).is_none());
        write_item(&dir, "a", 0, &params, &[("a.bin".into(), vec![1, 2, 3])], json!({})).unwrap();
        assert!(done_record(&dir, "a", &params).is_some());
        assert!(done_record(&dir, "a", &json!({"x": 2})).is_none(), "other parameters");
        let items = vec![("a".to_string(), params.clone())];
        verify(&dir, &items, json!({})).unwrap();
        std::fs::write(dir.join("a.bin"), [1, 2, 4]).unwrap();
        assert!(done_record(&dir, "a", &params).is_none(), "damaged file");
        let e = verify(&dir, &items, json!({})).unwrap_err().to_string();
        assert!(e.contains("a.bin does not match its checksum"), "{e}");
        std::fs::remove_file(dir.join("a.bin")).unwrap();
        let e = verify(&dir, &items, json!({})).unwrap_err().to_string();
        assert!(e.contains("a.bin is missing"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
