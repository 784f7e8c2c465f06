//! The scenes a fold is scored on, in the coordinates of the model and of the protocol.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rdb_core::fold::TableHashes;
use rdb_core::{Homography, SceneMeta};
use rdb_eval::{Protocol, Tracks};

use crate::{Error, Result};

/// One test log, ready to predict and score.
pub(crate) struct EvalScene {
    /// Log name (`zara01`, `students003_bench`).
    pub(crate) name: String,
    /// The protocol this log serves.
    pub(crate) protocol: Protocol,
    /// Agents in normalised pixels (row/H, col/W): what D reads, and the
    /// paper and robot protocols' Bs (the benchmark's read `coords`).
    pub(crate) norm: Tracks,
    /// The same agents and frames in the protocol's coordinates.
    pub(crate) coords: Tracks,
    /// R's latent of each frame of `norm`.
    pub(crate) latents: Vec<Vec<f32>>,
    /// The 64x64 frames of `norm`'s frames, for the figures and the review log.
    pub(crate) images: Vec<Vec<u8>>,
    /// Log time of each frame of `norm` (ns).
    pub(crate) timestamps: Vec<u64>,
    /// The scene log's metadata.
    pub(crate) meta: SceneMeta,
    /// The scene log.
    pub(crate) log: PathBuf,
    /// The SHA-256 of the tables read.
    pub(crate) tables: TableHashes,
}

impl EvalScene {
    /// Reads the log's tables and metadata; latents come from `encode`.
    pub(crate) fn load(
        tables: &Path,
        logs: &Path,
        name: &str,
        protocol: Protocol,
        encode: impl FnOnce(&[Vec<u8>]) -> Result<Vec<Vec<f32>>>,
    ) -> Result<Self> {
        let log = logs.join(format!("{name}.mcap"));
        let scene_log = rdb_log::SceneLog::open(&log)?;
        Self::from_log(tables, log, &scene_log, name, protocol, encode)
    }

    /// As [`EvalScene::load`], under the protocol the log was ingested for,
    /// which must be a fold's (paper or robot): a benchmark log is only
    /// ever scored beside a fold's own, so it is refused before encoding.
    pub(crate) fn load_own(
        tables: &Path,
        logs: &Path,
        name: &str,
        encode: impl FnOnce(&[Vec<u8>]) -> Result<Vec<Vec<f32>>>,
    ) -> Result<Self> {
        let log = logs.join(format!("{name}.mcap"));
        let scene_log = rdb_log::SceneLog::open(&log)?;
        let protocol = scene_log.meta().protocol;
        if protocol == Protocol::Benchmark {
            return Err(Error::Data(format!(
                "{}: a fold's test log is a paper or robot log, this one is for protocol {protocol}",
                log.display()
            )));
        }
        Self::from_log(tables, log, &scene_log, name, protocol, encode)
    }

    /// The scene from its opened log, under `protocol`.
    fn from_log(
        tables: &Path,
        log: PathBuf,
        scene_log: &rdb_log::SceneLog,
        name: &str,
        protocol: Protocol,
        encode: impl FnOnce(&[Vec<u8>]) -> Result<Vec<Vec<f32>>>,
    ) -> Result<Self> {
        let meta = scene_log.meta().clone();
        let times: HashMap<i64, u64> = scene_log
            .agent_states()?
            .into_iter()
            .map(|s| (s.frame, s.timestamp_ns))
            .collect();
        let tables_of = rdb_core::SceneTables::load(tables, name)?;
        let agents_path = tables.join(format!("{name}.agents.arrow"));
        let rows = rdb_core::tables::read_agents(&agents_path)?;
        let mut coords_rows = Vec::with_capacity(rows.len());
        for r in &rows {
            let p = match protocol {
                Protocol::Paper | Protocol::Robot => [r.state.row_norm, r.state.col_norm],
                Protocol::Benchmark => match (r.state.x_m, r.state.y_m) {
                    (Some(x), Some(y)) => [x, y],
                    _ => {
                        return Err(Error::Data(format!(
                            "{}: agent {} at frame {} has no ground-plane position, which the benchmark protocol needs",
                            agents_path.display(),
                            r.state.id,
                            r.frame
                        )));
                    }
                },
            };
            coords_rows.push((r.frame, r.state.id, p));
        }
        let norm = Tracks::from_rows(
            rows.iter()
                .map(|r| (r.frame, r.state.id, [r.state.row_norm, r.state.col_norm])),
        );
        let coords = Tracks::from_rows(coords_rows);
        let index: HashMap<i64, usize> = tables_of
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| (*f, i))
            .collect();
        let images: Vec<Vec<u8>> = norm
            .frames
            .iter()
            .map(|f| {
                index
                    .get(f)
                    .map(|&i| tables_of.images[i].clone())
                    .ok_or_else(|| {
                        Error::Data(format!("{name}: frame {f} has agents but no image"))
                    })
            })
            .collect::<Result<_>>()?;
        let latents = encode(&images)?;
        let timestamps = norm
            .frames
            .iter()
            .map(|f| times.get(f).copied().unwrap_or(0))
            .collect();
        Ok(Self {
            name: name.to_string(),
            protocol,
            norm,
            coords,
            latents,
            images,
            timestamps,
            meta,
            log,
            tables: TableHashes {
                frames_sha256: tables_of.frames_sha256,
                agents_sha256: tables_of.agents_sha256,
            },
        })
    }

    /// The scene's homography, which the benchmark protocol needs.
    pub(crate) fn homography(&self) -> Result<&Homography> {
        self.meta.homography.as_ref().ok_or_else(|| {
            Error::Data(format!(
                "{}: the benchmark protocol needs the scene's homography",
                self.name
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_benchmark_log_is_refused_as_a_folds_own_before_its_frames_are_encoded() {
        let dir = tempfile::tempdir().unwrap();
        let meta = SceneMeta {
            name: "eth_bench".into(),
            fps: 2.5,
            width: 64,
            height: 64,
            homography: None,
            frames_source: rdb_core::FramesSource::Rendered,
            annotation_file: "world.txt".into(),
            annotation_sha256: String::new(),
            protocol: Protocol::Benchmark,
            video_file: None,
        };
        let path = dir.path().join("eth_bench.mcap");
        rdb_log::SceneLogWriter::create(&path, &meta, None)
            .unwrap()
            .finish()
            .unwrap();
        let err = EvalScene::load_own(dir.path(), dir.path(), "eth_bench", |_| {
            panic!("a refused log is never encoded")
        })
        .err()
        .expect("a benchmark log is not a fold's own");
        let text = err.to_string();
        assert!(
            text.contains("eth_bench.mcap") && text.contains("protocol benchmark"),
            "{text}"
        );
    }
}
