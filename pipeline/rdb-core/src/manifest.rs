//! `recordings/manifest.toml`: which source feeds each default scene log.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::{Error, Result};

/// The recordings manifest.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Scene folders (ETH/UCY).
    #[serde(default)]
    pub scene: Vec<SceneEntry>,
    /// MCAP recordings (the robot task).
    #[serde(default)]
    pub recording: Vec<RecordingEntry>,
}

/// One scene log fed from a scene folder.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneEntry {
    /// Log name.
    pub name: String,
    /// Scene folder, relative to the manifest.
    pub dir: PathBuf,
    /// Annotation file in that folder (overrides `scene.toml`).
    pub annotation: Option<String>,
    /// The protocol the log serves (`paper`, `benchmark`).
    pub protocol: crate::Protocol,
    /// For a benchmark log, the leave-one-out fold (paper scene) whose test
    /// set it belongs to; benchmark logs without one only train.
    #[serde(default)]
    pub test_set: Option<String>,
}

/// One scene log fed from an MCAP recording.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordingEntry {
    /// Log name.
    pub name: String,
    /// The recording, relative to the manifest.
    pub path: PathBuf,
    /// Camera topic.
    pub camera_topic: String,
    /// Position topic.
    pub position_topic: String,
    /// The protocol the log serves (`robot`).
    pub protocol: crate::Protocol,
}

impl Manifest {
    /// Reads a manifest and makes its paths relative to the working directory.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            op: "read",
            path: path.to_path_buf(),
            source: e,
        })?;
        let mut m: Manifest = toml::from_str(&text).map_err(|e| Error::Manifest {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        for s in &mut m.scene {
            s.dir = base.join(&s.dir);
        }
        for r in &mut m.recording {
            r.path = base.join(&r.path);
        }
        let mut names: Vec<&str> = m
            .scene
            .iter()
            .map(|s| s.name.as_str())
            .chain(m.recording.iter().map(|r| r.name.as_str()))
            .collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(Error::Manifest {
                path: path.to_path_buf(),
                message: format!("log name {:?} appears twice", w[0]),
            });
        }
        Ok(m)
    }
}
