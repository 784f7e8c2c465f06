//! The three modules of RDB, in Burn, with their losses.
//!
//! - [`InfoVae`] (R): 64x64 RGB frames to a latent `l_t`, trained with
//!   reconstruction error plus MMD to a standard normal prior.
//! - [`MdnRnn`] (D): an LSTM over `[l_t, embed(agents_t)]` whose head is a
//!   factorised mixture of Gaussians over `l_{t+1}`; its hidden state `h_t`
//!   summarises the scene's dynamics.
//! - [`AgentLstm`] (B): one LSTM shared by all agents, one state per agent,
//!   whose head is a bivariate Gaussian over the next (scaled) displacement, conditioned
//!   on the agent's position and optionally on `[l_t, h_t]`.
//!
//! Beside them, what both training and the report need to feed them
//! ([`feed`]) and to rebuild a trained fold from its contract file
//! ([`FoldContract`]). Datasets and training loops live in the train stage.

mod b;
mod backend;
mod d;
pub mod feed;
mod foreground;
pub mod loss;
mod lstm;
mod r;
mod trained;

pub use b::{
    AGENT_FEATURES, AgentLstm, AgentLstmConfig, Bivariate, OFFSET_SCALE, agent_features,
    offset_target,
};
pub use backend::{BACKEND, cpu_device};
pub use d::{MdnOutput, MdnRnn, MdnRnnConfig};
pub use feed::{
    agent_slots, agents_vector, encode_all, frames_tensor, host_floats, weights_sha256,
};
pub use foreground::{
    FOREGROUND_THRESHOLD, ReconstructionError, background, foreground, pixel_weights,
    reconstruction_error,
};
pub use r::{InfoVae, InfoVaeConfig, InfoVaeOutput};
pub use trained::{FoldContract, TrainedFold, members_by_kind};

/// A tensor that cannot be read back as the floats the pipeline expects.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading a tensor to the host failed.
    #[error("tensor: {0}")]
    Tensor(String),
}
