//! ADE, FDE, negative log-likelihood and calibration under each protocol.

use serde::{Deserialize, Serialize};

use crate::{AgentWindow, Forecast, Protocol, Window};

/// A bivariate Gaussian's spread; its centre is the prediction it belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaussian {
    /// Standard deviations along the two coordinates.
    pub sigma: [f64; 2],
    /// Correlation.
    pub rho: f64,
}

impl Gaussian {
    /// The squared Mahalanobis distance of `d` (a point minus the centre).
    fn mahalanobis2(&self, d: [f64; 2]) -> f64 {
        let (zx, zy) = (d[0] / self.sigma[0], d[1] / self.sigma[1]);
        let one_minus = (1.0 - self.rho * self.rho).max(1e-12);
        (zx * zx + zy * zy - 2.0 * self.rho * zx * zy) / one_minus
    }

    /// The negative log-density of `d` (a point minus the centre).
    fn nll(&self, d: [f64; 2]) -> f64 {
        let one_minus = (1.0 - self.rho * self.rho).max(1e-12);
        0.5 * self.mahalanobis2(d)
            + (2.0 * std::f64::consts::PI * self.sigma[0] * self.sigma[1] * one_minus.sqrt()).ln()
    }

    /// The Gaussian matching the samples' spread at one step, around their mean.
    fn of_samples(points: &[[f64; 2]], floor: f64) -> ([f64; 2], Self) {
        let n = points.len() as f64;
        let mean = [0, 1].map(|i| points.iter().map(|p| p[i]).sum::<f64>() / n);
        let var = [0, 1].map(|i| {
            points.iter().map(|p| (p[i] - mean[i]).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)
                + floor * floor
        });
        let cov = points
            .iter()
            .map(|p| (p[0] - mean[0]) * (p[1] - mean[1]))
            .sum::<f64>()
            / (n - 1.0).max(1.0);
        let sigma = var.map(f64::sqrt);
        let rho = (cov / (sigma[0] * sigma[1])).clamp(-0.999, 0.999);
        (mean, Self { sigma, rho })
    }
}

/// Which path of a forecast is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pick {
    /// The first sample: one stochastic rollout, as the paper scores.
    First,
    /// The single prediction (`@mean`).
    Mean,
    /// The sample closest to the truth, per agent (`@best20`).
    Best,
}

/// One model's scores on one scene (or the pooled scenes of one test set).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// Average displacement error.
    pub ade: f64,
    /// Final displacement error.
    pub fde: f64,
    /// Windows scored.
    pub windows: usize,
    /// Agent-windows scored.
    pub agents: usize,
    /// Mean negative log-likelihood of the true positions (nats), where the
    /// model predicts a distribution.
    pub nll: Option<f64>,
    /// Share of true positions inside the predicted 1-sigma ellipse
    /// (a calibrated Gaussian puts 39.3 % there).
    pub coverage_1sigma: Option<f64>,
    /// Share inside the 2-sigma ellipse (86.5 % when calibrated).
    pub coverage_2sigma: Option<f64>,
}

/// Sums that pool windows from several scenes before dividing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Accumulator {
    ade: f64,
    fde: f64,
    /// What the sums are divided by: windows (paper) or agents (benchmark).
    count: usize,
    windows: usize,
    agents: usize,
    nll: f64,
    inside_1: usize,
    inside_2: usize,
    points: usize,
}

impl Accumulator {
    /// The scores, or `None` when nothing was scored.
    pub fn finish(&self) -> Option<Score> {
        if self.count == 0 {
            return None;
        }
        let per_point = |v: f64| (self.points > 0).then(|| v / self.points as f64);
        Some(Score {
            ade: self.ade / self.count as f64,
            fde: self.fde / self.count as f64,
            windows: self.windows,
            agents: self.agents,
            nll: per_point(self.nll),
            coverage_1sigma: per_point(self.inside_1 as f64),
            coverage_2sigma: per_point(self.inside_2 as f64),
        })
    }
}

/// The distance between two positions.
pub(crate) fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn round4(p: [f64; 2]) -> [f64; 2] {
    p.map(|v| (v * 1e4).round() / 1e4)
}

/// One agent's score in one window at one horizon: a row of `scores.arrow`.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentScore {
    /// The agent's id.
    pub agent: i64,
    /// The displacement error at each of the `horizon` steps, `None` where
    /// the step is not scored (for `Best`, of the sample of lowest ADE).
    pub step_errors: Vec<Option<f64>>,
    /// The agent's ADE: the mean of its scored steps' errors.
    pub ade: f64,
    /// The agent's FDE under the protocol's rule: the error at the last
    /// step (the paper's, `None` when that step is not scored), or at its
    /// last scored step (benchmark, robot); for `Best`, of the sample of
    /// lowest FDE.
    pub fde: Option<f64>,
    /// Negative log-likelihood of the true positions, summed over `points`.
    pub nll_sum: f64,
    /// True positions the likelihood and coverage are taken at (0 where the
    /// model predicts no distribution).
    pub points: usize,
    /// Of those, inside the 1-sigma ellipse.
    pub inside_1sigma: usize,
    /// Of those, inside the 2-sigma ellipse.
    pub inside_2sigma: usize,
}

/// The scored agents of one window at one horizon (none scored still
/// counts the window).
#[derive(Debug, Clone, PartialEq)]
pub struct WindowScore {
    /// Frame number of the window's first observed frame.
    pub start_frame: i64,
    /// Every scored agent, in id order.
    pub agents: Vec<AgentScore>,
}

/// Scores `forecasts` (one per agent of each window, in order) at
/// `horizon`, per window and agent; windows not scored at `horizon` are
/// left out. `spread_floor` keeps the Gaussian fitted to the samples from
/// collapsing (protocol units).
pub fn window_scores(
    protocol: Protocol,
    windows: &[Window],
    forecasts: &[Vec<Forecast>],
    horizon: usize,
    pick: Pick,
    spread_floor: f64,
) -> Vec<WindowScore> {
    windows
        .iter()
        .zip(forecasts)
        .filter(|(w, _)| w.horizons.contains(&horizon))
        .map(|(w, fs)| WindowScore {
            start_frame: w.start_frame,
            agents: w
                .agents
                .iter()
                .zip(fs)
                .filter(|(a, _)| a.scored(horizon))
                .map(|(a, f)| agent_score(protocol, a, f, horizon, pick, spread_floor))
                .collect(),
        })
        .collect()
}

fn agent_score(
    protocol: Protocol,
    a: &AgentWindow,
    f: &Forecast,
    horizon: usize,
    pick: Pick,
    spread_floor: f64,
) -> AgentScore {
    let truth = &a.truth[..horizon];
    let err = |path: &[[f64; 2]]| -> Vec<Option<f64>> {
        truth
            .iter()
            .zip(path)
            .map(|(t, p)| {
                t.map(|t| match protocol {
                    Protocol::Paper => dist(round4(*p), round4(t)),
                    Protocol::Benchmark | Protocol::Robot => dist(*p, t),
                })
            })
            .collect()
    };
    let mean_of = |e: &[Option<f64>]| {
        let v: Vec<f64> = e.iter().flatten().copied().collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let final_of = |e: &[Option<f64>]| e.iter().rev().flatten().next().copied().unwrap_or(0.0);
    let (ade_errors, fde_errors) = match pick {
        Pick::First => {
            let e = err(&f.samples[0]);
            (e.clone(), e)
        }
        Pick::Mean => {
            let e = err(&f.mean);
            (e.clone(), e)
        }
        Pick::Best => {
            let all: Vec<Vec<Option<f64>>> = f.samples.iter().map(|s| err(s)).collect();
            let by = |key: &dyn Fn(&[Option<f64>]) -> f64| {
                all.iter()
                    .min_by(|x, y| key(x).total_cmp(&key(y)))
                    .cloned()
                    .unwrap_or_default()
            };
            (by(&mean_of), by(&final_of))
        }
    };
    let fde = match protocol {
        // The paper's FDE only counts agents scored at the final step.
        Protocol::Paper => fde_errors.last().copied().flatten(),
        Protocol::Benchmark | Protocol::Robot => Some(final_of(&fde_errors)),
    };
    let mut score = AgentScore {
        agent: a.id,
        ade: mean_of(&ade_errors),
        step_errors: ade_errors,
        fde,
        nll_sum: 0.0,
        points: 0,
        inside_1sigma: 0,
        inside_2sigma: 0,
    };
    add_likelihood(&mut score, f, truth, pick, spread_floor);
    score
}

impl Accumulator {
    /// Adds one window's scores at `horizon` under `protocol`'s rule: the
    /// paper's ADE is a window's mean over steps of the mean over the
    /// agents scored at that step (a step with none scores 0), its FDE the
    /// mean over the agents scored at the last step, and every window
    /// counts; the benchmark's and robot's are means over agents.
    pub fn add(&mut self, protocol: Protocol, w: &WindowScore, horizon: usize) {
        self.windows += 1;
        self.agents += w.agents.len();
        for a in &w.agents {
            self.nll += a.nll_sum;
            self.inside_1 += a.inside_1sigma;
            self.inside_2 += a.inside_2sigma;
            self.points += a.points;
        }
        match protocol {
            Protocol::Paper => {
                self.count += 1;
                let mut step_sum = vec![0.0; horizon];
                let mut step_n = vec![0usize; horizon];
                for a in &w.agents {
                    for (k, e) in a.step_errors.iter().enumerate() {
                        if let Some(e) = e {
                            step_sum[k] += e;
                            step_n[k] += 1;
                        }
                    }
                }
                let per_step: f64 = step_sum
                    .iter()
                    .zip(&step_n)
                    .map(|(s, &n)| if n == 0 { 0.0 } else { s / n as f64 })
                    .sum();
                self.ade += per_step / horizon as f64;
                let finals: Vec<f64> = w.agents.iter().filter_map(|a| a.fde).collect();
                if !finals.is_empty() {
                    self.fde += finals.iter().sum::<f64>() / finals.len() as f64;
                }
            }
            Protocol::Benchmark | Protocol::Robot => {
                for a in &w.agents {
                    self.count += 1;
                    self.ade += a.ade;
                    self.fde += a.fde.unwrap_or(0.0);
                }
            }
        }
    }
}

/// Scores `forecasts` (one per agent of each window, in order) at
/// `horizon`, adding to `acc`. `spread_floor` keeps the Gaussian fitted to
/// the samples from collapsing (protocol units).
pub fn score_into(
    acc: &mut Accumulator,
    protocol: Protocol,
    windows: &[Window],
    forecasts: &[Vec<Forecast>],
    horizon: usize,
    pick: Pick,
    spread_floor: f64,
) {
    for w in window_scores(protocol, windows, forecasts, horizon, pick, spread_floor) {
        acc.add(protocol, &w, horizon);
    }
}

fn add_likelihood(
    acc: &mut AgentScore,
    f: &Forecast,
    truth: &[Option<[f64; 2]>],
    pick: Pick,
    floor: f64,
) {
    for (k, t) in truth.iter().enumerate() {
        let Some(t) = t else { continue };
        let (centre, g) = match pick {
            Pick::Mean => match f.gaussians.get(k) {
                Some(g) => (f.mean[k], *g),
                None => return,
            },
            Pick::First | Pick::Best => {
                if f.samples.len() < 2 {
                    return;
                }
                let points: Vec<[f64; 2]> = f.samples.iter().map(|s| s[k]).collect();
                Gaussian::of_samples(&points, floor)
            }
        };
        let d = [t[0] - centre[0], t[1] - centre[1]];
        let m2 = g.mahalanobis2(d);
        acc.nll_sum += g.nll(d);
        acc.inside_1sigma += usize::from(m2 <= 1.0);
        acc.inside_2sigma += usize::from(m2 <= 4.0);
        acc.points += 1;
    }
}

/// Adds each step's displacement errors over every scored agent to `sum`
/// and `count` (error against horizon); `Best` takes each agent's sample of
/// lowest ADE over the longest horizon.
pub fn add_step_errors(
    sum: &mut [f64],
    count: &mut [usize],
    windows: &[Window],
    forecasts: &[Vec<Forecast>],
    pick: Pick,
) {
    for (w, fs) in windows.iter().zip(forecasts) {
        for (a, f) in w.agents.iter().zip(fs) {
            let errors = |path: &[[f64; 2]]| -> Vec<Option<f64>> {
                a.truth
                    .iter()
                    .zip(path)
                    .map(|(t, p)| t.map(|t| dist(*p, t)))
                    .collect()
            };
            let e = match pick {
                Pick::First => errors(&f.samples[0]),
                Pick::Mean => errors(&f.mean),
                Pick::Best => f
                    .samples
                    .iter()
                    .map(|s| errors(s))
                    .min_by(|x, y| {
                        let m = |v: &[Option<f64>]| v.iter().flatten().sum::<f64>();
                        m(x).total_cmp(&m(y))
                    })
                    .unwrap_or_default(),
            };
            for (k, e) in e.iter().enumerate().take(sum.len()) {
                if let Some(e) = e {
                    sum[k] += e;
                    count[k] += 1;
                }
            }
        }
    }
}
