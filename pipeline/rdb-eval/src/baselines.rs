//! Baselines scored by the same code as the models.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::{AgentWindow, Forecast, Window};

/// The last observed step's displacement, zero for an agent seen in one
/// observed frame only.
fn last_velocity(agent: &AgentWindow) -> [f64; 2] {
    let n = agent.observed.len();
    match (agent.observed.get(n.wrapping_sub(2)), agent.observed.last()) {
        (Some(Some(a)), Some(Some(b))) => [b[0] - a[0], b[1] - a[1]],
        _ => [0.0; 2],
    }
}

/// `steps` positions from `start`, one `v` apart.
fn straight(start: [f64; 2], v: [f64; 2], steps: usize) -> Vec<[f64; 2]> {
    (1..=steps)
        .map(|k| [start[0] + v[0] * k as f64, start[1] + v[1] * k as f64])
        .collect()
}

/// Constant velocity: the last observed step's displacement, repeated. An
/// agent seen in one observed frame only stands still.
pub fn constant_velocity(agent: &AgentWindow, steps: usize) -> Forecast {
    Forecast::point(straight(agent.last_observed(), last_velocity(agent), steps))
}

/// How constant velocity misses on a training split: the spread of the turn
/// from an agent's last observed heading to the heading of its true mean
/// future step, and of the log ratio of their speeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CvNoise {
    /// Root mean square of the heading change, radians.
    pub heading_sigma: f64,
    /// Root mean square of the log speed ratio.
    pub log_speed_sigma: f64,
    /// Agent-windows it was fitted on.
    pub agents: usize,
}

impl CvNoise {
    /// Fits the noise on `windows` of the training scenes at `horizon`:
    /// every agent whose truth reaches the horizon and whose last observed
    /// step and mean future step are both longer than `min_step` (protocol
    /// units; below it a heading is noise). `None` when no agent moves.
    pub fn fit(windows: &[Window], horizon: usize, min_step: f64) -> Option<Self> {
        let (mut turn2, mut speed2, mut n) = (0.0, 0.0, 0usize);
        for w in windows.iter().filter(|w| w.horizons.contains(&horizon)) {
            for a in &w.agents {
                let Some(Some(end)) = a.truth.get(horizon - 1) else {
                    continue;
                };
                let last = a.last_observed();
                let v = last_velocity(a);
                let future = [
                    (end[0] - last[0]) / horizon as f64,
                    (end[1] - last[1]) / horizon as f64,
                ];
                let (s0, s1) = (v[0].hypot(v[1]), future[0].hypot(future[1]));
                if s0 <= min_step || s1 <= min_step {
                    continue;
                }
                let turn = future[1].atan2(future[0]) - v[1].atan2(v[0]);
                let turn = turn.sin().atan2(turn.cos());
                turn2 += turn * turn;
                speed2 += (s1 / s0).ln().powi(2);
                n += 1;
            }
        }
        (n > 0).then(|| Self {
            heading_sigma: (turn2 / n as f64).sqrt(),
            log_speed_sigma: (speed2 / n as f64).sqrt(),
            agents: n,
        })
    }
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Constant velocity with `samples` rollouts, each a straight line whose
/// heading is turned by a normal draw of `noise.heading_sigma` and whose
/// speed is scaled by a log-normal draw of `noise.log_speed_sigma`: the
/// honest anchor for a best-of-K score. Its single prediction (`mean`) is
/// plain constant velocity.
pub fn cv_sampled(
    agent: &AgentWindow,
    steps: usize,
    noise: &CvNoise,
    samples: usize,
    rng: &mut impl Rng,
) -> Forecast {
    let (last, v) = (agent.last_observed(), last_velocity(agent));
    let rollouts = (0..samples.max(1))
        .map(|_| {
            let turn = noise.heading_sigma * normal(rng);
            let scale = (noise.log_speed_sigma * normal(rng)).exp();
            let (sin, cos) = turn.sin_cos();
            let turned = [
                scale * (v[0] * cos - v[1] * sin),
                scale * (v[0] * sin + v[1] * cos),
            ];
            straight(last, turned, steps)
        })
        .collect();
    Forecast {
        samples: rollouts,
        mean: straight(last, v, steps),
        gaussians: Vec::new(),
    }
}

/// Standing still at the last observed position: the floor a predictor of a
/// task with long pauses (the gripper hovering over each gear) must beat.
pub fn stand_still(agent: &AgentWindow, steps: usize) -> Forecast {
    Forecast::point(vec![agent.last_observed(); steps])
}

/// A least-squares line through the observed positions against time,
/// extrapolated; fewer than two observed points stand still.
pub fn linear_fit(agent: &AgentWindow, steps: usize) -> Forecast {
    let points: Vec<(f64, [f64; 2])> = agent
        .observed
        .iter()
        .enumerate()
        .filter_map(|(t, p)| p.map(|p| (t as f64, p)))
        .collect();
    let last_t = (agent.observed.len() - 1) as f64;
    if points.len() < 2 {
        return stand_still(agent, steps);
    }
    let n = points.len() as f64;
    let t_mean = points.iter().map(|(t, _)| t).sum::<f64>() / n;
    let st = points
        .iter()
        .map(|(t, _)| (t - t_mean).powi(2))
        .sum::<f64>();
    let fit = [0, 1].map(|i| {
        let m = points.iter().map(|(_, p)| p[i]).sum::<f64>() / n;
        let slope = points
            .iter()
            .map(|(t, p)| (t - t_mean) * (p[i] - m))
            .sum::<f64>()
            / st;
        (m, slope)
    });
    Forecast::point(
        (1..=steps)
            .map(|k| {
                let t = last_t + k as f64 - t_mean;
                [fit[0].0 + fit[0].1 * t, fit[1].0 + fit[1].1 * t]
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agent(observed: Vec<Option<[f64; 2]>>) -> AgentWindow {
        AgentWindow {
            id: 1,
            observed,
            truth: vec![None; 3],
        }
    }

    #[test]
    fn constant_velocity_extrapolates_the_last_step() {
        let a = agent(vec![Some([0.0, 0.0]), Some([1.0, 0.0]), Some([3.0, 1.0])]);
        assert_eq!(constant_velocity(&a, 2).mean, vec![[5.0, 2.0], [7.0, 3.0]]);
        let alone = agent(vec![None, None, Some([3.0, 1.0])]);
        assert_eq!(constant_velocity(&alone, 1).mean, vec![[3.0, 1.0]]);
    }

    #[test]
    fn stand_still_repeats_the_last_seen_position() {
        let a = agent(vec![Some([0.0, 0.0]), Some([2.0, 1.0]), None]);
        assert_eq!(stand_still(&a, 2).mean, vec![[2.0, 1.0], [2.0, 1.0]]);
    }

    #[test]
    fn linear_fit_recovers_a_line_and_skips_gaps() {
        let a = agent(vec![
            Some([0.0, 1.0]),
            None,
            Some([2.0, 1.0]),
            Some([3.0, 1.0]),
        ]);
        let f = linear_fit(&a, 2);
        for (p, want) in f.mean.iter().zip([[4.0, 1.0], [5.0, 1.0]]) {
            assert!((p[0] - want[0]).abs() < 1e-12 && (p[1] - want[1]).abs() < 1e-12);
        }
    }
}
