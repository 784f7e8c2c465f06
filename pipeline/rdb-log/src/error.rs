use std::path::PathBuf;

/// A failure reading or writing an MCAP log, naming the file and the record.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A shared-type failure (IO on a named file, singular homography).
    #[error(transparent)]
    Core(#[from] rdb_core::Error),
    /// The MCAP layer failed on a file.
    #[error("mcap {}: {source}", path.display())]
    Mcap {
        /// The log.
        path: PathBuf,
        /// The underlying error.
        source: mcap::McapError,
    },
    /// The file is not a complete MCAP log (truncated, or not MCAP at all).
    #[error("{} is truncated or not an MCAP file: {reason}", path.display())]
    Truncated {
        /// The log.
        path: PathBuf,
        /// What the reader found.
        reason: String,
    },
    /// A named channel is absent.
    #[error("{} has no channel {topic:?} (channels: {available})", path.display())]
    MissingChannel {
        /// The log.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The topics that are there.
        available: String,
    },
    /// A message or record could not be decoded.
    #[error("{} record {record}: {message}", path.display())]
    BadRecord {
        /// The log.
        path: PathBuf,
        /// Which record: topic and sequence, or metadata name.
        record: String,
        /// What is wrong.
        message: String,
    },
}

/// The result type of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
