//! A command's units of work as `--plan` prints them: what a scheduler
//! (the Ray driver in `scale/`, or a person) needs to place each unit,
//! order it after its upstream units and skip the ones already done.
//!
//! A unit is done when its outputs exist and a stamp beside its first
//! output (`<output>.done`) holds its key: the stamp is written after the
//! outputs are renamed into place, so a unit killed half-way is not done,
//! and a unit rerun under another key overwrites the stamp.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::{Result, write_atomic};

/// What a unit runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum UnitKind {
    /// One manifest entry ingested into a scene log.
    Ingest,
    /// One scene log turned into its frame and agent tables.
    Frames,
    /// One stage of a fold's training.
    Train,
    /// One fold predicted and scored.
    Report,
    /// A report run's merged documents (metrics.json, report.md, figures).
    Documents,
}

/// One unit of work.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Unit {
    /// What it runs.
    pub kind: UnitKind,
    /// Its name, unique within its kind: the log (ingest, frames),
    /// `<fold>/<stage>` (train), the fold (report), the run (documents).
    pub name: String,
    /// The fold it belongs to (train and report units).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fold: Option<String>,
    /// The training stage's name, its checkpoint folder's prefix (`r`,
    /// `b_s_l`, ...; train units).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage: Option<String>,
    /// Its content key: a SHA-256 over its settings, its code's version,
    /// its upstream keys and the content of what it reads (for a training
    /// stage, the stage cache's key).
    pub key: String,
    /// The keys of the units it needs done first.
    pub upstream: Vec<String>,
    /// The files it reads.
    pub inputs: Vec<PathBuf>,
    /// What it writes.
    pub outputs: Vec<PathBuf>,
    /// The `rdb` arguments that run exactly this unit, with the settings
    /// of the command that planned it.
    pub args: Vec<String>,
    /// Whether its outputs are complete already (it would not run).
    pub done: bool,
}

/// The units a command would run, in an order that runs upstream first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(title = "rdb.Plan")]
pub struct Plan {
    /// Every unit.
    pub units: Vec<Unit>,
}

/// A unit's key: the SHA-256 of `what` as canonical JSON (serde_json's maps
/// are sorted by key, so equal values print equally).
pub fn key_of(what: &serde_json::Value) -> String {
    crate::sha256_hex(what.to_string().as_bytes())
}

/// The stamp that records the key `output` was made under.
pub fn stamp_path(output: &Path) -> PathBuf {
    let mut name = output.as_os_str().to_owned();
    name.push(".done");
    PathBuf::from(name)
}

/// Records that `output` (a unit's first output, already in place) was
/// made under `key`.
pub fn write_stamp(output: &Path, key: &str) -> Result<()> {
    write_atomic(&stamp_path(output), |w| {
        use std::io::Write;
        writeln!(w, "{key}").map_err(|e| crate::Error::Io {
            op: "write",
            path: stamp_path(output),
            source: e,
        })
    })
}

/// Whether every output exists and the first one's stamp holds `key`.
pub fn is_done(outputs: &[PathBuf], key: &str) -> bool {
    let Some(first) = outputs.first() else {
        return false;
    };
    outputs.iter().all(|o| o.exists())
        && std::fs::read_to_string(stamp_path(first)).is_ok_and(|s| s.trim() == key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_unit_is_done_once_its_outputs_and_stamp_agree() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.arrow"), dir.path().join("b.arrow"));
        let outputs = vec![a.clone(), b.clone()];
        std::fs::write(&a, "a").unwrap();
        write_stamp(&a, "k1").unwrap();
        assert!(!is_done(&outputs, "k1"), "b is missing");
        std::fs::write(&b, "b").unwrap();
        assert!(is_done(&outputs, "k1"));
        assert!(!is_done(&outputs, "k2"), "made under another key");
        assert!(!is_done(&[], "k1"));
    }

    #[test]
    fn keys_do_not_depend_on_the_order_fields_were_written() {
        let one: serde_json::Value = serde_json::from_str(r#"{"a": 1, "b": [2, 3]}"#).unwrap();
        let two: serde_json::Value = serde_json::from_str(r#"{"b": [2, 3], "a": 1}"#).unwrap();
        assert_eq!(key_of(&one), key_of(&two));
        assert_ne!(
            key_of(&one),
            key_of(&serde_json::json!({"a": 2, "b": [2, 3]}))
        );
    }
}
