use std::path::PathBuf;

use anyhow::Context;

use crate::progress::print_table;

/// Simulated recordings.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum SimulateCommand {
    /// The tabletop gripper task: training configurations and an anticlockwise test one.
    Robot(RobotArgs),
}

#[derive(Debug, clap::Args)]
pub(crate) struct RobotArgs {
    /// Output folder of the recordings.
    #[arg(long, default_value = "recordings/robot")]
    out: PathBuf,
    /// Seed of every random draw.
    #[arg(long, default_value_t = rdb_sim::SimConfig::default().seed)]
    seed: u64,
    /// Frames of the test configuration; the training ones share four times as many.
    #[arg(long, default_value_t = rdb_sim::SimConfig::default().frames)]
    frames: usize,
    /// Frames the training configurations share (default four times --frames).
    #[arg(long)]
    training_frames: Option<usize>,
    /// Camera image side in pixels.
    #[arg(long, default_value_t = rdb_sim::SimConfig::default().size)]
    size: u32,
    /// The table layouts: `paper` (four clockwise, one anticlockwise),
    /// `untied` (training orders that turn both ways) or `drawn` (sixteen
    /// such orders drawn from the seed); docs/robot.md.
    #[arg(long, default_value = "paper")]
    layouts: rdb_sim::Layouts,
    /// How many training configurations `--layouts drawn` draws (16 by
    /// default, at most 256); they share the training frames.
    #[arg(long)]
    drawn: Option<usize>,
}

impl SimulateCommand {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        let SimulateCommand::Robot(args) = self;
        if args.drawn.is_some() && args.layouts != rdb_sim::Layouts::Drawn {
            anyhow::bail!(
                "--drawn sets how many layouts `--layouts drawn` draws; the {} layouts are fixed",
                args.layouts.name()
            );
        }
        let defaults = rdb_sim::SimConfig::default();
        let sim = rdb_sim::SimConfig {
            seed: args.seed,
            frames: args.frames,
            training_frames: args.training_frames,
            size: args.size,
            layouts: args.layouts,
            drawn: args.drawn.unwrap_or(defaults.drawn),
            ..defaults
        };
        // Checked here too, to name the flags that set what is refused.
        sim.check()
            .context("checking --layouts, --drawn and --training-frames")?;
        let started = std::time::Instant::now();
        let paths = rdb_sim::simulate_all(&args.out, &sim)
            .with_context(|| format!("simulating into {}", args.out.display()))?;
        let picture = args.out.join(format!("layouts-{}.png", sim.layouts.name()));
        rdb_sim::layouts_picture(&sim)
            .save(&picture)
            .with_context(|| format!("writing {}", picture.display()))?;
        let configs = rdb_sim::configurations(&sim);
        let rows: Vec<Vec<String>> = configs
            .iter()
            .zip(&paths)
            .map(|(c, p)| {
                vec![
                    c.name.clone(),
                    c.part.name().to_string(),
                    rdb_sim::order(c, sim.size).to_string(),
                    c.frames.to_string(),
                    p.display().to_string(),
                ]
            })
            .collect();
        print_table(
            &["configuration", "part", "order", "frames", "written"],
            &rows,
        );
        println!(
            "{} layouts: in {:.0} % of the training transitions the next gear in colour order is not the next clockwise",
            sim.layouts.name(),
            100.0 * rdb_sim::untied_share(&configs, sim.size)
        );
        println!("the layouts' picture: {}", picture.display());
        println!(
            "{} recordings in {:.1} s",
            paths.len(),
            started.elapsed().as_secs_f64()
        );
        Ok(())
    }
}
