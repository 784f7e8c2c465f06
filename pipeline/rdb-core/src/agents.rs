use serde::{Deserialize, Serialize};

/// One agent at one frame, in every coordinate system the protocols need.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    /// The agent's id, stable within a scene log.
    pub id: i64,
    /// Image row in pixels (origin top-left, down positive).
    pub row: f64,
    /// Image column in pixels (origin top-left, right positive).
    pub col: f64,
    /// `row / image height`: the paper protocol's coordinate.
    pub row_norm: f64,
    /// `col / image width`: the paper protocol's coordinate.
    pub col_norm: f64,
    /// Ground-plane x in meters, `None` where no homography is known.
    pub x_m: Option<f64>,
    /// Ground-plane y in meters, `None` where no homography is known.
    pub y_m: Option<f64>,
}

/// The `/agents` message (`rdb.AgentStates`): every agent present at a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentStates {
    /// The frame number in the source's own numbering (25 fps video frames for ETH/UCY).
    pub frame: i64,
    /// Time of the frame from the start of the recording.
    pub timestamp_ns: u64,
    /// The agents present, sorted by id.
    pub agents: Vec<AgentState>,
}
