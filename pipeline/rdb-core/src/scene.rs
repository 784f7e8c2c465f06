use serde::{Deserialize, Serialize};

use crate::Homography;

/// Where a scene log's camera frames came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FramesSource {
    /// Decoded from a real video file.
    Video,
    /// Rendered over the reference frame from the annotations.
    Rendered,
    /// Taken from a robot recording's camera channel.
    Recording,
}

/// The `scene` metadata record of a scene log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneMeta {
    /// The log's name (`recordings/mcap/<name>.mcap`).
    pub name: String,
    /// Rate of the source's frame numbers (25 for ETH/UCY video frames).
    pub fps: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Image to ground plane, where known.
    pub homography: Option<Homography>,
    /// How the camera frames were obtained.
    pub frames_source: FramesSource,
    /// The annotation (or recording) file that feeds `/agents`, relative to the project.
    pub annotation_file: String,
    /// SHA-256 of that file.
    pub annotation_sha256: String,
    /// The evaluation protocol this log is meant for (`paper`, `benchmark`, `robot`).
    pub protocol: crate::Protocol,
    /// The video file, when frames came from one.
    pub video_file: Option<String>,
}
