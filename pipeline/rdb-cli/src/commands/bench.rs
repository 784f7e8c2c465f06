use std::path::PathBuf;

use super::ClaheArgs;
use crate::progress::print_table;

/// Benchmarks.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum BenchCommand {
    /// Render, decode, resize, CLAHE and table writing, with OpenCV's CLAHE beside ours.
    Ingest(IngestBenchArgs),
    /// One training step of R, D and B, with PyTorch's beside ours.
    Train(TrainBenchArgs),
    /// One fold's report from its checkpoints, by phase, with prediction throughput.
    Report(ReportBenchArgs),
}

#[derive(Debug, clap::Args)]
pub(crate) struct ReportBenchArgs {
    /// The fold to report (trained first if its checkpoints are missing).
    #[arg(long, default_value = "zara01")]
    fold: String,
    #[command(flatten)]
    inputs: super::report::ReportInputs,
}

#[derive(Debug, clap::Args)]
pub(crate) struct TrainBenchArgs {
    /// Steps per measurement (after one warm-up step).
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// The Python interpreter with torch, for PyTorch's side.
    #[arg(long, default_value = "python3")]
    python: String,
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
        let args = match self {
            BenchCommand::Ingest(args) => args,
            BenchCommand::Train(args) => return bench_train(&args),
            BenchCommand::Report(args) => return bench_report(args),
        };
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

fn bench_train(args: &TrainBenchArgs) -> anyhow::Result<()> {
    let rows = rdb_bench::bench_train(args.steps, &args.python)?;
    println!(
        "backend: {}, {} threads; {} steps each after a warm-up",
        rdb_models::BACKEND,
        rayon::current_num_threads(),
        args.steps
    );
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let ours = r.seconds_per_step;
            let mut row = vec![
                r.module.clone(),
                r.batch.to_string(),
                format!("{:.3}", ours),
                format!("{:.0}", r.batch as f64 / ours),
                format!("{:.0}", ours * r.steps_per_epoch as f64),
                format!("{:.0}", r.peak_rss_mb),
            ];
            match &r.torch {
                Ok((t, rss, version)) => row.extend([
                    format!("{t:.3}"),
                    format!("{:.0}", r.batch as f64 / t),
                    format!("{:.0}", rss),
                    format!("{:.2}x", ours / t),
                    format!("torch {version}"),
                ]),
                Err(why) => {
                    row.extend(["-".into(), "-".into(), "-".into(), "-".into(), why.clone()])
                }
            }
            row
        })
        .collect();
    print_table(
        &[
            "module",
            "batch",
            "s/step",
            "samples/s",
            "epoch s (est.)",
            "peak MB",
            "torch s/step",
            "torch samples/s",
            "torch peak MB",
            "ours/torch",
            "note",
        ],
        &table,
    );
    Ok(())
}

fn bench_report(args: ReportBenchArgs) -> anyhow::Result<()> {
    // The benchmark writes into a temporary folder of its own.
    let paths = args.inputs.data.paths(std::path::PathBuf::new());
    let r = rdb_bench::bench_report(&rdb_bench::ReportBenchConfig {
        fold: args.fold.clone(),
        task: args.inputs.task(),
        config: args.inputs.config()?,
        tables: paths.tables,
        checkpoints: paths.checkpoints,
        logs: paths.logs,
        manifest: paths.manifest,
    })?;
    println!("machine: {}; fold {}", r.machine, args.fold);
    let mut rows: Vec<Vec<String>> = r
        .phases
        .iter()
        .map(|(name, s)| vec![name.clone(), format!("{s:.1}")])
        .collect();
    rows.push(vec![
        "whole report".to_string(),
        format!("{:.1}", r.seconds),
    ]);
    print_table(&["phase", "seconds"], &rows);
    println!(
        "prediction: {} agent-windows (every B variant, both protocols, {} samples + 1 mean each) at {:.0} agent-windows/s; peak RSS {:.0} MB",
        r.agent_windows,
        args.inputs.config()?.eval.samples,
        r.agent_windows_per_second,
        r.peak_rss_mb
    );
    Ok(())
}
