use std::path::PathBuf;

/// A failure reading or writing an MCAP log, naming the file and the record.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A shared-type failure (IO on a named file, singular homography).
    #[error(transparent)]
    Core(#[from] rdb_core::Error),
    /// The MCAP layer failed on a file.
    #[error("mcap {}", path.display())]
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
    /// A camera message is not an image this crate reads.
    #[error("{} record {record}", path.display())]
    Image {
        /// The log.
        path: PathBuf,
        /// Which record: topic and sequence.
        record: String,
        /// Why.
        source: ImageError,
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

/// Why a camera message is not an image [`crate::decode_image`] reads.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ImageError {
    /// The bytes are not a message of the schema.
    #[error("not a {schema} message")]
    Protobuf {
        /// The schema.
        schema: &'static str,
        /// The decoder's error.
        source: <foxglove::messages::RawImage as foxglove::Decode>::Error,
    },
    /// A `foxglove.CompressedImage` in another format than PNG or JPEG.
    #[error("unsupported compressed image format {0:?}")]
    Format(String),
    /// A `foxglove.RawImage` in another encoding than rgb8, bgr8, rgba8, bgra8, mono8.
    #[error("unsupported raw image encoding {0:?}")]
    Encoding(String),
    /// A raw image with fewer bytes than its size and encoding need.
    #[error("raw image of {width}x{height} {encoding} needs {needs} bytes, has {has}")]
    Short {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// Its encoding.
        encoding: String,
        /// Bytes needed.
        needs: usize,
        /// Bytes present.
        has: usize,
    },
    /// The compressed bytes do not decode.
    #[error("the compressed image does not decode")]
    Decode(#[source] image::ImageError),
    /// The schema is not an image schema.
    #[error("{0:?} is not an image schema")]
    Schema(String),
}
