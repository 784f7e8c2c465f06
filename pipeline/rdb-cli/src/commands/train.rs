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
    /// The task whose defaults apply: `crowd` (the ETH/UCY folds) or `robot` (fold robot_acw).
    #[arg(long, default_value = "crowd")]
    task: String,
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
    /// Score B on this scene's windows instead of the test scene's (a
    /// training scene, say, to compare).
    #[arg(long)]
    score_scene: Option<String>,
    /// Print the resolved config and exit.
    #[arg(long)]
    print_config: bool,
    /// Print, as JSON (`schemas/rdb.Plan.json`), the stages this run would
    /// train: key, upstream keys, inputs, outputs, done; train nothing.
    #[arg(long)]
    plan: bool,
}

impl TrainCommand {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        let config =
            TrainConfig::load(Task::parse(&self.task)?, self.config.as_deref(), &self.sets)
                .context("resolving the training config")?;
        if self.print_config {
            print!("{}", config.to_toml());
            return Ok(());
        }
        let paths = TrainPaths {
            tables: self.tables.clone(),
            checkpoints: self.checkpoints.clone(),
        };
        let folds: Vec<String> = if self.fold == "all" {
            config.scenes.clone()
        } else {
            vec![self.fold.clone()]
        };
        if self.plan {
            let mut units = Vec::new();
            for fold in &folds {
                units.extend(
                    rdb_train::plan_fold(fold, &config, &paths)
                        .with_context(|| format!("planning fold {fold}"))?,
                );
            }
            let plan = rdb_core::plan::Plan { units };
            println!("{}", serde_json::to_string_pretty(&plan)?);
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
            print_report(&report, &test);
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

/// The stage table; B's stages also show how they do on the test scene.
fn print_report(report: &rdb_train::FoldReport, test: &[(&str, rdb_train::BScores)]) {
    let rows: Vec<Vec<String>> = report
        .stages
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
                s.epochs.to_string(),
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
