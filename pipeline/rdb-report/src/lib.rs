//! The report stage: predict every test window of a fold with RDB, its
//! ablations and the baselines, score both protocols, and write what a
//! person reviews (review logs, `metrics.json`, figures, `report.md` and a
//! self-contained `report.html`).
//!
//! A fold's results are kept in `reports/<run>/folds/<fold>.json`; the
//! run-wide documents are rebuilt from every fold file present, so folds can
//! be reported one at a time.

mod document;
mod figures;
pub mod plan;
mod predict;
pub mod probe;
mod results;
mod review;
mod scene;
mod transfer;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use rdb_core::scores::ScoreRow;
use rdb_core::{BInputs, Contract, Space, Task, TrainConfig};
use rdb_eval::{
    Accumulator, AgentScore, AgentWindow, CvNoise, Forecast, Pick, Protocol, Window, WindowScore,
};
use rdb_models::{AgentLstm, FoldContract, TrainedFold};

pub use document::write_documents;
pub use results::{FoldResults, SweepPoint};
pub use transfer::{TransferResults, TransferRow, TransferTask, scene_module_configs, transfer};

use crate::predict::{BCoords, CropSource, Predictor};
use crate::scene::EvalScene;

/// A failure of the report stage, naming the file or fold.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The fold's contract is missing, stale or names weights that are not there.
    #[error(transparent)]
    Fold(#[from] rdb_core::FoldError),
    /// A tensor could not be read back.
    #[error(transparent)]
    Models(#[from] rdb_models::Error),
    /// A log could not be read or written.
    #[error(transparent)]
    Log(#[from] rdb_log::Error),
    /// A shared-type failure (IO, tables).
    #[error(transparent)]
    Core(#[from] rdb_core::Error),
    /// A model produced something unusable.
    #[error("model: {0}")]
    Model(String),
    /// The data cannot be scored.
    #[error("data: {0}")]
    Data(String),
    /// A figure could not be drawn.
    #[error("figure {}: {message}", path.display())]
    Figure {
        /// The PNG.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

/// The result type of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Where the report stage reads and writes.
#[derive(Debug, Clone)]
pub struct ReportPaths {
    /// The frame and agent tables (`recordings/tables`).
    pub tables: PathBuf,
    /// The checkpoint root training wrote (`checkpoints`): read, never written.
    pub checkpoints: PathBuf,
    /// The name of the folds' contracts (`fold-<name>.json`); none reads
    /// `fold.json`.
    pub contract: Option<String>,
    /// The scene logs (`recordings/mcap`).
    pub logs: PathBuf,
    /// The manifest naming each benchmark log's test set (`recordings/manifest.toml`).
    pub manifest: PathBuf,
    /// The run's output folder (`reports/<run>`).
    pub out: PathBuf,
}

impl ReportPaths {
    /// The fold's contract file.
    pub fn contract_path(&self, fold: &str) -> PathBuf {
        Contract::whole(self.contract.as_deref()).path(&self.checkpoints, fold)
    }
}

/// Receives progress (the CLI draws bars from it).
pub trait Reporter: Sync {
    /// Prediction of `model` on `scene` starts, over `windows` windows.
    fn predict_started(&self, _scene: &str, _model: &str, _windows: usize) {}
    /// One window predicted.
    fn window_done(&self) {}
    /// Prediction of the current model finished.
    fn predict_done(&self) {}
}

/// A model the report scores: one B (with R and D where it reads them) or a baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Model {
    /// B with these inputs.
    Learned(BInputs),
    /// Constant velocity.
    ConstVel,
    /// Least-squares line.
    Linear,
    /// The last observed position, held.
    Still,
    /// Constant velocity with sampled heading and speed, its noise fitted
    /// on the training split: the anchor for best-of-K.
    CvSampled(CvNoise),
}

impl Model {
    fn name(self) -> &'static str {
        match self {
            Self::Learned(i) => i.model_name(),
            Self::ConstVel => "const_vel",
            Self::Linear => "linear",
            Self::Still => "still",
            Self::CvSampled(_) => "cv_sampled",
        }
    }

    /// Whether it draws samples, and so has `@mean` and `@best<K>` variants.
    fn stochastic(self) -> bool {
        matches!(self, Self::Learned(_) | Self::CvSampled(_))
    }
}

/// A stable per-window seed: the run's seed, the scene, the model, the window.
fn window_seed(seed: u64, scene: &str, model: &str, start: usize) -> u64 {
    let digest = rdb_core::sha256_hex(format!("{seed}/{scene}/{model}/{start}").as_bytes());
    u64::from_str_radix(&digest[..16], 16).unwrap_or(seed)
}

/// The benchmark logs of the fold's test set, from the manifest.
fn benchmark_scenes(fold: &str, manifest: &Path) -> Result<Vec<String>> {
    let manifest = rdb_core::Manifest::load(manifest)?;
    Ok(manifest
        .scene
        .into_iter()
        .filter(|s| s.protocol == Protocol::Benchmark && s.test_set.as_deref() == Some(fold))
        .map(|s| s.name)
        .collect())
}

/// Predicts every window of `scene` with `model`.
fn forecasts(
    scene: &EvalScene,
    windows: &[Window],
    model: Model,
    trained: &TrainedFold,
    config: &TrainConfig,
    temperature: f64,
    reporter: &dyn Reporter,
) -> Result<Vec<Vec<Forecast>>> {
    let with_agents = windows.iter().filter(|w| !w.agents.is_empty()).count();
    let space = scene.protocol.space();
    // A learned model predicts once per member.
    let members: &[AgentLstm] = match model {
        Model::Learned(inputs) => trained.members(space, inputs).ok_or_else(|| {
            Error::Model(format!(
                "{}: no B trained with inputs {} in {space:?} space \
                 (a fold trained before the benchmark's Bs in metres: `just train`)",
                scene.name,
                inputs.label()
            ))
        })?,
        _ => &[],
    };
    let calls = with_agents * members.len().max(1);
    reporter.predict_started(&scene.name, model.name(), calls);
    let out = match model {
        Model::Learned(inputs) => {
            let coords = BCoords {
                frame: config.b.frame_in(space),
                ground: match space {
                    Space::Image => None,
                    Space::Ground => Some(scene.homography()?),
                },
            };
            let device = rdb_models::cpu_device();
            let background = inputs.crop.then(|| rdb_models::background(&scene.images));
            let p = Predictor {
                d: &trained.d,
                b: &members[0],
                inputs,
                latents: &scene.latents,
                max_agents: config.max_agents,
                d_noise: trained.d_noise,
                samples: config.eval.draws(),
                temperature,
                future_frames: config.eval.future_frames,
                mirror: config.eval.mirror,
                shrink: config.eval.shrink_in(space),
                spread: config.eval.spread_in(space),
                persistence: config.eval.persistence_in(space),
                coords,
                crops: background.as_deref().map(|background| CropSource {
                    images: &scene.images,
                    background,
                }),
                device: &device,
            };
            let drawn = pooled_forecasts(
                scene,
                windows,
                &p,
                members,
                config.seed,
                model.name(),
                reporter,
            )?;
            finished(drawn, |f| predict::delivered(f, config.eval.samples))
        }
        Model::ConstVel => baseline_forecasts(windows, rdb_eval::constant_velocity),
        Model::Linear => baseline_forecasts(windows, rdb_eval::linear_fit),
        Model::Still => baseline_forecasts(windows, rdb_eval::stand_still),
        Model::CvSampled(noise) => finished(
            cv_sampled_forecasts(scene, windows, &noise, config, model.name()),
            |f| predict::kept(f, config.eval.samples),
        ),
    };
    reporter.predict_done();
    Ok(out)
}

/// `cv_sampled`'s forecast of every agent of every window, `eval.draws()`
/// rollouts each, every window seeded from (seed, scene, model, window).
fn cv_sampled_forecasts(
    scene: &EvalScene,
    windows: &[Window],
    noise: &rdb_eval::CvNoise,
    config: &TrainConfig,
    model: &str,
) -> Vec<Vec<Forecast>> {
    windows
        .iter()
        .map(|w| {
            let seed = window_seed(config.seed, &scene.name, model, w.start);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            w.agents
                .iter()
                .map(|a| rdb_eval::cv_sampled(a, w.steps, noise, config.eval.draws(), &mut rng))
                .collect()
        })
        .collect()
}

/// `finish` applied to every forecast, windows in parallel.
fn finished(
    forecasts: Vec<Vec<Forecast>>,
    finish: impl Fn(Forecast) -> Forecast + Sync,
) -> Vec<Vec<Forecast>> {
    forecasts
        .into_par_iter()
        .map(|w| w.into_iter().map(&finish).collect())
        .collect()
}

/// A deterministic baseline's forecast of every agent of every window.
fn baseline_forecasts(
    windows: &[Window],
    baseline: fn(&AgentWindow, usize) -> Forecast,
) -> Vec<Vec<Forecast>> {
    windows
        .iter()
        .map(|w| w.agents.iter().map(|a| baseline(a, w.steps)).collect())
        .collect()
}

/// Predicts every window of `scene` with `p` for each of `members` (a kind
/// of B's `b.members` Bs; `p` reads the first) and pools them, agent by
/// agent ([`predict::pooled`]). Each member draws its share of the samples
/// from seeds of its own (member 0 those of a single B), so one member
/// gives exactly a single B's forecasts.
fn pooled_forecasts(
    scene: &EvalScene,
    windows: &[Window],
    p: &Predictor,
    members: &[AgentLstm],
    seed: u64,
    model: &str,
    reporter: &dyn Reporter,
) -> Result<Vec<Vec<Forecast>>> {
    if members.len() < 2 {
        return learned_forecasts(scene, windows, p, seed, model, reporter);
    }
    let share = p.samples.div_ceil(members.len());
    let mut each = Vec::new();
    for (m, b) in members.iter().enumerate() {
        let member = Predictor {
            b,
            samples: share,
            ..*p
        };
        let name = rdb_core::member_name(model, m);
        each.push(learned_forecasts(
            scene, windows, &member, seed, &name, reporter,
        )?);
    }
    let mut out: Vec<Vec<Vec<Forecast>>> = windows
        .iter()
        .map(|w| vec![Vec::new(); w.agents.len()])
        .collect();
    for member in each {
        for (window, forecasts) in out.iter_mut().zip(member) {
            for (agent, f) in window.iter_mut().zip(forecasts) {
                agent.push(f);
            }
        }
    }
    Ok(out
        .into_iter()
        .map(|w| {
            w.into_iter()
                .map(|agent| predict::pooled(agent, p.samples))
                .collect()
        })
        .collect())
}

/// Predicts every window of `scene` with one learned predictor, batches of
/// windows in parallel, each window seeded from (`seed`, scene, `model`,
/// window). The predictor's B lives in the protocol's space, so its
/// forecasts are the protocol's.
fn learned_forecasts(
    scene: &EvalScene,
    windows: &[Window],
    p: &Predictor,
    seed: u64,
    model: &str,
    reporter: &dyn Reporter,
) -> Result<Vec<Vec<Forecast>>> {
    let done: Vec<Vec<(usize, Vec<Forecast>)>> = batches(windows)
        .par_iter()
        .map(|batch| {
            let ws: Vec<&Window> = batch.iter().map(|&i| &windows[i]).collect();
            let seeds: Vec<u64> = batch
                .iter()
                .map(|&i| window_seed(seed, &scene.name, model, windows[i].start))
                .collect();
            let f = p.predict(&scene.norm, &ws, &seeds)?;
            for _ in batch {
                reporter.window_done();
            }
            Ok(batch.iter().copied().zip(f).collect::<Vec<_>>())
        })
        .collect::<Result<_>>()?;
    let mut out = vec![Vec::new(); windows.len()];
    for (i, f) in done.into_iter().flatten() {
        out[i] = f;
    }
    Ok(out)
}

/// Windows that go through the modules together: consecutive windows with
/// agents and the same number of predicted steps, at most
/// [`WINDOWS_PER_BATCH`] at a time.
fn batches(windows: &[Window]) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = Vec::new();
    for (i, w) in windows.iter().enumerate() {
        if w.agents.is_empty() {
            continue;
        }
        match out.last_mut() {
            Some(b) if b.len() < WINDOWS_PER_BATCH && windows[b[0]].steps == w.steps => b.push(i),
            _ => out.push(vec![i]),
        }
    }
    out
}

/// Windows per model call: large enough that dispatch no longer dominates,
/// small enough that the two cores get several batches each.
const WINDOWS_PER_BATCH: usize = 8;

/// The shortest step (protocol units) whose heading `cv_sampled`'s noise
/// is fitted on: 5 cm on the ground plane; a thousandth of the image.
fn cv_min_step(protocol: Protocol) -> f64 {
    match protocol {
        Protocol::Paper | Protocol::Robot => 1e-3,
        Protocol::Benchmark => 0.05,
    }
}

/// `cv_sampled`'s noise under `protocol`, fitted on the fold's training
/// split, never its test scenes: the other scenes of the config (paper,
/// robot) or every benchmark log of the manifest outside the fold's test
/// set. `None` when the split holds no moving agent.
fn fit_cv_noise(
    protocol: Protocol,
    fold: &str,
    config: &TrainConfig,
    paths: &ReportPaths,
) -> Result<Option<CvNoise>> {
    let names: Vec<String> = match protocol {
        Protocol::Paper | Protocol::Robot => config
            .training_scenes(fold)?
            .into_iter()
            .map(String::from)
            .collect(),
        Protocol::Benchmark => rdb_core::Manifest::load(&paths.manifest)?
            .scene
            .into_iter()
            .filter(|s| s.protocol == Protocol::Benchmark && s.test_set.as_deref() != Some(fold))
            .map(|s| s.name)
            .collect(),
    };
    let mut windows = Vec::new();
    for name in names {
        if !paths.logs.join(format!("{name}.mcap")).exists() {
            continue;
        }
        let scene = EvalScene::load(&paths.tables, &paths.logs, &name, protocol, |_| {
            Ok(Vec::new())
        })?;
        windows.extend(rdb_eval::windows(protocol, &scene.coords));
    }
    Ok(CvNoise::fit(
        &windows,
        protocol.max_horizon(),
        cv_min_step(protocol),
    ))
}

/// What one model variant's rows of `scores.arrow` share.
struct RowKey<'a> {
    protocol: Protocol,
    fold: &'a str,
    scene: &'a str,
    model: &'a str,
    horizon: usize,
}

impl RowKey<'_> {
    /// One row per scored agent of each window, and one without an agent
    /// for a window where none is scored (the paper protocol counts it).
    fn rows(&self, scored: &[WindowScore]) -> Vec<ScoreRow> {
        let row = |start: i64, a: Option<&AgentScore>| ScoreRow {
            protocol: self.protocol,
            fold: self.fold.to_string(),
            scene: self.scene.to_string(),
            model: self.model.to_string(),
            horizon: self.horizon as u64,
            window_start: start,
            agent: a.map(|a| a.agent),
            ade: a.map(|a| a.ade),
            fde: a.and_then(|a| a.fde),
            step_errors: a.map(|a| a.step_errors.clone()).unwrap_or_default(),
            nll_sum: a.map_or(0.0, |a| a.nll_sum),
            points: a.map_or(0, |a| a.points as u64),
            inside_1sigma: a.map_or(0, |a| a.inside_1sigma as u64),
            inside_2sigma: a.map_or(0, |a| a.inside_2sigma as u64),
        };
        scored
            .iter()
            .flat_map(|w| {
                if w.agents.is_empty() {
                    vec![row(w.start_frame, None)]
                } else {
                    w.agents
                        .iter()
                        .map(|a| row(w.start_frame, Some(a)))
                        .collect()
                }
            })
            .collect()
    }
}

/// The variants of a model in `metrics.json`: the plain name scores one
/// rollout; `@mean` the single prediction, `@best20` the best of the samples.
fn variants_of(name: &str, stochastic: bool, samples: usize) -> Vec<(String, Pick)> {
    let mut v = vec![(name.to_string(), Pick::First)];
    if stochastic {
        v.push((format!("{name}@mean"), Pick::Mean));
        v.push((format!("{name}@best{samples}"), Pick::Best));
    }
    v
}

/// Spread floor of the Gaussian fitted to the samples, per protocol: a
/// tenth of a pixel-ish in normalised units, a centimetre in meters.
fn spread_floor(protocol: Protocol) -> f64 {
    match protocol {
        Protocol::Paper | Protocol::Robot => 1e-4,
        Protocol::Benchmark => 1e-2,
    }
}

/// Loads the fold's trained modules from its contract (`rdb train` wrote
/// it; the report never trains), predicts and scores both protocols,
/// writes the fold's review logs, figures and results, then rebuilds the
/// run's documents.
pub fn report_fold(
    fold: &str,
    task: Task,
    config: &TrainConfig,
    paths: &ReportPaths,
    reporter: &dyn Reporter,
) -> Result<FoldResults> {
    let contract = open_fold(fold, config, paths)?;
    let key = plan::fold_key(fold, config, paths)?;
    score_fold(fold, &contract, &key, task, config, paths, reporter)
}

/// A fold's results, scored by [`report_fold_once`] or read back.
#[derive(Debug)]
pub struct FoldReport {
    /// What the fold's report measured.
    pub results: FoldResults,
    /// Whether the run held them already, under the same report key.
    pub reused: bool,
}

/// [`report_fold`], unless the run already holds the fold's results under
/// the same report key (no setting and no file the report reads has
/// changed, as `rdb report --plan` marks a fold `done`). Those are read
/// back, and the run's documents rebuilt only if they are older.
pub fn report_fold_once(
    fold: &str,
    task: Task,
    config: &TrainConfig,
    paths: &ReportPaths,
    reporter: &dyn Reporter,
) -> Result<FoldReport> {
    let contract = open_fold(fold, config, paths)?;
    let unit = plan::fold_unit(fold, config, paths)?;
    if !unit.done {
        let results = score_fold(fold, &contract, &unit.key, task, config, paths, reporter)?;
        return Ok(FoldReport {
            results,
            reused: false,
        });
    }
    let results = FoldResults::load(&paths.out, fold)?;
    if !plan::documents_unit(&paths.out, &[])?.done {
        write_documents(&paths.out)?;
    }
    Ok(FoldReport {
        results,
        reused: true,
    })
}

/// [`report_fold`]'s work on the opened contract, stamped with `key`.
fn score_fold(
    fold: &str,
    contract: &FoldContract,
    key: &str,
    task: Task,
    config: &TrainConfig,
    paths: &ReportPaths,
    reporter: &dyn Reporter,
) -> Result<FoldResults> {
    let started = Instant::now();
    let mut clock = Instant::now();
    let mut phases: Vec<(String, f64)> = Vec::new();
    let mut lap = |name: &str, phases: &mut Vec<(String, f64)>| {
        let seconds = clock.elapsed().as_secs_f64();
        clock = Instant::now();
        match phases.iter_mut().find(|(n, _)| n == name) {
            Some((_, s)) => *s += seconds,
            None => phases.push((name.to_string(), seconds)),
        }
    };
    let trained = contract.load()?;
    lap("load checkpoints", &mut phases);
    let models = &trained;
    let device = rdb_models::cpu_device();
    let encode = |images: &[Vec<u8>]| -> Result<Vec<Vec<f32>>> {
        Ok(rdb_models::encode_all(&models.r, images, &device)?)
    };
    let mut list: Vec<Model> = models.b.iter().map(|(i, _)| Model::Learned(*i)).collect();
    list.extend([Model::ConstVel, Model::Linear, Model::Still]);

    let mut results = FoldResults::new(fold, task, config);
    let mut score_rows: Vec<ScoreRow> = Vec::new();
    let mut predict_seconds = 0.0;
    let mut agent_windows = 0usize;
    let mut scenes = Vec::new();
    let mut own_forecasts = None;
    // The fold's own log (paper or robot), then its test set's benchmark logs.
    let own = EvalScene::load_own(&paths.tables, &paths.logs, fold, encode)?;
    let benchmark = benchmark_scenes(fold, &paths.manifest)?;
    for scene in std::iter::once(Ok(own)).chain(benchmark.iter().map(|name| {
        EvalScene::load(
            &paths.tables,
            &paths.logs,
            name,
            Protocol::Benchmark,
            encode,
        )
    })) {
        let scene = scene?;
        contract
            .file
            .check_tables(&paths.tables, &scene.name, &scene.tables)?;
        scenes.push(scene);
    }
    lap("load scenes, encode frames", &mut phases);
    for protocol in Protocol::ALL {
        let in_protocol: Vec<&EvalScene> =
            scenes.iter().filter(|s| s.protocol == protocol).collect();
        if in_protocol.is_empty() {
            continue;
        }
        let mut acc: BTreeMap<(String, usize), Accumulator> = BTreeMap::new();
        let mut steps: BTreeMap<String, (Vec<f64>, Vec<usize>)> = BTreeMap::new();
        let mut list = list.clone();
        if let Some(noise) = fit_cv_noise(protocol, fold, config, paths)? {
            results.cv_noise.insert(protocol, noise);
            list.push(Model::CvSampled(noise));
        }
        for scene in &in_protocol {
            let windows = rdb_eval::windows(protocol, &scene.coords);
            let mut by_model = Vec::new();
            for &model in &list {
                let t = Instant::now();
                let f = forecasts(
                    scene,
                    &windows,
                    model,
                    models,
                    config,
                    config.eval.temperature,
                    reporter,
                )?;
                if matches!(model, Model::Learned(_)) {
                    predict_seconds += t.elapsed().as_secs_f64();
                    agent_windows += windows.iter().map(|w| w.agents.len()).sum::<usize>();
                }
                for (variant, pick) in
                    variants_of(model.name(), model.stochastic(), config.eval.samples)
                {
                    for &h in protocol.horizons() {
                        let scored = rdb_eval::window_scores(
                            protocol,
                            &windows,
                            &f,
                            h,
                            pick,
                            spread_floor(protocol),
                        );
                        let a = acc.entry((variant.clone(), h)).or_default();
                        for w in &scored {
                            a.add(protocol, w, h);
                        }
                        let key = RowKey {
                            protocol,
                            fold,
                            scene: &scene.name,
                            model: &variant,
                            horizon: h,
                        };
                        score_rows.extend(key.rows(&scored));
                    }
                    let e = steps.entry(variant.clone()).or_insert_with(|| {
                        (
                            vec![0.0; protocol.max_horizon()],
                            vec![0; protocol.max_horizon()],
                        )
                    });
                    rdb_eval::add_step_errors(&mut e.0, &mut e.1, &windows, &f, pick);
                }
                by_model.push((model.name(), f));
            }
            lap("predict and score", &mut phases);
            let review = paths
                .out
                .join("review")
                .join(format!("{}.mcap", scene.name));
            review::write(&review, scene, &windows, &by_model, models, config)?;
            lap("review logs", &mut phases);
            if protocol != Protocol::Benchmark {
                figures::fold_figures(
                    &paths.out,
                    scene,
                    &windows,
                    &by_model,
                    &contract.file,
                    models,
                    config,
                )?;
                lap("fold figures", &mut phases);
                results.reconstruction = Some(rdb_models::reconstruction_error(
                    &models.r,
                    &scene.images,
                    &device,
                )?);
                lap("R's reconstructions", &mut phases);
                // The sweep's point at the report's own temperature is this
                // prediction: windows are seeded alone, so a subset of them
                // predicts the same.
                if let Some((_, f)) = by_model.into_iter().next() {
                    own_forecasts = Some(f);
                }
            }
        }
        for ((variant, h), a) in &acc {
            if let Some(s) = a.finish() {
                results.insert(protocol, variant, *h, s);
            }
        }
        for (variant, (sum, n)) in steps {
            let curve = sum
                .iter()
                .zip(&n)
                .map(|(s, &n)| if n == 0 { 0.0 } else { s / n as f64 })
                .collect();
            results
                .step_errors
                .entry(protocol)
                .or_default()
                .insert(variant, curve);
        }
    }
    results.sweep = temperature_sweep(&scenes, models, config, own_forecasts, reporter)?;
    lap("temperature sweep", &mut phases);
    results.predict_agent_windows = agent_windows;
    results.predict_agent_windows_per_second = agent_windows as f64 / predict_seconds.max(1e-9);
    results.phases = phases;
    results.seconds = started.elapsed().as_secs_f64();
    rdb_core::scores::write_scores(&results::scores_path(&paths.out, fold), &score_rows)?;
    results.save(&paths.out)?;
    rdb_core::plan::write_stamp(&FoldResults::path(&paths.out, fold), key)?;
    write_documents(&paths.out)?;
    Ok(results)
}

/// The fold's contract, checked against the settings of this report: a
/// fold that is not a scene of the config, was never trained, or trained
/// with other settings fails here, before anything is read or written.
fn open_fold(fold: &str, config: &TrainConfig, paths: &ReportPaths) -> Result<FoldContract> {
    config.training_scenes(fold)?;
    Ok(FoldContract::open(
        &paths.contract_path(fold),
        fold,
        config,
    )?)
}

/// RDB's ADE/FDE against D's temperature on the fold's own log and protocol
/// (every `sweep_stride`-th window, the longest horizon).
fn temperature_sweep(
    scenes: &[EvalScene],
    models: &TrainedFold,
    config: &TrainConfig,
    own: Option<Vec<Vec<Forecast>>>,
    reporter: &dyn Reporter,
) -> Result<Vec<SweepPoint>> {
    let Some(scene) = scenes.iter().find(|s| s.protocol != Protocol::Benchmark) else {
        return Ok(Vec::new());
    };
    let Some((inputs, _)) = models.b.first() else {
        return Ok(Vec::new());
    };
    let model = Model::Learned(*inputs);
    let protocol = scene.protocol;
    let stride = config.eval.sweep_stride;
    let windows: Vec<Window> = rdb_eval::windows(protocol, &scene.coords)
        .into_iter()
        .step_by(stride)
        .collect();
    // The curve is D's temperature's: plain draws at every temperature
    // (covering draws, `eval.oversample`, would multiply its cost), and so the
    // report's own forecasts serve only when they are plain too.
    let plain = config.eval.oversample == 1;
    let own: Option<Vec<Vec<Forecast>>> = own
        .filter(|_| plain)
        .map(|f| f.into_iter().step_by(stride).collect());
    let mut config = config.clone();
    config.eval.oversample = 1;
    let horizon = protocol.max_horizon();
    let mut out = Vec::new();
    for &tau in &config.eval.temperature_sweep {
        let f = match &own {
            Some(f) if tau == config.eval.temperature => f.clone(),
            _ => forecasts(scene, &windows, model, models, &config, tau, reporter)?,
        };
        let score = |pick| {
            let mut a = Accumulator::default();
            rdb_eval::score_into(
                &mut a,
                protocol,
                &windows,
                &f,
                horizon,
                pick,
                spread_floor(protocol),
            );
            a.finish()
        };
        if let (Some(one), Some(best)) = (score(Pick::First), score(Pick::Best)) {
            out.push(SweepPoint {
                temperature: tau,
                one,
                best,
            });
        }
    }
    Ok(out)
}
