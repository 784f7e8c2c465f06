use std::path::PathBuf;

use anyhow::Context;
use rdb_core::{Contract, Task, TrainConfig};
use rdb_report::ReportPaths;

use crate::progress::{StageBars, print_table};

/// Predict and score trained folds; write review logs, metrics.json, figures and the report.
#[derive(Debug, clap::Args)]
pub(crate) struct ReportCommand {
    /// Folds (test scenes) to report, or `all`; by default every trained fold (one with a `fold.json`).
    #[arg(long, value_delimiter = ',')]
    fold: Vec<String>,
    /// The run's name: outputs go to `<reports>/<run>`.
    #[arg(long, default_value = "default")]
    run: String,
    /// Reports root.
    #[arg(long, default_value = "reports")]
    reports: PathBuf,
    /// Only rebuild metrics.json, report.md/html and the run-wide figures from the run's fold files.
    #[arg(long)]
    documents_only: bool,
    #[command(flatten)]
    inputs: ReportInputs,
}

/// What a report reads: the config the folds were trained with, tables, logs, checkpoints.
#[derive(Debug, clap::Args)]
pub(crate) struct ReportInputs {
    /// The task whose defaults apply: `crowd` (the ETH/UCY folds) or `robot` (fold robot_acw).
    #[arg(long, default_value = "crowd")]
    task: String,
    /// A TOML file overriding the task's default config (the one the folds were trained with).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one setting: `--set eval.samples=5` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    #[command(flatten)]
    pub(crate) data: DataArgs,
}

/// Where the report stages read: tables, logs, manifest, checkpoints.
#[derive(Debug, clap::Args)]
pub(crate) struct DataArgs {
    /// Folder of the frame and agent tables.
    #[arg(long, default_value = "recordings/tables")]
    tables: PathBuf,
    /// Folder of the scene logs.
    #[arg(long, default_value = "recordings/mcap")]
    logs: PathBuf,
    /// The manifest naming each benchmark log's test set.
    #[arg(long, default_value = "recordings/manifest.toml")]
    manifest: PathBuf,
    /// Checkpoint root, as `rdb train` wrote it (read only).
    #[arg(long, default_value = "checkpoints")]
    pub(crate) checkpoints: PathBuf,
}

impl DataArgs {
    /// The report stage's paths, writing to `out`.
    pub(crate) fn paths(&self, out: PathBuf) -> ReportPaths {
        ReportPaths {
            tables: self.tables.clone(),
            checkpoints: self.checkpoints.clone(),
            logs: self.logs.clone(),
            manifest: self.manifest.clone(),
            out,
        }
    }
}

impl ReportInputs {
    /// The resolved config.
    pub(crate) fn config(&self) -> anyhow::Result<TrainConfig> {
        TrainConfig::load(Task::parse(&self.task)?, self.config.as_deref(), &self.sets)
            .context("resolving the config")
    }
}

impl ReportCommand {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        if self.documents_only {
            let out = self.reports.join(&self.run);
            rdb_report::write_documents(&out)
                .with_context(|| format!("rebuilding the documents of {}", out.display()))?;
            println!("Report: {}", out.join("report.html").display());
            return Ok(());
        }
        let config = self.inputs.config()?;
        let folds: Vec<String> = match self.fold.as_slice() {
            [] => config
                .scenes
                .iter()
                .filter(|s| {
                    Contract::Fold
                        .path(&self.inputs.data.checkpoints, s)
                        .is_file()
                })
                .cloned()
                .collect(),
            [all] if all == "all" => config.scenes.clone(),
            some => some.to_vec(),
        };
        anyhow::ensure!(
            !folds.is_empty(),
            "no trained fold under {} (run `just train` first, or pass --fold)",
            self.inputs.data.checkpoints.display()
        );
        let paths = self.inputs.data.paths(self.reports.join(&self.run));
        let mut rows = Vec::new();
        let best = format!("rdb@best{}", config.eval.samples);
        for fold in &folds {
            let bars = StageBars::default();
            let r = rdb_report::report_fold(fold, &config, &paths, &bars)?;
            for (protocol, models) in &r.metrics {
                let h = protocol.max_horizon();
                let cell = |model: &str| {
                    models
                        .get(model)
                        .and_then(|m| m.get(&h))
                        .map_or("-".to_string(), |s| format!("{:.3}/{:.3}", s.ade, s.fde))
                };
                rows.push(vec![
                    fold.clone(),
                    protocol.to_string(),
                    h.to_string(),
                    cell("rdb"),
                    cell("rdb@mean"),
                    cell(&best),
                    cell("b_lstm"),
                    cell("const_vel"),
                    format!("{:.0}", r.predict_agent_windows_per_second),
                    format!("{:.1}", r.seconds),
                ]);
            }
        }
        print_table(
            &[
                "fold",
                "protocol",
                "steps",
                "rdb",
                "rdb@mean",
                &best,
                "b_lstm",
                "const_vel",
                "agent-win/s",
                "seconds",
            ],
            &rows,
        );
        println!(
            "ADE / FDE. Report: {}, metrics: {}, review logs: {}",
            paths.out.join("report.html").display(),
            paths.out.join("metrics.json").display(),
            paths.out.join("review").display()
        );
        Ok(())
    }
}
