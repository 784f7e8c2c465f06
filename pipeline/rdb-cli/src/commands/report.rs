use std::path::PathBuf;

use anyhow::Context;
use rdb_core::{Task, TrainConfig};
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
    /// Print, as JSON (`schemas/rdb.Plan.json`), one unit per fold and one
    /// that merges the documents: key, upstream, inputs, outputs, done;
    /// report nothing.
    #[arg(long, conflicts_with = "documents_only")]
    plan: bool,
    /// Score every named fold, even one the run holds under the same
    /// report key (by default such a fold's results are read back).
    #[arg(long, conflicts_with_all = ["documents_only", "plan"])]
    rescore: bool,
    #[command(flatten)]
    inputs: ReportInputs,
}

/// What a report reads: the config the folds were trained with, tables, logs, checkpoints.
#[derive(Debug, clap::Args)]
pub(crate) struct ReportInputs {
    /// The task whose defaults apply: `crowd` (the ETH/UCY folds), `robot` (fold robot_acw), `robot-untied` or `robot-drawn` (docs/robot.md).
    #[arg(long, default_value = "crowd")]
    task: Task,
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
    /// Read the folds' contracts `fold-<NAME>.json` (as `rdb train
    /// --contract NAME` wrote them) instead of `fold.json`.
    #[arg(long, value_name = "NAME")]
    pub(crate) contract: Option<String>,
}

impl DataArgs {
    /// The report stage's paths, writing to `out`.
    pub(crate) fn paths(&self, out: PathBuf) -> ReportPaths {
        ReportPaths {
            tables: self.tables.clone(),
            checkpoints: self.checkpoints.clone(),
            contract: self.contract.clone(),
            logs: self.logs.clone(),
            manifest: self.manifest.clone(),
            out,
        }
    }
}

impl ReportInputs {
    /// The same inputs as arguments, for a unit of a plan.
    fn args(&self) -> Vec<String> {
        let mut args = vec!["--task".to_string(), self.task.to_string()];
        if let Some(c) = &self.config {
            args.extend(["--config".into(), c.display().to_string()]);
        }
        for s in &self.sets {
            args.extend(["--set".into(), s.clone()]);
        }
        let d = &self.data;
        for (flag, path) in [
            ("--tables", &d.tables),
            ("--logs", &d.logs),
            ("--manifest", &d.manifest),
            ("--checkpoints", &d.checkpoints),
        ] {
            args.extend([flag.to_string(), path.display().to_string()]);
        }
        if let Some(c) = &d.contract {
            args.extend(["--contract".into(), c.clone()]);
        }
        args
    }

    /// The task whose defaults the config starts from.
    pub(crate) fn task(&self) -> Task {
        self.task
    }

    /// The resolved config.
    pub(crate) fn config(&self) -> anyhow::Result<TrainConfig> {
        TrainConfig::load(self.task, self.config.as_deref(), &self.sets)
            .context("resolving the config")
    }
}

impl ReportCommand {
    /// Prints the plan: one unit per fold, then the documents' unit.
    fn print_plan(
        &self,
        folds: &[String],
        config: &TrainConfig,
        paths: &rdb_report::ReportPaths,
    ) -> anyhow::Result<()> {
        let mut units = Vec::new();
        for fold in folds {
            let mut u = rdb_report::plan::fold_unit(fold, config, paths)
                .with_context(|| format!("planning the report of fold {fold}"))?;
            u.args = self.unit_args(Some(fold));
            units.push(u);
        }
        let mut docs = rdb_report::plan::documents_unit(&paths.out, &units)
            .context("planning the run's documents")?;
        docs.args = self.unit_args(None);
        units.push(docs);
        super::print_plan(units)
    }

    /// The `rdb` arguments that report one fold, or (no fold) that merge
    /// the run's documents.
    fn unit_args(&self, fold: Option<&str>) -> Vec<String> {
        let mut args: Vec<String> = ["report", "--run", &self.run].map(String::from).to_vec();
        args.extend(["--reports".into(), self.reports.display().to_string()]);
        let Some(fold) = fold else {
            args.push("--documents-only".into());
            return args;
        };
        args.extend(["--fold".into(), fold.to_string()]);
        args.extend(self.inputs.args());
        args
    }

    pub(crate) fn run(self) -> anyhow::Result<()> {
        if self.documents_only {
            let out = self.reports.join(&self.run);
            rdb_report::write_documents(&out)
                .with_context(|| format!("rebuilding the documents of {}", out.display()))?;
            println!("Report: {}", out.join("report.html").display());
            return Ok(());
        }
        let config = self.inputs.config()?;
        let paths = self.inputs.data.paths(self.reports.join(&self.run));
        let folds: Vec<String> = match self.fold.as_slice() {
            [] => config
                .scenes
                .iter()
                .filter(|s| paths.contract_path(s).is_file())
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
        if self.plan {
            return self.print_plan(&folds, &config, &paths);
        }
        let mut rows = Vec::new();
        let best = format!("rdb@best{}", config.eval.samples);
        for fold in &folds {
            let bars = StageBars::default();
            let r = if self.rescore {
                rdb_report::report_fold(fold, self.inputs.task(), &config, &paths, &bars)?
            } else {
                let report =
                    rdb_report::report_fold_once(fold, self.inputs.task(), &config, &paths, &bars)?;
                if report.reused {
                    println!(
                        "fold {fold}: nothing it reads has changed since its report; \
                         read back (--rescore scores it again)"
                    );
                }
                report.results
            };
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
