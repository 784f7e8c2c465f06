//! Windows and agent tracks over a scene's tables, as the training stages read them.

pub(crate) use rdb_core::SceneTables;
use rdb_core::{FrameAgents, Space};

use crate::{Error, Result};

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

/// `windows` of `len` frames over `scenes` parted into those B trains on
/// and those it validates on: a scene's validation windows lie in the last
/// `share` of its frames (at least one window's), its training windows
/// wholly before them (the windows across the boundary are in neither, so
/// no frame is in both).
pub(crate) fn split_validation(
    windows: &[Window],
    frames: &[usize],
    len: usize,
    share: f64,
) -> (Vec<Window>, Vec<Window>) {
    let boundary = |scene: usize| {
        let n = frames[scene];
        n - ((n as f64 * share).round() as usize).max(len).min(n)
    };
    let (mut train, mut validation) = (Vec::new(), Vec::new());
    for &w in windows {
        let b = boundary(w.scene);
        if share == 0.0 || w.start + len <= b {
            train.push(w);
        } else if w.start >= b {
            validation.push(w);
        }
    }
    (train, validation)
}

/// One B training sample: every agent seen in a window, its positions and presence.
#[derive(Debug, Clone)]
pub(crate) struct AgentTracks {
    /// The agents' ids, ascending.
    pub(crate) ids: Vec<i64>,
    /// Positions `[agents][len]` in the space the window was read in
    /// (normalised pixels or metres), zero where absent.
    pub(crate) positions: Vec<Vec<[f32; 2]>>,
    /// Presence `[agents][len]`.
    pub(crate) present: Vec<Vec<bool>>,
}

/// The positions of a scene's agents per frame in `space`, or why not.
pub(crate) fn positions(scene: &SceneTables, space: Space) -> Result<&[FrameAgents]> {
    match space {
        Space::Image => Ok(&scene.agents),
        Space::Ground => scene.ground.as_deref().ok_or_else(|| {
            Error::Data(format!(
                "{}: agents without ground-plane positions (no homography), which a B in metres needs",
                scene.name
            ))
        }),
    }
}

/// The tracks of every agent present somewhere in `len` frames from
/// `start`, from a scene's agents `per_frame`.
pub(crate) fn agent_tracks(per_frame: &[FrameAgents], start: usize, len: usize) -> AgentTracks {
    let mut ids: Vec<i64> = per_frame[start..start + len]
        .iter()
        .flatten()
        .map(|a| a.0)
        .collect();
    ids.sort_unstable();
    ids.dedup();
    let mut positions = vec![vec![[0.0; 2]; len]; ids.len()];
    let mut present = vec![vec![false; len]; ids.len()];
    for (t, frame) in per_frame[start..start + len].iter().enumerate() {
        for (id, row, col) in frame {
            if let Ok(k) = ids.binary_search(id) {
                positions[k][t] = [*row, *col];
                present[k][t] = true;
            }
        }
    }
    AgentTracks {
        ids,
        positions,
        present,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rdb_core::tables::FRAME_BYTES;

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
            ground: None,
            frames_sha256: String::new(),
            agents_sha256: String::new(),
        };
        assert!(positions(&scene, Space::Ground).is_err());
        let t = agent_tracks(positions(&scene, Space::Image).unwrap(), 0, 3);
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

    #[test]
    fn validation_windows_end_each_scene_and_share_no_frame_with_training() {
        let frames = [100, 40];
        let all: Vec<Window> = [0, 1]
            .iter()
            .flat_map(|&s| windows_in(s, frames[s], 9))
            .collect();
        let (train, validation) = split_validation(&all, &frames, 9, 0.1);
        for s in [0, 1] {
            let boundary = frames[s] - (frames[s] / 10).max(9);
            let last_trained = train.iter().filter(|w| w.scene == s).map(|w| w.start + 9);
            assert_eq!(last_trained.max(), Some(boundary));
            let first_validated = validation.iter().filter(|w| w.scene == s).map(|w| w.start);
            assert_eq!(first_validated.min(), Some(boundary));
        }
        // The windows across each boundary (8 per scene) are dropped.
        assert_eq!(train.len() + validation.len(), all.len() - 16);
        assert_eq!(
            split_validation(&all, &frames, 9, 0.0),
            (all.clone(), Vec::new())
        );
    }
}
