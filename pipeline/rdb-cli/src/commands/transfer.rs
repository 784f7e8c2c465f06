use std::path::PathBuf;

use anyhow::Context;
use rdb_core::{Task, TrainConfig};
use rdb_report::{TransferRow, TransferTask};
use rdb_train::TrainPaths;

use super::report::DataArgs;
use crate::progress::{StageBars, print_table};

/// The transfer experiment (Table III): B from one task predicts the other.
/// Trains what its rows need through the train stage, then reports them.
#[derive(Debug, clap::Args)]
pub(crate) struct TransferCommand {
    /// Target task: `robot` (crowd to robot), `crowd` (robot to crowd) or `both`.
    #[arg(long, value_enum, default_value_t = Target::Both)]
    to: Target,
    /// The crowd fold: its B is the crowd source, its test scene the crowd target.
    #[arg(long, default_value = "zara01")]
    crowd_fold: String,
    /// Rows of the table to run (comma-separated); all by default.
    #[arg(long, value_delimiter = ',')]
    rows: Vec<String>,
    /// A TOML file overriding the crowd task's default config.
    #[arg(long)]
    crowd_config: Option<PathBuf>,
    /// The robot task: `robot` (the paper's layouts), `robot-untied` or `robot-drawn`.
    #[arg(long, default_value = "robot")]
    robot_task: Task,
    /// A TOML file overriding the robot task's default config.
    #[arg(long)]
    robot_config: Option<PathBuf>,
    /// Override one setting of both tasks' configs: `--set eval.samples=5` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// The run's name: outputs go to `<reports>/<run>`.
    #[arg(long, default_value = "default")]
    run: String,
    /// Reports root.
    #[arg(long, default_value = "reports")]
    reports: PathBuf,
    #[command(flatten)]
    data: DataArgs,
}

/// Which way a transfer run goes: the task its source Bs are scored on.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Target {
    /// Crowd Bs predict the robot's test configuration.
    Robot,
    /// Robot Bs predict the crowd fold's test scene.
    Crowd,
    /// Both directions.
    Both,
}

impl TransferCommand {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        let task = |name: Task, fold: String, file: &Option<PathBuf>| -> anyhow::Result<_> {
            let config = TrainConfig::load(name, file.as_deref(), &self.sets)
                .with_context(|| format!("resolving the {name} config"))?;
            Ok(TransferTask {
                task: name,
                fold,
                config,
            })
        };
        let crowd = task(Task::Crowd, self.crowd_fold.clone(), &self.crowd_config)?;
        let robot_config = task(self.robot_task, String::new(), &self.robot_config)?;
        // The robot fold is the task's test configuration, its last scene.
        let robot = TransferTask {
            fold: robot_config
                .config
                .scenes
                .last()
                .cloned()
                .context("the robot config lists no scenes")?,
            ..robot_config
        };
        let directions: Vec<(&TransferTask, &TransferTask)> = match self.to {
            Target::Robot => vec![(&crowd, &robot)],
            Target::Crowd => vec![(&robot, &crowd)],
            Target::Both => vec![(&crowd, &robot), (&robot, &crowd)],
        };
        // Parsed here, not by clap, so that a bad name is one line of error.
        let rows = if self.rows.is_empty() {
            TransferRow::ALL.to_vec()
        } else {
            self.rows
                .iter()
                .map(|r| {
                    r.parse()
                        .map_err(|e| anyhow::anyhow!("transfer row {r:?}: {e}"))
                })
                .collect::<anyhow::Result<_>>()?
        };
        let paths = self.data.paths(self.reports.join(&self.run));
        let train = TrainPaths {
            tables: paths.tables.clone(),
            checkpoints: paths.checkpoints.clone(),
            manifest: paths.manifest.clone(),
            contract: None,
        };
        let mut table = Vec::new();
        for (source, target) in directions {
            let bars = StageBars::default();
            rdb_train::train_fold(&source.fold, &source.config, &train, None, &bars)?;
            rdb_train::train_fold(&target.fold, &target.config, &train, None, &bars)?;
            for config in rdb_report::scene_module_configs(source, target, &rows) {
                rdb_train::train_scene_modules(&target.fold, &config, &train, &bars)?;
            }
            let r = rdb_report::transfer(source, target, &rows, &paths, &bars)
                .with_context(|| format!("transfer from {} to {}", source.task, target.task))?;
            let h = r.horizon();
            for row in TransferRow::ALL.map(TransferRow::name) {
                if !r.metrics.contains_key(row) {
                    continue;
                }
                let cell = |name: &str| {
                    r.metrics
                        .get(name)
                        .and_then(|m| m.get(&h))
                        .map_or("-".to_string(), |s| format!("{:.3}/{:.3}", s.ade, s.fde))
                };
                table.push(vec![
                    format!("{} -> {}", r.source, r.target),
                    row.to_string(),
                    h.to_string(),
                    cell(row),
                    cell(&format!("{row}@mean")),
                ]);
            }
            println!("{} -> {} in {:.1} s", r.source, r.target, r.seconds);
        }
        print_table(
            &["direction", "row", "steps", "one rollout", "single"],
            &table,
        );
        println!(
            "ADE / FDE. Report: {}, metrics: {} (protocol transfer)",
            paths.out.join("report.html").display(),
            paths.out.join("metrics.json").display()
        );
        Ok(())
    }
}
