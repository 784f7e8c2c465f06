//! The coordinates B reads and predicts in: a protocol's space (image or
//! ground plane) and, optionally, a frame attached to each agent.

use serde::{Deserialize, Serialize};

/// Where a B's positions live: what it was trained on and predicts in.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Space {
    /// Normalised pixels (row/H, col/W): the paper and robot protocols.
    #[default]
    Image,
    /// Ground-plane metres: the benchmark protocol.
    Ground,
}

impl Space {
    /// Both spaces, image first.
    pub const ALL: [Self; 2] = [Self::Image, Self::Ground];

    /// Protocol units per B unit. B's features scale displacements by
    /// `OFFSET_SCALE` (100) for normalised pixels, where a pedestrian's
    /// step is 0.002-0.02; a step is 0.2-0.6 m, so metres are divided by 40
    /// to give B inputs of the same order.
    pub fn unit(self) -> f64 {
        match self {
            Self::Image => 1.0,
            Self::Ground => 40.0,
        }
    }

    /// The shortest step (protocol units) that defines a heading: a
    /// thousandth of the image, 2 cm on the ground.
    pub fn min_step(self) -> f64 {
        match self {
            Self::Image => 1e-3,
            Self::Ground => 0.02,
        }
    }

    /// A walker's step in B's units (`unit()` scales it there): 0.01 image
    /// heights, 0.4 m, the step `OFFSET_SCALE` makes of order one.
    pub const TYPICAL_STEP: f64 = 0.01;

    /// The slowest pace a speed-scaled frame divides by, as a share of the
    /// typical step (0.1 m a step on the ground): slower agents, and those
    /// standing still, are measured at this pace so their frame stays finite.
    pub const SLOWEST_PACE: f64 = 0.25;

    /// The suffix of a B stage's name in this space (`b`, `b_ground`).
    pub fn stage_suffix(self) -> &'static str {
        match self {
            Self::Image => "",
            Self::Ground => "_ground",
        }
    }
}

/// Which frame B's positions are expressed in.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum BFrame {
    /// The protocol's own axes and origin.
    #[default]
    Scene,
    /// The agent's: origin at its last observed position, +x along its last
    /// observed heading (see [`AgentFrame::fit`]).
    Agent,
    /// The agent's, and in units of its own speed: its mean observed step
    /// becomes the length of a typical step (see [`AgentFrame::fit_speed`]),
    /// so that B learns the shape of a path, not its pace.
    AgentSpeed,
}

impl BFrame {
    /// Whether the frame turns with the agent's heading, and so has a left
    /// and a right to mirror across (the scene's axes have neither).
    pub fn has_heading(self) -> bool {
        self != Self::Scene
    }
}

/// A similarity transform from a protocol's coordinates to B's: translate
/// by `origin`, turn by minus `heading`, divide by `unit`, and, if
/// `mirror`, reflect across the heading (local y to -y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentFrame {
    origin: [f64; 2],
    cos: f64,
    sin: f64,
    unit: f64,
    mirror: bool,
}

impl AgentFrame {
    /// The scene frame of `space`: no turn, no shift, only its unit.
    pub fn scene(space: Space) -> Self {
        Self {
            origin: [0.0, 0.0],
            cos: 1.0,
            sin: 0.0,
            unit: space.unit(),
            mirror: false,
        }
    }

    /// This frame reflected across the agent's heading: what lies to its
    /// left reads as lying to its right (`b.flip`'s augmentation).
    pub fn mirrored(self) -> Self {
        Self {
            mirror: !self.mirror,
            ..self
        }
    }

    /// [`Self::mirrored`] if `mirror`, else this frame.
    pub fn mirrored_if(self, mirror: bool) -> Self {
        if mirror { self.mirrored() } else { self }
    }

    /// The frame of `frame` for a track whose last observed step is
    /// `track[reference]` (absent steps are `None`).
    pub fn of(frame: BFrame, space: Space, track: &[Option<[f64; 2]>], reference: usize) -> Self {
        match frame {
            BFrame::Scene => Self::scene(space),
            BFrame::Agent => Self::fit(space, track, reference),
            BFrame::AgentSpeed => Self::fit_speed(space, track, reference),
        }
    }

    /// [`Self::fit`], with the unit set so that the agent's mean step
    /// between present positions up to `reference` is [`Space::TYPICAL_STEP`]
    /// long; a pace below [`Space::SLOWEST_PACE`] of it (or no step at all)
    /// counts as that pace.
    pub fn fit_speed(space: Space, track: &[Option<[f64; 2]>], reference: usize) -> Self {
        let upto = &track[..=reference.min(track.len().saturating_sub(1))];
        let steps: Vec<f64> = upto
            .windows(2)
            .filter_map(|w| Some((w[0]?, w[1]?)))
            .map(|(a, b)| (b[0] - a[0]).hypot(b[1] - a[1]))
            .collect();
        let typical = Space::TYPICAL_STEP * space.unit();
        let pace = (steps.iter().sum::<f64>() / steps.len().max(1) as f64)
            .max(Space::SLOWEST_PACE * typical);
        Self {
            unit: space.unit() * pace / typical,
            ..Self::fit(space, track, reference)
        }
    }

    /// The agent's frame at `reference`: origin at the last position present
    /// at or before it; heading along that position's last step when the
    /// step is at least `space.min_step()`, else along the whole displacement
    /// since the track's first present position, else along +x: an agent
    /// that stands still keeps the scene's axes.
    pub fn fit(space: Space, track: &[Option<[f64; 2]>], reference: usize) -> Self {
        let upto = &track[..=reference.min(track.len().saturating_sub(1))];
        let Some((last, origin)) = upto
            .iter()
            .enumerate()
            .rev()
            .find_map(|(i, p)| p.map(|p| (i, p)))
        else {
            return Self::scene(space);
        };
        let min = space.min_step();
        let step = last
            .checked_sub(1)
            .and_then(|i| upto[i])
            .map(|p| [origin[0] - p[0], origin[1] - p[1]])
            .filter(|d| d[0].hypot(d[1]) >= min);
        let whole = upto
            .iter()
            .flatten()
            .next()
            .map(|p| [origin[0] - p[0], origin[1] - p[1]])
            .filter(|d| d[0].hypot(d[1]) >= min);
        let (cos, sin) = match step.or(whole) {
            Some(d) => {
                let n = d[0].hypot(d[1]);
                (d[0] / n, d[1] / n)
            }
            None => (1.0, 0.0),
        };
        Self {
            origin,
            cos,
            sin,
            unit: space.unit(),
            mirror: false,
        }
    }

    /// A protocol point in B's coordinates.
    pub fn to_local(&self, p: [f64; 2]) -> [f64; 2] {
        let (x, y) = (p[0] - self.origin[0], p[1] - self.origin[1]);
        let across = (-self.sin * x + self.cos * y) / self.unit;
        [
            (self.cos * x + self.sin * y) / self.unit,
            if self.mirror { -across } else { across },
        ]
    }

    /// A point of B's coordinates back in the protocol's.
    pub fn to_world(&self, q: [f64; 2]) -> [f64; 2] {
        let across = if self.mirror { -q[1] } else { q[1] };
        let (x, y) = (q[0] * self.unit, across * self.unit);
        [
            self.origin[0] + self.cos * x - self.sin * y,
            self.origin[1] + self.sin * x + self.cos * y,
        ]
    }

    /// A Gaussian of B's coordinates (standard deviations and correlation)
    /// back in the protocol's: the covariance turns and scales with the frame.
    pub fn gaussian_to_world(&self, sigma: [f64; 2], rho: f64) -> ([f64; 2], f64) {
        // A reflection across x negates the correlation before the turn.
        let rho = if self.mirror { -rho } else { rho };
        let c = rho * sigma[0] * sigma[1];
        let s = [[sigma[0].powi(2), c], [c, sigma[1].powi(2)]];
        let r = [[self.cos, -self.sin], [self.sin, self.cos]];
        // R S R^T, times unit^2.
        let mut w = [[0.0; 2]; 2];
        for (i, row) in w.iter_mut().enumerate() {
            for (k, out) in row.iter_mut().enumerate() {
                *out = (0..2)
                    .map(|m| (0..2).map(|n| r[i][m] * s[m][n] * r[k][n]).sum::<f64>())
                    .sum::<f64>()
                    * self.unit.powi(2);
            }
        }
        let sd = [w[0][0].sqrt(), w[1][1].sqrt()];
        let rho = if sd[0] > 0.0 && sd[1] > 0.0 {
            (w[0][1] / (sd[0] * sd[1])).clamp(-1.0, 1.0)
        } else {
            0.0
        };
        (sd, rho)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 2], b: [f64; 2]) -> bool {
        (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9
    }

    #[test]
    fn agent_frame_round_trips_and_points_the_last_step_along_x() {
        let track = [Some([1.0, 1.0]), Some([1.3, 1.4]), Some([1.6, 1.8]), None];
        let f = AgentFrame::fit(Space::Ground, &track, 2);
        assert!(close(f.to_local([1.6, 1.8]), [0.0, 0.0]));
        let back = f.to_local([1.3, 1.4]);
        // The last step (0.3, 0.4) is 0.5 m long, along -x looking back.
        assert!(close(back, [-0.5 / 40.0, 0.0]), "{back:?}");
        for p in [[0.0, 0.0], [3.0, -2.0], [-7.5, 11.25]] {
            assert!(close(f.to_world(f.to_local(p)), p));
        }
    }

    #[test]
    fn a_mirrored_frame_swaps_left_and_right_and_round_trips() {
        // Heading +x from the origin: +y lies to the agent's left.
        let track = [Some([0.0, 0.0]), Some([1.0, 0.0])];
        let f = AgentFrame::fit(Space::Ground, &track, 1);
        let m = f.mirrored();
        assert!(close(f.to_local([2.0, 1.0]), [1.0 / 40.0, 1.0 / 40.0]));
        assert!(close(m.to_local([2.0, 1.0]), [1.0 / 40.0, -1.0 / 40.0]));
        assert_eq!(m.mirrored(), f);
        assert_eq!((f.mirrored_if(true), f.mirrored_if(false)), (m, f));
        for p in [[0.0, 0.0], [3.0, -2.0], [-7.5, 11.25]] {
            assert!(close(m.to_world(m.to_local(p)), p));
        }
    }

    #[test]
    fn a_track_keeps_its_shape_in_its_frame() {
        let track: Vec<Option<[f64; 2]>> = (0..6)
            .map(|i| Some([0.2 * i as f64, 0.05 * (i * i) as f64]))
            .collect();
        let f = AgentFrame::fit(Space::Image, &track, 5);
        let local: Vec<[f64; 2]> = track.iter().flatten().map(|&p| f.to_local(p)).collect();
        let pts: Vec<[f64; 2]> = track.iter().flatten().copied().collect();
        for i in 0..pts.len() {
            for j in 0..pts.len() {
                let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
                assert!((d(pts[i], pts[j]) - d(local[i], local[j])).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn a_standing_agent_gets_a_finite_heading() {
        let still = [Some([2.0, 3.0]); 4];
        let f = AgentFrame::fit(Space::Ground, &still, 3);
        let q = f.to_local([3.0, 3.0]);
        assert!(q.iter().all(|v| v.is_finite()));
        assert!(close(q, [1.0 / 40.0, 0.0]), "keeps the scene's axes: {q:?}");
        // A last step too short for a heading falls back to the whole track's.
        let slow = [Some([0.0, 0.0]), Some([0.0, 0.5]), Some([0.0, 0.505])];
        let f = AgentFrame::fit(Space::Ground, &slow, 2);
        assert!(close(f.to_local([0.0, 1.505]), [1.0 / 40.0, 0.0]));
        // No position at all: the scene frame.
        let f = AgentFrame::fit(Space::Image, &[None, None], 1);
        assert_eq!(f, AgentFrame::scene(Space::Image));
    }

    #[test]
    fn the_speed_frame_measures_a_path_in_its_own_steps() {
        let track = [Some([0.0, 0.0]), Some([0.3, 0.4]), Some([0.6, 0.8])];
        let f = AgentFrame::of(BFrame::AgentSpeed, Space::Ground, &track, 2);
        // Steps of 0.5 m become typical steps, along +x.
        assert!(close(f.to_local([0.9, 1.2]), [Space::TYPICAL_STEP, 0.0]));
        for p in [[0.0, 0.0], [3.0, -2.0]] {
            assert!(close(f.to_world(f.to_local(p)), p));
        }
        // The same path walked twice as fast reads the same in its frame.
        let fast: Vec<Option<[f64; 2]>> = track
            .iter()
            .map(|p| p.map(|p| p.map(|v| 2.0 * v)))
            .collect();
        let g = AgentFrame::of(BFrame::AgentSpeed, Space::Ground, &fast, 2);
        assert!(close(g.to_local([1.8, 2.4]), f.to_local([0.9, 1.2])));
        // Standing still: the slowest pace, finite.
        let still = [Some([2.0, 3.0]); 4];
        let s = AgentFrame::of(BFrame::AgentSpeed, Space::Image, &still, 3);
        let q = s.to_local([2.0 + Space::SLOWEST_PACE * Space::TYPICAL_STEP, 3.0]);
        assert!(close(q, [Space::TYPICAL_STEP, 0.0]), "{q:?}");
    }

    #[test]
    fn a_turned_gaussian_covers_the_same_points() {
        let track = [Some([0.0, 0.0]), Some([0.3, -0.4])];
        let (sigma, rho) = ([0.01, 0.004], 0.3);
        let frames = [BFrame::Agent, BFrame::AgentSpeed]
            .map(|frame| AgentFrame::of(frame, Space::Ground, &track, 1));
        for f in frames.into_iter().flat_map(|f| [f, f.mirrored()]) {
            let (ws, wr) = f.gaussian_to_world(sigma, rho);
            let mahalanobis = |d: [f64; 2], s: [f64; 2], r: f64| {
                let (a, b) = (d[0] / s[0], d[1] / s[1]);
                (a * a - 2.0 * r * a * b + b * b) / (1.0 - r * r)
            };
            // The same offsets from the centre, in either frame, are equally inside.
            for d in [[0.01, 0.0], [0.0, 0.004], [-0.007, 0.003], [0.02, 0.02]] {
                let centre = [0.1, 0.05];
                let (a, b) = (
                    f.to_world(centre),
                    f.to_world([centre[0] + d[0], centre[1] + d[1]]),
                );
                let dw = [b[0] - a[0], b[1] - a[1]];
                let (m_local, m_world) = (mahalanobis(d, sigma, rho), mahalanobis(dw, ws, wr));
                assert!(
                    (m_local - m_world).abs() < 1e-6 * m_local.max(1.0),
                    "{m_local} {m_world}"
                );
            }
        }
    }
}
