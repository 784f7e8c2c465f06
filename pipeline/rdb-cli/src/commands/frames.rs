use std::path::PathBuf;

use anyhow::Context;
use rayon::prelude::*;

use super::ClaheArgs;
use crate::progress::{bar, print_table};

/// Build frame and agent tables from scene logs.
#[derive(Debug, clap::Args)]
pub(crate) struct FramesCommand {
    /// Scene logs to convert (default: every .mcap in --logs).
    logs_to_convert: Vec<PathBuf>,
    /// Folder of scene logs.
    #[arg(long, default_value = "recordings/mcap")]
    logs: PathBuf,
    /// Output folder of the tables.
    #[arg(long, default_value = "recordings/tables")]
    out: PathBuf,
    #[command(flatten)]
    clahe: ClaheArgs,
    /// Print, as JSON (`schemas/rdb.Plan.json`), one unit per log: key,
    /// inputs, outputs, done; build nothing.
    #[arg(long)]
    plan: bool,
}

impl FramesCommand {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        let config = rdb_frames::FramesConfig {
            clahe: self.clahe.params()?,
        };
        let mut logs = self.logs_to_convert.clone();
        if logs.is_empty() {
            let entries = std::fs::read_dir(&self.logs).with_context(|| {
                format!(
                    "listing scene logs in {} (run `rdb ingest` first)",
                    self.logs.display()
                )
            })?;
            logs = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
                .collect();
            logs.sort();
        }
        anyhow::ensure!(!logs.is_empty(), "no scene logs in {}", self.logs.display());
        if self.plan {
            let units = logs
                .iter()
                .map(|log| {
                    rdb_frames::plan_log(log, &self.out, &config, self.unit_args(log))
                        .with_context(|| format!("planning tables of {}", log.display()))
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            return super::print_plan(units);
        }
        let progress = bar(logs.len(), "frames");
        let started = std::time::Instant::now();
        let results: Vec<anyhow::Result<rdb_frames::FramesSummary>> = logs
            .par_iter()
            .map(|log| {
                let r = rdb_frames::build_tables(log, &self.out, &config)
                    .with_context(|| format!("building tables from {}", log.display()));
                progress.inc(1);
                r
            })
            .collect();
        progress.finish_and_clear();
        let (done, failed): (Vec<_>, Vec<_>) = results.into_iter().partition(|r| r.is_ok());
        let rows: Vec<Vec<String>> = done
            .into_iter()
            .flatten()
            .map(|s| {
                vec![
                    s.name,
                    s.frames.to_string(),
                    s.agent_rows.to_string(),
                    format!("{:.1}", s.seconds),
                    s.frames_path.display().to_string(),
                ]
            })
            .collect();
        print_table(
            &["log", "frames", "agent rows", "seconds", "written"],
            &rows,
        );
        println!(
            "{} logs in {:.1} s (CLAHE clip {} on {}x{} tiles)",
            rows.len(),
            started.elapsed().as_secs_f64(),
            config.clahe.clip_limit,
            config.clahe.tiles.0,
            config.clahe.tiles.1
        );
        if let Some(Err(e)) = failed.into_iter().next() {
            return Err(e);
        }
        Ok(())
    }
}

impl FramesCommand {
    /// The `rdb` arguments that build the tables of the one log `log`.
    fn unit_args(&self, log: &std::path::Path) -> Vec<String> {
        let mut args = vec!["frames".to_string(), log.display().to_string()];
        args.extend(["--out".into(), self.out.display().to_string()]);
        args.extend(self.clahe.args());
        args
    }
}
