//! The scenes a fold is scored on, in the coordinates of the model and of the protocol.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rdb_core::fold::TableHashes;
use rdb_core::{Homography, SceneMeta};
use rdb_eval::{Forecast, Gaussian, Protocol, Tracks};

use crate::{Error, Result};

/// One test log, ready to predict and score.
pub(crate) struct EvalScene {
    /// Log name (`zara01`, `students003_bench`).
    pub(crate) name: String,
    /// The protocol this log serves.
    pub(crate) protocol: Protocol,
    /// Agents in normalised pixels (row/H, col/W): what the models read.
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

    /// Converts a forecast in normalised pixels to the protocol's coordinates.
    pub(crate) fn to_protocol(&self, f: Forecast) -> Result<Forecast> {
        match self.protocol {
            Protocol::Paper | Protocol::Robot => Ok(f),
            Protocol::Benchmark => {
                let h = self.meta.homography.as_ref().ok_or_else(|| {
                    Error::Data(format!(
                        "{}: the benchmark protocol needs the scene's homography",
                        self.name
                    ))
                })?;
                let map = |p: [f64; 2]| to_world(h, p);
                Ok(Forecast {
                    samples: f
                        .samples
                        .iter()
                        .map(|s| s.iter().map(|p| map(*p)).collect())
                        .collect(),
                    gaussians: f
                        .mean
                        .iter()
                        .zip(&f.gaussians)
                        .map(|(m, g)| gaussian_to_world(h, *m, *g))
                        .collect(),
                    mean: f.mean.iter().map(|p| map(*p)).collect(),
                })
            }
        }
    }
}

/// Normalised pixels (row/H, col/W) to ground-plane meters.
fn to_world(h: &Homography, p: [f64; 2]) -> [f64; 2] {
    let (x, y) = h.pixel_to_world(p[0] * f64::from(h.height), p[1] * f64::from(h.width));
    [x, y]
}

/// A Gaussian in normalised pixels carried to meters through the
/// homography's Jacobian at its centre.
fn gaussian_to_world(h: &Homography, centre: [f64; 2], g: Gaussian) -> Gaussian {
    let eps = 1e-4;
    let mut j = [[0.0; 2]; 2];
    for k in 0..2 {
        let (mut a, mut b) = (centre, centre);
        a[k] -= eps;
        b[k] += eps;
        let (pa, pb) = (to_world(h, a), to_world(h, b));
        for i in 0..2 {
            j[i][k] = (pb[i] - pa[i]) / (2.0 * eps);
        }
    }
    let c = g.rho * g.sigma[0] * g.sigma[1];
    let s = [[g.sigma[0].powi(2), c], [c, g.sigma[1].powi(2)]];
    // J S J^T
    let mut js = [[0.0; 2]; 2];
    for i in 0..2 {
        for k in 0..2 {
            js[i][k] = (0..2).map(|m| j[i][m] * s[m][k]).sum();
        }
    }
    let mut w = [[0.0; 2]; 2];
    for i in 0..2 {
        for k in 0..2 {
            w[i][k] = (0..2).map(|m| js[i][m] * j[k][m]).sum();
        }
    }
    let sigma = [w[0][0].sqrt(), w[1][1].sqrt()];
    Gaussian {
        sigma,
        rho: (w[0][1] / (sigma[0] * sigma[1])).clamp(-1.0, 1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rdb_core::PixelConvention;

    #[test]
    fn gaussians_scale_with_the_homography() {
        // 2 m per image height, 3 m per image width along swapped axes.
        let h = Homography::new(
            [
                [0.0, 3.0 / 100.0, 0.0],
                [2.0 / 50.0, 0.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            PixelConvention::RowCol,
            100,
            50,
        )
        .unwrap();
        let w = gaussian_to_world(
            &h,
            [0.5, 0.5],
            Gaussian {
                sigma: [0.1, 0.2],
                rho: 0.5,
            },
        );
        // x = 3 * col_norm, y = 2 * row_norm: sigma_x = 3 * 0.2, sigma_y = 2 * 0.1.
        assert!((w.sigma[0] - 0.6).abs() < 1e-6, "{w:?}");
        assert!((w.sigma[1] - 0.2).abs() < 1e-6, "{w:?}");
        assert!((w.rho - 0.5).abs() < 1e-6, "{w:?}");
        let p = to_world(&h, [0.5, 0.25]);
        assert!(
            (p[0] - 0.75).abs() < 1e-9 && (p[1] - 1.0).abs() < 1e-9,
            "{p:?}"
        );
    }
}
