//! The Arrow IPC tables that `rdb frames` writes and the training stages read.
//!
//! Both carry `rdb:schema_version` in their schema metadata; a breaking change
//! of columns bumps it.

use std::collections::HashMap;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, FixedSizeListArray, Float64Array, Int64Array, RecordBatch, StringArray,
    UInt8Array, UInt64Array,
};
use arrow::datatypes::{DataType, Field, Schema};
use arrow::ipc::reader::FileReader;
use arrow::ipc::writer::{FileWriter, IpcWriteOptions};

use crate::{AgentState, Error, Result, write_atomic};

/// Side of the square frames R sees.
pub const FRAME_SIDE: usize = 64;
/// Bytes of one 64x64 RGB frame.
pub const FRAME_BYTES: usize = FRAME_SIDE * FRAME_SIDE * 3;
/// Version of the table schemas, in each table's metadata.
pub const SCHEMA_VERSION: &str = "1";

/// One 64x64 CLAHE-normalised RGB frame (row-major, interleaved RGB).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRow {
    /// Frame number in the scene's numbering.
    pub frame: i64,
    /// Time from the start of the recording.
    pub timestamp_ns: u64,
    /// `FRAME_BYTES` bytes.
    pub image: Vec<u8>,
}

/// One agent at one frame: a row of the agents table.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentRow {
    /// Frame number.
    pub frame: i64,
    /// Time from the start of the recording.
    pub timestamp_ns: u64,
    /// The agent.
    pub state: AgentState,
}

pub(crate) fn metadata(kind: &str, scene: &str) -> HashMap<String, String> {
    HashMap::from([
        ("rdb:schema_version".to_string(), SCHEMA_VERSION.to_string()),
        ("rdb:table".to_string(), kind.to_string()),
        ("rdb:scene".to_string(), scene.to_string()),
    ])
}

/// The schema of `<scene>.frames.arrow`.
pub fn frames_schema(scene: &str) -> Schema {
    let item = Field::new("item", DataType::UInt8, false);
    Schema::new_with_metadata(
        vec![
            Field::new("scene", DataType::Utf8, false),
            Field::new("frame", DataType::Int64, false),
            Field::new("timestamp_ns", DataType::UInt64, false),
            Field::new(
                "image",
                DataType::FixedSizeList(Arc::new(item), FRAME_BYTES as i32),
                false,
            ),
        ],
        metadata("frames", scene),
    )
}

/// The schema of `<scene>.agents.arrow`.
pub fn agents_schema(scene: &str) -> Schema {
    let f = |name, ty, nullable| Field::new(name, ty, nullable);
    Schema::new_with_metadata(
        vec![
            f("scene", DataType::Utf8, false),
            f("frame", DataType::Int64, false),
            f("timestamp_ns", DataType::UInt64, false),
            f("id", DataType::Int64, false),
            f("row", DataType::Float64, false),
            f("col", DataType::Float64, false),
            f("row_norm", DataType::Float64, false),
            f("col_norm", DataType::Float64, false),
            f("x_m", DataType::Float64, true),
            f("y_m", DataType::Float64, true),
        ],
        metadata("agents", scene),
    )
}

pub(crate) fn arrow_err(path: &Path) -> impl Fn(arrow::error::ArrowError) -> Error + '_ {
    move |source| Error::Arrow {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn write_batch(path: &Path, schema: Schema, columns: Vec<ArrayRef>) -> Result<()> {
    write_batch_with(path, schema, columns, IpcWriteOptions::default())
}

/// Writes one batch with `options` (compression, for one).
pub(crate) fn write_batch_with(
    path: &Path,
    schema: Schema,
    columns: Vec<ArrayRef>,
    options: IpcWriteOptions,
) -> Result<()> {
    let schema = Arc::new(schema);
    let batch = RecordBatch::try_new(schema.clone(), columns).map_err(arrow_err(path))?;
    write_atomic(path, |w| {
        let mut writer =
            FileWriter::try_new_with_options(w, &schema, options).map_err(arrow_err(path))?;
        writer.write(&batch).map_err(arrow_err(path))?;
        writer.finish().map_err(arrow_err(path))
    })
}

/// Writes a frames table atomically.
pub fn write_frames(path: &Path, scene: &str, rows: &[FrameRow]) -> Result<()> {
    let mut bytes = Vec::with_capacity(rows.len() * FRAME_BYTES);
    for r in rows {
        if r.image.len() != FRAME_BYTES {
            return Err(Error::Schema {
                path: path.to_path_buf(),
                message: format!(
                    "frame {} has {} bytes, not {FRAME_BYTES}",
                    r.frame,
                    r.image.len()
                ),
            });
        }
        bytes.extend_from_slice(&r.image);
    }
    let item = Arc::new(Field::new("item", DataType::UInt8, false));
    let images = FixedSizeListArray::try_new(
        item,
        FRAME_BYTES as i32,
        Arc::new(UInt8Array::from(bytes)),
        None,
    )
    .map_err(arrow_err(path))?;
    let columns: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from(vec![scene; rows.len()])),
        Arc::new(Int64Array::from_iter_values(rows.iter().map(|r| r.frame))),
        Arc::new(UInt64Array::from_iter_values(
            rows.iter().map(|r| r.timestamp_ns),
        )),
        Arc::new(images),
    ];
    write_batch(path, frames_schema(scene), columns)
}

/// Writes an agents table atomically.
pub fn write_agents(path: &Path, scene: &str, rows: &[AgentRow]) -> Result<()> {
    let f64s = |f: fn(&AgentState) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from_iter_values(
            rows.iter().map(|r| f(&r.state)),
        ))
    };
    let opt = |f: fn(&AgentState) -> Option<f64>| -> ArrayRef {
        Arc::new(rows.iter().map(|r| f(&r.state)).collect::<Float64Array>())
    };
    let columns: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from(vec![scene; rows.len()])),
        Arc::new(Int64Array::from_iter_values(rows.iter().map(|r| r.frame))),
        Arc::new(UInt64Array::from_iter_values(
            rows.iter().map(|r| r.timestamp_ns),
        )),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.state.id),
        )),
        f64s(|s| s.row),
        f64s(|s| s.col),
        f64s(|s| s.row_norm),
        f64s(|s| s.col_norm),
        opt(|s| s.x_m),
        opt(|s| s.y_m),
    ];
    write_batch(path, agents_schema(scene), columns)
}

pub(crate) fn read_batches(path: &Path, expected: &Schema) -> Result<Vec<RecordBatch>> {
    let file = File::open(path).map_err(|e| Error::Io {
        op: "read",
        path: path.to_path_buf(),
        source: e,
    })?;
    let reader = FileReader::try_new(file, None).map_err(arrow_err(path))?;
    let got = reader.schema();
    if got.fields() != expected.fields() {
        return Err(Error::Schema {
            path: path.to_path_buf(),
            message: format!(
                "columns {:?}, expected {:?}",
                got.fields(),
                expected.fields()
            ),
        });
    }
    reader
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(arrow_err(path))
}

pub(crate) fn column<'a, T: 'static>(
    path: &Path,
    batch: &'a RecordBatch,
    name: &str,
) -> Result<&'a T> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| Error::Schema {
            path: path.to_path_buf(),
            message: format!("column {name} is missing or of the wrong type"),
        })
}

/// Reads a frames table.
pub fn read_frames(path: &Path) -> Result<Vec<FrameRow>> {
    let mut out = Vec::new();
    for batch in read_batches(path, &frames_schema(""))? {
        let frame = column::<Int64Array>(path, &batch, "frame")?;
        let ts = column::<UInt64Array>(path, &batch, "timestamp_ns")?;
        let images = column::<FixedSizeListArray>(path, &batch, "image")?;
        let values = images
            .values()
            .as_any()
            .downcast_ref::<UInt8Array>()
            .ok_or_else(|| Error::Schema {
                path: path.to_path_buf(),
                message: "image items are not UInt8".to_string(),
            })?;
        for i in 0..batch.num_rows() {
            let start = (images.offset() + i) * FRAME_BYTES;
            out.push(FrameRow {
                frame: frame.value(i),
                timestamp_ns: ts.value(i),
                image: values.values()[start..start + FRAME_BYTES].to_vec(),
            });
        }
    }
    Ok(out)
}

/// Reads an agents table.
pub fn read_agents(path: &Path) -> Result<Vec<AgentRow>> {
    let mut out = Vec::new();
    for batch in read_batches(path, &agents_schema(""))? {
        let frame = column::<Int64Array>(path, &batch, "frame")?;
        let ts = column::<UInt64Array>(path, &batch, "timestamp_ns")?;
        let id = column::<Int64Array>(path, &batch, "id")?;
        let f = |name| column::<Float64Array>(path, &batch, name);
        let (row, col, rn, cn, x, y) = (
            f("row")?,
            f("col")?,
            f("row_norm")?,
            f("col_norm")?,
            f("x_m")?,
            f("y_m")?,
        );
        let opt = |a: &Float64Array, i| (!a.is_null(i)).then(|| a.value(i));
        for i in 0..batch.num_rows() {
            out.push(AgentRow {
                frame: frame.value(i),
                timestamp_ns: ts.value(i),
                state: AgentState {
                    id: id.value(i),
                    row: row.value(i),
                    col: col.value(i),
                    row_norm: rn.value(i),
                    col_norm: cn.value(i),
                    x_m: opt(x, i),
                    y_m: opt(y, i),
                },
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.frames.arrow");
        let rows: Vec<FrameRow> = (0..3)
            .map(|i| FrameRow {
                frame: i * 10,
                timestamp_ns: i as u64 * 400_000_000,
                image: (0..FRAME_BYTES)
                    .map(|b| ((b as i64 + i) % 251) as u8)
                    .collect(),
            })
            .collect();
        write_frames(&path, "s", &rows).unwrap();
        assert_eq!(read_frames(&path).unwrap(), rows);
    }

    #[test]
    fn agents_round_trip_with_nulls() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.agents.arrow");
        let state = |id, x_m| AgentState {
            id,
            row: 1.5,
            col: 2.5,
            row_norm: 0.1,
            col_norm: 0.2,
            x_m,
            y_m: x_m,
        };
        let rows = vec![
            AgentRow {
                frame: 0,
                timestamp_ns: 0,
                state: state(1, Some(3.0)),
            },
            AgentRow {
                frame: 10,
                timestamp_ns: 5,
                state: state(2, None),
            },
        ];
        write_agents(&path, "s", &rows).unwrap();
        assert_eq!(read_agents(&path).unwrap(), rows);
    }

    #[test]
    fn wrong_table_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.agents.arrow");
        write_agents(&path, "s", &[]).unwrap();
        let err = read_frames(&path).unwrap_err().to_string();
        assert!(err.contains("s.agents.arrow"), "{err}");
    }
}
