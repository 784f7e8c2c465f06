use std::path::PathBuf;

/// A failure in the shared types: an IO or Arrow error on a named file, or a
/// value that breaks an invariant of the data model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{op} {}", path.display())]
    Io {
        /// What was being done: "write", "rename", "read".
        op: &'static str,
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An Arrow table could not be encoded or decoded.
    #[error("arrow table {}", path.display())]
    Arrow {
        /// The table file.
        path: PathBuf,
        /// The underlying error.
        source: arrow::error::ArrowError,
    },
    /// A table has the wrong columns or types.
    #[error("table {}: {message}", path.display())]
    Schema {
        /// The table file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A config is invalid (a setting, a task, a config file).
    #[error("config: {0}")]
    Config(String),
    /// The recordings manifest is invalid.
    #[error("{}: {message}", path.display())]
    Manifest {
        /// The manifest.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A table a stage needs is absent.
    #[error("table not found: {} (run `just ingest` first)", .0.display())]
    MissingTable(PathBuf),
    /// Two tables of a scene disagree.
    #[error("{}: {message}", path.display())]
    Tables {
        /// The table.
        path: PathBuf,
        /// What disagrees.
        message: String,
    },
    /// A homography cannot be inverted.
    #[error("singular homography (determinant {det:e})")]
    SingularHomography {
        /// Its determinant.
        det: f64,
    },
}

/// The result type of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
