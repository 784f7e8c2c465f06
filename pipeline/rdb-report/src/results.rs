//! A fold's scores as kept between runs (`reports/<run>/folds/<fold>.json`).

use std::collections::BTreeMap;
use std::path::Path;

use rdb_core::{Task, TrainConfig};
use rdb_eval::{CvNoise, ModelScores, Protocol, Score};
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// One point of the temperature sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// D's sampling temperature.
    pub temperature: f64,
    /// One stochastic rollout.
    pub one: Score,
    /// Best of the samples.
    pub best: Score,
}

/// Everything a fold's report measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldResults {
    /// The test scene.
    pub fold: String,
    /// The task whose config the fold trained with; `None` in results
    /// written before the task was recorded.
    #[serde(default)]
    pub task: Option<Task>,
    /// `protocol -> model -> horizon -> score`, the fold's test set as one scene.
    pub metrics: BTreeMap<Protocol, ModelScores>,
    /// `protocol -> model -> mean displacement error at each predicted step`.
    pub step_errors: BTreeMap<Protocol, BTreeMap<String, Vec<f64>>>,
    /// RDB's scores against D's temperature (paper protocol, horizon 12).
    pub sweep: Vec<SweepPoint>,
    /// Samples per agent and window.
    pub samples: usize,
    /// Every how many windows the temperature sweep scores.
    pub sweep_stride: usize,
    /// Agent-windows the RDB family predicted (every B variant, both protocols).
    pub predict_agent_windows: usize,
    /// RDB-family prediction throughput, agent-windows per second.
    pub predict_agent_windows_per_second: f64,
    /// Wall time of each phase of the fold's report, in order, seconds.
    pub phases: Vec<(String, f64)>,
    /// Wall time of the fold's report up to the run-wide documents, training cache lookups included.
    pub seconds: f64,
    /// The run config. Fold files written before it was a table hold its
    /// TOML text under `config_toml`.
    #[serde(alias = "config_toml", deserialize_with = "config_or_its_toml")]
    pub config: TrainConfig,
    /// `cv_sampled`'s noise per protocol, fitted on the fold's training split.
    #[serde(default)]
    pub cv_noise: BTreeMap<Protocol, CvNoise>,
    /// How well the adapted R reconstructs the test scene's frames, what
    /// moves apart from the background (paper-protocol log).
    #[serde(default)]
    pub reconstruction: Option<rdb_models::ReconstructionError>,
}

impl FoldResults {
    /// An empty result for `fold`.
    pub(crate) fn new(fold: &str, task: Task, config: &TrainConfig) -> Self {
        Self {
            fold: fold.to_string(),
            task: Some(task),
            metrics: BTreeMap::new(),
            step_errors: BTreeMap::new(),
            sweep: Vec::new(),
            samples: config.eval.samples,
            sweep_stride: config.eval.sweep_stride,
            predict_agent_windows: 0,
            predict_agent_windows_per_second: 0.0,
            phases: Vec::new(),
            seconds: 0.0,
            config: config.clone(),
            cv_noise: BTreeMap::new(),
            reconstruction: None,
        }
    }

    /// Records one score.
    pub(crate) fn insert(&mut self, protocol: Protocol, model: &str, horizon: usize, score: Score) {
        self.metrics
            .entry(protocol)
            .or_default()
            .entry(model.to_string())
            .or_default()
            .insert(horizon, score);
    }

    /// `folds/<fold>.json`, the file a fold's report is stamped on.
    pub(crate) fn path(out: &Path, fold: &str) -> std::path::PathBuf {
        out.join("folds").join(format!("{fold}.json"))
    }

    /// Writes `folds/<fold>.json` atomically.
    pub(crate) fn save(&self, out: &Path) -> Result<()> {
        let path = Self::path(out, &self.fold);
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Data(e.to_string()))?;
        write_text(&path, &text)
    }

    /// `folds/<fold>.json` of the run in `out`.
    pub(crate) fn load(out: &Path, fold: &str) -> Result<Self> {
        load_json(&Self::path(out, fold))
    }

    /// Every fold's results in `out/folds`, in fold-name order.
    pub fn load_all(out: &Path) -> Result<Vec<Self>> {
        load_json_dir(&out.join("folds"))
    }
}

/// A fold file's run config: the table, or an older file's TOML text.
fn config_or_its_toml<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<TrainConfig, D::Error> {
    use serde::de::Error as _;
    match serde_json::Value::deserialize(d)? {
        serde_json::Value::String(text) => TrainConfig::from_toml(&text).map_err(D::Error::custom),
        table => TrainConfig::deserialize(table).map_err(D::Error::custom),
    }
}

/// `folds/<fold>.scores.arrow`: the fold's rows of `scores.arrow`.
pub(crate) fn scores_path(out: &Path, fold: &str) -> std::path::PathBuf {
    out.join("folds").join(format!("{fold}.scores.arrow"))
}

/// `scores.arrow`: the rows of every fold present, in fold order (a fold
/// reported before the table existed has none).
pub(crate) fn write_run_scores(out: &Path, folds: &[FoldResults]) -> Result<()> {
    let mut rows = Vec::new();
    for f in folds {
        let path = scores_path(out, &f.fold);
        if path.exists() {
            rows.extend(rdb_core::scores::read_scores(&path)?);
        }
    }
    Ok(rdb_core::scores::write_scores(
        &out.join("scores.arrow"),
        &rows,
    )?)
}

/// Every `*.json` of `dir` (none if it does not exist), in file-name order.
pub(crate) fn load_json_dir<T: serde::de::DeserializeOwned>(dir: &Path) -> Result<Vec<T>> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(Vec::new());
    };
    let mut paths: Vec<_> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    paths.sort();
    paths.iter().map(|p| load_json(p)).collect()
}

/// One JSON file, a failure naming it.
fn load_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| rdb_core::Error::Io {
        op: "read",
        path: path.to_path_buf(),
        source: e,
    })?;
    serde_json::from_str(&text).map_err(|e| Error::Data(format!("{}: {e}", path.display())))
}

/// Writes a text file through a temporary file and a rename.
pub(crate) fn write_text(path: &Path, text: &str) -> Result<()> {
    rdb_core::write_atomic::<_, Error>(path, |w| {
        std::io::Write::write_all(w, text.as_bytes()).map_err(|e| {
            Error::Core(rdb_core::Error::Io {
                op: "write",
                path: path.to_path_buf(),
                source: e,
            })
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fold_file_keeps_its_config_as_a_table_and_reads_an_older_ones_toml() {
        let mut config = TrainConfig::default();
        config.eval.mirror = rdb_core::Mirror::Off;
        let results = FoldResults::new("hotel", rdb_core::Task::Crowd, &config);
        let json = serde_json::to_value(&results).unwrap();
        assert!(json["config"]["eval"].is_object());
        let back: FoldResults = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(back, results);

        let mut older = json;
        let fields = older.as_object_mut().unwrap();
        fields.remove("config");
        fields.remove("task");
        fields.insert("config_toml".into(), config.to_toml().into());
        let read: FoldResults = serde_json::from_value(older.clone()).unwrap();
        assert_eq!(read.config, config);
        assert_eq!(read.task, None);

        older["config_toml"] = "eval = 3".into();
        let err = serde_json::from_value::<FoldResults>(older).unwrap_err();
        assert!(err.to_string().contains("eval"), "{err}");
    }
}
