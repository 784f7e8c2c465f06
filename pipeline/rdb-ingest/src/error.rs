use std::path::PathBuf;

/// A failure of ingest, naming the file and the line or record at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A line of an annotation file could not be parsed.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The annotation file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A file the source needs is absent.
    #[error("{what} not found: {}", path.display())]
    Missing {
        /// What the file is for ("homography", "reference frame").
        what: &'static str,
        /// Where it was looked for.
        path: PathBuf,
    },
    /// A homography file is invalid.
    #[error("homography {}", path.display())]
    Homography {
        /// The file.
        path: PathBuf,
        /// Why.
        source: rdb_core::Error,
    },
    /// `scene.toml` or the recordings manifest is invalid.
    #[error("{}: {message}", path.display())]
    Config {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// An image could not be read or written.
    #[error("image {}", path.display())]
    Image {
        /// The file.
        path: PathBuf,
        /// Why.
        source: image::ImageError,
    },
    /// A video could not be decoded or lacks an annotated frame.
    #[error("video {}: {message}", path.display())]
    Video {
        /// The video file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A recording has no usable data.
    #[error("recording {}: {message}", path.display())]
    Recording {
        /// The recording.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// Reading or writing a log failed.
    #[error(transparent)]
    Log(#[from] rdb_log::Error),
    /// A shared-type failure (IO on a named file).
    #[error(transparent)]
    Core(#[from] rdb_core::Error),
}

/// The result type of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
