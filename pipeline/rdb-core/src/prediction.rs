//! The JSON messages of a review log: `/prediction/<model>` and `/metrics`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::Protocol;

/// The `/prediction/<model>` message (`rdb.Prediction`): one agent's
/// prediction in one window, in the protocol's coordinates (normalised
/// pixels, row then column, for the paper and robot protocols; metres, x
/// then y, for the benchmark), logged at the time of the window's last
/// observed frame, with everything needed to recompute the metrics from the
/// log alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "rdb.Prediction")]
pub struct Prediction {
    /// The protocol whose coordinates and windows these are.
    pub protocol: crate::Protocol,
    /// The model's name as in `metrics.json` (rdb, b_lstm, b_s_l, b_s_h, const_vel, linear, still, or a transfer row).
    pub model: String,
    /// Frame number of the window's first observed frame.
    pub window_start: i64,
    /// The agent's id.
    pub agent: i64,
    /// The observed positions, `None` where the agent was absent.
    pub observed: Vec<Option<[f64; 2]>>,
    /// The true future positions, `None` where the step is not scored.
    pub truth: Vec<Option<[f64; 2]>>,
    /// The horizons (numbers of predicted steps) this window is scored at.
    pub horizons: Vec<usize>,
    /// Sampled futures `[sample][step]`; the first is the paper's single rollout.
    pub samples: Vec<Vec<[f64; 2]>>,
    /// The single prediction `[step]`.
    pub mean: Vec<[f64; 2]>,
    /// Per step, the standard deviations of the predicted Gaussian, empty for
    /// a model that predicts no distribution.
    pub sigma: Vec<[f64; 2]>,
    /// Per step, the correlation of the predicted Gaussian.
    pub rho: Vec<f64>,
}

/// Whether a `/metrics` message scores one window or the whole test log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum MetricsKind {
    /// One scored window, with the running means so far.
    Window,
    /// The test log's final scores of one model variant and horizon, as in `metrics.json`.
    Summary,
}

/// The `/metrics` message (`rdb.Metrics`): one per model and scored window
/// (`kind = window`) with that window's ADE/FDE at the protocol's longest
/// horizon and the running means so far, then one per model (`kind =
/// summary`) with the test log's final scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "rdb.Metrics")]
pub struct MetricsMessage {
    /// A window's score or the final one.
    pub kind: MetricsKind,
    /// The protocol scored.
    pub protocol: Protocol,
    /// The model's name as in `metrics.json`.
    pub model: String,
    /// Predicted steps scored.
    pub horizon: usize,
    /// Frame number of the window's first observed frame (window messages).
    pub window_start: Option<i64>,
    /// Average displacement error: the window's, or the final one.
    pub ade: f64,
    /// Final displacement error: the window's, or the final one.
    pub fde: f64,
    /// ADE over the windows so far (window messages).
    pub running_ade: Option<f64>,
    /// FDE over the windows so far (window messages).
    pub running_fde: Option<f64>,
    /// Windows scored so far.
    pub windows: usize,
    /// Agent-windows scored so far.
    pub agents: usize,
}
