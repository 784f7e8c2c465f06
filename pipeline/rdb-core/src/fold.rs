//! `checkpoints/<fold>/fold.json`: the contract between training and the
//! report. Training writes it last, once every stage it lists is complete;
//! the report loads the modules it names and never trains. Its schema is
//! `schemas/rdb.Fold.json`, generated from these types (`crate::schemas`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{BInputs, DCondition, TrainConfig};
use crate::{Error, Result};

/// The version of the contract's layout; a reader refuses any other.
pub const FOLD_FILE_VERSION: u32 = 1;

/// Which modules a contract file describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Contract<'a> {
    /// The whole fold, R to B (`fold.json`): what `rdb report` reads.
    Fold,
    /// The whole fold under a name (`fold-<name>.json`), so that the
    /// configs of a sweep that share a checkpoint root (and so their common
    /// stages) each keep their own contract.
    Named {
        /// The config's name in the sweep.
        name: &'a str,
    },
    /// Only the scene modules R, R adapted and D, trained with D conditioned
    /// as named (`scene-modules-<condition>.json`): what the transfer
    /// experiment takes from its target task.
    SceneModules {
        /// The D's `d.condition`.
        condition: DCondition,
    },
}

impl<'a> Contract<'a> {
    /// The whole fold's contract: named, or `fold.json`.
    pub fn whole(name: Option<&'a str>) -> Self {
        name.map_or(Self::Fold, |name| Self::Named { name })
    }

    /// The contract's file under the checkpoint root.
    pub fn path(self, checkpoints: &Path, fold: &str) -> PathBuf {
        let dir = checkpoints.join(fold);
        match self {
            Self::Fold => dir.join("fold.json"),
            Self::Named { name } => dir.join(format!("fold-{name}.json")),
            Self::SceneModules { condition } => dir.join(format!("scene-modules-{condition}.json")),
        }
    }
}

/// The part a stage's module plays in the fold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Role {
    /// R on the training scenes.
    R,
    /// R adapted to the test scene's images: the R that predicts.
    RAdapted,
    /// D on the training scenes: the D that B trained with.
    D,
    /// D adapted to the test scene's images: the D that predicts, when present.
    DAdapted,
    /// D on the training scenes D never read (`b.cross_fit_d`): it formed
    /// `h_t` for B's training windows of D's own scenes, and never predicts.
    DCross,
    /// A B reading these inputs.
    B {
        /// What this B reads besides the positions.
        inputs: BInputs,
        /// Where its positions live: normalised pixels (the paper and robot
        /// protocols) or ground-plane metres (the benchmark's).
        #[serde(default)]
        space: crate::Space,
        /// Which of `b.members` Bs of this kind it is; left out of the
        /// contract at 0, so folds written before members read the same.
        #[serde(default, skip_serializing_if = "is_zero")]
        member: usize,
    },
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// One finished stage: where its weights are and how they were made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StageEntry {
    /// The stage's name (`r`, `r_adapt`, `d`, `b`, `b_s`, ..., `d_adapt`).
    pub stage: String,
    /// The part its module plays.
    pub role: Role,
    /// The stage's cache key (SHA-256 hex).
    pub key: String,
    /// Its checkpoint folder, relative to the contract file's folder.
    pub dir: PathBuf,
    /// The saved record of the kept weights (the last epoch's, or the one
    /// validation chose), relative to the contract file's folder.
    pub record: PathBuf,
    /// SHA-256 of the kept weights, as the stage's `state.json` records it.
    pub weights_sha256: String,
    /// The module's Burn `Config`, as JSON: with the record it rebuilds the module.
    pub module: serde_json::Value,
    /// Epochs trained.
    pub epochs: usize,
    /// Mean training loss of each epoch.
    pub losses: Vec<f64>,
    /// Loss on the validation windows after each epoch, for a B trained
    /// with `b.validation`; the kept epoch is the first of the lowest.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub validation_losses: Vec<f64>,
}

/// The SHA-256 of one scene's two tables, as training read them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TableHashes {
    /// The frames table.
    pub frames_sha256: String,
    /// The agents table.
    pub agents_sha256: String,
}

/// A trained fold, as `rdb train` leaves it for `rdb report`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "rdb.Fold")]
pub struct FoldFile {
    /// [`FOLD_FILE_VERSION`] when written.
    pub version: u32,
    /// The fold's test scene.
    pub fold: String,
    /// The whole config the fold trained with.
    pub config: TrainConfig,
    /// The tables of every scene training read, by scene name.
    pub tables: BTreeMap<String, TableHashes>,
    /// Every stage, in training order.
    pub stages: Vec<StageEntry>,
}

/// Why a fold cannot be reported; each names the fold and the command that trains it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FoldError {
    /// No contract file: the fold was never trained with this checkpoint root.
    #[error("fold {fold} is not trained ({} not found): run `just train {fold}` first", path.display())]
    NotTrained {
        /// The test scene.
        fold: String,
        /// The missing file.
        path: PathBuf,
    },
    /// The contract cannot be read or is of another version.
    #[error("fold {fold}: {}: {message}; run `just train {fold}` to write it anew", path.display())]
    Unreadable {
        /// The test scene.
        fold: String,
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The fold trained with settings other than the ones asked for.
    #[error(
        "fold {fold} was trained with other settings ({differences}): run `just train {fold}` with the same settings first"
    )]
    OtherSettings {
        /// The test scene.
        fold: String,
        /// `key: trained -> asked`, for each setting that differs.
        differences: String,
    },
    /// A table changed since the fold trained.
    #[error("fold {fold}: {} changed since the fold was trained: run `just train {fold}` again", path.display())]
    StaleTable {
        /// The test scene.
        fold: String,
        /// The table.
        path: PathBuf,
    },
    /// A stage's weights are missing or not the ones the contract names.
    #[error("fold {fold}: stage {stage}: {message}; run `just train {fold}` again")]
    BadStage {
        /// The test scene.
        fold: String,
        /// The stage.
        stage: String,
        /// What is wrong.
        message: String,
    },
}

impl FoldFile {
    /// Writes the contract atomically to `path`.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Config(e.to_string()))?;
        crate::write_atomic::<_, Error>(path, |w| {
            std::io::Write::write_all(w, text.as_bytes()).map_err(|source| Error::Io {
                op: "write",
                path: path.to_path_buf(),
                source,
            })
        })
    }

    /// Reads the contract of `fold` at `path`.
    pub fn load(path: &Path, fold: &str) -> Result<Self, FoldError> {
        let unreadable = |message: String| FoldError::Unreadable {
            fold: fold.to_string(),
            path: path.to_path_buf(),
            message,
        };
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(FoldError::NotTrained {
                    fold: fold.to_string(),
                    path: path.to_path_buf(),
                });
            }
            Err(e) => return Err(unreadable(e.to_string())),
        };
        let file: Self = serde_json::from_str(&text).map_err(|e| unreadable(e.to_string()))?;
        if file.version != FOLD_FILE_VERSION {
            return Err(unreadable(format!(
                "contract version {}, this rdb reads {FOLD_FILE_VERSION}",
                file.version
            )));
        }
        if file.fold != fold {
            return Err(unreadable(format!("it describes fold {:?}", file.fold)));
        }
        Ok(file)
    }

    /// Checks that the fold trained with `asked` in every setting but the
    /// report's own (`eval`), which may differ from run to run.
    pub fn check_settings(&self, asked: &TrainConfig) -> Result<(), FoldError> {
        let trained = TrainConfig {
            eval: asked.eval.clone(),
            ..self.config.clone()
        };
        if trained == *asked {
            return Ok(());
        }
        let mut differences = Vec::new();
        diff(
            "",
            &toml_value(&trained),
            &toml_value(asked),
            &mut differences,
        );
        Err(FoldError::OtherSettings {
            fold: self.fold.clone(),
            differences: differences.join(", "),
        })
    }

    /// Checks that `scene`'s tables are the ones training read, when it read them.
    pub fn check_tables(
        &self,
        dir: &Path,
        scene: &str,
        hashes: &TableHashes,
    ) -> Result<(), FoldError> {
        let Some(trained) = self.tables.get(scene) else {
            return Ok(());
        };
        let stale = |kind: &str| FoldError::StaleTable {
            fold: self.fold.clone(),
            path: dir.join(format!("{scene}.{kind}.arrow")),
        };
        if trained.frames_sha256 != hashes.frames_sha256 {
            return Err(stale("frames"));
        }
        if trained.agents_sha256 != hashes.agents_sha256 {
            return Err(stale("agents"));
        }
        Ok(())
    }

    /// The stage playing `role`, if the fold has one.
    pub fn stage(&self, role: Role) -> Option<&StageEntry> {
        self.stages.iter().find(|s| s.role == role)
    }
}

fn toml_value(config: &TrainConfig) -> toml::Value {
    toml::Value::try_from(config).unwrap_or(toml::Value::Table(toml::Table::new()))
}

/// Every dotted key whose value differs between `a` and `b`, as `key: a -> b`.
fn diff(prefix: &str, a: &toml::Value, b: &toml::Value, out: &mut Vec<String>) {
    match (a, b) {
        (toml::Value::Table(ta), toml::Value::Table(tb)) => {
            let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
            keys.sort();
            keys.dedup();
            let unset = toml::Value::String("(unset)".to_string());
            for k in keys {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                diff(
                    &key,
                    ta.get(k).unwrap_or(&unset),
                    tb.get(k).unwrap_or(&unset),
                    out,
                );
            }
        }
        (a, b) if a != b => out.push(format!("{prefix}: {a} -> {b}")),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Task;

    fn file(config: TrainConfig) -> FoldFile {
        FoldFile {
            version: FOLD_FILE_VERSION,
            fold: "zara01".into(),
            config,
            tables: BTreeMap::from([(
                "zara01".to_string(),
                TableHashes {
                    frames_sha256: "f".into(),
                    agents_sha256: "a".into(),
                },
            )]),
            stages: Vec::new(),
        }
    }

    #[test]
    fn settings_other_than_eval_must_match_and_name_the_difference() {
        let trained = TrainConfig::default();
        let f = file(trained.clone());
        let eval_only = TrainConfig::load(Task::Crowd, None, &["eval.samples=3".into()]).unwrap();
        assert!(f.check_settings(&eval_only).is_ok());
        let other = TrainConfig::load(
            Task::Crowd,
            None,
            &["b.hidden=7".into(), "b.rollout_weight=0.5".into()],
        )
        .unwrap();
        let err = f.check_settings(&other).unwrap_err().to_string();
        assert!(err.contains("b.hidden: 128 -> 7"), "{err}");
        assert!(err.contains("b.rollout_weight: 1.0 -> 0.5"), "{err}");
        assert!(err.contains("just train zara01"), "{err}");
        assert_eq!(err.lines().count(), 1);
    }

    #[test]
    fn a_missing_or_foreign_contract_names_the_fold_and_the_command() {
        let dir = tempfile::tempdir().unwrap();
        let path = Contract::Fold.path(dir.path(), "eth");
        let err = FoldFile::load(&path, "eth").unwrap_err().to_string();
        assert!(
            err.contains("fold eth is not trained") && err.contains("just train eth"),
            "{err}"
        );
        let mut f = file(TrainConfig::default());
        f.save(&path).unwrap();
        assert!(
            FoldFile::load(&path, "eth")
                .unwrap_err()
                .to_string()
                .contains("zara01")
        );
        f.fold = "eth".into();
        f.version = FOLD_FILE_VERSION + 1;
        f.save(&path).unwrap();
        assert!(
            FoldFile::load(&path, "eth")
                .unwrap_err()
                .to_string()
                .contains("version")
        );
        f.version = FOLD_FILE_VERSION;
        f.save(&path).unwrap();
        assert_eq!(FoldFile::load(&path, "eth").unwrap(), f);
    }

    #[test]
    fn changed_tables_are_stale() {
        let f = file(TrainConfig::default());
        let same = TableHashes {
            frames_sha256: "f".into(),
            agents_sha256: "a".into(),
        };
        assert!(f.check_tables(Path::new("t"), "zara01", &same).is_ok());
        assert!(f.check_tables(Path::new("t"), "students003", &same).is_ok());
        let changed = TableHashes {
            frames_sha256: "g".into(),
            ..same
        };
        let err = f
            .check_tables(Path::new("t"), "zara01", &changed)
            .unwrap_err();
        assert!(err.to_string().contains("zara01.frames.arrow"), "{err}");
    }
}
