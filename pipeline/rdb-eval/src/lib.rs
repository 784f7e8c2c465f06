//! The two evaluation protocols of rdb, their windows, metrics and baselines.
//!
//! - `paper`: the RDB authors' scoring, in normalised pixels (row/H, col/W):
//!   windows at stride 1, observe 4 and predict 8 or 12 steps; an agent is
//!   scored where it is present in the last observed frame and in the
//!   ground-truth frame with the truth inside [0, 1]; a step without such an
//!   agent scores 0 and still counts, and so does a window.
//! - `benchmark`: the Social-GAN rule in meters: windows of 20 consecutive
//!   annotated frames, observe 8 and predict 12, scoring every pedestrian
//!   present in all 20 frames of a window that holds at least two of them;
//!   ADE and FDE are means over those pedestrians.
//! - `robot`: the paper's robot experiment in normalised pixels: windows at
//!   stride 1, observe 12 and predict 32 steps, scoring every agent (the
//!   gripper) present in all 44 frames; means over agents.
//!
//! Nothing here knows a model: predictions arrive as [`Forecast`]s, one per
//! agent of each [`Window`], and the same code scores the baselines and RDB.

mod baselines;
mod covering;
mod metrics;
mod run_metrics;
mod windows;

pub use baselines::{CvNoise, constant_velocity, cv_sampled, linear_fit, stand_still};
pub use covering::covering;
pub use metrics::{
    Accumulator, AgentScore, Gaussian, Pick, Score, WindowScore, add_step_errors, score_into,
    window_scores,
};
pub use rdb_core::Protocol;
pub use run_metrics::{AVERAGE, Metrics, ModelScores};
pub use windows::{AgentWindow, Tracks, Window, windows};

/// One model's prediction of one agent in one window, in protocol coordinates.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Forecast {
    /// Sampled futures `[sample][step]`; the first is the single stochastic rollout.
    pub samples: Vec<Vec<[f64; 2]>>,
    /// The single prediction `[step]`.
    pub mean: Vec<[f64; 2]>,
    /// The Gaussian of each step of the single prediction, centred on `mean`;
    /// empty for a model without a distribution.
    pub gaussians: Vec<Gaussian>,
}

impl Forecast {
    /// A deterministic prediction: one path, no distribution.
    pub fn point(path: Vec<[f64; 2]>) -> Self {
        Self {
            samples: vec![path.clone()],
            mean: path,
            gaussians: Vec::new(),
        }
    }
}
