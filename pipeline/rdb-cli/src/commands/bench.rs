use std::path::PathBuf;

use super::ClaheArgs;
use crate::progress::print_table;

/// Benchmarks.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum BenchCommand {
    /// Render, decode, resize, CLAHE and table writing, with OpenCV's CLAHE beside ours.
    Ingest(IngestBenchArgs),
}

#[derive(Debug, clap::Args)]
pub(crate) struct IngestBenchArgs {
    /// The scene folder to benchmark on.
    #[arg(long, default_value = "recordings/eth_ucy/hotel")]
    scene_dir: PathBuf,
    /// Frames per measurement.
    #[arg(long, default_value_t = 400)]
    frames: usize,
    /// The Python interpreter with opencv-python-headless, for OpenCV's CLAHE.
    #[arg(long, default_value = "python3")]
    python: String,
    #[command(flatten)]
    clahe: ClaheArgs,
}

impl BenchCommand {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        let BenchCommand::Ingest(args) = self;
        let config = rdb_bench::IngestBenchConfig {
            scene_dir: args.scene_dir,
            frames: args.frames,
            clahe: args.clahe.params()?,
            python: args.python,
        };
        let report = rdb_bench::bench_ingest(&config)?;
        println!("machine: {}", report.machine);
        let rows: Vec<Vec<String>> = report
            .rows
            .iter()
            .map(|r| {
                vec![
                    r.step.clone(),
                    r.frames.to_string(),
                    if r.seconds.is_nan() {
                        "-".to_string()
                    } else {
                        format!("{:.3}", r.seconds)
                    },
                    if r.seconds.is_nan() {
                        "-".to_string()
                    } else {
                        format!("{:.0}", r.frames as f64 / r.seconds)
                    },
                    r.note.clone(),
                ]
            })
            .collect();
        print_table(&["step", "frames", "seconds", "frames/s", "note"], &rows);
        Ok(())
    }
}
