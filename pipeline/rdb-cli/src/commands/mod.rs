//! One file per subcommand.

mod bench;
mod clahe;
mod frames;
mod ingest;
mod probe;
mod report;
mod simulate;
mod train;
mod transfer;

use clap::{Parser, Subcommand};
use std::io::Write;

/// RDB trajectory prediction pipeline over MCAP logs.
#[derive(Debug, Parser)]
#[command(name = "rdb", version, about)]
pub(crate) struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Turn scene folders and robot recordings into scene logs (recordings/mcap).
    Ingest(ingest::IngestCommand),
    /// Turn scene logs into 64x64 CLAHE frame tables and agent tables (recordings/tables).
    Frames(frames::FramesCommand),
    /// Train R, D and B on a leave-one-out fold, each stage cached (checkpoints/).
    Train(train::TrainCommand),
    /// Predict and score trained folds: review logs, metrics.json, figures, report.md/html (reports/).
    Report(report::ReportCommand),
    /// The transfer experiment (Table III): B from one task predicts the other (reports/).
    Transfer(transfer::TransferCommand),
    /// Probe a trained fold: does l_t or h_t hold where the agent goes (reports/<run>/probe/).
    Probe(probe::ProbeCommand),
    /// Write simulated recordings.
    #[command(subcommand)]
    Simulate(simulate::SimulateCommand),
    /// Apply the pipeline's CLAHE to an image file (for comparison with other tools).
    Clahe(clahe::ClaheCommand),
    /// Benchmarks that print a table.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// Prints a command's `--plan` (`schemas/rdb.Plan.json`). A reader that
/// stops early (`rdb train --plan | head`) is not an error: the plan is
/// for other programs to read as far as they like.
fn print_plan(units: Vec<rdb_core::plan::Unit>) -> anyhow::Result<()> {
    let plan = rdb_core::plan::Plan { units };
    let text = serde_json::to_string_pretty(&plan)?;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

impl Cli {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        match self.command {
            Command::Ingest(c) => c.run(),
            Command::Frames(c) => c.run(),
            Command::Simulate(c) => c.run(),
            Command::Train(c) => c.run(),
            Command::Report(c) => c.run(),
            Command::Transfer(c) => c.run(),
            Command::Probe(c) => c.run(),
            Command::Clahe(c) => c.run(),
            Command::Bench(c) => c.run(),
        }
    }
}

/// CLAHE flags shared by `frames`, `clahe` and `bench`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct ClaheArgs {
    /// CLAHE clip limit (OpenCV's clipLimit).
    #[arg(long, default_value_t = rdb_frames::ClaheParams::default().clip_limit)]
    clip_limit: f64,
    /// CLAHE tile grid, tiles across and down (OpenCV's tileGridSize).
    #[arg(long, default_value_t = rdb_frames::ClaheParams::default().tiles.0)]
    tiles: usize,
}

impl ClaheArgs {
    fn params(&self) -> anyhow::Result<rdb_frames::ClaheParams> {
        anyhow::ensure!(self.tiles > 0, "--tiles must be at least 1");
        anyhow::ensure!(self.clip_limit >= 0.0, "--clip-limit must not be negative");
        Ok(rdb_frames::ClaheParams {
            clip_limit: self.clip_limit,
            tiles: (self.tiles, self.tiles),
        })
    }

    /// The same settings as arguments, for a unit of a plan.
    fn args(&self) -> Vec<String> {
        vec![
            "--clip-limit".into(),
            self.clip_limit.to_string(),
            "--tiles".into(),
            self.tiles.to_string(),
        ]
    }
}
