use std::path::PathBuf;

use anyhow::Context;
use rayon::prelude::*;
use rdb_core::{Manifest, RecordingEntry, SceneEntry};
use rdb_ingest::{IngestOutputs, IngestSummary, Job};

use crate::progress::{bar, print_table};

/// Ingest every source of the manifest, or one scene folder or recording.
#[derive(Debug, clap::Args)]
pub(crate) struct IngestCommand {
    /// Recordings manifest (used when no --scene-dir or --recording is given).
    #[arg(long, default_value = "recordings/manifest.toml")]
    manifest: PathBuf,
    /// One scene folder to ingest (ETH/UCY layout, optional scene.toml).
    #[arg(long, conflicts_with = "recording", requires = "name")]
    scene_dir: Option<PathBuf>,
    /// One MCAP recording to ingest (camera and position channels).
    #[arg(long, requires = "name")]
    recording: Option<PathBuf>,
    /// Name of the log written for --scene-dir or --recording.
    #[arg(long)]
    name: Option<String>,
    /// Annotation file in the scene folder (overrides scene.toml).
    #[arg(long, requires = "scene_dir")]
    annotation: Option<String>,
    /// A real video of the scene: its annotated frames are decoded with ffmpeg.
    #[arg(long, requires = "scene_dir")]
    video: Option<PathBuf>,
    /// Camera topic of --recording (default: camera_topic of a scene.toml beside it).
    #[arg(long, requires = "recording")]
    camera_topic: Option<String>,
    /// Position topic of --recording (default: position_topic of a scene.toml beside it).
    #[arg(long, requires = "recording")]
    position_topic: Option<String>,
    /// Evaluation protocol the log serves (paper, benchmark, robot).
    #[arg(long, default_value = "paper")]
    protocol: rdb_core::Protocol,
    /// Folder of scene logs.
    #[arg(long, default_value = "recordings/mcap")]
    logs: PathBuf,
    /// Folder of trajectory pictures.
    #[arg(long, default_value = "reports/ingest")]
    pictures: PathBuf,
    /// Ingest only these entries of the manifest (repeatable).
    #[arg(long, conflicts_with_all = ["scene_dir", "recording"])]
    entry: Vec<String>,
    /// Print, as JSON (`schemas/rdb.Plan.json`), one unit per manifest
    /// entry: key, inputs, outputs, done; ingest nothing.
    #[arg(long, conflicts_with_all = ["scene_dir", "recording"])]
    plan: bool,
}

impl IngestCommand {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        let outputs = IngestOutputs {
            logs: self.logs.clone(),
            pictures: self.pictures.clone(),
        };
        let jobs = match (&self.scene_dir, &self.recording, &self.name) {
            (Some(dir), _, Some(name)) => {
                let overrides = rdb_ingest::SceneOverrides {
                    annotation: self.annotation.clone(),
                    video: self.video.clone(),
                };
                let s =
                    rdb_ingest::ingest_scene_dir(dir, name, &overrides, self.protocol, &outputs)
                        .with_context(|| format!("ingesting scene folder {}", dir.display()))?;
                print_summary(&[s]);
                return Ok(());
            }
            (None, Some(path), Some(name)) => {
                let topics = rdb_ingest::RecordingTopics::resolve(
                    path,
                    self.camera_topic.clone(),
                    self.position_topic.clone(),
                )?;
                vec![Job::Recording(RecordingEntry {
                    name: name.clone(),
                    path: path.clone(),
                    camera_topic: topics.camera,
                    position_topic: topics.position,
                    protocol: self.protocol,
                })]
            }
            _ => self.manifest_jobs()?,
        };
        if self.plan {
            let units = jobs
                .iter()
                .map(|job| {
                    job.unit(&outputs, self.unit_args(job.name()))
                        .with_context(|| format!("planning {}", describe(job)))
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            return super::print_plan(units);
        }
        let progress = bar(jobs.len(), "ingest");
        let started = std::time::Instant::now();
        let results: Vec<anyhow::Result<IngestSummary>> = jobs
            .par_iter()
            .map(|job| {
                let r = job
                    .run(&outputs)
                    .with_context(|| format!("ingesting {}", describe(job)));
                progress.inc(1);
                progress.set_message(job.name().to_string());
                r
            })
            .collect();
        progress.finish_and_clear();
        let mut done = Vec::new();
        let mut failed = Vec::new();
        for r in results {
            match r {
                Ok(s) => done.push(s),
                Err(e) => failed.push(e),
            }
        }
        print_summary(&done);
        println!(
            "{} logs in {:.1} s",
            done.len(),
            started.elapsed().as_secs_f64()
        );
        if let Some(first) = failed.into_iter().next() {
            return Err(first);
        }
        Ok(())
    }
}

impl IngestCommand {
    /// The manifest's jobs, or the entries asked for with `--entry`.
    fn manifest_jobs(&self) -> anyhow::Result<Vec<Job>> {
        let manifest = Manifest::load(&self.manifest)
            .with_context(|| format!("reading manifest {}", self.manifest.display()))?;
        let mut jobs = rdb_ingest::jobs(&manifest);
        if !self.entry.is_empty() {
            if let Some(unknown) = self
                .entry
                .iter()
                .find(|e| jobs.iter().all(|j| j.name() != *e))
            {
                anyhow::bail!(
                    "manifest {} has no entry {unknown:?}",
                    self.manifest.display()
                );
            }
            jobs.retain(|j| self.entry.iter().any(|e| e == j.name()));
        }
        Ok(jobs)
    }

    /// The `rdb` arguments that ingest the one entry `name`.
    fn unit_args(&self, name: &str) -> Vec<String> {
        [
            "ingest",
            "--manifest",
            &self.manifest.display().to_string(),
            "--entry",
            name,
            "--logs",
            &self.logs.display().to_string(),
            "--pictures",
            &self.pictures.display().to_string(),
        ]
        .map(String::from)
        .to_vec()
    }
}

fn describe(job: &Job) -> String {
    match job {
        Job::Scene(SceneEntry { name, dir, .. }) => format!("{name} from {}", dir.display()),
        Job::Recording(RecordingEntry { name, path, .. }) => {
            format!("{name} from {}", path.display())
        }
    }
}

fn print_summary(done: &[IngestSummary]) {
    let rows: Vec<Vec<String>> = done
        .iter()
        .map(|s| {
            vec![
                s.name.clone(),
                s.frames.to_string(),
                s.agents.to_string(),
                s.observations.to_string(),
                format!("{:?}", s.frames_source).to_lowercase(),
                format!("{:.1}", s.seconds),
                s.log.display().to_string(),
            ]
        })
        .collect();
    print_table(
        &[
            "log",
            "frames",
            "agents",
            "observations",
            "frames from",
            "seconds",
            "written",
        ],
        &rows,
    );
}
