//! `bench report`: one fold's report from its cached checkpoints, timed by phase.

use std::path::PathBuf;
use std::time::Instant;

use rdb_core::{Task, TrainConfig};

use crate::Error;

/// What `bench report` reads; the report itself goes to a temporary folder.
#[derive(Debug, Clone)]
pub struct ReportBenchConfig {
    /// The fold (test scene).
    pub fold: String,
    /// The task whose defaults the config starts from.
    pub task: Task,
    /// The config the fold was trained with.
    pub config: TrainConfig,
    /// The frame and agent tables.
    pub tables: PathBuf,
    /// The checkpoint root the fold was trained into.
    pub checkpoints: PathBuf,
    /// Scene logs.
    pub logs: PathBuf,
    /// The manifest.
    pub manifest: PathBuf,
}

/// The measured report of one fold.
#[derive(Debug, Clone)]
pub struct ReportBench {
    /// CPU model and threads.
    pub machine: String,
    /// Each phase of the fold's report and its wall seconds, then the run-wide documents.
    pub phases: Vec<(String, f64)>,
    /// Wall seconds of the whole report.
    pub seconds: f64,
    /// Agent-windows the RDB family predicted.
    pub agent_windows: usize,
    /// Their throughput, agent-windows per second of prediction.
    pub agent_windows_per_second: f64,
    /// Peak RSS of the process, MB.
    pub peak_rss_mb: f64,
}

/// Reports one fold into a temporary folder and times it.
pub fn bench_report(config: &ReportBenchConfig) -> Result<ReportBench, Error> {
    let out = tempfile::tempdir().map_err(|e| Error::Other(format!("temporary folder: {e}")))?;
    let paths = rdb_report::ReportPaths {
        tables: config.tables.clone(),
        checkpoints: config.checkpoints.clone(),
        contract: None,
        logs: config.logs.clone(),
        manifest: config.manifest.clone(),
        out: out.path().join("bench"),
    };
    let started = Instant::now();
    let r = rdb_report::report_fold(&config.fold, config.task, &config.config, &paths, &Quiet)?;
    let seconds = started.elapsed().as_secs_f64();
    let mut phases = r.phases.clone();
    phases.push(("run-wide documents".to_string(), seconds - r.seconds));
    Ok(ReportBench {
        machine: crate::machine(),
        phases,
        seconds,
        agent_windows: r.predict_agent_windows,
        agent_windows_per_second: r.predict_agent_windows_per_second,
        peak_rss_mb: crate::train::peak_rss_mb(),
    })
}

/// No progress bars in a benchmark.
struct Quiet;

impl rdb_report::Reporter for Quiet {}
