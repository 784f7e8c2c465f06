//! Frames: scene logs into the tables R, D and B train on.
//!
//! `<name>.frames.arrow` holds one 64x64 RGB frame per annotated frame,
//! resized with a triangle (area-like) filter and then CLAHE-normalised;
//! `<name>.agents.arrow` one row per frame and agent, the fields of `/agents`.

mod clahe;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use fast_image_resize as fir;
use image::RgbImage;
use rayon::prelude::*;
use rdb_core::plan::{Unit, UnitKind};
use rdb_core::tables::{self, AgentRow, FRAME_SIDE, FrameRow};
use rdb_log::SceneLog;

pub use clahe::{ClaheParams, clahe_plane, clahe_rgb};

/// A failure of the frames stage, naming the log and record.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading the scene log failed.
    #[error(transparent)]
    Log(#[from] rdb_log::Error),
    /// Writing a table failed.
    #[error(transparent)]
    Core(#[from] rdb_core::Error),
    /// A camera message is not an image (see [`rdb_log::ImageError`]).
    #[error("{}: camera message {sequence}", path.display())]
    Image {
        /// The log.
        path: PathBuf,
        /// The message's sequence number.
        sequence: u32,
        /// Why.
        source: rdb_log::ImageError,
    },
    /// A camera image could not be resized to 64x64.
    #[error("{}: camera message {sequence}", path.display())]
    Resize {
        /// The log.
        path: PathBuf,
        /// The message's sequence number.
        sequence: u32,
        /// Why.
        source: ResizeError,
    },
    /// The log's channels disagree.
    #[error("{}: {message}", path.display())]
    Inconsistent {
        /// The log.
        path: PathBuf,
        /// What disagrees.
        message: String,
    },
}

/// Why an image could not be resized to 64x64.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ResizeError {
    /// Its buffer does not match its size.
    #[error("the image buffer does not match its size")]
    Buffer(#[source] fir::ImageBufferError),
    /// The resizer refused it.
    #[error("the resizer failed")]
    Resizer(#[source] fir::ResizeError),
    /// The resizer returned fewer bytes than 64x64 RGB.
    #[error("the resizer returned a short buffer")]
    Short,
}

/// The result type of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// How frames are prepared for R.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FramesConfig {
    /// CLAHE after the resize.
    pub clahe: ClaheParams,
}

/// What one log produced.
#[derive(Debug, Clone)]
pub struct FramesSummary {
    /// Log name.
    pub name: String,
    /// Frames written.
    pub frames: usize,
    /// Agent rows written.
    pub agent_rows: usize,
    /// The frames table.
    pub frames_path: PathBuf,
    /// The agents table.
    pub agents_path: PathBuf,
    /// Wall time in seconds.
    pub seconds: f64,
}

/// Resizes a frame to 64x64 with a triangle filter whose support grows with
/// the shrink factor, so every source pixel contributes, as in an area filter.
pub fn resize(img: &RgbImage) -> std::result::Result<RgbImage, ResizeError> {
    let (w, h) = img.dimensions();
    let src = fir::images::ImageRef::new(w, h, img.as_raw(), fir::PixelType::U8x3)
        .map_err(ResizeError::Buffer)?;
    let side = FRAME_SIDE as u32;
    let mut dst = fir::images::Image::new(side, side, fir::PixelType::U8x3);
    let options = fir::ResizeOptions::new()
        .resize_alg(fir::ResizeAlg::Convolution(fir::FilterType::Bilinear));
    fir::Resizer::new()
        .resize(&src, &mut dst, &options)
        .map_err(ResizeError::Resizer)?;
    RgbImage::from_raw(side, side, dst.into_vec()).ok_or(ResizeError::Short)
}

/// Resizes to 64x64 and applies CLAHE: the bytes of one frames-table row.
pub fn prepare(img: &RgbImage, config: &FramesConfig) -> std::result::Result<Vec<u8>, ResizeError> {
    let small = resize(img)?;
    Ok(clahe_rgb(
        small.as_raw(),
        FRAME_SIDE,
        FRAME_SIDE,
        config.clahe,
    ))
}

/// Table paths of a log name.
pub fn table_paths(out_dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    (
        out_dir.join(format!("{name}.frames.arrow")),
        out_dir.join(format!("{name}.agents.arrow")),
    )
}

/// Bump when the tables of the same log and settings change, so that the
/// tables written before are planned again.
const FRAMES_CODE_VERSION: u32 = 1;

/// The content key of a log's tables: the log's SHA-256, the CLAHE
/// settings and this code's version.
fn frames_key(log_path: &Path, config: &FramesConfig) -> Result<String> {
    let c = config.clahe;
    Ok(rdb_core::plan::key_of(&serde_json::json!({
        "unit": "frames",
        "code_version": FRAMES_CODE_VERSION,
        "log_sha256": rdb_core::sha256_file(log_path)?,
        "clahe": { "clip_limit": c.clip_limit, "tiles": [c.tiles.0, c.tiles.1] },
    })))
}

/// The unit of work `rdb frames --plan` prints for one log; `args` run it.
pub fn plan_log(
    log_path: &Path,
    out_dir: &Path,
    config: &FramesConfig,
    args: Vec<String>,
) -> Result<Unit> {
    let name = SceneLog::open(log_path)?.meta().name.clone();
    let (frames, agents) = table_paths(out_dir, &name);
    let key = frames_key(log_path, config)?;
    let outputs = vec![frames, agents];
    Ok(Unit {
        kind: UnitKind::Frames,
        name,
        fold: None,
        stage: None,
        done: rdb_core::plan::is_done(&outputs, &key),
        key,
        upstream: Vec::new(),
        inputs: vec![log_path.to_path_buf()],
        outputs,
        args,
    })
}

/// Builds both tables of one scene log, then stamps them with their key
/// (see [`rdb_core::plan`]).
pub fn build_tables(
    log_path: &Path,
    out_dir: &Path,
    config: &FramesConfig,
) -> Result<FramesSummary> {
    let start = Instant::now();
    let log = SceneLog::open(log_path)?;
    let name = log.meta().name.clone();
    let states = log.agent_states()?;
    let frame_of: HashMap<u64, i64> = states.iter().map(|s| (s.timestamp_ns, s.frame)).collect();
    let messages = log.camera_messages()?;
    let frames: Vec<FrameRow> = messages
        .par_iter()
        .map(|m| {
            let frame = *frame_of
                .get(&m.log_time)
                .ok_or_else(|| Error::Inconsistent {
                    path: log_path.to_path_buf(),
                    message: format!(
                        "camera message {} at {} ns has no /agents message",
                        m.sequence, m.log_time
                    ),
                })?;
            let img = rdb_log::decode_image(&m.schema, &m.data).map_err(|source| Error::Image {
                path: log_path.to_path_buf(),
                sequence: m.sequence,
                source,
            })?;
            let image = prepare(&img, config).map_err(|source| Error::Resize {
                path: log_path.to_path_buf(),
                sequence: m.sequence,
                source,
            })?;
            Ok(FrameRow {
                frame,
                timestamp_ns: m.log_time,
                image,
            })
        })
        .collect::<Result<_>>()?;
    let agents: Vec<AgentRow> = states
        .iter()
        .flat_map(|s| {
            s.agents.iter().map(|a| AgentRow {
                frame: s.frame,
                timestamp_ns: s.timestamp_ns,
                state: a.clone(),
            })
        })
        .collect();
    let (frames_path, agents_path) = table_paths(out_dir, &name);
    tables::write_frames(&frames_path, &name, &frames)?;
    tables::write_agents(&agents_path, &name, &agents)?;
    rdb_core::plan::write_stamp(&frames_path, &frames_key(log_path, config)?)?;
    Ok(FramesSummary {
        name,
        frames: frames.len(),
        agent_rows: agents.len(),
        frames_path,
        agents_path,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Applies CLAHE to each channel of an image file and writes a PNG: the
/// pipeline's CLAHE on any input, for comparison with other tools.
pub fn clahe_file(input: &Path, output: &Path, params: ClaheParams) -> Result<()> {
    let image_err = |path: &Path, e: image::ImageError| Error::Inconsistent {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let img = image::open(input)
        .map_err(|e| image_err(input, e))?
        .into_rgb8();
    let (w, h) = img.dimensions();
    let out = clahe_rgb(img.as_raw(), w as usize, h as usize, params);
    let out = RgbImage::from_raw(w, h, out).ok_or_else(|| Error::Inconsistent {
        path: input.to_path_buf(),
        message: "CLAHE changed the image size".to_string(),
    })?;
    rdb_core::write_atomic::<_, Error>(output, |f| {
        out.write_to(f, image::ImageFormat::Png)
            .map_err(|e| image_err(output, e))
    })
}
