//! Training: R, then R adapted to the test scene, then D, then B, over the
//! frame and agent tables of a leave-one-out fold; optionally D adapted to
//! the test scene too, from its images alone.
//!
//! Each stage is a cached step (see [`cache`]): a second run on unchanged
//! inputs trains nothing, a changed input retrains exactly the stages
//! downstream of it, and a killed run resumes from its last finished epoch.

pub mod cache;
mod data;
mod stages;

use std::collections::BTreeMap;
use std::path::PathBuf;

use burn::optim::AdamConfig;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::prelude::*;
use rdb_core::fold::{Contract, FOLD_FILE_VERSION, FoldFile, Role, StageEntry, TableHashes};
use rdb_core::{BInputs, SceneTables, TrainConfig};
use rdb_models::feed::{b_config, d_config, r_config, seed_init};
use rdb_models::{AgentLstm, TrainedFold, encode_all};

pub use cache::{Outcome, StageReport};

/// A failure of training, naming the stage, file or setting.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A loss became NaN or infinite; the last good checkpoint is intact.
    #[error(
        "stage {stage}: loss is {value} at epoch {epoch}, batch {batch}; the last finished epoch's checkpoint is kept"
    )]
    NonFinite {
        /// Stage name.
        stage: String,
        /// 1-based epoch.
        epoch: usize,
        /// 1-based batch.
        batch: usize,
        /// The loss.
        value: f64,
    },
    /// A checkpoint could not be written or read.
    #[error("checkpoint {}: {message}", path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// The config is invalid.
    #[error("config: {0}")]
    Config(String),
    /// The data cannot be trained on.
    #[error("data: {0}")]
    Data(String),
    /// A shared-type failure (IO, tables, config).
    #[error(transparent)]
    Core(#[from] rdb_core::Error),
    /// A tensor could not be read back.
    #[error(transparent)]
    Models(#[from] rdb_models::Error),
}

/// The result type of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Receives progress as stages run (the CLI draws bars from it).
pub trait Reporter: Sync {
    /// A stage starts at `first_epoch` of `epochs`, with `batches` per epoch.
    fn stage_started(&self, _stage: &str, _epochs: usize, _batches: usize, _first_epoch: usize) {}
    /// One batch trained.
    fn batch_done(&self, _stage: &str, _epoch: usize, _loss: f64) {}
    /// One epoch trained and checkpointed.
    fn epoch_done(&self, _stage: &str, _epoch: usize, _loss: f64) {}
    /// A stage finished (cached, resumed or trained).
    fn stage_done(&self, _report: &StageReport) {}
}

/// A fold's training stages, in the order they run (and `--force` counts).
/// B trains with the unadapted D (its training scenes' dynamics), so
/// `d_adapt` comes last and nothing trains downstream of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    /// R on the training scenes' frames.
    R,
    /// R adapted to the test scene's frames.
    RAdapt,
    /// D on the training scenes.
    D,
    /// B (and its ablation variants) on the training scenes, D frozen.
    B,
    /// D adapted to the test scene's frames.
    DAdapt,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Self; 5] = [Self::R, Self::RAdapt, Self::D, Self::B, Self::DAdapt];

    /// The name in checkpoint folders, keys and `--force`.
    pub fn name(self) -> &'static str {
        match self {
            Self::R => "r",
            Self::RAdapt => "r_adapt",
            Self::D => "d",
            Self::B => "b",
            Self::DAdapt => "d_adapt",
        }
    }

    /// Bump a stage's version when its training code changes what it
    /// computes, so that its cached checkpoints (and those downstream) retrain.
    fn code_version(self) -> u32 {
        match self {
            Self::B => 2,
            Self::R | Self::RAdapt | Self::D | Self::DAdapt => 1,
        }
    }

    /// The stage's cache key: its settings, upstream keys and input tables.
    fn key<'a>(
        self,
        seed: u64,
        settings: serde_json::Value,
        upstream: &[&'a str],
        tables: &[&'a str],
    ) -> cache::StageKey<'a> {
        cache::StageKey {
            format: cache::KEY_FORMAT,
            stage: self.name(),
            code_version: self.code_version(),
            seed,
            settings,
            upstream: upstream.to_vec(),
            tables: tables.to_vec(),
        }
    }
}

impl std::str::FromStr for Stage {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|s| s.name() == name)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|s| s.name()).collect();
                Error::Config(format!("stage {name:?}: the stages are {names:?}"))
            })
    }
}

/// Where training reads and writes.
#[derive(Debug, Clone)]
pub struct TrainPaths {
    /// The frame and agent tables (`recordings/tables`).
    pub tables: PathBuf,
    /// The checkpoint root (`checkpoints`).
    pub checkpoints: PathBuf,
}

/// What a fold's run did, stage by stage, and the modules it ended with.
#[derive(Debug, Clone)]
pub struct FoldReport {
    /// The test scene.
    pub fold: String,
    /// One report per stage, in order.
    pub stages: Vec<StageReport>,
    /// The trained modules.
    pub models: TrainedFold,
}

/// Trains the fold whose test scene is `fold`; `force` retrains from that stage on.
pub fn train_fold(
    fold: &str,
    config: &TrainConfig,
    paths: &TrainPaths,
    force: Option<Stage>,
    reporter: &dyn Reporter,
) -> Result<FoldReport> {
    train(fold, config, paths, force, true, reporter)
}

/// Trains only the fold's scene modules, R, R adapted and D (no B): what the
/// transfer experiment takes from a target task (`d.condition = "noise"`
/// gives `D_unsup`, trained from images alone).
pub fn train_scene_modules(
    fold: &str,
    config: &TrainConfig,
    paths: &TrainPaths,
    reporter: &dyn Reporter,
) -> Result<FoldReport> {
    train(fold, config, paths, None, false, reporter)
}

fn train(
    fold: &str,
    config: &TrainConfig,
    paths: &TrainPaths,
    force: Option<Stage>,
    with_b: bool,
    reporter: &dyn Reporter,
) -> Result<FoldReport> {
    if !config.scenes.iter().any(|s| s == fold) {
        return Err(Error::Config(format!(
            "fold {fold:?} is not one of the scenes {:?}",
            config.scenes
        )));
    }
    let forced = |s: Stage| force.is_some_and(|f| s >= f);
    // The training scenes, then the test scene: D may read all of them.
    let mut scenes: Vec<SceneTables> = config
        .scenes
        .iter()
        .filter(|s| *s != fold)
        .map(|s| SceneTables::load(&paths.tables, s))
        .collect::<Result<_, _>>()?;
    scenes.push(SceneTables::load(&paths.tables, fold)?);
    let (train, test) = (&scenes[..scenes.len() - 1], &scenes[scenes.len() - 1]);
    let plain = rdb_models::cpu_device();
    let device = plain.clone().autodiff();
    let stage = |s: Stage, key: &cache::StageKey, epochs: usize, batches: usize| {
        let hash = key.hash();
        cache::Stage {
            name: s.name(),
            dir: cache::Stage::dir_for(&paths.checkpoints, fold, s.name(), &hash),
            key: hash,
            epochs,
            batches,
            config_toml: format!(
                "# stage {} of fold {fold}, keyed on {}\n# whole run config\n{}",
                s.name(),
                key.canonical(),
                config.to_toml()
            ),
            reporter,
        }
    };
    let mut reports = Vec::new();

    // R on the training scenes' frames.
    let train_images: Vec<&[u8]> = train
        .iter()
        .flat_map(|s| s.images.iter().map(Vec::as_slice))
        .collect();
    let hashes: Vec<&str> = train.iter().map(|s| s.frames_sha256.as_str()).collect();
    let r_key = Stage::R.key(
        config.seed,
        serde_json::json!({ "r": config.r }),
        &[],
        &hashes,
    );
    let r_stage = stage(
        Stage::R,
        &r_key,
        config.r.optim.epochs,
        stages::batches(train_images.len(), config.r.optim.batch),
    );
    let r_key = r_stage.key.clone();
    seed_init(&device, config.seed, Stage::R.name());
    let r_init = r_config(config).init(&device);
    let (r, report) = stages::fit_r(
        &stages::Run {
            stage: &r_stage,
            force: forced(Stage::R),
            device: &device,
            seed: config.seed,
        },
        &config.r.optim,
        r_init,
        &train_images,
    )?;
    reports.push((Role::R, json(&r_config(config)), report));

    // R adapted to the test scene: images only, never positions.
    let adapt_n = ((test.len() as f64) * config.adapt_fraction).round() as usize;
    let adapt_images: Vec<&[u8]> = test.images[..adapt_n].iter().map(Vec::as_slice).collect();
    let adapt_stage = stage(
        Stage::RAdapt,
        &Stage::RAdapt.key(
            config.seed,
            serde_json::json!({
                "adapt": config.adapt,
                "adapt_fraction": config.adapt_fraction,
            }),
            &[&r_key],
            &[&test.frames_sha256],
        ),
        config.adapt.epochs,
        stages::batches(adapt_n, config.adapt.batch),
    );
    let adapt_key = adapt_stage.key.clone();
    let (r_adapted, report) = stages::fit_r(
        &stages::Run {
            stage: &adapt_stage,
            force: forced(Stage::RAdapt),
            device: &device,
            seed: config.seed,
        },
        &config.adapt,
        r.clone(),
        &adapt_images,
    )?;
    reports.push((Role::RAdapted, json(&r_config(config)), report));
    let r_adapted = r_adapted.valid();

    // D on the training scenes: R's latents and every agent's position;
    // with `d_test_frames`, also the test scene's adaptation frames as the
    // adapted R encodes them (a D_unsup: no positions).
    // Latents and B's windows are only computed for a stage that will train.
    let agent_hashes: Vec<&str> = train.iter().map(|s| s.agents_sha256.as_str()).collect();
    let mut d_upstream = vec![r_key.as_str()];
    let mut d_tables = agent_hashes.clone();
    if config.d_test_frames {
        d_upstream.push(adapt_key.as_str());
        d_tables.push(test.frames_sha256.as_str());
    }
    let d_key = Stage::D.key(
        config.seed,
        serde_json::json!({
            "d": config.d,
            "seq_len": config.seq_len,
            "max_agents": config.max_agents,
            "test_frames": config.d_test_frames,
            // The test frames D trains on, when it does.
            "adapt_fraction": config.d_test_frames.then_some(config.adapt_fraction),
        }),
        &d_upstream,
        &d_tables,
    );
    let d_scenes = if config.d_test_frames {
        &scenes[..]
    } else {
        train
    };
    let len = config.seq_len + 1;
    let mut d_windows = data::windows(train, len);
    if config.d_test_frames {
        d_windows.extend(data::windows_in(train.len(), adapt_n, len));
    }
    let d_stage = stage(
        Stage::D,
        &d_key,
        config.d.optim.epochs,
        stages::batches(d_windows.len(), config.d.optim.batch),
    );
    let d_key = d_stage.key.clone();
    // B on the training scenes with D frozen: the configured inputs, then
    // each ablation variant as its own cached stage.
    let mut variants = if with_b {
        vec![config.b.parsed_inputs()?]
    } else {
        Vec::new()
    };
    for a in config.ablations.iter().filter(|_| with_b) {
        let v = BInputs::parse(a)?;
        if !variants.contains(&v) {
            variants.push(v);
        }
    }
    let b_stages: Vec<cache::Stage> = variants
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let key = Stage::B.key(
                config.seed,
                serde_json::json!({ "b": config.b.for_inputs(*v) }),
                &[&r_key, &d_key],
                &agent_hashes,
            );
            let mut st = stage(Stage::B, &key, config.b.optim.epochs, 0);
            st.name = b_stage_name(i, *v);
            st.dir = cache::Stage::dir_for(&paths.checkpoints, fold, st.name, &st.key);
            st
        })
        .collect();
    let need_latents = !cache::will_reuse(&d_stage, forced(Stage::D))
        || b_stages
            .iter()
            .any(|st| !cache::will_reuse(st, forced(Stage::B)));
    let r_valid = r.valid();
    let mut latents: Vec<Vec<Vec<f32>>> = if need_latents {
        train
            .iter()
            .map(|s| encode_all(&r_valid, &s.images, &plain))
            .collect::<Result<_, _>>()?
    } else {
        Vec::new()
    };
    if config.d_test_frames && !cache::will_reuse(&d_stage, forced(Stage::D)) {
        latents.push(encode_all(&r_adapted, &test.images[..adapt_n], &plain)?);
    }
    let d_data = stages::DData {
        scenes: d_scenes,
        latents: &latents,
        seq_len: config.seq_len,
        max_agents: config.max_agents,
        noise: config.d.noise(),
    };
    // B never reads the test scene: its windows hold positions.
    let b_data = stages::DData {
        scenes: train,
        latents: &latents[..latents.len().min(train.len())],
        seq_len: config.b.seq_len,
        ..d_data
    };
    let d_optim = AdamConfig::new()
        .with_grad_clipping(Some(GradientClippingConfig::Value(config.d.clip as f32)));
    seed_init(&device, config.seed, Stage::D.name());
    let d_init = d_config(config).init(&device);
    let (d, report) = stages::fit_d(
        &stages::Run {
            stage: &d_stage,
            force: forced(Stage::D),
            device: &device,
            seed: config.seed,
        },
        &config.d.optim,
        d_optim.clone(),
        d_init,
        &d_data,
        &d_windows,
    )?;
    reports.push((Role::D, json(&d_config(config)), report));

    let d_valid = d.valid();
    // One set of windows for every B that trains: D runs over them once.
    let to_train: Vec<BInputs> = variants
        .iter()
        .zip(&b_stages)
        .filter(|(_, st)| !cache::will_reuse(st, forced(Stage::B)))
        .map(|(v, _)| *v)
        .collect();
    let b_windows = if to_train.is_empty() {
        Vec::new()
    } else {
        // D_unsup's noise for B's windows is drawn from the run's seed too.
        seed_init(&plain, config.seed, "b/windows");
        let hidden = to_train.iter().any(|v| v.hidden);
        stages::b_windows(&b_data, &d_valid, hidden, &plain)?
    };
    let b_trained_windows = b_windows.iter().filter(|w| w.has_agents()).count();
    let b_jobs: Vec<(BInputs, cache::Stage, AgentLstm)> = variants
        .into_iter()
        .zip(b_stages)
        .map(|(inputs, mut b_stage)| {
            b_stage.batches = stages::batches(b_trained_windows, config.b.optim.batch);
            seed_init(&device, config.seed, Stage::B.name());
            (inputs, b_stage, b_config(config, inputs).init(&device))
        })
        .collect();
    // The B stages are independent given D, and one B's products are too
    // small to keep both cores busy, so two train side by side. Their
    // weights are drawn from the backend's one generator at their first
    // forward pass, which `stages::epoch` keeps to one stage at a time;
    // `b.scene_dropout` draws at every pass, so then they take turns.
    let side_by_side = if config.b.scene_dropout > 0.0 { 1 } else { 2 };
    let b_trained = stages::run_longest_first(
        b_jobs,
        side_by_side,
        |(inputs, _, _)| (inputs.hidden, inputs.latent),
        |(inputs, b_stage, b_init)| {
            let b_optim = AdamConfig::new()
                .with_grad_clipping(Some(GradientClippingConfig::Norm(config.b.clip as f32)));
            stages::fit_b(
                &stages::Run {
                    stage: &b_stage,
                    force: forced(Stage::B),
                    device: &device,
                    seed: config.seed,
                },
                &config.b,
                b_optim,
                b_init,
                &b_windows,
                inputs,
            )
            .map(|(b, report)| (inputs, b.valid(), report))
        },
    );
    let mut bs = Vec::new();
    for trained in b_trained {
        let (inputs, b, report) = trained?;
        reports.push((Role::B { inputs }, json(&b_config(config, inputs)), report));
        bs.push((inputs, b));
    }

    // D adapted to the test scene: its frames as the adapted R encodes them
    // and noise in place of positions (images only, as R's adaptation), so
    // that h_t carries the test scene's own dynamics. B keeps the D it
    // trained with; the transfer rows take D from their own stages.
    let d = if with_b && config.d_adapt.epochs > 0 {
        let windows = data::windows_in(0, adapt_n, len);
        let key = Stage::DAdapt.key(
            config.seed,
            serde_json::json!({
                "d_adapt": config.d_adapt,
                "seq_len": config.seq_len,
                "max_agents": config.max_agents,
                "adapt_fraction": config.adapt_fraction,
            }),
            &[&d_key, &adapt_key],
            &[&test.frames_sha256],
        );
        let st = stage(
            Stage::DAdapt,
            &key,
            config.d_adapt.epochs,
            stages::batches(windows.len(), config.d_adapt.batch),
        );
        let test_latents = if cache::will_reuse(&st, forced(Stage::DAdapt)) {
            Vec::new()
        } else if latents.len() > train.len() {
            // D trained on these frames too (`d_test_frames`): encoded already.
            latents.split_off(train.len())
        } else {
            vec![encode_all(&r_adapted, &test.images[..adapt_n], &plain)?]
        };
        let (adapted, report) = stages::fit_d(
            &stages::Run {
                stage: &st,
                force: forced(Stage::DAdapt),
                device: &device,
                seed: config.seed,
            },
            &config.d_adapt,
            d_optim,
            d,
            &stages::DData {
                scenes: std::slice::from_ref(test),
                latents: &test_latents,
                seq_len: config.seq_len,
                max_agents: config.max_agents,
                noise: true,
            },
            &windows,
        )?;
        reports.push((Role::DAdapted, json(&d_config(config)), report));
        adapted.valid()
    } else {
        d_valid
    };

    let contract = if with_b {
        Contract::Fold
    } else {
        Contract::SceneModules {
            condition: &config.d.condition,
        }
    };
    write_contract(
        &contract.path(&paths.checkpoints, fold),
        fold,
        config,
        &scenes,
        &reports,
    )?;
    Ok(FoldReport {
        fold: fold.to_string(),
        stages: reports.into_iter().map(|(_, _, r)| r).collect(),
        models: TrainedFold {
            r: r_adapted,
            d,
            d_noise: config.d.noise(),
            b: bs,
        },
    })
}

/// A module's Burn `Config` as the JSON the contract keeps.
fn json<C: serde::Serialize>(config: &C) -> serde_json::Value {
    serde_json::to_value(config).unwrap_or(serde_json::Value::Null)
}

/// Writes the fold's contract last, once every stage it names is complete,
/// so that a report never reads a fold half trained.
fn write_contract(
    path: &std::path::Path,
    fold: &str,
    config: &TrainConfig,
    scenes: &[SceneTables],
    stages: &[(Role, serde_json::Value, StageReport)],
) -> Result<()> {
    let relative = |p: &std::path::Path| {
        p.strip_prefix(path.parent().unwrap_or(std::path::Path::new("")))
            .unwrap_or(p)
            .to_path_buf()
    };
    let file = FoldFile {
        version: FOLD_FILE_VERSION,
        fold: fold.to_string(),
        config: config.clone(),
        tables: scenes
            .iter()
            .map(|s| {
                let hashes = TableHashes {
                    frames_sha256: s.frames_sha256.clone(),
                    agents_sha256: s.agents_sha256.clone(),
                };
                (s.name.clone(), hashes)
            })
            .collect::<BTreeMap<_, _>>(),
        stages: stages
            .iter()
            .map(|(role, module, r)| StageEntry {
                stage: r.stage.clone(),
                role: *role,
                key: r.key.clone(),
                dir: relative(&r.dir),
                record: relative(&r.record),
                weights_sha256: r.weights_sha256.clone(),
                module: module.clone(),
                epochs: r.epochs,
                losses: r.losses.clone(),
            })
            .collect(),
    };
    Ok(file.save(path)?)
}

/// How one B does on a scene's windows (the fold's test scene unless asked
/// for another) with all of its inputs observed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BScores {
    /// Mean negative log-likelihood of the scaled displacements: the training loss.
    pub nll: f64,
    /// Mean distance from B's mean to the next position (normalised pixels).
    pub step_error: f64,
    /// Share of B's scene-embedding units that fire (`None` for B(s)).
    pub scene_activity: Option<f64>,
}

/// Scores every B of `models` on every window of `scene` (the fold's test
/// scene, or any other for comparison) with all of its inputs observed: the
/// adapted R's latents of the true frames, D run on them, the true
/// positions. On the test scene it is B's training loss on data B never
/// saw, so the gap between the two is over-fitting, apart from the
/// rollout. One `(stage, scores)` per B, named as the training stages.
pub fn test_scores(
    scene: &str,
    config: &TrainConfig,
    paths: &TrainPaths,
    models: &TrainedFold,
) -> Result<Vec<(&'static str, BScores)>> {
    let test = SceneTables::load(&paths.tables, scene)?;
    let device = rdb_models::cpu_device();
    let latents = vec![encode_all(&models.r, &test.images, &device)?];
    let data = stages::DData {
        scenes: std::slice::from_ref(&test),
        latents: &latents,
        seq_len: config.b.seq_len,
        max_agents: config.max_agents,
        noise: models.d_noise,
    };
    seed_init(&device, config.seed, "b/test_windows");
    let hidden = models.b.iter().any(|(v, _)| v.hidden);
    let windows = stages::b_windows(&data, &models.d, hidden, &device)?;
    models
        .b
        .iter()
        .enumerate()
        .map(|(i, (inputs, b))| {
            let scores = stages::b_scores(b, &windows, *inputs, config.b.seq_len, &device)?;
            Ok((b_stage_name(i, *inputs), scores))
        })
        .collect()
}

/// The stage name of the `i`-th B of a run: `b` for the configured inputs,
/// then `b_s`, `b_s_l`, `b_s_h` for the ablation variants.
fn b_stage_name(i: usize, v: BInputs) -> &'static str {
    if i == 0 {
        return Stage::B.name();
    }
    match (v.latent, v.hidden) {
        (false, false) => "b_s",
        (true, false) => "b_s_l",
        (false, true) => "b_s_h",
        (true, true) => "b_s_l_h",
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stages_parse_by_name_and_run_in_order() {
        for s in Stage::ALL {
            assert_eq!(s.name().parse::<Stage>().unwrap(), s);
        }
        assert!(Stage::ALL.windows(2).all(|w| w[0] < w[1]));
        let err = "bb".parse::<Stage>().unwrap_err().to_string();
        assert!(err.contains("\"bb\"") && err.contains("r_adapt"), "{err}");
    }
}
