//! Ingest: scene folders, videos and robot MCAP recordings into scene logs.
//!
//! Each source becomes `recordings/mcap/<name>.mcap` with the channels of
//! PIPELINE.md, and a picture of every trajectory over the reference frame
//! (`reports/ingest/<name>.png`). Both are written atomically.

pub mod annotations;
mod error;
mod plot;
mod render;
mod robot;
mod scene_dir;
pub mod video;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use image::RgbImage;
use rayon::prelude::*;
use rdb_core::plan::{Unit, UnitKind};
use rdb_core::{
    AgentState, AgentStates, FramesSource, Manifest, Protocol, RecordingEntry, SceneEntry,
    SceneMeta,
};
use rdb_log::{CameraImage, LogFrame, SceneLogWriter};

pub use error::{Error, Result};
pub use plot::draw_trajectories;
pub use render::{JPEG_QUALITY, encode_jpeg, render_frame};
pub use robot::{GRIPPER_ID, RecordingTopics};
pub use scene_dir::{SceneConfig, SceneOverrides, SceneSource};

/// Bump when ingest writes other bytes for the same inputs, so that the
/// logs it wrote before are planned again.
const INGEST_CODE_VERSION: u32 = 1;

/// Where ingest writes.
#[derive(Debug, Clone)]
pub struct IngestOutputs {
    /// Scene logs (`recordings/mcap`).
    pub logs: PathBuf,
    /// Trajectory pictures (`reports/ingest`).
    pub pictures: PathBuf,
}

/// What one ingest produced, for the run's summary.
#[derive(Debug, Clone)]
pub struct IngestSummary {
    /// Log name.
    pub name: String,
    /// The scene log written.
    pub log: PathBuf,
    /// The trajectory picture written.
    pub picture: PathBuf,
    /// Frames in the log.
    pub frames: usize,
    /// Distinct agents.
    pub agents: usize,
    /// Agent observations.
    pub observations: usize,
    /// Where the frames came from.
    pub frames_source: FramesSource,
    /// Wall time in seconds.
    pub seconds: f64,
}

fn timestamp_ns(frame: i64, fps: f64) -> u64 {
    (frame.max(0) as f64 / fps * 1e9).round() as u64
}

fn summary(
    name: &str,
    outputs: &IngestOutputs,
    frames: &[LogFrame],
    source: FramesSource,
    start: Instant,
) -> IngestSummary {
    let ids: BTreeSet<i64> = frames
        .iter()
        .flat_map(|f| f.states.agents.iter().map(|a| a.id))
        .collect();
    IngestSummary {
        name: name.to_string(),
        log: outputs.logs.join(format!("{name}.mcap")),
        picture: outputs.pictures.join(format!("{name}.png")),
        frames: frames.len(),
        agents: ids.len(),
        observations: frames.iter().map(|f| f.states.agents.len()).sum(),
        frames_source: source,
        seconds: start.elapsed().as_secs_f64(),
    }
}

fn write_outputs(
    meta: &SceneMeta,
    reference: &RgbImage,
    reference_png: &[u8],
    frames: &[LogFrame],
    outputs: &IngestOutputs,
) -> Result<()> {
    let tracks: Vec<(i64, Vec<AgentState>)> = frames
        .iter()
        .map(|f| (f.states.frame, f.states.agents.clone()))
        .collect();
    let picture = draw_trajectories(reference, &tracks);
    let picture_path = outputs.pictures.join(format!("{}.png", meta.name));
    let log_path = outputs.logs.join(format!("{}.mcap", meta.name));
    let mut log = SceneLogWriter::create(&log_path, meta, Some(reference_png))?;
    for f in frames {
        log.write_frame(f)?;
    }
    // The picture first: if it cannot be written, the old log stays too.
    rdb_core::write_atomic::<_, Error>(&picture_path, |w| {
        let mut png = Vec::new();
        picture
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|source| Error::Image {
                path: picture_path.clone(),
                source,
            })?;
        std::io::Write::write_all(w, &png).map_err(|e| {
            Error::Core(rdb_core::Error::Io {
                op: "write",
                path: picture_path.clone(),
                source: e,
            })
        })
    })?;
    log.finish()?;
    Ok(())
}

/// Ingests a scene folder into `<logs>/<name>.mcap`.
pub fn ingest_scene_dir(
    dir: &Path,
    name: &str,
    overrides: &SceneOverrides,
    protocol: Protocol,
    outputs: &IngestOutputs,
) -> Result<IngestSummary> {
    let start = Instant::now();
    let src = SceneSource::load(dir, overrides)?;
    let annotated = src.frames();
    let states = |frame: i64, agents: Vec<AgentState>| AgentStates {
        frame,
        timestamp_ns: timestamp_ns(frame, src.fps),
        agents,
    };
    let jpeg = |img: &RgbImage, frame: i64| {
        encode_jpeg(img).map_err(|e| Error::Recording {
            path: src.dir.clone(),
            message: format!("frame {frame}: JPEG encoding failed: {e}"),
        })
    };
    let (frames, frames_source): (Vec<LogFrame>, FramesSource) = match &src.video {
        Some(video) => {
            let wanted: BTreeSet<i64> = annotated.iter().map(|(f, _)| *f).collect();
            let decoded = video::decode_frames(video, &wanted)?;
            if let Some((_, img)) = decoded.first()
                && img.dimensions() != (src.width, src.height)
            {
                return Err(Error::Video {
                    path: video.clone(),
                    message: format!(
                        "frames are {:?}, the scene's annotations are for {}x{}",
                        img.dimensions(),
                        src.width,
                        src.height
                    ),
                });
            }
            let frames = decoded
                .into_par_iter()
                .zip(annotated.into_par_iter())
                .map(|((f, img), (frame, agents))| {
                    debug_assert_eq!(f, frame);
                    Ok(LogFrame {
                        image: CameraImage::Jpeg(jpeg(&img, frame)?),
                        states: states(frame, agents),
                    })
                })
                .collect::<Result<_>>()?;
            (frames, FramesSource::Video)
        }
        None => {
            let (reference, _) = src.reference.as_ref().ok_or_else(|| Error::Missing {
                what: "reference frame",
                path: dir.join("reference.png"),
            })?;
            let frames = annotated
                .into_par_iter()
                .map(|(frame, agents)| {
                    let img = render_frame(reference, &agents, src.homography.as_ref());
                    Ok(LogFrame {
                        image: CameraImage::Jpeg(jpeg(&img, frame)?),
                        states: states(frame, agents),
                    })
                })
                .collect::<Result<_>>()?;
            (frames, FramesSource::Rendered)
        }
    };
    let meta = SceneMeta {
        name: name.to_string(),
        fps: src.fps,
        width: src.width,
        height: src.height,
        homography: src.homography.clone(),
        frames_source,
        annotation_file: src.annotation.display().to_string(),
        annotation_sha256: rdb_core::sha256_file(&src.annotation)?,
        protocol,
        video_file: src.video.as_ref().map(|v| v.display().to_string()),
    };
    let (reference, png) = match &src.reference {
        Some((img, png)) => (img.clone(), png.clone()),
        None => {
            // A video without a reference frame: its first annotated frame stands in.
            let img = match frames.first().map(|f| &f.image) {
                Some(CameraImage::Jpeg(j)) => image::load_from_memory(j)
                    .map_err(|source| Error::Image {
                        path: dir.to_path_buf(),
                        source,
                    })?
                    .into_rgb8(),
                _ => RgbImage::new(src.width, src.height),
            };
            let mut png = Vec::new();
            img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                .map_err(|source| Error::Image {
                    path: dir.to_path_buf(),
                    source,
                })?;
            (img, png)
        }
    };
    write_outputs(&meta, &reference, &png, &frames, outputs)?;
    Ok(summary(name, outputs, &frames, frames_source, start))
}

/// Ingests an MCAP recording (camera and position channels) into `<logs>/<name>.mcap`.
pub fn ingest_recording(
    path: &Path,
    name: &str,
    topics: &RecordingTopics,
    protocol: Protocol,
    outputs: &IngestOutputs,
) -> Result<IngestSummary> {
    let start = Instant::now();
    let rec = robot::read_recording(path, topics)?;
    let t0 = rec.frames.first().map_or(0, |f| f.1);
    let frames: Vec<LogFrame> = rec
        .frames
        .into_iter()
        .map(|(frame, t, agents, image)| LogFrame {
            states: AgentStates {
                frame,
                timestamp_ns: t - t0,
                agents,
            },
            image,
        })
        .collect();
    let reference = match frames.first().map(|f| &f.image) {
        Some(CameraImage::Rgb8 {
            width,
            height,
            data,
        }) => RgbImage::from_raw(*width, *height, data.clone()),
        _ => None,
    }
    .ok_or_else(|| Error::Recording {
        path: path.to_path_buf(),
        message: "no camera frame".to_string(),
    })?;
    let mut png = Vec::new();
    reference
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|source| Error::Image {
            path: path.to_path_buf(),
            source,
        })?;
    let meta = SceneMeta {
        name: name.to_string(),
        fps: rec.fps,
        width: rec.width,
        height: rec.height,
        homography: None,
        frames_source: FramesSource::Recording,
        annotation_file: path.display().to_string(),
        annotation_sha256: rdb_core::sha256_file(path)?,
        protocol,
        video_file: None,
    };
    write_outputs(&meta, &reference, &png, &frames, outputs)?;
    Ok(summary(
        name,
        outputs,
        &frames,
        FramesSource::Recording,
        start,
    ))
}

/// One job of a manifest.
#[derive(Debug, Clone)]
pub enum Job {
    /// A scene folder.
    Scene(SceneEntry),
    /// An MCAP recording.
    Recording(RecordingEntry),
}

impl Job {
    /// The log name.
    pub fn name(&self) -> &str {
        match self {
            Job::Scene(s) => &s.name,
            Job::Recording(r) => &r.name,
        }
    }

    /// Runs it, then stamps its log with its key (see [`rdb_core::plan`]).
    pub fn run(&self, outputs: &IngestOutputs) -> Result<IngestSummary> {
        let summary = self.ingest(outputs)?;
        rdb_core::plan::write_stamp(&summary.log, &self.key()?)?;
        Ok(summary)
    }

    /// The files it reads: a scene folder's files (its annotations, reference
    /// frame, homography, scene.toml), or the recording.
    pub fn inputs(&self) -> Result<Vec<PathBuf>> {
        match self {
            Job::Scene(s) => {
                let entries = std::fs::read_dir(&s.dir).map_err(|e| rdb_core::Error::Io {
                    op: "list",
                    path: s.dir.clone(),
                    source: e,
                })?;
                let mut files: Vec<PathBuf> = entries
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.is_file())
                    .collect();
                files.sort();
                Ok(files)
            }
            Job::Recording(r) => Ok(vec![r.path.clone()]),
        }
    }

    /// The files it writes: the scene log first, then its picture.
    pub fn outputs(&self, outputs: &IngestOutputs) -> Vec<PathBuf> {
        let name = self.name();
        vec![
            outputs.logs.join(format!("{name}.mcap")),
            outputs.pictures.join(format!("{name}.png")),
        ]
    }

    /// Its content key: the entry's settings, this code's version and the
    /// SHA-256 of every file it reads. The same key makes the same log.
    pub fn key(&self) -> Result<String> {
        self.key_over(&self.inputs()?)
    }

    /// [`Job::key`] over the files it reads.
    fn key_over(&self, inputs: &[PathBuf]) -> Result<String> {
        let entry = match self {
            Job::Scene(s) => serde_json::json!({
                "scene": s.name, "annotation": s.annotation, "protocol": s.protocol,
            }),
            Job::Recording(r) => serde_json::json!({
                "recording": r.name, "protocol": r.protocol,
                "camera_topic": r.camera_topic, "position_topic": r.position_topic,
            }),
        };
        let files = inputs
            .iter()
            .map(|p| {
                let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
                Ok((name.unwrap_or_default(), rdb_core::sha256_file(p)?))
            })
            .collect::<Result<std::collections::BTreeMap<_, _>>>()?;
        Ok(rdb_core::plan::key_of(&serde_json::json!({
            "unit": "ingest", "code_version": INGEST_CODE_VERSION, "entry": entry, "files": files,
        })))
    }

    /// The unit of work `rdb ingest --plan` prints for it; `args` run it.
    pub fn unit(&self, outputs: &IngestOutputs, args: Vec<String>) -> Result<Unit> {
        let inputs = self.inputs()?;
        let key = self.key_over(&inputs)?;
        let written = self.outputs(outputs);
        Ok(Unit {
            kind: UnitKind::Ingest,
            name: self.name().to_string(),
            fold: None,
            stage: None,
            done: rdb_core::plan::is_done(&written, &key),
            key,
            upstream: Vec::new(),
            inputs,
            outputs: written,
            args,
        })
    }

    fn ingest(&self, outputs: &IngestOutputs) -> Result<IngestSummary> {
        match self {
            Job::Scene(s) => {
                let overrides = SceneOverrides {
                    annotation: s.annotation.clone(),
                    video: None,
                };
                ingest_scene_dir(&s.dir, &s.name, &overrides, s.protocol, outputs)
            }
            Job::Recording(r) => {
                let topics = RecordingTopics {
                    camera: r.camera_topic.clone(),
                    position: r.position_topic.clone(),
                };
                ingest_recording(&r.path, &r.name, &topics, r.protocol, outputs)
            }
        }
    }
}

/// Every job of a manifest, scenes first.
pub fn jobs(manifest: &Manifest) -> Vec<Job> {
    manifest
        .scene
        .iter()
        .cloned()
        .map(Job::Scene)
        .chain(manifest.recording.iter().cloned().map(Job::Recording))
        .collect()
}
