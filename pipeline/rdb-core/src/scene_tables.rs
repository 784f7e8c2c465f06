//! The frame and agent tables of a scene, as the training and report stages read them.

use std::collections::BTreeMap;
use std::path::Path;

use crate::tables;
use crate::{Error, Result};

/// The agents of one frame as (id, first coordinate, second coordinate), sorted by id.
pub type FrameAgents = Vec<(i64, f32, f32)>;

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
    pub agents: Vec<FrameAgents>,
    /// The same agents as (id, x_m, y_m) on the ground plane, where every
    /// agent of the table has a ground position (a scene with a homography).
    pub ground: Option<Vec<FrameAgents>>,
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
        let mut ground = Some(vec![Vec::new(); rows.len()]);
        for a in tables::read_agents(&agents_path)? {
            let Some(&i) = index.get(&a.frame) else {
                return Err(Error::Tables {
                    path: agents_path,
                    message: format!("agents at frame {} which has no image", a.frame),
                });
            };
            agents[i].push((a.state.id, a.state.row_norm as f32, a.state.col_norm as f32));
            ground = match (ground, a.state.x_m, a.state.y_m) {
                (Some(mut g), Some(x), Some(y)) => {
                    g[i].push((a.state.id, x as f32, y as f32));
                    Some(g)
                }
                _ => None,
            };
        }
        for a in agents.iter_mut().chain(ground.iter_mut().flatten()) {
            a.sort_by_key(|x| x.0);
        }
        Ok(Self {
            name: name.to_string(),
            frames: rows.iter().map(|r| r.frame).collect(),
            images: rows.into_iter().map(|r| r.image).collect(),
            agents,
            ground,
            frames_sha256: crate::sha256_file(&frames_path)?,
            agents_sha256: crate::sha256_file(&agents_path)?,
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
