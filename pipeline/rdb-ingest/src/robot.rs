//! MCAP recordings with a camera channel and a position channel, as a robot
//! logger writes them, read into scene frames.

use std::path::Path;

use rdb_core::AgentState;
use rdb_log::{CameraImage, McapRecording};
use serde::Deserialize;

use crate::{Error, Result};

/// The topics of a recording.
#[derive(Debug, Clone)]
pub struct RecordingTopics {
    /// Camera images (`foxglove.RawImage` or `foxglove.CompressedImage`).
    pub camera: String,
    /// Positions in pixels: JSON with `row` and `col`.
    pub position: String,
}

impl RecordingTopics {
    /// The topics of a recording: the given ones, else `camera_topic` and
    /// `position_topic` of a `scene.toml` beside the recording.
    pub fn resolve(
        recording: &Path,
        camera: Option<String>,
        position: Option<String>,
    ) -> Result<Self> {
        let dir = recording
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let config = crate::SceneConfig::load(dir)?;
        let missing = |what: &str, key: &str| -> Result<String> {
            // A truncated file says so, rather than "no topic".
            let topics = McapRecording::open(recording)?.topics().join(", ");
            Err(Error::Recording {
                path: recording.to_path_buf(),
                message: format!(
                    "no {what} topic: pass --{what}-topic or set {key} in {} (topics in the file: {topics})",
                    dir.join("scene.toml").display()
                ),
            })
        };
        Ok(Self {
            camera: match camera.or(config.camera_topic) {
                Some(t) => t,
                None => missing("camera", "camera_topic")?,
            },
            position: match position.or(config.position_topic) {
                Some(t) => t,
                None => missing("position", "position_topic")?,
            },
        })
    }
}

#[derive(Deserialize)]
struct PixelPosition {
    row: f64,
    col: f64,
}

/// A recording read into frames: (frame, log time, agents, image).
pub(crate) struct RecordingFrames {
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) fps: f64,
    pub(crate) frames: Vec<(i64, u64, Vec<AgentState>, CameraImage)>,
}

/// The agent id the tracked end effector gets.
pub const GRIPPER_ID: i64 = 1;

pub(crate) fn read_recording(path: &Path, topics: &RecordingTopics) -> Result<RecordingFrames> {
    let rec = McapRecording::open(path)?;
    let camera = rec.camera_frames(&topics.camera)?;
    let positions: Vec<(u64, PixelPosition)> = rec.json_messages(&topics.position)?;
    let bad = |message: String| Error::Recording {
        path: path.to_path_buf(),
        message,
    };
    let first = camera
        .first()
        .ok_or_else(|| bad(format!("no messages on {}", topics.camera)))?;
    let (width, height) = first.image.dimensions();
    let mut frames = Vec::with_capacity(camera.len());
    let mut p = 0;
    for (index, cam) in camera.into_iter().enumerate() {
        if cam.image.dimensions() != (width, height) {
            return Err(bad(format!(
                "camera frame {index} changes size to {:?}",
                cam.image.dimensions()
            )));
        }
        // Zero-order hold: the latest position logged at or before the image.
        while p + 1 < positions.len() && positions[p + 1].0 <= cam.log_time {
            p += 1;
        }
        let Some((t, pos)) = positions.get(p) else {
            return Err(bad(format!("no messages on {}", topics.position)));
        };
        if *t > cam.log_time {
            continue;
        }
        let agent = AgentState {
            id: GRIPPER_ID,
            row: pos.row,
            col: pos.col,
            row_norm: pos.row / f64::from(height),
            col_norm: pos.col / f64::from(width),
            x_m: None,
            y_m: None,
        };
        let image = CameraImage::Rgb8 {
            width,
            height,
            data: cam.image.into_raw(),
        };
        frames.push((index as i64, cam.log_time, vec![agent], image));
    }
    if frames.is_empty() {
        return Err(bad(format!(
            "no camera frame has a position on {} before it",
            topics.position
        )));
    }
    let mut gaps: Vec<u64> = frames
        .windows(2)
        .map(|w| w[1].1.saturating_sub(w[0].1))
        .collect();
    gaps.sort_unstable();
    let fps = gaps
        .get(gaps.len() / 2)
        .filter(|g| **g > 0)
        .map_or(10.0, |g| 1e9 / *g as f64);
    Ok(RecordingFrames {
        width,
        height,
        fps,
        frames,
    })
}
