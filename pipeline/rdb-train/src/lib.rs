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
use std::path::{Path, PathBuf};
use std::sync::Arc;

use burn::optim::AdamConfig;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::prelude::*;
use rdb_core::fold::{Contract, FOLD_FILE_VERSION, FoldFile, Role, StageEntry, TableHashes};
use rdb_core::plan::{Unit, UnitKind};
use rdb_core::{BInputs, Protocol, SceneTables, Space, TrainConfig, member_name};
use rdb_models::feed::{b_config, d_config, r_config, seed_init};
use rdb_models::{AgentLstm, InfoVae, MdnRnn, TrainedFold, encode_all};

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
    /// `--stage` was asked of a stage whose upstream stages are not trained.
    #[error(
        "fold {fold}: stage {stage} needs {missing:?} trained first (`rdb train --fold {fold} --stage NAME`, or the whole fold)"
    )]
    UpstreamNotDone {
        /// The fold.
        fold: String,
        /// The stage asked for.
        stage: String,
        /// Its upstream stages that are not done, in training order.
        missing: Vec<String>,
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
    /// Another run holds the stage's lock (`lock`); this one waits for it.
    fn stage_waiting(&self, _stage: &str, _lock: &Path) {}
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
        mut settings: serde_json::Value,
        upstream: &[&'a str],
        tables: &[&'a str],
    ) -> cache::StageKey<'a> {
        for section in settings
            .as_object_mut()
            .into_iter()
            .flat_map(|s| s.values_mut())
            .filter_map(serde_json::Value::as_object_mut)
        {
            section.retain(|name, value| !is_off(name, value));
        }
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
    /// The recordings manifest (`recordings/manifest.toml`): which
    /// benchmark logs form a fold's benchmark split. A missing file means
    /// no benchmark split.
    pub manifest: PathBuf,
    /// The name of the fold's contract (`fold-<name>.json`); none writes
    /// `fold.json`.
    pub contract: Option<String>,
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
    let run = FoldRun::new(fold, config, paths, force, reporter)?;
    let mut reports = Vec::new();
    let r = run.r(&mut reports)?;
    let r_adapted = run.r_adapt(&r, &mut reports)?;
    let d_plan = run.d_plan(&r.key, &r_adapted.key);
    // The second D serves B's training alone.
    let cross = (run.d_cross_plan(&r.key, &r_adapted.key)).filter(|_| with_b);
    let b_plans = if with_b {
        run.b_plans(&r.key, &d_keys(&d_plan, cross.as_ref()))?
    } else {
        Vec::new()
    };
    let adapted = Some(&r_adapted.module);
    let mut latents = run.latents(&r.module, adapted, &d_plan, cross.as_ref(), &b_plans)?;
    let (d, bs) = run.d_and_bs(
        &d_plan,
        cross.as_ref(),
        b_plans,
        &r.module,
        &latents,
        &mut reports,
    )?;
    let d_final = if with_b && config.d_adapt.epochs > 0 {
        run.d_adapt(d, &r_adapted, &mut latents, &mut reports)?
    } else {
        d.module.valid()
    };
    let contract = if with_b {
        Contract::whole(paths.contract.as_deref())
    } else {
        Contract::SceneModules {
            condition: config.d.condition,
        }
    };
    write_contract(
        &contract.path(&paths.checkpoints, fold),
        fold,
        config,
        run.scenes.iter().chain(&run.bench),
        &reports,
    )?;
    Ok(FoldReport {
        fold: fold.to_string(),
        stages: reports.into_iter().map(|(_, _, r)| r).collect(),
        models: TrainedFold {
            r: r_adapted.module,
            d: d_final,
            d_noise: config.d.noise(),
            b: bs_in(&bs, Space::Image),
            b_ground: bs_in(&bs, Space::Ground),
        },
    })
}

/// The Bs of `bs` in `space`, each kind in training order with its members.
fn bs_in(bs: &[TrainedB], space: Space) -> Vec<(BInputs, Vec<AgentLstm>)> {
    let of_space = bs.iter().filter(|(_, s, _, _)| *s == space);
    rdb_models::members_by_kind(of_space.map(|(inputs, _, _, b)| (*inputs, b.clone())))
}

/// The fold's training stages as units of work, in training order (what
/// `rdb train --plan` prints): each stage's cache key, the keys it needs
/// done first, the tables it reads, its checkpoint folder, and whether it is
/// complete already. Nothing trains; the keys are those `train_fold` uses.
pub fn plan_fold(fold: &str, config: &TrainConfig, paths: &TrainPaths) -> Result<Vec<Unit>> {
    struct Silent;
    impl Reporter for Silent {}
    let run = FoldRun::new(fold, config, paths, None, &Silent)?;
    let tables = |scenes: &[SceneTables], which: &str| -> Vec<PathBuf> {
        scenes
            .iter()
            .map(|s| paths.tables.join(format!("{}.{which}.arrow", s.name)))
            .collect()
    };
    let both =
        |scenes: &[SceneTables]| [tables(scenes, "frames"), tables(scenes, "agents")].concat();
    let (train, test) = (run.train_scenes(), std::slice::from_ref(run.test()));
    let mut units = Vec::new();
    let mut add = |st: &cache::Stage, inputs: Vec<PathBuf>| {
        units.push(Unit {
            kind: UnitKind::Train,
            name: format!("{fold}/{}", st.name),
            fold: Some(fold.to_string()),
            stage: Some(st.name.to_string()),
            key: st.key.clone(),
            upstream: st.upstream.clone(),
            inputs,
            outputs: vec![st.dir.clone()],
            // The command that plans knows its own settings: it fills these.
            args: Vec::new(),
            done: cache::will_reuse(st, false),
        });
    };
    let r = run.r_stage();
    add(&r, tables(train, "frames"));
    let adapt = run.r_adapt_stage(&r.key);
    add(&adapt, tables(test, "frames"));
    let d = run.d_plan(&r.key, &adapt.key);
    let cross = run.d_cross_plan(&r.key, &adapt.key);
    for plan in std::iter::once(&d).chain(&cross) {
        let mut inputs = both(&train[plan.scenes.clone()]);
        if config.d_test_frames {
            inputs.extend(tables(test, "frames"));
        }
        add(&plan.stage, inputs);
    }
    for b in run.b_plans(&r.key, &d_keys(&d, cross.as_ref()))? {
        let scenes = match b.space {
            Space::Image => train,
            Space::Ground => &run.bench[..],
        };
        let inputs = if b.inputs.reads_frames() {
            both(scenes)
        } else {
            tables(scenes, "agents")
        };
        add(&b.stage, inputs);
    }
    if config.d_adapt.epochs > 0 {
        let da = run.d_adapt_stage(&d.stage.key, &adapt.key);
        add(&da, tables(test, "frames"));
    }
    units.push(contract_unit(fold, paths, &units));
    Ok(units)
}

/// The unit that writes the fold's contract (`fold.json`) once every stage
/// is trained: `rdb train --fold F`, which then trains nothing. It is done
/// when the contract names exactly the planned stages' keys.
fn contract_unit(fold: &str, paths: &TrainPaths, stages: &[Unit]) -> Unit {
    let keys: Vec<String> = stages.iter().map(|u| u.key.clone()).collect();
    let path = Contract::whole(paths.contract.as_deref()).path(&paths.checkpoints, fold);
    let done =
        FoldFile::load(&path, fold).is_ok_and(|f| f.stages.iter().map(|s| &s.key).eq(keys.iter()));
    Unit {
        kind: UnitKind::Train,
        name: format!("{fold}/contract"),
        fold: Some(fold.to_string()),
        stage: None,
        key: rdb_core::plan::key_of(&serde_json::json!({ "contract": fold, "stages": keys })),
        upstream: keys,
        inputs: stages.iter().flat_map(|u| u.outputs.clone()).collect(),
        outputs: vec![path],
        args: Vec::new(),
        done,
    }
}

/// Trains one stage of the fold, named as its checkpoint folder is (`r`,
/// `r_adapt`, `d`, `b_s_l`, `d_adapt`...), once its upstream stages are
/// trained: what one unit of `rdb train --plan` runs. The stages upstream
/// are loaded, not trained; the contract is left to the whole fold's run.
pub fn train_stage(
    fold: &str,
    config: &TrainConfig,
    paths: &TrainPaths,
    stage: &str,
    reporter: &dyn Reporter,
) -> Result<Vec<StageReport>> {
    let units = plan_fold(fold, config, paths)?;
    let stages: Vec<&Unit> = units.iter().filter(|u| u.stage.is_some()).collect();
    let Some(unit) = stages.iter().find(|u| u.stage.as_deref() == Some(stage)) else {
        let names: Vec<&str> = stages.iter().filter_map(|u| u.stage.as_deref()).collect();
        return Err(Error::Config(format!(
            "fold {fold} has no stage {stage:?}; its stages are {names:?}"
        )));
    };
    let missing: Vec<String> = stages
        .iter()
        .filter(|u| !u.done && upstream_of(&stages, unit).contains(&u.key.as_str()))
        .filter_map(|u| u.stage.clone())
        .collect();
    if !missing.is_empty() {
        return Err(Error::UpstreamNotDone {
            fold: fold.to_string(),
            stage: stage.to_string(),
            missing,
        });
    }
    let run = FoldRun::new(fold, config, paths, None, reporter)?;
    let mut reports = Vec::new();
    run.until(stage, &mut reports)?;
    Ok(reports.into_iter().map(|(_, _, r)| r).collect())
}

/// Every key `unit` needs, directly or through its upstream units.
fn upstream_of<'u>(units: &[&'u Unit], unit: &'u Unit) -> Vec<&'u str> {
    let mut keys: Vec<&str> = unit.upstream.iter().map(String::as_str).collect();
    let mut i = 0;
    while i < keys.len() {
        if let Some(u) = units.iter().find(|u| u.key == keys[i]) {
            for k in &u.upstream {
                if !keys.contains(&k.as_str()) {
                    keys.push(k);
                }
            }
        }
        i += 1;
    }
    keys
}

/// One fold's training in progress: what every stage reads. Each stage is
/// one method that keys its cached step and runs it (the cache trains,
/// resumes or reuses it); [`train`] calls them in order.
struct FoldRun<'a> {
    fold: &'a str,
    config: &'a TrainConfig,
    paths: &'a TrainPaths,
    force: Option<Stage>,
    reporter: &'a dyn Reporter,
    /// The training scenes, then the test scene: D may read all of them.
    scenes: Vec<SceneTables>,
    /// The benchmark split the ground-plane Bs train on: every benchmark
    /// log of the manifest but the fold's test set's (the other scenes and
    /// the extra UCY sequences). Empty when the manifest scores no
    /// benchmark log in this fold (the robot task).
    bench: Vec<SceneTables>,
    /// How many of the training scenes D trains on (see `b.unseen_by_d`).
    d_scene_count: usize,
    /// The CPU device, and the same with autodiff for the stages that train.
    plain: Device,
    device: Device,
}

/// A module with its stage's key, which downstream stages key on.
struct Keyed<M> {
    module: M,
    key: String,
}

/// A finished stage as the contract records it: role, module config, report.
type Reported = (Role, serde_json::Value, StageReport);

/// A D's stage, the part it plays, the training scenes it reads, and the
/// windows it trains on, which count scenes from the first of those.
struct DPlan<'a> {
    stage: cache::Stage<'a>,
    role: Role,
    scenes: std::ops::Range<usize>,
    windows: Vec<data::Window>,
}

impl DPlan<'_> {
    fn first(&self) -> usize {
        self.scenes.start
    }
}

/// The keys of D and of the second D, if any, that the Bs reading them key on.
fn d_keys<'k>(d: &'k DPlan, cross: Option<&'k DPlan>) -> Vec<&'k str> {
    std::iter::once(d)
        .chain(cross)
        .map(|p| p.stage.key.as_str())
        .collect()
}

/// The folder name of the second D's stage (`b.cross_fit_d`).
const D_CROSS: &str = "d_cross";

/// One B to train: its inputs, its space, which of `b.members` it is, and its stage.
struct BPlan<'a> {
    inputs: BInputs,
    space: Space,
    member: usize,
    stage: cache::Stage<'a>,
}

/// One B's training: its plan's place in the run's order, the plan, its
/// fresh module and the windows of its space.
struct BJob<'a> {
    index: usize,
    plan: BPlan<'a>,
    init: AgentLstm,
    sets: Arc<stages::BSets>,
}

impl BJob<'_> {
    /// The order Bs start in, costliest first: metres (the larger split),
    /// then those reading `h_t` and `l_t`.
    fn cost(&self) -> (bool, bool, bool) {
        let p = &self.plan;
        (p.space == Space::Ground, p.inputs.hidden, p.inputs.latent)
    }
}

/// A trained B: its inputs, its space, its member and the module.
type TrainedB = (BInputs, Space, usize, AgentLstm);

/// What the Bs that read R or D take from them: R (which encodes the
/// benchmark split), the frozen D, the frozen second D that reads D's own
/// scenes (`b.cross_fit_d`), and R's latents of the training scenes.
#[derive(Clone, Copy)]
struct SceneModules<'m> {
    r: &'m InfoVae,
    d: &'m MdnRnn,
    cross: Option<&'m MdnRnn>,
    latents: &'m [Vec<Vec<f32>>],
}

impl<'a> FoldRun<'a> {
    fn new(
        fold: &'a str,
        config: &'a TrainConfig,
        paths: &'a TrainPaths,
        force: Option<Stage>,
        reporter: &'a dyn Reporter,
    ) -> Result<Self> {
        let mut scenes: Vec<SceneTables> = config
            .training_scenes(fold)?
            .into_iter()
            .map(|s| SceneTables::load(&paths.tables, s))
            .collect::<Result<_, _>>()?;
        let d_scene_count = config.b.d_scene_count(fold, scenes.len())?;
        scenes.push(SceneTables::load(&paths.tables, fold)?);
        let bench = benchmark_split(fold, paths)?
            .iter()
            .map(|s| SceneTables::load(&paths.tables, s))
            .collect::<Result<_, _>>()?;
        let plain = rdb_models::cpu_device();
        let device = plain.clone().autodiff();
        Ok(Self {
            fold,
            config,
            paths,
            force,
            reporter,
            scenes,
            bench,
            d_scene_count,
            plain,
            device,
        })
    }

    fn train_scenes(&self) -> &[SceneTables] {
        &self.scenes[..self.scenes.len() - 1]
    }

    fn test(&self) -> &SceneTables {
        &self.scenes[self.scenes.len() - 1]
    }

    /// Frames of the test scene that adaptation may read (the first ones).
    fn adapt_n(&self) -> usize {
        ((self.test().len() as f64) * self.config.adapt_fraction).round() as usize
    }

    fn forced(&self, s: Stage) -> bool {
        self.force.is_some_and(|f| s >= f)
    }

    /// The cached step named `name` (its folder's prefix) under `key`.
    fn stage(
        &self,
        name: &str,
        key: &cache::StageKey,
        epochs: usize,
        batches: usize,
    ) -> cache::Stage<'a> {
        let hash = key.hash();
        cache::Stage {
            name: name.to_string(),
            dir: cache::Stage::dir_for(&self.paths.checkpoints, self.fold, name, &hash),
            key: hash,
            upstream: key.upstream.iter().map(|k| (*k).to_string()).collect(),
            epochs,
            batches,
            config_toml: format!(
                "# stage {name} of fold {}, keyed on {}\n# whole run config\n{}",
                self.fold,
                key.canonical(),
                self.config.to_toml()
            ),
            reporter: self.reporter,
        }
    }

    /// How a stage of kind `s` runs: forced or not, on the autodiff device.
    fn run<'s>(&'s self, stage: &'s cache::Stage<'s>, s: Stage) -> stages::Run<'s> {
        stages::Run {
            stage,
            force: self.forced(s),
            device: &self.device,
            plain: &self.plain,
            seed: self.config.seed,
            draws_as: &stage.name,
            draws: false,
        }
    }

    fn will_reuse(&self, stage: &cache::Stage, s: Stage) -> bool {
        cache::will_reuse(stage, self.forced(s))
    }

    /// Runs `stage` and the stages upstream of it, and no other: upstream
    /// stages are reused (the caller checked they are done), so that units
    /// running side by side never write the same stage.
    fn until(&self, stage: &str, reports: &mut Vec<Reported>) -> Result<()> {
        let r_key = self.r_stage().key;
        let adapt_key = self.r_adapt_stage(&r_key).key;
        let d_plan = self.d_plan(&r_key, &adapt_key);
        let cross = self.d_cross_plan(&r_key, &adapt_key);
        let b_plans: Vec<BPlan> = (self.b_plans(&r_key, &d_keys(&d_plan, cross.as_ref()))?)
            .into_iter()
            .filter(|b| b.stage.name == stage)
            .collect();
        // A B that reads neither R nor D trains without them, as its key says.
        if b_plans.iter().any(|b| !b.inputs.reads_scene()) {
            let jobs = self.b_jobs(b_plans.into_iter().enumerate().collect(), None)?;
            let ((), trained) = self.train_bs(jobs, reports, |_| ((), Vec::new()));
            return trained.map(drop);
        }
        let r = self.r(reports)?;
        if stage == Stage::R.name() {
            return Ok(());
        }
        // D reads R adapted only when it trains on the test frames too.
        let needs_adapted = [Stage::RAdapt.name(), Stage::DAdapt.name()].contains(&stage)
            || self.config.d_test_frames;
        let adapted = if needs_adapted {
            Some(self.r_adapt(&r, reports)?)
        } else {
            None
        };
        if stage == Stage::RAdapt.name() {
            return Ok(());
        }
        let adapted_r = adapted.as_ref().map(|a| &a.module);
        let mut latents = self.latents(&r.module, adapted_r, &d_plan, cross.as_ref(), &b_plans)?;
        if !b_plans.is_empty() {
            self.d_and_bs(
                &d_plan,
                cross.as_ref(),
                b_plans,
                &r.module,
                &latents,
                reports,
            )?;
            return Ok(());
        }
        if let (D_CROSS, Some(cross)) = (stage, &cross) {
            self.d(cross, &latents, reports)?;
            return Ok(());
        }
        let d = self.d(&d_plan, &latents, reports)?;
        if let (true, Some(adapted)) = (stage == Stage::DAdapt.name(), &adapted) {
            self.d_adapt(d, adapted, &mut latents, reports)?;
        }
        Ok(())
    }

    /// R's stage: on the training scenes' frames.
    fn r_stage(&self) -> cache::Stage<'a> {
        let config = self.config;
        let train = self.train_scenes();
        let frames: usize = train.iter().map(|s| s.images.len()).sum();
        let hashes: Vec<&str> = train.iter().map(|s| s.frames_sha256.as_str()).collect();
        let settings = serde_json::json!({ "r": config.r });
        let key = Stage::R.key(config.seed, settings, &[], &hashes);
        let batches = stages::batches(frames, config.r.optim.batch);
        self.stage(Stage::R.name(), &key, config.r.optim.epochs, batches)
    }

    /// R on the training scenes' frames.
    fn r(&self, reports: &mut Vec<Reported>) -> Result<Keyed<InfoVae>> {
        let config = self.config;
        let st = self.r_stage();
        let scenes: Vec<&[Vec<u8>]> = if self.will_reuse(&st, Stage::R) {
            Vec::new()
        } else {
            self.train_scenes().iter().map(|s| &s.images[..]).collect()
        };
        let backgrounds = self.backgrounds(&scenes);
        let frames = r_frames(&scenes, &backgrounds, config.r.foreground_weight);
        let init = stages::seeded(&self.device, config.seed, Stage::R.name(), || {
            r_config(config).init(&self.device)
        });
        let (r, report) = stages::fit_r(&self.run(&st, Stage::R), &config.r.optim, init, &frames)?;
        reports.push((Role::R, json(&r_config(config)), report));
        Ok(Keyed {
            module: r,
            key: st.key,
        })
    }

    /// Each scene's background, where R weighs the foreground more.
    fn backgrounds(&self, scenes: &[&[Vec<u8>]]) -> Vec<Vec<u8>> {
        if self.config.r.foreground_weight == 0.0 {
            return Vec::new();
        }
        scenes
            .iter()
            .map(|images| rdb_models::background(images))
            .collect()
    }

    /// R adapted's stage: the test scene's first frames, after R.
    fn r_adapt_stage(&self, r_key: &str) -> cache::Stage<'a> {
        let config = self.config;
        let settings = serde_json::json!({
            "adapt": config.adapt,
            "adapt_fraction": config.adapt_fraction,
        });
        let test_frames = [self.test().frames_sha256.as_str()];
        let key = Stage::RAdapt.key(config.seed, settings, &[r_key], &test_frames);
        let batches = stages::batches(self.adapt_n(), config.adapt.batch);
        self.stage(Stage::RAdapt.name(), &key, config.adapt.epochs, batches)
    }

    /// R adapted to the test scene: images only, never positions.
    fn r_adapt(&self, r: &Keyed<InfoVae>, reports: &mut Vec<Reported>) -> Result<Keyed<InfoVae>> {
        let config = self.config;
        let st = self.r_adapt_stage(&r.key);
        let scenes: Vec<&[Vec<u8>]> = if self.will_reuse(&st, Stage::RAdapt) {
            Vec::new()
        } else {
            vec![&self.test().images[..self.adapt_n()]]
        };
        let backgrounds = self.backgrounds(&scenes);
        let frames = r_frames(&scenes, &backgrounds, config.r.foreground_weight);
        let run = self.run(&st, Stage::RAdapt);
        let (adapted, report) = stages::fit_r(&run, &config.adapt, r.module.clone(), &frames)?;
        reports.push((Role::RAdapted, json(&r_config(config)), report));
        Ok(Keyed {
            module: adapted.valid(),
            key: st.key,
        })
    }

    /// D's stage: on the training scenes (the first of them, with
    /// `b.unseen_by_d`), R's latents and every agent's position; with
    /// `d_test_frames`, also the test scene's adaptation frames as the
    /// adapted R encodes them (a D_unsup: no positions).
    fn d_plan(&self, r_key: &str, adapt_key: &str) -> DPlan<'a> {
        self.d_plan_on(Role::D, 0..self.d_scene_count, r_key, adapt_key)
    }

    /// The second D's stage, with `b.cross_fit_d`: as D's, on the training
    /// scenes D never saw.
    fn d_cross_plan(&self, r_key: &str, adapt_key: &str) -> Option<DPlan<'a>> {
        let scenes = self.d_scene_count..self.train_scenes().len();
        (self.config.b.cross_fit_d).then(|| self.d_plan_on(Role::DCross, scenes, r_key, adapt_key))
    }

    /// The stage of a D in `role` on the training scenes `scenes`.
    fn d_plan_on(
        &self,
        role: Role,
        scenes: std::ops::Range<usize>,
        r_key: &str,
        adapt_key: &str,
    ) -> DPlan<'a> {
        let config = self.config;
        let first = scenes.start;
        let train = &self.train_scenes()[scenes.clone()];
        let mut upstream = vec![r_key];
        let mut tables: Vec<&str> = train.iter().map(|s| s.agents_sha256.as_str()).collect();
        if config.d_test_frames {
            upstream.push(adapt_key);
            tables.push(self.test().frames_sha256.as_str());
        }
        let mut settings = d_settings(config);
        let name = if role == Role::DCross {
            // It draws as D does (see `d`), which its key records.
            settings["draws_as"] = Stage::D.name().into();
            D_CROSS
        } else {
            Stage::D.name()
        };
        let key = Stage::D.key(config.seed, settings, &upstream, &tables);
        let len = config.seq_len + 1;
        let mut windows = data::windows(train, len);
        if config.d_test_frames {
            // D reads the test scene after every training scene (see `d`).
            let test = self.train_scenes().len() - first;
            windows.extend(data::windows_in(test, self.adapt_n(), len));
        }
        let batches = stages::batches(windows.len(), config.d.optim.batch);
        let stage = self.stage(name, &key, config.d.optim.epochs, batches);
        DPlan {
            stage,
            role,
            scenes,
            windows,
        }
    }

    /// B's stages, with D frozen: the configured inputs, then each
    /// ablation variant as its own cached stage, in normalised pixels on the
    /// training scenes, then the same in metres on the benchmark split.
    fn b_plans(&self, r_key: &str, d_keys: &[&str]) -> Result<Vec<BPlan<'a>>> {
        let config = self.config;
        let mut variants = vec![config.b.inputs];
        for &v in &config.ablations {
            if !variants.contains(&v) {
                variants.push(v);
            }
        }
        let image: Vec<&str> = self
            .train_scenes()
            .iter()
            .map(|s| s.agents_sha256.as_str())
            .collect();
        // A B that reads the crop reads the training scenes' frames too.
        let image_frames: Vec<&str> = self
            .train_scenes()
            .iter()
            .flat_map(|s| [s.frames_sha256.as_str(), s.agents_sha256.as_str()])
            .collect();
        // The benchmark logs' frames are not R's or D's: their latents (and
        // crops) are B's inputs, so they key B.
        let ground_agents: Vec<&str> = self
            .bench
            .iter()
            .map(|s| s.agents_sha256.as_str())
            .collect();
        let ground: Vec<&str> = self
            .bench
            .iter()
            .flat_map(|s| [s.frames_sha256.as_str(), s.agents_sha256.as_str()])
            .collect();
        let spaces: &[Space] = if self.bench.is_empty() {
            &[Space::Image]
        } else {
            &Space::ALL
        };
        let mut plans = Vec::new();
        let kinds = spaces.iter().flat_map(|&space| {
            variants
                .iter()
                .enumerate()
                .map(move |(i, &v)| (space, i, v))
        });
        for (space, i, inputs) in kinds {
            for member in 0..config.b.members {
                let settings = b_settings(&config.b, inputs, space, member);
                let tables = match space {
                    Space::Image if inputs.crop => &image_frames,
                    Space::Image => &image,
                    Space::Ground => {
                        if inputs.reads_frames() {
                            &ground
                        } else {
                            &ground_agents
                        }
                    }
                };
                // B(s) and B(s, c) read neither R nor D, so they need
                // neither trained first; the second D forms `h_t` for
                // pixel-space windows alone.
                let upstream: Vec<&str> = match (inputs.reads_scene(), space) {
                    (false, _) => Vec::new(),
                    (true, Space::Image) => [&[r_key], d_keys].concat(),
                    (true, Space::Ground) => vec![r_key, d_keys[0]],
                };
                let key = Stage::B.key(config.seed, settings, &upstream, tables);
                let name = member_name(b_stage_name(i, inputs, space), member);
                // Batches are known once B's windows are: see `b_jobs`.
                let stage = self.stage(&name, &key, config.b.optim.epochs, 0);
                plans.push(BPlan {
                    inputs,
                    space,
                    member,
                    stage,
                });
            }
        }
        Ok(plans)
    }

    /// R's latents of the training scenes (and, for a D that trains on them,
    /// of the test scene's adaptation frames), where a stage will train.
    fn latents(
        &self,
        r: &InfoVae,
        r_adapted: Option<&InfoVae>,
        d: &DPlan,
        cross: Option<&DPlan>,
        bs: &[BPlan],
    ) -> Result<Vec<Vec<Vec<f32>>>> {
        let d_trains = std::iter::once(d)
            .chain(cross)
            .any(|d| !self.will_reuse(&d.stage, Stage::D));
        let b_trains =
            (bs.iter()).any(|b| b.inputs.reads_scene() && !self.will_reuse(&b.stage, Stage::B));
        let mut latents = Vec::new();
        if d_trains || b_trains {
            let r = r.valid();
            for s in self.train_scenes() {
                latents.push(encode_all(&r, &s.images, &self.plain)?);
            }
        }
        if let (true, Some(r_adapted)) = (self.config.d_test_frames && d_trains, r_adapted) {
            let frames = &self.test().images[..self.adapt_n()];
            latents.push(encode_all(r_adapted, frames, &self.plain)?);
        }
        Ok(latents)
    }

    /// What D (or B's windows) read: `scenes` with their latents.
    fn d_data<'d>(
        &self,
        scenes: &'d [SceneTables],
        latents: &'d [Vec<Vec<f32>>],
        seq_len: usize,
    ) -> stages::DData<'d> {
        stages::DData {
            scenes,
            latents,
            seq_len,
            max_agents: self.config.max_agents,
            noise: self.config.d.noise(),
        }
    }

    fn d_optimizer(&self) -> AdamConfig {
        let clip = GradientClippingConfig::Value(self.config.d.clip as f32);
        AdamConfig::new().with_grad_clipping(Some(clip))
    }

    /// A D, on the plan's windows.
    fn d(
        &self,
        plan: &DPlan,
        latents: &[Vec<Vec<f32>>],
        reports: &mut Vec<Reported>,
    ) -> Result<Keyed<MdnRnn>> {
        let config = self.config;
        let scenes = if config.d_test_frames {
            &self.scenes[plan.first()..]
        } else {
            &self.train_scenes()[plan.first()..]
        };
        // Empty where no stage that reads them trains.
        let latents = latents.get(plan.first()..).unwrap_or_default();
        // Both Ds draw as D does: from the same weights, in one basis of
        // `h_t`, as one B reads both. B(s) may be training: see `stages::seeded`.
        let init = stages::seeded(&self.device, config.seed, Stage::D.name(), || {
            d_config(config).init(&self.device)
        });
        let run = stages::Run {
            draws_as: Stage::D.name(),
            ..self.run(&plan.stage, Stage::D)
        };
        let (d, report) = stages::fit_d(
            &run,
            &config.d.optim,
            self.d_optimizer(),
            init,
            &self.d_data(scenes, latents, config.seq_len),
            &plan.windows,
            config.d.agent_weight,
        )?;
        reports.push((plan.role, json(&d_config(config)), report));
        Ok(Keyed {
            module: d,
            key: plan.stage.key.clone(),
        })
    }

    /// D (and the second D of `cross`), and every B of `plans` with D
    /// frozen. The Bs that read neither R nor D train beside D, the others
    /// once D is done (see [`Self::train_bs`]); D_unsup draws noise at every
    /// batch, so then every B waits for it.
    fn d_and_bs(
        &self,
        d_plan: &DPlan,
        cross: Option<&DPlan>,
        plans: Vec<BPlan<'a>>,
        r: &InfoVae,
        latents: &[Vec<Vec<f32>>],
        reports: &mut Vec<Reported>,
    ) -> Result<(Keyed<MdnRnn>, Vec<TrainedB>)> {
        let (alone, scene): (Vec<_>, Vec<_>) = plans
            .into_iter()
            .enumerate()
            .partition(|(_, p)| !p.inputs.reads_scene());
        let alone = self.b_jobs(alone, None)?;
        let (now, mut later) = if self.config.d.noise() {
            (Vec::new(), alone)
        } else {
            (alone, Vec::new())
        };
        let (d, bs) = self.train_bs(now, reports, |reports| {
            let d = self.d(d_plan, latents, reports).and_then(|d| {
                let frozen = d.module.valid();
                let second = (cross.map(|c| self.d(c, latents, reports)))
                    .transpose()?
                    .map(|c| c.module.valid());
                let modules = SceneModules {
                    r,
                    d: &frozen,
                    cross: second.as_ref(),
                    latents,
                };
                later.extend(self.b_jobs(scene, Some(modules))?);
                Ok(d)
            });
            match d {
                Ok(d) => (Ok(d), later),
                Err(e) => (Err(e), Vec::new()),
            }
        });
        Ok((d?, bs?))
    }

    /// Trains the Bs of `now` while `lead` runs on this thread, then those
    /// it returns, two stages at a time: one B's products (and D's) are too
    /// small to keep both cores busy. Each B's report joins `reports` after
    /// `lead`'s, in plan order.
    fn train_bs<T>(
        &self,
        now: Vec<BJob<'a>>,
        reports: &mut Vec<Reported>,
        lead: impl FnOnce(&mut Vec<Reported>) -> (T, Vec<BJob<'a>>),
    ) -> (T, Result<Vec<TrainedB>>) {
        let (value, mut trained) =
            stages::run_beside(now, 2, BJob::cost, |job| self.fit_b(job), || lead(reports));
        trained.sort_by_key(|(index, _)| *index);
        let mut bs = Vec::new();
        for (_, t) in trained {
            match t {
                Ok(((inputs, space, member, b), report)) => {
                    let role = Role::B {
                        inputs,
                        space,
                        member,
                    };
                    reports.push((role, json(&b_config(self.config, inputs, space)), report));
                    bs.push((inputs, space, member, b));
                }
                Err(e) => return (value, Err(e)),
            }
        }
        (value, Ok(bs))
    }

    /// One job per plan of `plans` (each with its place in the run's
    /// order): a fresh B and the windows of its space, built once per
    /// space for every B that trains in it, so D runs over them once.
    /// `modules` are what Bs that read R or D need; B never reads the test
    /// scene: its windows hold positions.
    fn b_jobs(
        &self,
        plans: Vec<(usize, BPlan<'a>)>,
        modules: Option<SceneModules>,
    ) -> Result<Vec<BJob<'a>>> {
        let mut sets = Vec::new();
        for space in Space::ALL {
            let of_space: Vec<&BPlan> = (plans.iter().map(|(_, p)| p))
                .filter(|p| p.space == space)
                .collect();
            sets.push(Arc::new(self.b_sets(&of_space, space, modules)?));
        }
        let config = self.config;
        let jobs = plans.into_iter().map(|(index, mut plan)| {
            let sets = Arc::clone(&sets[usize::from(plan.space == Space::Ground)]);
            let trained = sets.train.iter().filter(|w| w.has_agents()).count();
            plan.stage.batches = stages::batches(trained, config.b.optim.batch);
            // Every kind of B starts from the same draw; each member from its own.
            let draw = member_name(Stage::B.name(), plan.member);
            let init = stages::seeded(&self.device, config.seed, &draw, || {
                b_config(config, plan.inputs, plan.space).init(&self.device)
            });
            BJob {
                index,
                plan,
                init,
                sets,
            }
        });
        Ok(jobs.collect())
    }

    /// Trains the B of `job`.
    fn fit_b(&self, job: BJob) -> (usize, Result<(TrainedB, StageReport)>) {
        let BJob {
            index,
            plan,
            init,
            sets,
        } = job;
        let b = &self.config.b.in_space(plan.space);
        let clip = GradientClippingConfig::Norm(b.clip as f32);
        let optimizer = AdamConfig::new().with_grad_clipping(Some(clip));
        let mut run = self.run(&plan.stage, Stage::B);
        // Its dropout masks come from the backend's generator at every pass.
        run.draws = plan.inputs.reads_scene() && b.scene_dropout > 0.0;
        let view = stages::BView::of(b, plan.space);
        let trained = stages::fit_b(&run, b, optimizer, init, &sets, plan.inputs, view);
        let trained =
            trained.map(|(m, report)| ((plan.inputs, plan.space, plan.member, m.valid()), report));
        (index, trained)
    }

    /// The windows the Bs of `plans` in `space` train and validate on,
    /// empty when none of them trains: the training scenes' (with their
    /// latents of `modules`, then only of the scenes D never saw, with
    /// `b.unseen_by_d`) in normalised pixels, the benchmark split's
    /// (encoded by its R here) in metres.
    fn b_sets(
        &self,
        plans: &[&BPlan],
        space: Space,
        modules: Option<SceneModules>,
    ) -> Result<stages::BSets> {
        let config = self.config;
        let to_train: Vec<BInputs> = plans
            .iter()
            .filter(|p| p.space == space && !self.will_reuse(&p.stage, Stage::B))
            .map(|p| p.inputs)
            .collect();
        if to_train.is_empty() {
            return Ok(stages::BSets {
                train: Vec::new(),
                validation: Vec::new(),
            });
        }
        let crop_at = (to_train.iter().any(|v| v.crop))
            .then(|| stages::BView::of(&config.b, space).reference);
        // D_unsup's noise for B's windows is drawn from the run's seed too.
        let suffix = space.stage_suffix();
        stages::seeded(
            &self.plain,
            config.seed,
            &format!("b/windows{suffix}"),
            || (),
        );
        let scenes = match space {
            Space::Image => self.train_scenes(),
            Space::Ground => &self.bench[..],
        };
        let encoded;
        let (latents, feed): (&[Vec<Vec<f32>>], _) = match modules {
            None => (&[], stages::Feed::Tracks),
            Some(m) => {
                let latents = match space {
                    Space::Image => &m.latents[..m.latents.len().min(scenes.len())],
                    Space::Ground => {
                        let r = m.r.valid();
                        encoded = (scenes.iter())
                            .map(|s| encode_all(&r, &s.images, &self.plain))
                            .collect::<Result<Vec<_>, _>>()?;
                        &encoded[..]
                    }
                };
                let hidden = to_train.iter().any(|v| v.hidden);
                (
                    latents,
                    if hidden {
                        stages::Feed::Hidden(m.d)
                    } else {
                        stages::Feed::Latents
                    },
                )
            }
        };
        let data = self.d_data(scenes, latents, config.b.seq_len);
        let len = config.b.seq_len + 1;
        let frames: Vec<usize> = scenes.iter().map(SceneTables::len).collect();
        let mut windows = data::windows(scenes, len);
        let cross = modules
            .and_then(|m| m.cross)
            .filter(|_| space == Space::Image);
        // The Bs that read D learn on the scenes it never saw, or with a
        // second D on the others, each window read by the D that never saw it.
        if modules.is_some()
            && space == Space::Image
            && config.b.unseen_by_d > 0.0
            && cross.is_none()
        {
            windows.retain(|w| w.scene >= self.d_scene_count);
        }
        let (train, validation) =
            data::split_validation(&windows, &frames, len, config.b.validation);
        let read = |w: &[data::Window], feed| {
            stages::b_windows(&data, w, feed, crop_at, space, &self.plain)
        };
        let b_windows = |w: &[data::Window]| match (feed, cross) {
            (stages::Feed::Hidden(_), Some(cross)) => {
                let (seen, unseen): (Vec<_>, Vec<_>) =
                    w.iter().partition(|w| w.scene < self.d_scene_count);
                let mut out = read(&seen, stages::Feed::Hidden(cross))?;
                out.extend(read(&unseen, feed)?);
                Ok(out)
            }
            _ => read(w, feed),
        };
        Ok(stages::BSets {
            train: b_windows(&train)?,
            validation: b_windows(&validation)?,
        })
    }

    /// D adapted's windows: over the test scene's adaptation frames.
    fn d_adapt_windows(&self) -> Vec<data::Window> {
        data::windows_in(0, self.adapt_n(), self.config.seq_len + 1)
    }

    /// D adapted's stage: after D and R adapted, on the test scene's frames.
    fn d_adapt_stage(&self, d_key: &str, adapt_key: &str) -> cache::Stage<'a> {
        let config = self.config;
        let settings = serde_json::json!({
            "d_adapt": config.d_adapt,
            "seq_len": config.seq_len,
            "max_agents": config.max_agents,
            "adapt_fraction": config.adapt_fraction,
        });
        let test_frames = [self.test().frames_sha256.as_str()];
        let key = Stage::DAdapt.key(config.seed, settings, &[d_key, adapt_key], &test_frames);
        let batches = stages::batches(self.d_adapt_windows().len(), config.d_adapt.batch);
        self.stage(Stage::DAdapt.name(), &key, config.d_adapt.epochs, batches)
    }

    /// D adapted to the test scene: its frames as the adapted R encodes them
    /// and noise in place of positions (images only, as R's adaptation), so
    /// that h_t carries the test scene's own dynamics. B keeps the D it
    /// trained with; the transfer rows take D from their own stages.
    fn d_adapt(
        &self,
        d: Keyed<MdnRnn>,
        r_adapted: &Keyed<InfoVae>,
        latents: &mut Vec<Vec<Vec<f32>>>,
        reports: &mut Vec<Reported>,
    ) -> Result<MdnRnn> {
        let config = self.config;
        let n = self.adapt_n();
        let windows = self.d_adapt_windows();
        let st = self.d_adapt_stage(&d.key, &r_adapted.key);
        let train_len = self.train_scenes().len();
        let test_latents = if self.will_reuse(&st, Stage::DAdapt) {
            Vec::new()
        } else if latents.len() > train_len {
            // D trained on these frames too (`d_test_frames`): encoded already.
            latents.split_off(train_len)
        } else {
            let frames = &self.test().images[..n];
            vec![encode_all(&r_adapted.module, frames, &self.plain)?]
        };
        let data = stages::DData {
            noise: true,
            ..self.d_data(
                std::slice::from_ref(self.test()),
                &test_latents,
                config.seq_len,
            )
        };
        let run = self.run(&st, Stage::DAdapt);
        let (adapted, report) = stages::fit_d(
            &run,
            &config.d_adapt,
            self.d_optimizer(),
            d.module,
            &data,
            &windows,
            config.d.agent_weight,
        )?;
        reports.push((Role::DAdapted, json(&d_config(config)), report));
        Ok(adapted.valid())
    }
}

/// R's frames: every image of `scenes`, each with its scene's background
/// of `backgrounds` (one per scene, or none when `weight` is 0).
fn r_frames<'s>(
    scenes: &[&'s [Vec<u8>]],
    backgrounds: &'s [Vec<u8>],
    weight: f64,
) -> stages::RFrames<'s> {
    let images = scenes
        .iter()
        .flat_map(|s| s.iter().map(Vec::as_slice))
        .collect();
    let backgrounds = backgrounds
        .iter()
        .zip(scenes)
        .flat_map(|(bg, s)| std::iter::repeat_n(bg.as_slice(), s.len()))
        .collect();
    stages::RFrames {
        images,
        backgrounds,
        foreground_weight: weight,
    }
}

/// Whether a stage setting named `name` holds the value that turns it off.
/// Each was added after checkpoints had been cached without it, so at that
/// value it stays out of the key and those checkpoints stay valid.
fn is_off(name: &str, value: &serde_json::Value) -> bool {
    match name {
        "foreground_weight" | "validation" | "unseen_by_d" => value.as_f64() == Some(0.0),
        "flip" | "cross_fit_d" => value.as_bool() == Some(false),
        "schedule" => value.as_str() == Some("constant"),
        _ => false,
    }
}

/// The settings that key D.
fn d_settings(config: &TrainConfig) -> serde_json::Value {
    let mut d = serde_json::json!(config.d);
    // D without the agents' objective keeps the key it had before it existed.
    if let (None, Some(d)) = (config.d.agent_head(), d.as_object_mut()) {
        d.remove("agent_horizon");
        d.remove("agent_weight");
    }
    serde_json::json!({
        "d": d,
        "seq_len": config.seq_len,
        "max_agents": config.max_agents,
        "test_frames": config.d_test_frames,
        // The test frames D trains on, when it does.
        "adapt_fraction": config.d_test_frames.then_some(config.adapt_fraction),
    })
}

/// The settings that key the B reading `inputs` in `space`: `b` as it
/// trains there (`BConfig::in_space`), the crop's version if it reads the
/// crop, and the space if it is not the paper protocol's.
fn b_settings(
    b: &rdb_core::config::BConfig,
    inputs: BInputs,
    space: Space,
    member: usize,
) -> serde_json::Value {
    let mut settings = serde_json::json!({ "b": b.for_inputs(inputs).keyed_in(space) });
    // `keyed_in` moved the space's schedule into `schedule` and its
    // dropout into `scene_dropout`; how many
    // members train does not change any one of them.
    if let Some(b) = settings["b"].as_object_mut() {
        b.remove("ground_schedule");
        b.remove("ground_scene_dropout");
        b.remove("members");
    }
    if member > 0 {
        settings["member"] = serde_json::json!(member);
    }
    if inputs.crop {
        settings["crop"] = serde_json::json!(rdb_core::CROP_VERSION);
    }
    if space == Space::Ground {
        settings["space"] = serde_json::json!(space);
    }
    settings
}

/// A module's Burn `Config` as the JSON the contract keeps.
fn json<C: serde::Serialize>(config: &C) -> serde_json::Value {
    serde_json::to_value(config).unwrap_or(serde_json::Value::Null)
}

/// Writes the fold's contract last, once every stage it names is complete,
/// so that a report never reads a fold half trained; `scenes` are every
/// scene a stage read (the fold's and the benchmark split's).
fn write_contract<'a>(
    path: &std::path::Path,
    fold: &str,
    config: &TrainConfig,
    scenes: impl Iterator<Item = &'a SceneTables>,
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
                validation_losses: r.validation_losses.clone(),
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
/// rollout. One `(stage, scores)` per kind of B (its member 0), named as
/// the training stages.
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
    let feed = if models.b.iter().any(|(v, _)| v.hidden) {
        stages::Feed::Hidden(&models.d)
    } else {
        stages::Feed::Latents
    };
    let view = stages::BView::of(&config.b, Space::Image);
    let crop_at = models
        .b
        .iter()
        .any(|(v, _)| v.crop)
        .then_some(view.reference);
    let all = data::windows(data.scenes, data.seq_len + 1);
    let windows = stages::b_windows(&data, &all, feed, crop_at, Space::Image, &device)?;
    models
        .b
        .iter()
        .enumerate()
        .map(|(i, (inputs, members))| {
            let b = &members[0];
            let scores = stages::b_scores(b, &windows, *inputs, view, config.b.seq_len, &device)?;
            Ok((b_stage_name(i, *inputs, Space::Image), scores))
        })
        .collect()
}

/// The stage name of the `i`-th B of a run in `space`: `b` for the
/// configured inputs, then `b_s`, `b_s_l`, `b_s_h` for the ablation
/// variants; in metres the same with `_ground` (`b_ground`, `b_s_ground`).
fn b_stage_name(i: usize, v: BInputs, space: Space) -> &'static str {
    match (space, i == 0) {
        (Space::Image, true) => Stage::B.name(),
        (Space::Image, false) => v.ablation_stage(),
        (Space::Ground, true) => "b_ground",
        (Space::Ground, false) => v.ground_stage(),
    }
}

/// The benchmark logs a fold's ground-plane Bs train on: every benchmark
/// log of the manifest that is not scored in the fold, when some log is
/// (so never one of the test scene's sequences); none otherwise.
fn benchmark_split(fold: &str, paths: &TrainPaths) -> Result<Vec<String>> {
    if !paths.manifest.exists() {
        return Ok(Vec::new());
    }
    let manifest = rdb_core::Manifest::load(&paths.manifest)?;
    let bench: Vec<&rdb_core::SceneEntry> = manifest
        .scene
        .iter()
        .filter(|s| s.protocol == Protocol::Benchmark)
        .collect();
    if !bench.iter().any(|s| s.test_set.as_deref() == Some(fold)) {
        return Ok(Vec::new());
    }
    Ok(bench
        .iter()
        .filter(|s| s.test_set.as_deref() != Some(fold))
        .map(|s| s.name.clone())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The crowd task's config under `--set` lines `sets`.
    fn crowd(sets: &[&str]) -> TrainConfig {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        TrainConfig::load(rdb_core::Task::Crowd, None, &sets).unwrap()
    }

    /// The crowd task's B settings under `--set` lines `sets`.
    fn crowd_b(sets: &[&str]) -> rdb_core::config::BConfig {
        crowd(sets).b
    }

    /// The stage key of B `member` reading `inputs` in `space`, at seed 1
    /// with no upstream stage or table.
    fn b_key(
        b: &rdb_core::config::BConfig,
        inputs: BInputs,
        space: Space,
        member: usize,
    ) -> cache::StageKey<'static> {
        Stage::B.key(1, b_settings(b, inputs, space, member), &[], &[])
    }

    #[test]
    fn settings_at_their_off_value_stay_out_of_the_key_and_count_once_set() {
        let mut config = TrainConfig::default();
        let key = |config: &TrainConfig| {
            let settings =
                serde_json::json!({ "r": config.r, "b": config.b, "adapt": config.adapt });
            Stage::B.key(1, settings, &[], &[])
        };
        let off = key(&config);
        let (r, b) = (&off.settings["r"], &off.settings["b"]);
        for (section, name) in [(r, "foreground_weight"), (b, "validation"), (b, "flip")] {
            assert!(section.get(name).is_none(), "{name} in {section}");
        }
        for section in ["r", "b", "adapt"] {
            assert!(off.settings[section].get("schedule").is_none(), "{section}");
        }
        assert_eq!(
            (r["latent"].as_u64(), b["lr"].as_f64()),
            (Some(96), Some(3e-3))
        );

        config.r.foreground_weight = 10.0;
        config.b.validation = 0.1;
        config.b.flip = true;
        config.adapt.schedule = rdb_core::config::LrSchedule::Cosine;
        let on = key(&config);
        assert_eq!(on.settings["r"]["foreground_weight"], 10.0);
        assert_eq!(on.settings["b"]["validation"], 0.1);
        assert_eq!(on.settings["b"]["flip"], true);
        assert_eq!(on.settings["adapt"]["schedule"], "cosine");
        assert_ne!(on.hash(), off.hash());
    }

    #[test]
    fn d_is_keyed_on_the_agents_objective_only_once_it_is_set() {
        let load = crowd;
        let key = |config: &TrainConfig| Stage::D.key(1, d_settings(config), &[], &[]);
        let paper = key(&load(&[]));
        assert!(paper.settings["d"].get("agent_horizon").is_none());
        // The weight of an objective that is off changes nothing.
        assert_eq!(paper.hash(), key(&load(&["d.agent_weight=5"])).hash());
        let ahead = key(&load(&["d.agent_horizon=12"]));
        assert_eq!(ahead.settings["d"]["agent_horizon"], 12);
        assert_eq!(ahead.settings["d"]["agent_weight"], 1.0);
        let heavier = key(&load(&["d.agent_horizon=12", "d.agent_weight=5"]));
        assert_ne!(ahead.hash(), paper.hash());
        assert_ne!(ahead.hash(), heavier.hash());
    }

    #[test]
    fn only_the_pixel_bs_that_read_d_are_keyed_on_the_scenes_held_out_of_it() {
        let key = |b: &rdb_core::config::BConfig, inputs, space| b_key(b, inputs, space, 0);
        let (all, held) = (crowd_b(&[]), crowd_b(&["b.unseen_by_d=0.5"]));
        let slh = key(&held, BInputs::SLH, Space::Image);
        assert_eq!(slh.settings["b"]["unseen_by_d"], 0.5);
        assert!(
            key(&all, BInputs::SLH, Space::Image).settings["b"]
                .get("unseen_by_d")
                .is_none()
        );
        assert_ne!(slh.hash(), key(&all, BInputs::SLH, Space::Image).hash());
        for (inputs, space) in [(BInputs::S, Space::Image), (BInputs::SLH, Space::Ground)] {
            let (a, h) = (key(&all, inputs, space), key(&held, inputs, space));
            assert_eq!(a.hash(), h.hash(), "{inputs:?} in {space:?}");
        }
    }

    #[test]
    fn cross_fitting_keys_only_the_pixel_bs_that_read_scene_modules() {
        let key = |b: &rdb_core::config::BConfig, inputs, space| b_key(b, inputs, space, 0);
        let held = crowd_b(&["b.unseen_by_d=0.5"]);
        let cross = crowd_b(&["b.unseen_by_d=0.5", "b.cross_fit_d=true"]);
        let slh = key(&cross, BInputs::SLH, Space::Image);
        assert_eq!(slh.settings["b"]["cross_fit_d"], true);
        assert!(
            key(&held, BInputs::SLH, Space::Image).settings["b"]
                .get("cross_fit_d")
                .is_none()
        );
        assert_ne!(slh.hash(), key(&held, BInputs::SLH, Space::Image).hash());
        for (inputs, space) in [(BInputs::S, Space::Image), (BInputs::SLH, Space::Ground)] {
            let (h, c) = (key(&held, inputs, space), key(&cross, inputs, space));
            assert_eq!(h.hash(), c.hash(), "{inputs:?} in {space:?}");
        }
    }

    #[test]
    fn a_b_is_keyed_on_its_own_spaces_schedule_whichever_setting_names_it() {
        let load = crowd_b;
        let key = |b: &rdb_core::config::BConfig, space| b_key(b, BInputs::S, space, 0);
        let hash = |b, space| key(b, space).hash();
        let default = load(&[]);
        let cosine = load(&[r#"b.schedule="cosine""#]);
        let constant = load(&[r#"b.ground_schedule="constant""#]);
        let ground = key(&default, Space::Ground);
        assert_eq!(ground.settings["b"]["schedule"], "cosine");
        assert!(ground.settings["b"].get("ground_schedule").is_none());
        assert_eq!(ground.settings["space"], "ground");
        // The Bs in pixels ignore the ground's schedule, and the ground's
        // the pixels'.
        let image = hash(&default, Space::Image);
        assert_eq!(image, hash(&constant, Space::Image));
        assert_ne!(image, hash(&cosine, Space::Image));
        assert_eq!(ground.hash(), hash(&cosine, Space::Ground));
        assert_ne!(ground.hash(), hash(&constant, Space::Ground));
        assert!(
            key(&constant, Space::Ground).settings["b"]
                .get("schedule")
                .is_none()
        );
    }

    #[test]
    fn only_the_bs_that_read_the_scene_in_metres_are_keyed_on_its_dropout() {
        let load = crowd_b;
        let key = |b: &rdb_core::config::BConfig, inputs, space| b_key(b, inputs, space, 0);
        let hash = |b, inputs, space| key(b, inputs, space).hash();
        let off = load(&["b.ground_scene_dropout=0"]);
        let on = load(&["b.ground_scene_dropout=0.5"]);
        let both = load(&["b.scene_dropout=0.5", "b.ground_scene_dropout=0.5"]);
        for space in Space::ALL {
            assert_eq!(hash(&off, BInputs::S, space), hash(&on, BInputs::S, space));
        }
        let slh = BInputs::SLH;
        assert_eq!(hash(&off, slh, Space::Image), hash(&on, slh, Space::Image));
        assert_ne!(
            hash(&off, slh, Space::Ground),
            hash(&on, slh, Space::Ground)
        );
        // The key names the probability a B trained with, in `scene_dropout`
        // as before the setting existed, so a B in metres trained at 0.5 is
        // the same B whichever setting said so.
        let ground = key(&on, slh, Space::Ground);
        assert_eq!(ground.settings["b"]["scene_dropout"], 0.5);
        assert!(ground.settings["b"].get("ground_scene_dropout").is_none());
        assert_eq!(ground.hash(), hash(&both, slh, Space::Ground));
    }

    #[test]
    fn a_bs_key_holds_its_own_spaces_frame_and_not_the_others() {
        let hash = |sets: &[&str], inputs, space| b_key(&crowd_b(sets), inputs, space, 0).hash();
        for inputs in [BInputs::S, BInputs::SLH] {
            let (pixels, metres) = (Space::Image, Space::Ground);
            let default = |space| hash(&[], inputs, space);
            assert_eq!(
                default(metres),
                hash(&["b.frame=\"agent\""], inputs, metres)
            );
            assert_ne!(
                default(pixels),
                hash(&["b.frame=\"agent\""], inputs, pixels)
            );
            let scene = "b.ground_frame=\"scene\"";
            assert_eq!(default(pixels), hash(&[scene], inputs, pixels));
            assert_ne!(default(metres), hash(&[scene], inputs, metres));
        }
    }

    #[test]
    fn member_zero_keeps_the_key_of_a_single_b_and_each_other_member_has_its_own() {
        let load = |members: usize| crowd_b(&[&format!("b.members={members}")]);
        let hash = |b: &rdb_core::config::BConfig, member| {
            b_key(b, BInputs::S, Space::Ground, member).hash()
        };
        let (one, three) = (load(1), load(3));
        let single = hash(&one, 0);
        assert_eq!(single, hash(&three, 0));
        let others = [hash(&three, 1), hash(&three, 2)];
        assert!(others.iter().all(|h| *h != single));
        assert_ne!(others[0], others[1]);
        assert_eq!(rdb_core::member_name("b_ground", 2), "b_ground.2");
    }

    #[test]
    fn r_frames_pair_each_image_with_its_scenes_background() {
        let (a, b) = (vec![vec![1u8]; 2], vec![vec![2u8]; 3]);
        let backgrounds = vec![vec![10u8], vec![20u8]];
        let frames = r_frames(&[&a[..], &b[..]], &backgrounds, 5.0);
        assert_eq!(frames.images.len(), 5);
        let bgs: Vec<u8> = frames.backgrounds.iter().map(|b| b[0]).collect();
        assert_eq!(bgs, [10, 10, 20, 20, 20]);
        assert!(r_frames(&[&a[..]], &[], 0.0).backgrounds.is_empty());
    }

    #[test]
    fn each_folds_benchmark_split_is_the_standard_one_without_its_test_scene() {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
        let paths = TrainPaths {
            tables: root.join("recordings/tables"),
            checkpoints: root.join("checkpoints"),
            manifest: root.join("recordings/manifest.toml"),
            contract: None,
        };
        let manifest = rdb_core::Manifest::load(&paths.manifest).unwrap();
        let test_set = |name: &str| {
            let entry = manifest.scene.iter().find(|s| s.name == name).unwrap();
            entry.test_set.clone()
        };
        let mut sizes = Vec::new();
        for fold in ["eth", "hotel", "univ", "zara01", "zara02"] {
            let split = benchmark_split(fold, &paths).unwrap();
            assert!(
                split.iter().all(|s| test_set(s).as_deref() != Some(fold)),
                "{fold}: {split:?}"
            );
            // The extra UCY sequences train every fold but the one they belong to.
            for extra in ["zara03_bench", "uni_examples_bench"] {
                assert!(split.iter().any(|s| s == extra), "{fold}: {split:?}");
            }
            assert_eq!(
                split.iter().any(|s| s == "students001_bench"),
                fold != "univ",
                "students001 is UNIV's: {fold}: {split:?}"
            );
            sizes.push(split.len());
        }
        // Eight benchmark logs: seven train each fold, but univ's two sequences.
        assert_eq!(sizes, [7, 7, 6, 7, 7]);
        // The robot task's fold has no benchmark log, and so no split.
        assert!(benchmark_split("robot_acw", &paths).unwrap().is_empty());
    }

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
