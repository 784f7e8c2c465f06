//! Reads and writes rdb scene logs: MCAP files with Foxglove schemas.
//!
//! [`McapFile`] is the atomic MCAP writer every stage uses (scene logs, robot
//! recordings, later review logs); [`SceneLogWriter`] lays out the channels of
//! a scene log (PIPELINE.md), and [`SceneLog`] reads one back.

mod error;
mod mcap_file;
mod reader;
mod scene_log;

pub use error::{Error, ImageError, Result};
pub use mcap_file::{ChannelId, McapFile};
pub use reader::{CameraFrame, McapRecording, RawMessage, decode_image};
pub use scene_log::{CameraImage, LogFrame, SceneLog, SceneLogWriter};

/// JSON Schema of `/agents` messages, from `schemas/`.
pub const AGENT_STATES_SCHEMA: &str = include_str!("../../../schemas/rdb.AgentStates.json");
/// JSON Schema of the simulator's `/gripper/position` messages, from `schemas/`.
pub const GRIPPER_POSITION_SCHEMA: &str = include_str!("../../../schemas/rdb.GripperPosition.json");
/// JSON Schema of `/prediction/<model>` (`rdb.Prediction`).
pub const PREDICTION_SCHEMA: &str = include_str!("../../../schemas/rdb.Prediction.json");
/// JSON Schema of `/metrics` (`rdb.Metrics`).
pub const METRICS_SCHEMA: &str = include_str!("../../../schemas/rdb.Metrics.json");
