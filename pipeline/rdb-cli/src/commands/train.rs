use std::path::PathBuf;

use anyhow::Context;
use rdb_core::{Task, TrainConfig};
use rdb_train::{Outcome, TrainPaths};

use crate::progress::{StageBars, print_table};

/// Train one fold: R, R adapted to the test scene, D, then B.
#[derive(Debug, clap::Args)]
pub(crate) struct TrainCommand {
    /// The test scene of the leave-one-out fold, or `all` for every fold.
    #[arg(long, default_value = "zara01")]
    fold: String,
    /// The task whose defaults apply: `crowd` (the ETH/UCY folds), `robot` (fold robot_acw), `robot-untied` or `robot-drawn` (docs/robot.md).
    #[arg(long, default_value = "crowd")]
    task: Task,
    /// A TOML file overriding the task's default config.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one setting: `--set r.epochs=2` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Retrain from this stage on (r, r_adapt, d, b), even if cached.
    #[arg(long)]
    force: Option<rdb_train::Stage>,
    /// Folder of the frame and agent tables.
    #[arg(long, default_value = "recordings/tables")]
    tables: PathBuf,
    /// Checkpoint root.
    #[arg(long, default_value = "checkpoints")]
    checkpoints: PathBuf,
    /// The recordings manifest: its benchmark logs outside the fold's test
    /// set are the split the benchmark protocol's Bs train on, in metres.
    #[arg(long, default_value = "recordings/manifest.toml")]
    manifest: PathBuf,
    /// Score B on this scene's windows instead of the test scene's (a
    /// training scene, say, to compare).
    #[arg(long)]
    score_scene: Option<String>,
    /// Name the fold's contract `fold-<NAME>.json` instead of `fold.json`:
    /// a sweep's configs share the checkpoint root, each with its own.
    #[arg(long, value_name = "NAME")]
    contract: Option<String>,
    /// Print the resolved config and exit.
    #[arg(long)]
    print_config: bool,
    /// Print, as JSON (`schemas/rdb.Plan.json`), the stages this run would
    /// train: key, upstream keys, inputs, outputs, done; train nothing.
    #[arg(long, conflicts_with_all = ["stage", "force"])]
    plan: bool,
    /// Train only this stage of the fold (`r`, `r_adapt`, `d`, `b_s_l`,
    /// ... as `--plan` names them), whose upstream stages must be trained.
    #[arg(long, conflicts_with = "force")]
    stage: Option<String>,
}

impl TrainCommand {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        let config = TrainConfig::load(self.task, self.config.as_deref(), &self.sets)
            .context("resolving the training config")?;
        if self.print_config {
            print!("{}", config.to_toml());
            return Ok(());
        }
        let paths = TrainPaths {
            tables: self.tables.clone(),
            checkpoints: self.checkpoints.clone(),
            manifest: self.manifest.clone(),
            contract: self.contract.clone(),
        };
        let folds: Vec<String> = if self.fold == "all" {
            config.scenes.clone()
        } else {
            vec![self.fold.clone()]
        };
        if self.plan {
            let mut units = Vec::new();
            for fold in &folds {
                let planned = rdb_train::plan_fold(fold, &config, &paths)
                    .with_context(|| format!("planning fold {fold}"))?;
                units.extend(planned.into_iter().map(|mut u| {
                    u.args = self.unit_args(fold, u.stage.as_deref());
                    u
                }));
            }
            return super::print_plan(units);
        }
        if let Some(stage) = &self.stage {
            for fold in &folds {
                let bars = StageBars::default();
                let reports = rdb_train::train_stage(fold, &config, &paths, stage, &bars)
                    .with_context(|| format!("training stage {stage} of fold {fold}"))?;
                print_stages(&reports, &[]);
            }
            return Ok(());
        }
        for fold in folds {
            let started = std::time::Instant::now();
            let bars = StageBars::default();
            let report = rdb_train::train_fold(&fold, &config, &paths, self.force, &bars)
                .with_context(|| format!("training fold {fold}"))?;
            let scene = self.score_scene.as_deref().unwrap_or(&fold);
            let test = rdb_train::test_scores(scene, &config, &paths, &report.models)
                .with_context(|| format!("scoring fold {fold}'s B on scene {scene}"))?;
            print_stages(&report.stages, &test);
            println!(
                "fold {} in {:.1} s on the {} backend",
                report.fold,
                started.elapsed().as_secs_f64(),
                rdb_models::BACKEND
            );
        }
        Ok(())
    }
}

impl TrainCommand {
    /// The `rdb` arguments that run one unit of this command's plan: one
    /// stage of `fold`, or (no stage) the whole fold, which then only
    /// writes its contract.
    fn unit_args(&self, fold: &str, stage: Option<&str>) -> Vec<String> {
        let mut args = vec!["train".to_string(), "--fold".into(), fold.into()];
        args.extend(["--task".into(), self.task.to_string()]);
        if let Some(c) = &self.config {
            args.extend(["--config".into(), c.display().to_string()]);
        }
        for s in &self.sets {
            args.extend(["--set".into(), s.clone()]);
        }
        args.extend(["--tables".into(), self.tables.display().to_string()]);
        args.extend([
            "--checkpoints".into(),
            self.checkpoints.display().to_string(),
        ]);
        args.extend(["--manifest".into(), self.manifest.display().to_string()]);
        if let Some(c) = &self.contract {
            args.extend(["--contract".into(), c.clone()]);
        }
        if let Some(stage) = stage {
            args.extend(["--stage".into(), stage.into()]);
        }
        args
    }
}

/// The stage table; B's stages also show how they do on the test scene.
fn print_stages(stages: &[rdb_train::StageReport], test: &[(&str, rdb_train::BScores)]) {
    let rows: Vec<Vec<String>> = stages
        .iter()
        .map(|s| {
            let scores = test.iter().find(|(stage, _)| *stage == s.stage);
            let cell = |f: fn(&rdb_train::BScores) -> String| {
                scores.map(|(_, t)| f(t)).unwrap_or_default()
            };
            vec![
                s.stage.clone(),
                match s.outcome {
                    Outcome::Cached => "cached".to_string(),
                    Outcome::Resumed { from_epoch } => {
                        format!("resumed at epoch {}", from_epoch + 1)
                    }
                    Outcome::Trained => "trained".to_string(),
                },
                if s.kept_epoch == s.epochs {
                    s.epochs.to_string()
                } else {
                    format!("{} (kept {})", s.epochs, s.kept_epoch)
                },
                format!("{:.4}", s.final_loss),
                cell(|t| format!("{:.4}", t.nll)),
                cell(|t| format!("{:.5}", t.step_error)),
                cell(|t| {
                    t.scene_activity
                        .map(|a| format!("{:.0} %", a * 100.0))
                        .unwrap_or_default()
                }),
                format!("{:.1}", s.seconds),
                s.dir.display().to_string(),
            ]
        })
        .collect();
    print_table(
        &[
            "stage",
            "outcome",
            "epochs",
            "final loss",
            "test nll",
            "test step error",
            "scene units firing",
            "seconds",
            "checkpoint",
        ],
        &rows,
    );
}
