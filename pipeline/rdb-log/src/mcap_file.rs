use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};
use serde::Serialize;

use crate::{Error, McapRecording, Result};

/// A channel added to an [`McapFile`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelId(u16);

/// An MCAP file being written through a temporary file beside its final
/// path; [`McapFile::finish`] renames it into place, and dropping it
/// unfinished removes the temporary file, so a failed run leaves no partial log.
pub struct McapFile {
    path: PathBuf,
    tmp: tempfile::TempPath,
    writer: Writer<BufWriter<File>>,
    sequence: u32,
    buf: Vec<u8>,
}

impl McapFile {
    /// Starts writing `path` (zstd chunks).
    pub fn create(path: &Path) -> Result<Self> {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let io = |op, source| {
            Error::Core(rdb_core::Error::Io {
                op,
                path: dir.clone(),
                source,
            })
        };
        std::fs::create_dir_all(&dir).map_err(|e| io("create folder", e))?;
        let tmp = tempfile::Builder::new()
            .prefix(rdb_core::PARTIAL_PREFIX)
            .suffix(".mcap")
            .tempfile_in(&dir)
            .map_err(|e| io("create a temporary file in", e))?;
        let (file, tmp) = tmp.into_parts();
        let writer = WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .profile("rdb")
            .create(BufWriter::new(file))
            .map_err(|source| Error::Mcap {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            writer,
            sequence: 0,
            buf: Vec::new(),
        })
    }

    fn err(&self) -> impl Fn(mcap::McapError) -> Error + '_ {
        |source| Error::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// Adds a channel of a Foxglove (protobuf) message type.
    pub fn add_foxglove_channel<T: foxglove::Encode>(&mut self, topic: &str) -> Result<ChannelId> {
        let schema = T::get_schema().ok_or_else(|| Error::BadRecord {
            path: self.path.clone(),
            record: topic.to_string(),
            message: "foxglove type without a schema".to_string(),
        })?;
        let schema_id = self
            .writer
            .add_schema(&schema.name, &schema.encoding, &schema.data)
            .map_err(self.err())?;
        let id = self
            .writer
            .add_channel(
                schema_id,
                topic,
                &T::get_message_encoding(),
                &BTreeMap::new(),
            )
            .map_err(self.err())?;
        Ok(ChannelId(id))
    }

    /// Adds a JSON channel with a JSON Schema.
    pub fn add_json_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &str,
    ) -> Result<ChannelId> {
        let schema_id = self
            .writer
            .add_schema(schema_name, "jsonschema", schema.as_bytes())
            .map_err(self.err())?;
        let id = self
            .writer
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(self.err())?;
        Ok(ChannelId(id))
    }

    fn write_raw(&mut self, channel: ChannelId, log_time: u64, data: &[u8]) -> Result<()> {
        let header = MessageHeader {
            channel_id: channel.0,
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        self.sequence += 1;
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|source| Error::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    /// Writes a Foxglove message at `log_time` (ns).
    pub fn write_foxglove<T: foxglove::Encode>(
        &mut self,
        channel: ChannelId,
        log_time: u64,
        msg: &T,
    ) -> Result<()> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        if let Some(n) = msg.encoded_len() {
            buf.reserve(n);
        }
        let encoded = msg.encode(&mut buf).map_err(|e| Error::BadRecord {
            path: self.path.clone(),
            record: format!("message {}", self.sequence),
            message: e.to_string(),
        });
        let result = encoded.and_then(|()| self.write_raw(channel, log_time, &buf));
        self.buf = buf;
        result
    }

    /// Writes a JSON message at `log_time` (ns).
    pub fn write_json<T: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time: u64,
        msg: &T,
    ) -> Result<()> {
        let data = serde_json::to_vec(msg).map_err(|e| Error::BadRecord {
            path: self.path.clone(),
            record: format!("message {}", self.sequence),
            message: e.to_string(),
        })?;
        self.write_raw(channel, log_time, &data)
    }

    /// Writes a metadata record.
    pub fn write_metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()> {
        let record = Metadata {
            name: name.to_string(),
            metadata: entries,
        };
        self.writer.write_metadata(&record).map_err(self.err())
    }

    /// Attaches a file.
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> Result<()> {
        let attachment = Attachment {
            log_time: 0,
            create_time: 0,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: std::borrow::Cow::Borrowed(data),
        };
        self.writer.attach(&attachment).map_err(self.err())
    }

    /// Copies every channel, message, metadata record and attachment of
    /// `src`, so that a review log starts as its scene log.
    pub fn copy_from(&mut self, src: &McapRecording) -> Result<()> {
        let mut channels: BTreeMap<u16, ChannelId> = BTreeMap::new();
        src.for_each_message(|channel, log_time, data| {
            let id = match channels.get(&channel.id) {
                Some(id) => *id,
                None => {
                    let schema_id = match &channel.schema {
                        Some(s) => self
                            .writer
                            .add_schema(&s.name, &s.encoding, &s.data)
                            .map_err(self.err())?,
                        None => 0,
                    };
                    let id = ChannelId(
                        self.writer
                            .add_channel(
                                schema_id,
                                &channel.topic,
                                &channel.message_encoding,
                                &channel.metadata,
                            )
                            .map_err(self.err())?,
                    );
                    channels.insert(channel.id, id);
                    id
                }
            };
            self.write_raw(id, log_time, data)
        })?;
        let (metadata, attachments) = src.record_names();
        for name in metadata {
            if let Some(entries) = src.metadata(&name)? {
                self.write_metadata(&name, entries)?;
            }
        }
        for (name, media_type) in attachments {
            if let Some(data) = src.attachment(&name)? {
                self.attach(&name, &media_type, &data)?;
            }
        }
        Ok(())
    }

    /// Writes the summary, syncs the file and renames it into place.
    pub fn finish(self) -> Result<()> {
        let McapFile {
            path,
            tmp,
            mut writer,
            ..
        } = self;
        let io = |op, source| {
            Error::Core(rdb_core::Error::Io {
                op,
                path: path.clone(),
                source,
            })
        };
        writer.finish().map_err(|source| Error::Mcap {
            path: path.clone(),
            source,
        })?;
        let file = writer
            .into_inner()
            .into_inner()
            .map_err(|e| io("write", e.into_error()))?;
        file.sync_all().map_err(|e| io("write", e))?;
        rdb_core::publish_permissions(&tmp).map_err(|e| io("set permissions of", e))?;
        tmp.persist(&path).map_err(|e| io("rename into", e.error))?;
        Ok(())
    }
}
