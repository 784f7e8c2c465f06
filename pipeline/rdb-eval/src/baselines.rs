//! Baselines scored by the same code as the models.

use crate::{AgentWindow, Forecast};

/// Constant velocity: the last observed step's displacement, repeated. An
/// agent seen in one observed frame only stands still.
pub fn constant_velocity(agent: &AgentWindow, steps: usize) -> Forecast {
    let n = agent.observed.len();
    let last = agent.last_observed();
    let v = match (agent.observed.get(n.wrapping_sub(2)), agent.observed.last()) {
        (Some(Some(a)), Some(Some(b))) => [b[0] - a[0], b[1] - a[1]],
        _ => [0.0; 2],
    };
    Forecast::point(
        (1..=steps)
            .map(|k| [last[0] + v[0] * k as f64, last[1] + v[1] * k as f64])
            .collect(),
    )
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
