//! `reports/<run>/scores.arrow`: every score of a report, one row per
//! protocol, fold, scene, model, horizon, window and agent, so that a user
//! can slice errors by any of them (polars, pyarrow) and `metrics.json`
//! can be recomputed from it.

use std::path::Path;
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, Float64Array, Float64Builder, Int64Array, ListArray, ListBuilder, StringArray,
    UInt64Array,
};
use arrow::datatypes::{DataType, Field, Schema};

use arrow::ipc::CompressionType;
use arrow::ipc::writer::IpcWriteOptions;

use crate::tables::{arrow_err, column, read_batches, write_batch_with};
use crate::{Error, Protocol, Result};

/// One agent's score in one window (or a window with no scored agent).
#[derive(Debug, Clone, PartialEq)]
pub struct ScoreRow {
    /// The protocol scored.
    pub protocol: Protocol,
    /// The fold (its test scene): the `scene` key of `metrics.json`.
    pub fold: String,
    /// The log the window comes from (`zara01`, `zara01_bench`).
    pub scene: String,
    /// The model variant as in `metrics.json` (`rdb`, `rdb@mean`, `rdb@best20`, `const_vel`).
    pub model: String,
    /// Predicted steps scored.
    pub horizon: u64,
    /// Frame number of the window's first observed frame.
    pub window_start: i64,
    /// The agent; `None` for a window in which no agent is scored (it still
    /// counts under the paper protocol).
    pub agent: Option<i64>,
    /// The agent's mean error over its scored steps.
    pub ade: Option<f64>,
    /// The agent's FDE under the protocol's rule (see `rdb_eval::AgentScore`).
    pub fde: Option<f64>,
    /// The error at each of the `horizon` steps, null where not scored.
    pub step_errors: Vec<Option<f64>>,
    /// Negative log-likelihood of the true positions, summed over `points`.
    pub nll_sum: f64,
    /// True positions the likelihood and coverage are taken at.
    pub points: u64,
    /// Of those, inside the predicted 1-sigma ellipse.
    pub inside_1sigma: u64,
    /// Of those, inside the 2-sigma ellipse.
    pub inside_2sigma: u64,
}

/// The schema of `scores.arrow` (`rdb:table = scores`).
pub fn scores_schema() -> Schema {
    let f = |name, ty, nullable| Field::new(name, ty, nullable);
    let item = Arc::new(Field::new("item", DataType::Float64, true));
    Schema::new_with_metadata(
        vec![
            f("protocol", DataType::Utf8, false),
            f("fold", DataType::Utf8, false),
            f("scene", DataType::Utf8, false),
            f("model", DataType::Utf8, false),
            f("horizon", DataType::UInt64, false),
            f("window_start", DataType::Int64, false),
            f("agent", DataType::Int64, true),
            f("ade", DataType::Float64, true),
            f("fde", DataType::Float64, true),
            f("step_errors", DataType::List(item), false),
            f("nll_sum", DataType::Float64, false),
            f("points", DataType::UInt64, false),
            f("inside_1sigma", DataType::UInt64, false),
            f("inside_2sigma", DataType::UInt64, false),
        ],
        crate::tables::metadata("scores", ""),
    )
}

/// Writes a scores table atomically.
pub fn write_scores(path: &Path, rows: &[ScoreRow]) -> Result<()> {
    let text = |g: fn(&ScoreRow) -> &str| -> ArrayRef {
        Arc::new(StringArray::from_iter_values(rows.iter().map(g)))
    };
    let float = |g: fn(&ScoreRow) -> Option<f64>| -> ArrayRef {
        Arc::new(Float64Array::from_iter(rows.iter().map(g)))
    };
    let count = |g: fn(&ScoreRow) -> u64| -> ArrayRef {
        Arc::new(UInt64Array::from_iter_values(rows.iter().map(g)))
    };
    let mut steps = ListBuilder::new(Float64Builder::new()).with_field(Arc::new(Field::new(
        "item",
        DataType::Float64,
        true,
    )));
    for r in rows {
        steps.values().extend(r.step_errors.iter().copied());
        steps.append(true);
    }
    let columns: Vec<ArrayRef> = vec![
        text(|r| r.protocol.name()),
        text(|r| &r.fold),
        text(|r| &r.scene),
        text(|r| &r.model),
        count(|r| r.horizon),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.window_start),
        )),
        Arc::new(Int64Array::from_iter(rows.iter().map(|r| r.agent))),
        float(|r| r.ade),
        float(|r| r.fde),
        Arc::new(steps.finish()),
        float(|r| Some(r.nll_sum)),
        count(|r| r.points),
        count(|r| r.inside_1sigma),
        count(|r| r.inside_2sigma),
    ];
    // A fold's rows run to tens of megabytes; LZ4 frames, which polars and
    // pyarrow read as they are, make them a fraction of that.
    let options = IpcWriteOptions::default()
        .try_with_compression(Some(CompressionType::LZ4_FRAME))
        .map_err(arrow_err(path))?;
    write_batch_with(path, scores_schema(), columns, options)
}

/// Reads a scores table.
pub fn read_scores(path: &Path) -> Result<Vec<ScoreRow>> {
    let mut out = Vec::new();
    for batch in read_batches(path, &scores_schema())? {
        let text = |name| column::<StringArray>(path, &batch, name);
        let float = |name| column::<Float64Array>(path, &batch, name);
        let count = |name| column::<UInt64Array>(path, &batch, name);
        let (protocol, fold, scene, model) = (
            text("protocol")?,
            text("fold")?,
            text("scene")?,
            text("model")?,
        );
        let (ade, fde, nll) = (float("ade")?, float("fde")?, float("nll_sum")?);
        let (horizon, points, in1, in2) = (
            count("horizon")?,
            count("points")?,
            count("inside_1sigma")?,
            count("inside_2sigma")?,
        );
        let start = column::<Int64Array>(path, &batch, "window_start")?;
        let agent = column::<Int64Array>(path, &batch, "agent")?;
        let steps = column::<ListArray>(path, &batch, "step_errors")?;
        let opt = |a: &Float64Array, i| (!a.is_null(i)).then(|| a.value(i));
        for i in 0..batch.num_rows() {
            let name = protocol.value(i);
            let protocol = Protocol::from_name(name).ok_or_else(|| Error::Schema {
                path: path.to_path_buf(),
                message: format!("row {i}: protocol {name:?}"),
            })?;
            let errors = steps.value(i);
            let errors = errors
                .as_any()
                .downcast_ref::<Float64Array>()
                .ok_or_else(|| Error::Schema {
                    path: path.to_path_buf(),
                    message: "step_errors items are not Float64".to_string(),
                })?;
            out.push(ScoreRow {
                protocol,
                fold: fold.value(i).to_string(),
                scene: scene.value(i).to_string(),
                model: model.value(i).to_string(),
                horizon: horizon.value(i),
                window_start: start.value(i),
                agent: (!agent.is_null(i)).then(|| agent.value(i)),
                ade: opt(ade, i),
                fde: opt(fde, i),
                step_errors: (0..errors.len()).map(|k| opt(errors, k)).collect(),
                nll_sum: nll.value(i),
                points: points.value(i),
                inside_1sigma: in1.value(i),
                inside_2sigma: in2.value(i),
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_with_their_nulls() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scores.arrow");
        let row = ScoreRow {
            protocol: Protocol::Paper,
            fold: "zara01".into(),
            scene: "zara01".into(),
            model: "rdb@mean".into(),
            horizon: 3,
            window_start: 40,
            agent: Some(7),
            ade: Some(0.5),
            fde: None,
            step_errors: vec![Some(0.25), None, Some(0.75)],
            nll_sum: -3.5,
            points: 2,
            inside_1sigma: 1,
            inside_2sigma: 2,
        };
        let empty = ScoreRow {
            agent: None,
            ade: None,
            step_errors: Vec::new(),
            nll_sum: 0.0,
            points: 0,
            inside_1sigma: 0,
            inside_2sigma: 0,
            protocol: Protocol::Benchmark,
            ..row.clone()
        };
        write_scores(&path, &[row.clone(), empty.clone()]).unwrap();
        assert_eq!(read_scores(&path).unwrap(), vec![row, empty]);
    }
}
