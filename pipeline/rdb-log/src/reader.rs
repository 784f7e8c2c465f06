use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use foxglove::Decode;
use foxglove::messages::{CompressedImage, RawImage};
use image::RgbImage;

use crate::{Error, ImageError, Result};

/// One decoded camera frame and its log time.
#[derive(Debug, Clone)]
pub struct CameraFrame {
    /// Log time in nanoseconds.
    pub log_time: u64,
    /// The image.
    pub image: RgbImage,
}

/// An MCAP file read fully into memory and checked to be complete.
///
/// Works for any MCAP recording: our scene logs, or a robot logger's file
/// with a camera channel and a position channel.
pub struct McapRecording {
    path: PathBuf,
    bytes: Vec<u8>,
    summary: mcap::Summary,
}

/// A raw message of one topic.
#[derive(Debug, Clone)]
pub struct RawMessage {
    /// Log time in nanoseconds.
    pub log_time: u64,
    /// Sequence number as written.
    pub sequence: u32,
    /// The schema's name (`foxglove.RawImage`, `rdb.AgentStates`).
    pub schema: String,
    /// The payload.
    pub data: Vec<u8>,
}

impl McapRecording {
    /// Reads `path` and checks that it is a complete MCAP file with a summary.
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| rdb_core::Error::Io {
            op: "read",
            path: path.to_path_buf(),
            source: e,
        })?;
        let truncated = |reason: String| Error::Truncated {
            path: path.to_path_buf(),
            reason,
        };
        let summary = mcap::Summary::read(&bytes)
            .map_err(|e| truncated(e.to_string()))?
            .ok_or_else(|| truncated("no summary section".to_string()))?;
        Ok(Self {
            path: path.to_path_buf(),
            bytes,
            summary,
        })
    }

    /// Every topic, sorted.
    pub fn topics(&self) -> Vec<String> {
        let mut t: Vec<String> = self
            .summary
            .channels
            .values()
            .map(|c| c.topic.clone())
            .collect();
        t.sort();
        t
    }

    fn require(&self, topic: &str) -> Result<()> {
        if self.summary.channels.values().any(|c| c.topic == topic) {
            Ok(())
        } else {
            Err(Error::MissingChannel {
                path: self.path.clone(),
                topic: topic.to_string(),
                available: self.topics().join(", "),
            })
        }
    }

    /// Every message of `topic` in file order; errors if the topic is absent
    /// or a chunk is corrupt.
    pub fn messages(&self, topic: &str) -> Result<Vec<RawMessage>> {
        self.require(topic)?;
        let stream = mcap::MessageStream::new(&self.bytes).map_err(|e| Error::Truncated {
            path: self.path.clone(),
            reason: e.to_string(),
        })?;
        let mut out = Vec::new();
        for m in stream {
            let m = m.map_err(|e| Error::Truncated {
                path: self.path.clone(),
                reason: e.to_string(),
            })?;
            if m.channel.topic == topic {
                out.push(RawMessage {
                    log_time: m.log_time,
                    sequence: m.sequence,
                    schema: m
                        .channel
                        .schema
                        .as_ref()
                        .map(|s| s.name.clone())
                        .unwrap_or_default(),
                    data: m.data.into_owned(),
                });
            }
        }
        Ok(out)
    }

    /// Every message of a JSON topic, decoded.
    pub fn json_messages<T: serde::de::DeserializeOwned>(
        &self,
        topic: &str,
    ) -> Result<Vec<(u64, T)>> {
        self.messages(topic)?
            .into_iter()
            .map(|m| {
                serde_json::from_slice(&m.data)
                    .map(|v| (m.log_time, v))
                    .map_err(|e| Error::BadRecord {
                        path: self.path.clone(),
                        record: format!("{topic} message {}", m.sequence),
                        message: e.to_string(),
                    })
            })
            .collect()
    }

    /// Every image of a camera topic (`foxglove.RawImage` or `foxglove.CompressedImage`), decoded.
    pub fn camera_frames(&self, topic: &str) -> Result<Vec<CameraFrame>> {
        self.messages(topic)?
            .into_iter()
            .map(|m| {
                decode_image(&m.schema, &m.data)
                    .map(|image| CameraFrame {
                        log_time: m.log_time,
                        image,
                    })
                    .map_err(|source| Error::Image {
                        path: self.path.clone(),
                        record: format!("{topic} message {}", m.sequence),
                        source,
                    })
            })
            .collect()
    }

    fn mcap_err(&self) -> impl Fn(mcap::McapError) -> Error + '_ {
        |source| Error::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// The entries of the metadata record `name`, if present.
    pub fn metadata(&self, name: &str) -> Result<Option<BTreeMap<String, String>>> {
        let Some(index) = self
            .summary
            .metadata_indexes
            .iter()
            .find(|i| i.name == name)
        else {
            return Ok(None);
        };
        let record = mcap::read::metadata(&self.bytes, index).map_err(self.mcap_err())?;
        Ok(Some(record.metadata))
    }

    /// Calls `each` with every message in file order, with its channel.
    pub(crate) fn for_each_message(
        &self,
        mut each: impl FnMut(&mcap::Channel, u64, &[u8]) -> Result<()>,
    ) -> Result<()> {
        let stream = mcap::MessageStream::new(&self.bytes).map_err(|e| Error::Truncated {
            path: self.path.clone(),
            reason: e.to_string(),
        })?;
        for m in stream {
            let m = m.map_err(|e| Error::Truncated {
                path: self.path.clone(),
                reason: e.to_string(),
            })?;
            each(&m.channel, m.log_time, &m.data)?;
        }
        Ok(())
    }

    /// Names of the metadata records and of the attachments.
    pub(crate) fn record_names(&self) -> (Vec<String>, Vec<(String, String)>) {
        (
            self.summary
                .metadata_indexes
                .iter()
                .map(|i| i.name.clone())
                .collect(),
            self.summary
                .attachment_indexes
                .iter()
                .map(|i| (i.name.clone(), i.media_type.clone()))
                .collect(),
        )
    }

    /// The data of the attachment `name`, if present.
    pub fn attachment(&self, name: &str) -> Result<Option<Vec<u8>>> {
        let Some(index) = self
            .summary
            .attachment_indexes
            .iter()
            .find(|i| i.name == name)
        else {
            return Ok(None);
        };
        let a = mcap::read::attachment(&self.bytes, index).map_err(self.mcap_err())?;
        Ok(Some(a.data.into_owned()))
    }
}

/// Decodes a Foxglove image message into RGB.
pub fn decode_image(schema: &str, data: &[u8]) -> std::result::Result<RgbImage, ImageError> {
    match schema {
        "foxglove.CompressedImage" => {
            let msg = CompressedImage::decode(data).map_err(|source| ImageError::Protobuf {
                schema: "foxglove.CompressedImage",
                source,
            })?;
            let format = match msg.format.as_str() {
                "png" => image::ImageFormat::Png,
                "jpeg" | "jpg" => image::ImageFormat::Jpeg,
                other => return Err(ImageError::Format(other.to_string())),
            };
            image::load_from_memory_with_format(&msg.data, format)
                .map(|i| i.into_rgb8())
                .map_err(ImageError::Decode)
        }
        "foxglove.RawImage" => {
            let msg = RawImage::decode(data).map_err(|source| ImageError::Protobuf {
                schema: "foxglove.RawImage",
                source,
            })?;
            raw_to_rgb(&msg)
        }
        other => Err(ImageError::Schema(other.to_string())),
    }
}

/// A `foxglove.RawImage` as RGB.
fn raw_to_rgb(msg: &RawImage) -> std::result::Result<RgbImage, ImageError> {
    let (w, h) = (msg.width as usize, msg.height as usize);
    let channels = match msg.encoding.as_str() {
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        "mono8" => 1,
        other => return Err(ImageError::Encoding(other.to_string())),
    };
    let step = if msg.step == 0 {
        w * channels
    } else {
        msg.step as usize
    };
    if step < w * channels || msg.data.len() < step * h {
        return Err(ImageError::Short {
            width: msg.width,
            height: msg.height,
            encoding: msg.encoding.clone(),
            needs: step * h,
            has: msg.data.len(),
        });
    }
    let mut out = RgbImage::new(msg.width, msg.height);
    for (y, row) in msg.data.chunks(step).take(h).enumerate() {
        for x in 0..w {
            let p = &row[x * channels..(x + 1) * channels];
            let rgb = match msg.encoding.as_str() {
                "bgr8" | "bgra8" => [p[2], p[1], p[0]],
                "mono8" => [p[0]; 3],
                _ => [p[0], p[1], p[2]],
            };
            out.put_pixel(x as u32, y as u32, image::Rgb(rgb));
        }
    }
    Ok(out)
}
