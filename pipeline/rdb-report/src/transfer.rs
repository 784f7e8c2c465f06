//! The transfer experiment, the paper's Table III: B trained on one task
//! (the source) predicts the other (the target), and the unsupervised rows
//! take from the target only what is trained from its images.
//!
//! B_src reads `[l_t, h_t]` of the sizes it was trained with, so the
//! target's image-trained modules (`R_targ`, `D_unsup_targ`, `D_targ`,
//! `D_untrained`) are trained at the source's latent and hidden sizes; every
//! other setting is the target task's own. `rdb transfer` trains all of it
//! through the train stage first ([`scene_module_configs`] says what); this
//! stage only loads the contracts training wrote.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use rdb_core::{BFrame, BInputs, Contract, DCondition, Space, Task, TrainConfig};
use rdb_eval::{Accumulator, Forecast, ModelScores, Protocol};
use rdb_models::{AgentLstm, MdnRnn};
use rdb_models::{FoldContract, TrainedFold};
use serde::{Deserialize, Serialize};

use crate::predict::Predictor;
use crate::results::{load_json_dir, write_text};
use crate::scene::EvalScene;
use crate::{Error, ReportPaths, Reporter, Result};

/// A row of Table III: which B predicts the target, with whose R and D.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum TransferRow {
    /// B(s) with untrained weights.
    Random,
    /// B(s) trained on the target.
    BTargS,
    /// RDB trained on the target.
    RdbTarg,
    /// The source's B(s).
    BSrcS,
    /// The source's B(s, l, h) with the source's R and D.
    RdbSrc,
    /// The source's B with the target's R and an untrained D.
    BSrcRtargDuntrained,
    /// The source's B with the target's R and D_unsup (target images only).
    BSrcRtargDunsup,
    /// The source's B with the target's R and D (weakly supervised).
    BSrcRtargDtarg,
}

impl TransferRow {
    /// Every row, in the table's order.
    pub const ALL: [Self; 8] = [
        Self::Random,
        Self::BTargS,
        Self::RdbTarg,
        Self::BSrcS,
        Self::RdbSrc,
        Self::BSrcRtargDuntrained,
        Self::BSrcRtargDunsup,
        Self::BSrcRtargDtarg,
    ];

    /// The row's model name in `metrics.json` and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Random => "random",
            Self::BTargS => "b_targ_s",
            Self::RdbTarg => "rdb_targ",
            Self::BSrcS => "b_src_s",
            Self::RdbSrc => "rdb_src",
            Self::BSrcRtargDuntrained => "b_src_rtarg_duntrained",
            Self::BSrcRtargDunsup => "b_src_rtarg_dunsup",
            Self::BSrcRtargDtarg => "b_src_rtarg_dtarg",
        }
    }

    /// What the row is, for the report.
    pub(crate) fn label(self) -> &'static str {
        match self {
            Self::Random => "B(s) with untrained weights",
            Self::BTargS => "B_targ(s), trained on the target",
            Self::RdbTarg => "B_targ(s, l, h) with R_targ, D_targ (supervised on the target)",
            Self::BSrcS => "B_src(s)",
            Self::RdbSrc => "B_src(s, l, h) with R_src, D_src",
            Self::BSrcRtargDuntrained => "B_src with R_targ, D_untrained",
            Self::BSrcRtargDunsup => "B_src with R_targ, D_unsup_targ (target images only)",
            Self::BSrcRtargDtarg => "B_src with R_targ, D_targ (weakly supervised)",
        }
    }

    /// The conditions of the target's scene modules (trained at the
    /// source's sizes) the row reads: `noise` for R_targ, whose R every row
    /// with the target's R reads, and `agents` for the weakly supervised D.
    fn scene_modules(self) -> &'static [DCondition] {
        match self {
            Self::BSrcRtargDuntrained | Self::BSrcRtargDunsup => &[DCondition::Noise],
            Self::BSrcRtargDtarg => &[DCondition::Noise, DCondition::Agents],
            _ => &[],
        }
    }
}

impl std::fmt::Display for TransferRow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for TransferRow {
    /// The rows there are, for the command line to print after the bad name.
    type Err = String;

    fn from_str(name: &str) -> std::result::Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|r| r.name() == name)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|r| r.name()).collect();
                format!("the rows are {}", names.join(", "))
            })
    }
}

/// One side of the experiment: a task's fold and the config it trains with.
#[derive(Debug, Clone)]
pub struct TransferTask {
    /// The task: its name is the target's scene name in `metrics.json`.
    pub task: Task,
    /// The fold (its test scene is what the target is scored on).
    pub fold: String,
    /// The task's config.
    pub config: TrainConfig,
}

/// What one direction measured (`transfer/<target>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransferResults {
    /// The target task (`crowd`, `robot`).
    pub target: String,
    /// The source task.
    pub source: String,
    /// The fold B_src and the source modules come from.
    pub source_fold: String,
    /// The target fold, whose test scene is scored.
    pub target_fold: String,
    /// The protocol the target's test log is scored under.
    pub protocol: Protocol,
    /// `row -> horizon -> score`, with `@mean` and `@best<K>` variants.
    pub metrics: ModelScores,
    /// Samples per agent and window.
    pub samples: usize,
    /// Wall time, seconds (training cache lookups included).
    pub seconds: f64,
}

impl TransferResults {
    /// Every direction's results in `out/transfer`, in target-name order.
    pub fn load_all(out: &Path) -> Result<Vec<Self>> {
        load_json_dir(&out.join("transfer"))
    }

    /// The horizon the table reports: the target protocol's longest.
    pub fn horizon(&self) -> usize {
        self.protocol.max_horizon()
    }

    fn save(&self, out: &Path) -> Result<()> {
        let path = out.join("transfer").join(format!("{}.json", self.target));
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Data(e.to_string()))?;
        write_text(&path, &text)
    }
}

/// The modules one row predicts with, and the R whose latents it reads.
struct RowModules<'a> {
    /// The row's `b.members` Bs.
    b: &'a [AgentLstm],
    inputs: BInputs,
    /// The frame that B was trained in (its task's `b.frame`).
    frame: BFrame,
    d: &'a MdnRnn,
    /// D reads noise in place of the agents (`D_unsup`).
    d_noise: bool,
    r: Which,
    max_agents: usize,
}

/// Whose R encodes the target's frames for a row.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Which {
    Target,
    Source,
    TargetAtSourceShape,
}

const S: BInputs = BInputs::S;
const SLH: BInputs = BInputs::SLH;

/// The `b.members` Bs of `fold` that read `inputs`.
fn b_of(fold: &TrainedFold, inputs: BInputs, task: Task) -> Result<&[AgentLstm]> {
    fold.members(Space::Image, inputs).ok_or_else(|| {
        Error::Model(format!(
            "the {task} fold has no B with inputs {} (b.inputs or ablations must include it)",
            inputs.label()
        ))
    })
}

fn trained(what: Option<&TrainedFold>, row: impl std::fmt::Display) -> Result<&TrainedFold> {
    what.ok_or_else(|| Error::Model(format!("row {row}: its modules were not trained")))
}

/// The target's scene modules, R, R adapted and D, at the source's latent
/// and hidden sizes with D conditioned on `condition`.
fn shaped(source: &TransferTask, target: &TransferTask, condition: DCondition) -> TrainConfig {
    let mut c = target.config.clone();
    c.r.latent = source.config.r.latent;
    c.d.hidden = source.config.d.hidden;
    c.d.condition = condition;
    c
}

/// The D conditions of the target's scene modules that `rows` read, each once.
fn scene_module_conditions(rows: &[TransferRow]) -> Vec<DCondition> {
    let mut out = Vec::new();
    for c in rows.iter().flat_map(|r| r.scene_modules()) {
        if !out.contains(c) {
            out.push(*c);
        }
    }
    out
}

/// The configs of the target's scene modules that `rows` read: what the
/// train stage trains for them, besides both tasks' folds.
pub fn scene_module_configs(
    source: &TransferTask,
    target: &TransferTask,
    rows: &[TransferRow],
) -> Vec<TrainConfig> {
    scene_module_conditions(rows)
        .into_iter()
        .map(|c| shaped(source, target, c))
        .collect()
}

/// The modules of a contract `rdb train` wrote for `fold` under `config`.
fn load(
    checkpoints: &Path,
    fold: &str,
    contract: Contract,
    config: &TrainConfig,
) -> Result<TrainedFold> {
    let path = contract.path(checkpoints, fold);
    Ok(FoldContract::open(&path, fold, config)?.load()?)
}

/// Runs the rows `rows` of one direction, `source` to
/// `target`: loads every module they need from the contracts training wrote, predicts the target
/// fold's test log, scores it under that log's protocol, and writes
/// `transfer/<target>.json`, the figures, a review log when the target is
/// the robot, and the run's documents.
pub fn transfer(
    source: &TransferTask,
    target: &TransferTask,
    rows: &[TransferRow],
    paths: &ReportPaths,
    reporter: &dyn Reporter,
) -> Result<TransferResults> {
    let started = Instant::now();
    let ck = &paths.checkpoints;
    let src = load(ck, &source.fold, Contract::Fold, &source.config)?;
    let tgt = load(ck, &target.fold, Contract::Fold, &target.config)?;
    let needed = scene_module_conditions(rows);
    let scene_modules = |condition: DCondition| -> Result<Option<TrainedFold>> {
        if !needed.contains(&condition) {
            return Ok(None);
        }
        let contract = Contract::SceneModules { condition };
        let config = shaped(source, target, condition);
        load(ck, &target.fold, contract, &config).map(Some)
    };
    let unsup = scene_modules(DCondition::Noise)?;
    let weak = scene_modules(DCondition::Agents)?;
    let untrained_d = rdb_models::feed::untrained_d(&shaped(source, target, DCondition::Noise));
    let random_b = rdb_models::feed::untrained_b(&target.config, S, Space::Image);

    let device = rdb_models::cpu_device();
    let scene = EvalScene::load_own(&paths.tables, &paths.logs, &target.fold, |images| {
        Ok(rdb_models::encode_all(&tgt.r, images, &device)?)
    })?;
    let protocol = scene.protocol;
    let windows = rdb_eval::windows(protocol, &scene.coords);

    let mut plans: Vec<(TransferRow, RowModules)> = Vec::new();
    for row in TransferRow::ALL.into_iter().filter(|r| rows.contains(r)) {
        let plan = match row {
            TransferRow::Random => RowModules {
                b: std::slice::from_ref(&random_b),
                inputs: S,
                frame: target.config.b.frame,
                d: &tgt.d,
                d_noise: tgt.d_noise,
                r: Which::Target,
                max_agents: target.config.max_agents,
            },
            TransferRow::BTargS => RowModules {
                b: b_of(&tgt, S, target.task)?,
                inputs: S,
                frame: target.config.b.frame,
                d: &tgt.d,
                d_noise: tgt.d_noise,
                r: Which::Target,
                max_agents: target.config.max_agents,
            },
            TransferRow::RdbTarg => RowModules {
                b: b_of(&tgt, SLH, target.task)?,
                inputs: SLH,
                frame: target.config.b.frame,
                d: &tgt.d,
                d_noise: tgt.d_noise,
                r: Which::Target,
                max_agents: target.config.max_agents,
            },
            TransferRow::BSrcS => RowModules {
                b: b_of(&src, S, source.task)?,
                inputs: S,
                frame: source.config.b.frame,
                d: &src.d,
                d_noise: src.d_noise,
                r: Which::Source,
                max_agents: source.config.max_agents,
            },
            TransferRow::RdbSrc => RowModules {
                b: b_of(&src, SLH, source.task)?,
                inputs: SLH,
                frame: source.config.b.frame,
                d: &src.d,
                d_noise: src.d_noise,
                r: Which::Source,
                max_agents: source.config.max_agents,
            },
            TransferRow::BSrcRtargDuntrained => RowModules {
                b: b_of(&src, SLH, source.task)?,
                inputs: SLH,
                frame: source.config.b.frame,
                d: &untrained_d,
                d_noise: false,
                r: Which::TargetAtSourceShape,
                max_agents: target.config.max_agents,
            },
            TransferRow::BSrcRtargDunsup => RowModules {
                b: b_of(&src, SLH, source.task)?,
                inputs: SLH,
                frame: source.config.b.frame,
                d: &trained(unsup.as_ref(), row)?.d,
                d_noise: trained(unsup.as_ref(), row)?.d_noise,
                r: Which::TargetAtSourceShape,
                max_agents: target.config.max_agents,
            },
            TransferRow::BSrcRtargDtarg => RowModules {
                b: b_of(&src, SLH, source.task)?,
                inputs: SLH,
                frame: source.config.b.frame,
                d: &trained(weak.as_ref(), row)?.d,
                d_noise: trained(weak.as_ref(), row)?.d_noise,
                r: Which::TargetAtSourceShape,
                max_agents: target.config.max_agents,
            },
        };
        plans.push((row, plan));
    }
    // Each R encodes the target's frames once, and only if a row reads it.
    let mut latents: BTreeMap<u8, Vec<Vec<f32>>> = BTreeMap::new();
    for (_, plan) in &plans {
        let key = plan.r as u8;
        if latents.contains_key(&key) || !plan.inputs.reads_scene() {
            continue;
        }
        let r = match plan.r {
            Which::Target => &tgt.r,
            Which::Source => &src.r,
            Which::TargetAtSourceShape => &trained(unsup.as_ref(), "R_targ")?.r,
        };
        latents.insert(key, rdb_models::encode_all(r, &scene.images, &device)?);
    }

    let config = &target.config;
    let samples = config.eval.samples;
    let mut metrics = ModelScores::new();
    let mut by_row: Vec<(&str, Vec<Vec<Forecast>>)> = Vec::new();
    let background =
        (plans.iter().any(|(_, p)| p.inputs.crop)).then(|| rdb_models::background(&scene.images));
    for (row, plan) in &plans {
        let row = row.name();
        let p = Predictor {
            d: plan.d,
            b: &plan.b[0],
            inputs: plan.inputs,
            latents: latents.get(&(plan.r as u8)).unwrap_or(&scene.latents),
            max_agents: plan.max_agents,
            d_noise: plan.d_noise,
            samples: config.eval.draws(),
            temperature: config.eval.temperature,
            future_frames: config.eval.future_frames,
            mirror: config.eval.mirror,
            shrink: config.eval.shrink_in(Space::Image),
            spread: config.eval.spread_in(Space::Image),
            persistence: config.eval.persistence_in(Space::Image),
            coords: crate::predict::BCoords {
                frame: plan.frame,
                ground: None,
            },
            crops: background
                .as_deref()
                .filter(|_| plan.inputs.crop)
                .map(|background| crate::predict::CropSource {
                    images: &scene.images,
                    background,
                }),
            device: &device,
        };
        let with_agents = windows.iter().filter(|w| !w.agents.is_empty()).count();
        reporter.predict_started(&scene.name, row, with_agents * plan.b.len());
        let drawn =
            crate::pooled_forecasts(&scene, &windows, &p, plan.b, config.seed, row, reporter)?;
        let f = crate::finished(drawn, |f| crate::predict::delivered(f, samples));
        reporter.predict_done();
        for (variant, pick) in crate::variants_of(row, true, samples) {
            for &h in protocol.horizons() {
                let mut acc = Accumulator::default();
                rdb_eval::score_into(
                    &mut acc,
                    protocol,
                    &windows,
                    &f,
                    h,
                    pick,
                    crate::spread_floor(protocol),
                );
                if let Some(s) = acc.finish() {
                    metrics.entry(variant.clone()).or_default().insert(h, s);
                }
            }
        }
        by_row.push((row, f));
    }

    let figure = paths
        .out
        .join("figures")
        .join(format!("transfer_{}_trajectories.png", target.task));
    crate::figures::trajectories(
        &figure,
        &scene,
        &windows,
        &by_row,
        &[
            TransferRow::RdbTarg,
            TransferRow::BSrcS,
            TransferRow::BSrcRtargDunsup,
            TransferRow::BSrcRtargDtarg,
        ]
        .map(TransferRow::name),
    )?;
    if protocol == Protocol::Robot {
        let review = paths
            .out
            .join("review")
            .join(format!("transfer_{}.mcap", scene.name));
        crate::review::write(&review, &scene, &windows, &by_row, &tgt, config)?;
    }
    let results = TransferResults {
        target: target.task.to_string(),
        source: source.task.to_string(),
        source_fold: source.fold.clone(),
        target_fold: target.fold.clone(),
        protocol,
        metrics,
        samples,
        seconds: started.elapsed().as_secs_f64(),
    };
    results.save(&paths.out)?;
    crate::write_documents(&paths.out)?;
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_parse_from_their_names_and_nothing_else() {
        for row in TransferRow::ALL {
            assert_eq!(row.name().parse::<TransferRow>(), Ok(row));
            assert!(!row.label().is_empty());
        }
        let err = "b_src".parse::<TransferRow>().unwrap_err();
        assert!(err.contains("b_src_rtarg_dtarg"), "{err}");
    }

    #[test]
    fn only_the_rows_with_the_target_r_need_scene_modules() {
        let all = scene_module_conditions(&TransferRow::ALL);
        assert_eq!(all, [DCondition::Noise, DCondition::Agents]);
        let supervised = [
            TransferRow::Random,
            TransferRow::BTargS,
            TransferRow::RdbTarg,
            TransferRow::BSrcS,
            TransferRow::RdbSrc,
        ];
        assert!(scene_module_conditions(&supervised).is_empty());
        // The untrained D still reads R_targ, which the noise modules train.
        assert_eq!(
            scene_module_conditions(&[TransferRow::BSrcRtargDuntrained]),
            [DCondition::Noise]
        );
    }
}
