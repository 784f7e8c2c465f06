//! The frame and agent tables of a scene, as the training stages read them.

use std::collections::BTreeMap;
use std::path::Path;

use burn::prelude::*;
use rdb_core::tables::{self, FRAME_BYTES, FRAME_SIDE};

use crate::{Error, Result};

/// One scene's tables: frames in frame order, and each frame's agents.
#[derive(Debug, Clone)]
pub struct SceneTables {
    /// Scene (log) name.
    pub name: String,
    /// Frame numbers, ascending.
    pub frames: Vec<i64>,
    /// The 64x64 RGB images, `FRAME_BYTES` each, in frame order.
    pub images: Vec<Vec<u8>>,
    /// Per frame, the agents present as (id, row_norm, col_norm), sorted by id.
    pub agents: Vec<Vec<(i64, f32, f32)>>,
    /// SHA-256 of the frames table.
    pub frames_sha256: String,
    /// SHA-256 of the agents table.
    pub agents_sha256: String,
}

impl SceneTables {
    /// Reads `<dir>/<name>.frames.arrow` and `<dir>/<name>.agents.arrow`.
    pub fn load(dir: &Path, name: &str) -> Result<Self> {
        let frames_path = dir.join(format!("{name}.frames.arrow"));
        let agents_path = dir.join(format!("{name}.agents.arrow"));
        for p in [&frames_path, &agents_path] {
            if !p.exists() {
                return Err(Error::MissingTable(p.clone()));
            }
        }
        let mut rows = tables::read_frames(&frames_path)?;
        rows.sort_by_key(|r| r.frame);
        let index: BTreeMap<i64, usize> =
            rows.iter().enumerate().map(|(i, r)| (r.frame, i)).collect();
        let mut agents = vec![Vec::new(); rows.len()];
        for a in tables::read_agents(&agents_path)? {
            let Some(&i) = index.get(&a.frame) else {
                return Err(Error::Data(format!(
                    "{}: agents at frame {} which has no image",
                    agents_path.display(),
                    a.frame
                )));
            };
            agents[i].push((a.state.id, a.state.row_norm as f32, a.state.col_norm as f32));
        }
        for a in &mut agents {
            a.sort_by_key(|x| x.0);
        }
        Ok(Self {
            name: name.to_string(),
            frames: rows.iter().map(|r| r.frame).collect(),
            images: rows.into_iter().map(|r| r.image).collect(),
            agents,
            frames_sha256: rdb_core::sha256_file(&frames_path)?,
            agents_sha256: rdb_core::sha256_file(&agents_path)?,
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the scene has no frames.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

/// Frames `[n, 3, 64, 64]` in [0, 1] from HWC bytes.
pub fn frames_tensor(images: &[&[u8]], device: &Device) -> Tensor<4> {
    let n = images.len();
    let plane = FRAME_SIDE * FRAME_SIDE;
    let mut data = vec![0f32; n * FRAME_BYTES];
    for (i, img) in images.iter().enumerate() {
        let out = &mut data[i * FRAME_BYTES..(i + 1) * FRAME_BYTES];
        for (p, px) in img.chunks_exact(3).enumerate() {
            for c in 0..3 {
                out[c * plane + p] = f32::from(px[c]) / 255.0;
            }
        }
    }
    Tensor::from_data(
        TensorData::new(data, [n, 3, FRAME_SIDE, FRAME_SIDE]),
        device,
    )
}

/// D's conditioning vector of one frame: (row, col, present) for up to
/// `max_agents` agents in id order, zero-padded.
pub fn agents_vector(agents: &[(i64, f32, f32)], max_agents: usize, out: &mut [f32]) {
    out.fill(0.0);
    for (slot, (_, row, col)) in agents.iter().take(max_agents).enumerate() {
        out[slot * 3] = *row;
        out[slot * 3 + 1] = *col;
        out[slot * 3 + 2] = 1.0;
    }
}

/// A window of `len` consecutive annotated frames of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Window {
    /// Index of the scene in the stage's scene list.
    pub(crate) scene: usize,
    /// First frame index.
    pub(crate) start: usize,
}

/// Every window of `len` frames, stride 1, over the scenes.
pub(crate) fn windows(scenes: &[SceneTables], len: usize) -> Vec<Window> {
    scenes
        .iter()
        .enumerate()
        .flat_map(|(s, t)| windows_in(s, t.len(), len))
        .collect()
}

/// Every window of `len` frames, stride 1, within the first `frames`
/// frames of scene `scene` (the test scene's adaptation part).
pub(crate) fn windows_in(scene: usize, frames: usize, len: usize) -> Vec<Window> {
    (0..(frames + 1).saturating_sub(len))
        .map(|start| Window { scene, start })
        .collect()
}

/// One B training sample: every agent seen in a window, its positions and presence.
#[derive(Debug, Clone)]
pub(crate) struct AgentTracks {
    /// Positions `[agents][len]` as (row, col), zero where absent.
    pub(crate) positions: Vec<Vec<[f32; 2]>>,
    /// Presence `[agents][len]`.
    pub(crate) present: Vec<Vec<bool>>,
}

/// The tracks of every agent present somewhere in `len` frames from `start`.
pub(crate) fn agent_tracks(scene: &SceneTables, start: usize, len: usize) -> AgentTracks {
    let mut ids: Vec<i64> = scene.agents[start..start + len]
        .iter()
        .flatten()
        .map(|a| a.0)
        .collect();
    ids.sort_unstable();
    ids.dedup();
    let mut positions = vec![vec![[0.0; 2]; len]; ids.len()];
    let mut present = vec![vec![false; len]; ids.len()];
    for (t, frame) in scene.agents[start..start + len].iter().enumerate() {
        for (id, row, col) in frame {
            if let Ok(k) = ids.binary_search(id) {
                positions[k][t] = [*row, *col];
                present[k][t] = true;
            }
        }
    }
    AgentTracks { positions, present }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agents_vector_pads_and_truncates() {
        let mut v = vec![9.0; 6];
        agents_vector(&[(3, 0.1, 0.2), (5, 0.3, 0.4), (7, 0.5, 0.6)], 2, &mut v);
        assert_eq!(v, vec![0.1, 0.2, 1.0, 0.3, 0.4, 1.0]);
        agents_vector(&[], 2, &mut v);
        assert_eq!(v, vec![0.0; 6]);
    }

    #[test]
    fn tracks_mark_presence() {
        let scene = SceneTables {
            name: "s".into(),
            frames: vec![0, 10, 20],
            images: vec![vec![0; FRAME_BYTES]; 3],
            agents: vec![
                vec![(1, 0.1, 0.1)],
                vec![(1, 0.2, 0.2), (2, 0.5, 0.5)],
                vec![(2, 0.6, 0.6)],
            ],
            frames_sha256: String::new(),
            agents_sha256: String::new(),
        };
        let t = agent_tracks(&scene, 0, 3);
        assert_eq!(
            t.present,
            vec![vec![true, true, false], vec![false, true, true]]
        );
        assert_eq!(t.positions[1][2], [0.6, 0.6]);
        assert_eq!(
            windows(&[scene], 2),
            vec![Window { scene: 0, start: 0 }, Window { scene: 0, start: 1 }]
        );
    }
}
