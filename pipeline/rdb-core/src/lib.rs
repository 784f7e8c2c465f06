//! The shared vocabulary of the rdb pipeline.
//!
//! Every type that crosses a stage boundary lives here: the run config, the
//! recordings manifest, the trained-fold contract, the scene metadata
//! written into each scene log, the per-frame agent states, the homography and
//! its pixel convention, the Arrow schemas of the frame and agent tables, and
//! the atomic-write helper every stage uses so that a failed run never leaves
//! a half-written file behind.

mod agents;
mod atomic;
mod color;
pub mod config;
mod crop;
mod error;
pub mod fold;
mod frame;
mod hash;
mod homography;
mod manifest;
pub mod plan;
mod prediction;
mod protocol;
mod scene;
mod scene_tables;
pub mod schemas;
pub mod scores;
pub mod tables;
pub mod topics;

pub use agents::{AgentState, AgentStates};
pub use atomic::{PARTIAL_PREFIX, publish_permissions, remove_partials, write_atomic};
pub use color::agent_rgb;
pub use config::{BInputs, DCondition, Mirror, Task, TrainConfig, member_name};
pub use crop::{CROP_FEATURES, CROP_HALF, CROP_SIDE, CROP_VERSION, agent_crop, mirror_crop};
pub use error::{Error, Result};
pub use fold::{Contract, FoldError, FoldFile};
pub use frame::{AgentFrame, BFrame, Space};
pub use hash::{sha256_file, sha256_hex};
pub use homography::{Homography, PixelConvention};
pub use manifest::{Manifest, RecordingEntry, SceneEntry};
pub use prediction::{MetricsKind, MetricsMessage, Prediction};
pub use protocol::Protocol;
pub use scene::{FramesSource, SceneMeta};
pub use scene_tables::{FrameAgents, SceneTables};
