//! RDB's rollout: warm R, D and B up on the observed steps, then let D step
//! on its own sampled latents and B on its own sampled positions.
//!
//! Several windows go through the modules as one batch (one row per window,
//! rollout and agent), because at these sizes a tensor operation costs far
//! more to dispatch than to compute. Each window draws from its own seeded
//! generator, so the numbers do not depend on how windows are batched.

use burn::nn::LstmState;
use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rdb_core::{AgentFrame, BFrame, BInputs, Homography, Mirror, Space};
use rdb_eval::{AgentWindow, Forecast, Gaussian, Tracks, Window};
use rdb_models::host_floats;
use rdb_models::{AGENT_FEATURES, AgentLstm, MdnOutput, MdnRnn, OFFSET_SCALE, agent_features};

use crate::{Error, Result};

/// One B (with R's latents and D where it reads them), ready to predict a scene.
pub(crate) struct Predictor<'a> {
    /// D, stepped on its own samples during the rollout.
    pub(crate) d: &'a MdnRnn,
    /// B.
    pub(crate) b: &'a AgentLstm,
    /// What B reads besides the position.
    pub(crate) inputs: BInputs,
    /// R's posterior mean of every frame of the scene.
    pub(crate) latents: &'a [Vec<f32>],
    /// D's agent slots.
    pub(crate) max_agents: usize,
    /// D reads noise in place of the agents (`D_unsup`).
    pub(crate) d_noise: bool,
    /// Sampled futures per agent.
    pub(crate) samples: usize,
    /// D's sampling temperature.
    pub(crate) temperature: f64,
    /// D steps on the true future frames' latents (`eval.future_frames`).
    pub(crate) future_frames: bool,
    /// What of each forecast is averaged with the mirror image's
    /// (`eval.mirror`), for a B in an agent's frame.
    pub(crate) mirror: Mirror,
    /// How far the single prediction is drawn toward constant velocity
    /// (`eval.shrink`, or `eval.ground_shrink` in metres).
    pub(crate) shrink: f64,
    /// The factor on B's standard deviations in its stochastic rollouts
    /// (`eval.spread`, or `eval.ground_spread` in metres).
    pub(crate) spread: f64,
    /// How much of each sampled step's noise carries over from the step
    /// before (`eval.persistence`, or `eval.ground_persistence` in metres).
    pub(crate) persistence: f64,
    /// Where B's positions live and the frame it reads them in.
    pub(crate) coords: BCoords<'a>,
    /// The frames a B that reads the crop takes it from; `None` for the others.
    pub(crate) crops: Option<CropSource<'a>>,
    /// Where the tensors live.
    pub(crate) device: &'a Device,
}

/// The scene's frames (indexed as the windows' frames) and their
/// background, for the agent-centric crop ([`rdb_core::agent_crop`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct CropSource<'a> {
    /// One 64x64 frame per frame of the tracks.
    pub(crate) images: &'a [Vec<u8>],
    /// The scene's background ([`rdb_models::background`]).
    pub(crate) background: &'a [u8],
}

/// Where a B's positions live (the windows it is given are in the same
/// space) and the frame it reads them in.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BCoords<'a> {
    /// The protocol's axes, or each agent's own frame.
    pub(crate) frame: BFrame,
    /// `None`: normalised pixels. Some: ground-plane metres, with the
    /// scene's homography, which puts B's positions in D's normalised
    /// pixels during the rollout.
    pub(crate) ground: Option<&'a Homography>,
}

impl BCoords<'_> {
    /// Normalised pixels in the protocol's own frame.
    #[cfg(test)]
    pub(crate) const IMAGE: BCoords<'static> = BCoords {
        frame: BFrame::Scene,
        ground: None,
    };

    fn space(self) -> Space {
        if self.ground.is_some() {
            Space::Ground
        } else {
            Space::Image
        }
    }

    /// A position of B's space in the normalised pixels D reads.
    fn in_image(self, p: [f64; 2]) -> [f64; 2] {
        match self.ground {
            None => p,
            Some(h) => {
                let (row, col) = h.world_to_pixel(p[0], p[1]);
                [row / f64::from(h.height), col / f64::from(h.width)]
            }
        }
    }
}

/// The agents of `tracks`' frame `frame` as D's condition reads them.
pub(crate) fn frame_agents(tracks: &Tracks, frame: usize) -> Vec<(i64, f32, f32)> {
    tracks.agents[frame]
        .iter()
        .map(|&(id, p)| (id, p[0] as f32, p[1] as f32))
        .collect()
}

/// D's conditioning at one step: the agents' vector, or, for a D trained on
/// noise in place of positions (`D_unsup`), a standard normal draw of its
/// shape, as in its training.
pub(crate) fn d_condition(
    agents: &[(i64, f32, f32)],
    max_agents: usize,
    noise: Option<&mut ChaCha8Rng>,
    out: &mut [f32],
) {
    match noise {
        Some(rng) => out.iter_mut().for_each(|v| *v = normal(rng) as f32),
        None => rdb_models::agents_vector(agents, max_agents, out),
    }
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn f32s(p: [f64; 2]) -> [f32; 2] {
    [p[0] as f32, p[1] as f32]
}

/// One scene rollout of the batch: which window, and whether it samples.
#[derive(Clone, Copy)]
struct Rollout {
    window: usize,
    stochastic: bool,
}

/// D's mixture, on the host, for per-rollout sampling.
struct Mixture {
    logits: Vec<f32>,
    mu: Vec<f32>,
    log_sigma: Vec<f32>,
    latent: usize,
    k: usize,
}

impl Mixture {
    fn of(out: &MdnOutput, t: usize) -> Result<Self> {
        let last = last_step_of(out, t);
        let [_, _, latent, k] = last.logits.dims();
        Ok(Self {
            logits: host_floats(last.logits)?,
            mu: host_floats(last.mu)?,
            log_sigma: host_floats(last.log_sigma)?,
            latent,
            k,
        })
    }

    /// Row `r`'s next latent: a component per dimension from the softmax at
    /// temperature `tau`, then its Gaussian with variance scaled by `tau`;
    /// `None` is the greedy choice (the most probable component's mean).
    fn sample(&self, r: usize, tau: Option<f64>, rng: &mut ChaCha8Rng, out: &mut Vec<f32>) {
        for l in 0..self.latent {
            let base = (r * self.latent + l) * self.k;
            let logits = &self.logits[base..base + self.k];
            let pick = match tau {
                None => (0..self.k)
                    .max_by(|&a, &b| logits[a].total_cmp(&logits[b]))
                    .unwrap_or(0),
                Some(tau) => {
                    let top = logits.iter().copied().fold(f32::MIN, f32::max);
                    let w: Vec<f64> = logits
                        .iter()
                        .map(|&x| ((f64::from(x - top)) / tau).exp())
                        .collect();
                    let mut u = rng.random::<f64>() * w.iter().sum::<f64>();
                    let mut pick = self.k - 1;
                    for (i, wi) in w.iter().enumerate() {
                        if u < *wi {
                            pick = i;
                            break;
                        }
                        u -= wi;
                    }
                    pick
                }
            };
            let mu = f64::from(self.mu[base + pick]);
            let z = match tau {
                None => mu,
                Some(tau) => {
                    mu + f64::from(self.log_sigma[base + pick]).exp() * tau.sqrt() * normal(rng)
                }
            };
            out.push(z as f32);
        }
    }
}

impl Predictor<'_> {
    fn uses_d(&self) -> bool {
        self.inputs.reads_scene()
    }

    /// B's scene vector `[l_t, h_t]` (what this B reads of it), one row per
    /// scene row; `None` for B(s).
    fn scene(&self, z: Tensor<3>, h: Tensor<3>) -> Option<Tensor<3>> {
        if !self.b.uses_scene() {
            return None;
        }
        let mut parts = Vec::new();
        if self.inputs.latent {
            parts.push(z);
        }
        if self.inputs.hidden {
            parts.push(h);
        }
        Some(Tensor::cat(parts, 2))
    }

    /// Forecasts every agent of each window in B's space (`coords`): `samples`
    /// stochastic rollouts, and one greedy rollout (B's means and D's most
    /// probable component fed back) as the single prediction, without
    /// Gaussians ([`delivered`] spreads them from the samples kept).
    /// Windows must share their number of observed and predicted steps.
    ///
    /// The warm-up on the observed steps is the same for every rollout of a
    /// window, so D and B run it once per window and each rollout starts
    /// from a copy of its window's states.
    pub(crate) fn predict(
        &self,
        tracks: &Tracks,
        windows: &[&Window],
        seeds: &[u64],
    ) -> Result<Vec<Vec<Forecast>>> {
        let forecasts = self.mirrored(tracks, windows, seeds)?;
        Ok((windows.iter().zip(forecasts))
            .map(|(w, f)| {
                (w.agents.iter().zip(f))
                    .map(|(a, f)| toward_cv(f, a, self.shrink))
                    .collect()
            })
            .collect())
    }

    /// [`Self::predict`]'s paths before the shrink: each agent's own, or
    /// averaged with its mirror image's as `eval.mirror` says.
    fn mirrored(
        &self,
        tracks: &Tracks,
        windows: &[&Window],
        seeds: &[u64],
    ) -> Result<Vec<Vec<Forecast>>> {
        let plain = self.roll(tracks, windows, seeds, false, self.samples)?;
        if self.mirror == Mirror::Off || !self.coords.frame.has_heading() {
            return Ok(plain);
        }
        // For the single prediction alone the mirror needs only its greedy rollout.
        let samples = if self.mirror == Mirror::All {
            self.samples
        } else {
            0
        };
        let mirrored = self.roll(tracks, windows, seeds, true, samples)?;
        let pairs = plain.into_iter().zip(mirrored);
        Ok(pairs
            .map(|(a, b)| a.into_iter().zip(b).map(|(a, b)| halves(a, b)).collect())
            .collect())
    }

    /// [`Self::predict`] once, with `samples` stochastic rollouts, in each
    /// agent's frame or (`mirror`) in its mirror image across the agent's heading.
    fn roll(
        &self,
        tracks: &Tracks,
        windows: &[&Window],
        seeds: &[u64],
        mirror: bool,
        samples: usize,
    ) -> Result<Vec<Vec<Forecast>>> {
        let Some(first) = windows.first() else {
            return Ok(Vec::new());
        };
        let obs = first.agents.first().map_or(0, |a| a.observed.len());
        let mut rngs: Vec<ChaCha8Rng> = seeds
            .iter()
            .map(|&s| ChaCha8Rng::seed_from_u64(s))
            .collect();
        let layout = Layout::new(windows, samples + 1);
        let mut d = if self.uses_d() {
            Some(self.warm_up_d(tracks, windows, obs, &layout, &mut rngs)?)
        } else {
            None
        };
        let warm_scene = d.as_mut().and_then(|d| d.scene.take());
        let mut b = self.warm_up_b(windows, obs, warm_scene, &layout, mirror)?;
        let rows = layout.rows();
        let rollout_rows = self.ints(&layout.rollout_of_row);
        let mut paths = vec![Vec::with_capacity(first.steps); rows];
        for k in 0..first.steps {
            let next = self.draw_step(&layout, &mut b, &mut rngs, &mut paths);
            if k + 1 == first.steps {
                break;
            }
            // D imagines the next latent and steps on it with the agents' new positions.
            let scene = match &mut d {
                Some(d) => {
                    let frames = |ro: &Rollout| windows[ro.window].start + obs + k;
                    let seen: Vec<[f64; 2]> = (b.last.iter().zip(&b.frames))
                        .map(|(p, f)| self.coords.in_image(f.to_world(*p)))
                        .collect();
                    self.step_d(d, windows, &layout, &seen, frames, &mut rngs)?
                        .map(|s| s.select(0, rollout_rows.clone()))
                }
                None => None,
            };
            let scene = joined(scene, b.crops.clone());
            let input = self.t3(next, [rows, 1, AGENT_FEATURES]);
            let (g, state) = self.b.forward(input, scene, b.state.take());
            b.state = Some(state);
            b.gauss = last_gaussian(&g.mu, &g.sigma, &g.rho, 1)?;
        }
        Ok(layout.forecasts(windows, &paths, samples))
    }

    fn t3(&self, v: Vec<f32>, shape: [usize; 3]) -> Tensor<3> {
        Tensor::<3>::from_data(TensorData::new(v, shape), self.device)
    }

    fn ints(&self, v: &[usize]) -> Tensor<1, Int> {
        let v: Vec<i64> = v.iter().map(|&i| i as i64).collect();
        let n = v.len();
        Tensor::<1, Int>::from_data(TensorData::new(v, [n]), self.device)
    }

    /// `s`'s rows `idx`, in that order.
    fn copy(&self, s: LstmState<2>, idx: &[usize]) -> LstmState<2> {
        let idx = self.ints(idx);
        LstmState::new(s.cell.select(0, idx.clone()), s.hidden.select(0, idx))
    }

    /// D's warm-up on the observed frames' latents and agents, once per
    /// window (and only if D runs: D_unsup's noise would shift B(s)'s draws).
    fn warm_up_d(
        &self,
        tracks: &Tracks,
        windows: &[&Window],
        obs: usize,
        layout: &Layout,
        rngs: &mut [ChaCha8Rng],
    ) -> Result<DState> {
        let (latent, width) = (self.latent(), self.max_agents * 3);
        let mut z_obs = Vec::with_capacity(windows.len() * obs * latent);
        let mut a_obs = vec![0f32; windows.len() * obs * width];
        for (w, win) in windows.iter().enumerate() {
            for t in 0..obs {
                let frame = win.start + t;
                z_obs.extend_from_slice(&self.latents[frame]);
                let agents = frame_agents(tracks, frame);
                let off = (w * obs + t) * width;
                d_condition(
                    &agents,
                    self.max_agents,
                    self.d_noise.then(|| &mut rngs[w]),
                    &mut a_obs[off..off + width],
                );
            }
        }
        let z = self.t3(z_obs, [windows.len(), obs, latent]);
        let a = self.t3(a_obs, [windows.len(), obs, width]);
        let (out, h, state) = self.d.forward(z.clone(), a, None);
        let idx = self.ints(&layout.window_of_rollout);
        let per_rollout = MdnOutput {
            logits: out.logits.select(0, idx.clone()),
            mu: out.mu.select(0, idx.clone()),
            log_sigma: out.log_sigma.select(0, idx),
        };
        Ok(DState {
            mixture: Mixture::of(&per_rollout, obs)?,
            state: Some(self.copy(state, &layout.window_of_rollout)),
            scene: self.scene(z, h),
        })
    }

    /// B's warm-up on the observed steps (zeros where absent, as in
    /// training) in each agent's frame (its mirror image if `mirror`), once
    /// per window's agents; then a copy per rollout.
    fn warm_up_b(
        &self,
        windows: &[&Window],
        obs: usize,
        warm_scene: Option<Tensor<3>>,
        layout: &Layout,
        mirror: bool,
    ) -> Result<BState> {
        let warm_rows = layout.warm_start[windows.len()];
        let mut feats = Vec::with_capacity(warm_rows * obs * AGENT_FEATURES);
        let mut warm_last = Vec::with_capacity(warm_rows);
        let mut warm_frames = Vec::with_capacity(warm_rows);
        let mut crops = Vec::new();
        let space = self.coords.space();
        for win in windows {
            for a in &win.agents {
                if self.inputs.crop {
                    crops.extend(self.crop(win.start + obs - 1, &a.observed, mirror)?);
                }
                let frame = AgentFrame::of(self.coords.frame, space, &a.observed, obs - 1)
                    .mirrored_if(mirror);
                let local: Vec<Option<[f64; 2]>> = a
                    .observed
                    .iter()
                    .map(|p| p.map(|p| frame.to_local(p)))
                    .collect();
                for (t, p) in local.iter().enumerate() {
                    match p {
                        Some(p) => {
                            let previous = t.checked_sub(1).and_then(|u| local[u]).map(f32s);
                            feats.extend_from_slice(&agent_features(previous, f32s(*p)));
                        }
                        None => feats.extend_from_slice(&[0.0; AGENT_FEATURES]),
                    }
                }
                warm_last.push(frame.to_local(a.last_observed()));
                warm_frames.push(frame);
            }
        }
        let crops = self
            .inputs
            .crop
            .then(|| self.t3(crops, [warm_rows, 1, rdb_core::CROP_FEATURES]));
        let warm_scene = warm_scene.map(|s| s.select(0, self.ints(&layout.window_of_warm)));
        let (g, warm_state) = self.b.forward(
            self.t3(feats, [warm_rows, obs, AGENT_FEATURES]),
            joined(warm_scene, crops.clone().map(|c| c.repeat_dim(1, obs))),
            None,
        );
        let warm_gauss = last_gaussian(&g.mu, &g.sigma, &g.rho, obs)?;
        Ok(BState {
            crops: crops.map(|c| c.select(0, self.ints(&layout.warm_of_row))),
            gauss: layout.warm_of_row.iter().map(|&r| warm_gauss[r]).collect(),
            last: layout.warm_of_row.iter().map(|&r| warm_last[r]).collect(),
            frames: layout.warm_of_row.iter().map(|&r| warm_frames[r]).collect(),
            noise: vec![[0.0; 2]; layout.warm_of_row.len()],
            state: Some(self.copy(warm_state, &layout.warm_of_row)),
        })
    }

    /// Each rollout row's next position: a draw from B's Gaussian for a
    /// stochastic rollout, its mean for the greedy one. Appends it to the
    /// row's path and returns B's next input features.
    fn draw_step(
        &self,
        layout: &Layout,
        b: &mut BState,
        rngs: &mut [ChaCha8Rng],
        paths: &mut [Vec<[f64; 2]>],
    ) -> Vec<f32> {
        let scale = f64::from(OFFSET_SCALE);
        let mut next = Vec::with_capacity(layout.rows() * AGENT_FEATURES);
        for (j, ro) in layout.rollouts.iter().enumerate() {
            let rows = layout.row_start[j]..layout.row_start[j + 1];
            let row_states = b.gauss[rows.clone()].iter().zip(&mut b.last[rows.clone()]);
            let row_states = row_states.zip(&b.frames[rows.clone()]);
            let row_states = row_states.zip(&mut b.noise[rows.clone()]);
            for ((((step, last), frame), noise), path) in row_states.zip(&mut paths[rows]) {
                let Step { mu, sigma, rho } = *step;
                let d = if ro.stochastic {
                    let sigma = sigma.map(|s| s * self.spread);
                    let rng = &mut rngs[ro.window];
                    let fresh = [normal(rng), normal(rng)];
                    let [e1, e2] = persisted(fresh, *noise, path.is_empty(), self.persistence);
                    *noise = [e1, e2];
                    [
                        mu[0] + sigma[0] * e1,
                        mu[1] + sigma[1] * (rho * e1 + (1.0 - rho * rho).max(0.0).sqrt() * e2),
                    ]
                } else {
                    mu
                };
                let p = [last[0] + d[0] / scale, last[1] + d[1] / scale];
                path.push(frame.to_world(p));
                next.extend_from_slice(&agent_features(Some(f32s(*last)), f32s(p)));
                *last = p;
            }
        }
        next
    }

    /// One step of D per rollout: on its sampled next latent (or, with
    /// `eval.future_frames`, the true one of frame `frame(rollout)`) and
    /// the agents' positions `last` (normalised pixels); B's scene vector
    /// for the step.
    fn step_d(
        &self,
        d: &mut DState,
        windows: &[&Window],
        layout: &Layout,
        last: &[[f64; 2]],
        frame: impl Fn(&Rollout) -> usize,
        rngs: &mut [ChaCha8Rng],
    ) -> Result<Option<Tensor<3>>> {
        let batch = layout.rollouts.len();
        let (latent, width) = (self.latent(), self.max_agents * 3);
        let mut z_next = Vec::with_capacity(batch * latent);
        for (j, ro) in layout.rollouts.iter().enumerate() {
            if self.future_frames {
                let f = frame(ro);
                let z = self.latents.get(f).ok_or_else(|| {
                    Error::Data(format!("eval.future_frames: no frame {f} in the scene"))
                })?;
                z_next.extend_from_slice(z);
            } else {
                let tau = ro.stochastic.then_some(self.temperature);
                d.mixture.sample(j, tau, &mut rngs[ro.window], &mut z_next);
            }
        }
        let mut a = vec![0f32; batch * width];
        for (j, ro) in layout.rollouts.iter().enumerate() {
            let agents: Vec<(i64, f32, f32)> = windows[ro.window]
                .agents
                .iter()
                .zip(&last[layout.row_start[j]..layout.row_start[j + 1]])
                .map(|(ag, p)| (ag.id, p[0] as f32, p[1] as f32))
                .collect();
            d_condition(
                &agents,
                self.max_agents,
                self.d_noise.then(|| &mut rngs[ro.window]),
                &mut a[j * width..(j + 1) * width],
            );
        }
        let z = self.t3(z_next, [batch, 1, latent]);
        let a = self.t3(a, [batch, 1, width]);
        let (out, h, state) = self.d.forward(z.clone(), a, d.state.take());
        d.mixture = Mixture::of(&out, 1)?;
        d.state = Some(state);
        Ok(self.scene(z, h))
    }

    fn latent(&self) -> usize {
        self.latents.first().map_or(0, Vec::len)
    }

    /// The crop of frame `frame` around an agent whose observed positions
    /// (B's space) are `observed`, in its frame over normalised pixels (its
    /// mirror image if `mirror`).
    fn crop(&self, frame: usize, observed: &[Option<[f64; 2]>], mirror: bool) -> Result<Vec<f32>> {
        let src = self.crops.ok_or_else(|| {
            Error::Model("a B that reads the crop, predicting without the scene's frames".into())
        })?;
        let image = src.images.get(frame).ok_or_else(|| {
            Error::Data(format!(
                "the crop: no frame {frame} among {}",
                src.images.len()
            ))
        })?;
        let track: Vec<Option<[f64; 2]>> = observed
            .iter()
            .map(|p| p.map(|p| self.coords.in_image(p)))
            .collect();
        let at = AgentFrame::fit(Space::Image, &track, observed.len() - 1).mirrored_if(mirror);
        Ok(rdb_core::agent_crop(image, src.background, &at))
    }
}

/// Two parts of B's scene vector side by side, either of which may be absent.
fn joined(a: Option<Tensor<3>>, b: Option<Tensor<3>>) -> Option<Tensor<3>> {
    match (a, b) {
        (Some(a), Some(b)) => Some(Tensor::cat(vec![a, b], 2)),
        (a, b) => a.or(b),
    }
}

/// D during a batch's rollouts: its mixture for the next latent, its LSTM
/// state per rollout, and (after the warm-up) B's scene vector per window.
struct DState {
    mixture: Mixture,
    state: Option<LstmState<2>>,
    scene: Option<Tensor<3>>,
}

/// B during a batch's rollouts, per rollout row: its Gaussian for the next
/// offset, the last position in the agent's frame, that frame, and its
/// LSTM state.
struct BState {
    /// Each row's crop `[rows, 1, CROP_FEATURES]`, for a B that reads it.
    crops: Option<Tensor<3>>,
    gauss: Vec<Step>,
    last: Vec<[f64; 2]>,
    frames: Vec<AgentFrame>,
    /// Each row's standard-normal noise of its last sampled step.
    noise: Vec<[f64; 2]>,
    state: Option<LstmState<2>>,
}

/// How a batch of windows lays out as rows: each window's `per_window`
/// rollouts (the last greedy), and each rollout's rows (one per agent).
struct Layout {
    rollouts: Vec<Rollout>,
    /// B's warm-up rows: window w holds its agents from `warm_start[w]` on.
    warm_start: Vec<usize>,
    /// B's rollout rows: rollout j holds its window's agents from `row_start[j]` on.
    row_start: Vec<usize>,
    window_of_rollout: Vec<usize>,
    /// Each rollout row's warm-up row.
    warm_of_row: Vec<usize>,
    rollout_of_row: Vec<usize>,
    window_of_warm: Vec<usize>,
    per_window: usize,
}

impl Layout {
    fn new(windows: &[&Window], per_window: usize) -> Self {
        let rollouts: Vec<Rollout> = (0..windows.len())
            .flat_map(|w| {
                (0..per_window).map(move |s| Rollout {
                    window: w,
                    stochastic: s < per_window - 1,
                })
            })
            .collect();
        let agents_of = |w: usize| windows[w].agents.len();
        let mut warm_start = vec![0];
        for w in 0..windows.len() {
            warm_start.push(warm_start[w] + agents_of(w));
        }
        let mut row_start = vec![0];
        for (j, ro) in rollouts.iter().enumerate() {
            row_start.push(row_start[j] + agents_of(ro.window));
        }
        let window_of_rollout = rollouts.iter().map(|r| r.window).collect();
        let warm_of_row = rollouts
            .iter()
            .flat_map(|ro| warm_start[ro.window]..warm_start[ro.window + 1])
            .collect();
        let rollout_of_row = (0..rollouts.len())
            .flat_map(|j| std::iter::repeat_n(j, row_start[j + 1] - row_start[j]))
            .collect();
        let window_of_warm = (0..windows.len())
            .flat_map(|w| std::iter::repeat_n(w, agents_of(w)))
            .collect();
        Self {
            rollouts,
            warm_start,
            row_start,
            window_of_rollout,
            warm_of_row,
            rollout_of_row,
            window_of_warm,
            per_window,
        }
    }

    fn rows(&self) -> usize {
        self.row_start[self.rollouts.len()]
    }

    /// Each window's forecasts from the rows' paths: the stochastic
    /// rollouts as samples, the greedy one as the single prediction.
    fn forecasts(
        &self,
        windows: &[&Window],
        paths: &[Vec<[f64; 2]>],
        samples: usize,
    ) -> Vec<Vec<Forecast>> {
        windows
            .iter()
            .enumerate()
            .map(|(w, win)| {
                let j0 = w * self.per_window;
                let greedy = j0 + samples;
                (0..win.agents.len())
                    .map(|i| {
                        let samples: Vec<Vec<[f64; 2]>> = (j0..greedy)
                            .map(|j| paths[self.row_start[j] + i].clone())
                            .collect();
                        let mean = paths[self.row_start[greedy] + i].clone();
                        Forecast {
                            samples,
                            mean,
                            gaussians: Vec::new(),
                        }
                    })
                    .collect()
            })
            .collect()
    }
}

/// The forecast of two rollouts of one agent, each B's mirror image of the
/// other's: the midpoint of their single predictions, and their samples
/// taken in turn (the first is `a`'s first), as many as `a` has; `a`'s own
/// when `b` has none (`eval.mirror = "single"`).
fn halves(a: Forecast, b: Forecast) -> Forecast {
    let n = a.samples.len();
    pooled(vec![a, b], n)
}

/// One agent's forecast from several of its forecasts (Bs of one kind, or a
/// B and its mirror image): the mean of their single predictions and
/// `samples` of their samples taken in turn (the first forecast's first,
/// then the second's first, ...; those with fewer drop out), without
/// Gaussians.
pub(crate) fn pooled(forecasts: Vec<Forecast>, samples: usize) -> Forecast {
    let n = forecasts.len().max(1) as f64;
    let steps = forecasts.first().map_or(0, |f| f.mean.len());
    let mean: Vec<[f64; 2]> = (0..steps)
        .map(|k| {
            let sum = (forecasts.iter())
                .fold([0.0; 2], |s, f| [s[0] + f.mean[k][0], s[1] + f.mean[k][1]]);
            [sum[0] / n, sum[1] / n]
        })
        .collect();
    let mut queues: Vec<_> = forecasts
        .into_iter()
        .map(|f| f.samples.into_iter())
        .collect();
    let mut taken = Vec::with_capacity(samples);
    while taken.len() < samples {
        let before = taken.len();
        taken.extend(
            queues
                .iter_mut()
                .filter_map(Iterator::next)
                .take(samples - before),
        );
        if taken.len() == before {
            break;
        }
    }
    Forecast {
        gaussians: Vec::new(),
        samples: taken,
        mean,
    }
}

/// A learned B's forecast as the report scores and logs it: `keep` of its
/// draws ([`kept`]) and the Gaussian of each step of its single prediction,
/// the kept samples' spread about it.
pub(crate) fn delivered(f: Forecast, keep: usize) -> Forecast {
    let mut f = kept(f, keep);
    f.gaussians = spread_about(&f.mean, &f.samples);
    f
}

/// `f` with `keep` of its draws as its samples, those that cover all of
/// them best ([`rdb_eval::covering`]; the first draw stays first); as it is
/// when it holds no more than `keep`.
pub(crate) fn kept(mut f: Forecast, keep: usize) -> Forecast {
    if f.samples.len() <= keep {
        return f;
    }
    let chosen = rdb_eval::covering(&f.samples, keep);
    let mut draws = std::mem::take(&mut f.samples);
    f.samples = chosen
        .iter()
        .map(|&i| std::mem::take(&mut draws[i]))
        .collect();
    f
}

/// `f` with its single prediction drawn the share `shrink` of the way to
/// the agent's constant velocity. A B's departures from a straight walk are
/// noisy on a camera it has never seen; shrinking them accepts some bias
/// for less variance.
fn toward_cv(mut f: Forecast, agent: &AgentWindow, shrink: f64) -> Forecast {
    if shrink == 0.0 {
        return f;
    }
    let cv = rdb_eval::constant_velocity(agent, f.mean.len()).mean;
    for (p, c) in f.mean.iter_mut().zip(&cv) {
        *p = [0, 1].map(|i| p[i] + shrink * (c[i] - p[i]));
    }
    f
}

/// The Gaussian at each step centred on `mean` with the samples' second
/// moments about it. B's own per-step Gaussians, added up along the greedy
/// path, were far too narrow (a third of the truth inside 2 sigma): they
/// treat each step's error as independent, while a heading error persists.
fn spread_about(mean: &[[f64; 2]], samples: &[Vec<[f64; 2]>]) -> Vec<Gaussian> {
    let n = samples.len().max(1) as f64;
    mean.iter()
        .enumerate()
        .map(|(k, m)| {
            let (mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0);
            for s in samples {
                let (dx, dy) = (s[k][0] - m[0], s[k][1] - m[1]);
                xx += dx * dx;
                yy += dy * dy;
                xy += dx * dy;
            }
            // A floor far below a pixel keeps a degenerate spread finite.
            let (sx, sy) = ((xx / n).sqrt().max(1e-9), (yy / n).sqrt().max(1e-9));
            Gaussian {
                sigma: [sx, sy],
                rho: (xy / n / (sx * sy)).clamp(-0.999, 0.999),
            }
        })
        .collect()
}

/// A sampled step's standard-normal noise: `fresh` on the first step, then
/// the first-order autoregression of `previous` with correlation `a` and
/// unit variance, so that each step's marginal stays B's Gaussian.
fn persisted(fresh: [f64; 2], previous: [f64; 2], first: bool, a: f64) -> [f64; 2] {
    if first || a == 0.0 {
        return fresh;
    }
    let keep = (1.0 - a * a).max(0.0).sqrt();
    [0, 1].map(|i| a * previous[i] + keep * fresh[i])
}

/// D's mixture at the last of `t` steps, as a one-step output.
pub(crate) fn last_step_of(out: &MdnOutput, t: usize) -> MdnOutput {
    MdnOutput {
        logits: out.logits.clone().narrow(1, t - 1, 1),
        mu: out.mu.clone().narrow(1, t - 1, 1),
        log_sigma: out.log_sigma.clone().narrow(1, t - 1, 1),
    }
}

/// B's bivariate Gaussian over one row's next scaled displacement.
#[derive(Clone, Copy)]
struct Step {
    mu: [f64; 2],
    sigma: [f64; 2],
    rho: f64,
}

/// B's Gaussian at the last of `t` steps, per row.
fn last_gaussian(
    mu: &Tensor<3>,
    sigma: &Tensor<3>,
    rho: &Tensor<3>,
    t: usize,
) -> Result<Vec<Step>> {
    let m = host_floats(mu.clone().narrow(1, t - 1, 1))?;
    let s = host_floats(sigma.clone().narrow(1, t - 1, 1))?;
    let r = host_floats(rho.clone().narrow(1, t - 1, 1))?;
    Ok((0..r.len())
        .map(|i| Step {
            mu: [f64::from(m[2 * i]), f64::from(m[2 * i + 1])],
            sigma: [f64::from(s[2 * i]), f64::from(s[2 * i + 1])],
            rho: f64::from(r[i]),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rdb_eval::AgentWindow;
    use rdb_models::{AgentLstmConfig, MdnRnnConfig};

    /// Two walkers over ten frames, and one window observing three frames
    /// from `start` and predicting four.
    fn walkers(start: usize) -> (Tracks, Window) {
        let at = |id: i64, t: usize| [0.2 + 0.01 * t as f64, 0.3 + 0.1 * id as f64];
        let tracks =
            Tracks::from_rows((0..10).flat_map(|t| [0, 1].map(|id| (t as i64, id, at(id, t)))));
        let agents = [0, 1]
            .map(|id| AgentWindow {
                id,
                observed: (start..start + 3).map(|t| Some(at(id, t))).collect(),
                truth: (start + 3..start + 7).map(|t| Some(at(id, t))).collect(),
            })
            .to_vec();
        let window = Window {
            start,
            start_frame: start as i64,
            horizons: vec![4],
            steps: 4,
            agents,
        };
        (tracks, window)
    }

    #[test]
    fn future_frames_take_the_latents_from_the_frames_not_from_d() {
        let device = rdb_models::cpu_device();
        let d_config = MdnRnnConfig::new()
            .with_latent(4)
            .with_hidden(8)
            .with_max_agents(3)
            .with_agent_embedding(6);
        let (d1, d2) = (d_config.init(&device), d_config.init(&device));
        // B(s, l): with the true frames' latents it reads nothing of D.
        let b = AgentLstmConfig::new(4).with_hidden(8).init(&device);
        let latents: Vec<Vec<f32>> = (0..10)
            .map(|t| (0..4).map(|i| ((t * 4 + i) as f32 * 0.37).sin()).collect())
            .collect();
        let (tracks, window) = walkers(2);
        let predict = |d: &MdnRnn, future_frames: bool, window: &Window| {
            Predictor {
                d,
                b: &b,
                inputs: BInputs {
                    latent: true,
                    hidden: false,
                    crop: false,
                },
                latents: &latents,
                max_agents: 3,
                d_noise: false,
                samples: 3,
                temperature: 0.21,
                future_frames,
                mirror: Mirror::Off,
                shrink: 0.0,
                spread: 1.0,
                persistence: 0.0,
                coords: BCoords::IMAGE,
                crops: None,
                device: &device,
            }
            .predict(&tracks, &[window], &[7])
        };
        assert_eq!(
            predict(&d1, true, &window).unwrap(),
            predict(&d2, true, &window).unwrap()
        );
        assert_ne!(
            predict(&d1, false, &window).unwrap(),
            predict(&d2, false, &window).unwrap()
        );
        // A window whose future runs past the scene's frames names the frame.
        let (_, late) = walkers(5);
        let err = predict(&d1, true, &late).unwrap_err().to_string();
        assert!(err.contains("no frame 10"), "{err}");
    }

    /// An untrained D and B(s) over ten frames of blank latents.
    struct UntrainedBs {
        device: Device,
        d: MdnRnn,
        b: AgentLstm,
        latents: Vec<Vec<f32>>,
    }

    impl UntrainedBs {
        fn new() -> Self {
            let device = rdb_models::cpu_device();
            let d = MdnRnnConfig::new()
                .with_latent(4)
                .with_hidden(8)
                .with_max_agents(3)
                .with_agent_embedding(6)
                .init(&device);
            let b = AgentLstmConfig::new(0).with_hidden(8).init(&device);
            let latents = vec![vec![0.0; 4]; 10];
            Self {
                device,
                d,
                b,
                latents,
            }
        }

        /// B(s)'s forecasts of `window`'s agents, four samples each, with
        /// the prediction settings `tune` sets.
        fn predict(
            &self,
            (tracks, window): (&Tracks, &Window),
            frame: BFrame,
            mirror: Mirror,
            tune: impl FnOnce(&mut Predictor<'_>),
        ) -> Vec<Forecast> {
            let mut p = Predictor {
                d: &self.d,
                b: &self.b,
                inputs: BInputs::parse("s").unwrap(),
                latents: &self.latents,
                max_agents: 3,
                d_noise: false,
                samples: 4,
                temperature: 0.21,
                future_frames: false,
                mirror,
                shrink: 0.0,
                spread: 1.0,
                persistence: 0.0,
                coords: BCoords {
                    frame,
                    ground: None,
                },
                crops: None,
                device: &self.device,
            };
            tune(&mut p);
            p.predict(tracks, &[window], &[7]).unwrap().remove(0)
        }
    }

    #[test]
    fn a_mirrored_average_drifts_to_neither_side_of_a_straight_walk() {
        let model = UntrainedBs::new();
        // Each walker walks straight along the rows, at column 0.3 or 0.4.
        let (tracks, window) = walkers(2);
        let predict = |frame, mirror| model.predict((&tracks, &window), frame, mirror, |_| {});
        let sideways = |f: &[Forecast]| -> f64 {
            (f.iter().zip([0.3, 0.4]))
                .flat_map(|(a, col)| a.mean.iter().map(move |p| (p[1] - col).abs()))
                .fold(0.0, f64::max)
        };
        let plain = predict(BFrame::Agent, Mirror::Off);
        let averaged = predict(BFrame::Agent, Mirror::All);
        let single = predict(BFrame::Agent, Mirror::Single);
        assert!(sideways(&plain) > 1e-4, "an untrained B drifts");
        assert!(sideways(&averaged) < 1e-6, "{}", sideways(&averaged));
        assert_eq!(averaged[0].samples.len(), 4);
        assert_eq!(averaged[0].samples[0], plain[0].samples[0]);
        assert_ne!(averaged[0].samples[1], plain[0].samples[1]);
        // `single` takes the same midpoint, and keeps every sample of the track's own B.
        for (s, a) in single.iter().zip(&averaged) {
            for (p, q) in s.mean.iter().zip(&a.mean) {
                assert!((p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9);
            }
        }
        assert_eq!(single[0].samples, plain[0].samples);
        // In the scene's axes there is no heading to mirror across.
        assert_eq!(
            predict(BFrame::Scene, Mirror::All),
            predict(BFrame::Scene, Mirror::Off)
        );
    }

    #[test]
    fn a_shrink_draws_the_single_prediction_toward_constant_velocity_and_keeps_the_samples() {
        let model = UntrainedBs::new();
        let (tracks, window) = walkers(2);
        let predict = |shrink| {
            model.predict((&tracks, &window), BFrame::Agent, Mirror::Single, |p| {
                p.shrink = shrink
            })
        };
        let (own, half, cv) = (predict(0.0), predict(0.5), predict(1.0));
        for (k, a) in window.agents.iter().enumerate() {
            let straight = rdb_eval::constant_velocity(a, window.steps).mean;
            assert_ne!(
                own[k].mean, straight,
                "an untrained B does not walk straight"
            );
            let steps = own[k].mean.iter().zip(&half[k].mean).zip(&cv[k].mean);
            for (((b, h), c), line) in steps.zip(&straight) {
                for i in 0..2 {
                    assert!((h[i] - (b[i] + line[i]) / 2.0).abs() < 1e-12);
                    assert!((c[i] - line[i]).abs() < 1e-12);
                }
            }
            assert_eq!(cv[k].mean.len(), window.steps);
            assert_eq!(half[k].samples, own[k].samples);
        }
    }

    #[test]
    fn a_spread_widens_each_sampled_step_and_leaves_the_greedy_path() {
        let model = UntrainedBs::new();
        let (tracks, window) = walkers(2);
        let predict = |spread| {
            model.predict((&tracks, &window), BFrame::Scene, Mirror::Off, |p| {
                p.spread = spread
            })
        };
        let (own, wide) = (predict(1.0), predict(2.0));
        for (o, w) in own.iter().zip(&wide) {
            assert_eq!(o.mean, w.mean);
            // The first step is drawn from the same state with the same
            // noise, so its distance from the greedy step doubles.
            for (so, sw) in o.samples.iter().zip(&w.samples) {
                for i in 0..2 {
                    let (d_own, d_wide) = (so[0][i] - o.mean[0][i], sw[0][i] - w.mean[0][i]);
                    assert!(d_own.abs() > 1e-9);
                    assert!((d_wide - 2.0 * d_own).abs() < 1e-6 * d_own.abs().max(1e-3));
                }
            }
        }
    }

    #[test]
    fn persisted_noise_keeps_unit_variance_and_carries_its_correlation() {
        let model = UntrainedBs::new();
        let (tracks, window) = walkers(2);
        let predict = |a| {
            model.predict((&tracks, &window), BFrame::Scene, Mirror::Off, |p| {
                p.persistence = a
            })
        };
        let (fresh, kept) = (predict(0.0), predict(0.8));
        for (f, k) in fresh.iter().zip(&kept) {
            assert_eq!(f.mean, k.mean);
            // The first step is drawn afresh either way; the later ones differ.
            assert!(f.samples.iter().zip(&k.samples).all(|(x, y)| x[0] == y[0]));
            assert_ne!(f.samples, k.samples);
        }
        // Over many rollouts of twelve steps, the last step's noise has unit
        // variance and correlation `a` with the step before.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for a in [0.0, 0.5, 1.0] {
            let (n, mut var, mut lag) = (20_000, 0.0, 0.0);
            for _ in 0..n {
                let mut e = [[0.0; 2]; 2];
                for t in 0..12 {
                    let fresh = [normal(&mut rng), normal(&mut rng)];
                    e = [e[1], persisted(fresh, e[1], t == 0, a)];
                }
                var += e[1][1] * e[1][1] / n as f64;
                lag += e[1][1] * e[0][1] / n as f64;
            }
            assert!((var - 1.0).abs() < 0.05, "{a}: variance {var}");
            assert!((lag - a).abs() < 0.05, "{a}: lag-one correlation {lag}");
        }
    }

    #[test]
    fn pooled_forecasts_average_the_single_predictions_and_take_the_samples_in_turn() {
        let forecast = |x: f64, samples: usize| Forecast {
            samples: (0..samples).map(|s| vec![[x, s as f64]; 2]).collect(),
            mean: vec![[x, 0.0], [2.0 * x, 0.0]],
            gaussians: Vec::new(),
        };
        let f = pooled(vec![forecast(1.0, 3), forecast(3.0, 3)], 5);
        assert_eq!(f.mean, [[2.0, 0.0], [4.0, 0.0]]);
        let firsts: Vec<[f64; 2]> = f.samples.iter().map(|s| s[0]).collect();
        assert_eq!(
            firsts,
            [[1.0, 0.0], [3.0, 0.0], [1.0, 1.0], [3.0, 1.0], [1.0, 2.0]]
        );
        assert!(f.gaussians.is_empty());
        // One with fewer samples drops out; one alone is itself.
        let short = pooled(vec![forecast(1.0, 3), forecast(3.0, 1)], 4);
        assert_eq!(short.samples.len(), 4);
        assert_eq!(short.samples[3][0], [1.0, 2.0]);
        let alone = pooled(vec![forecast(1.0, 3)], 3);
        assert_eq!(
            (alone.mean, alone.samples),
            (forecast(1.0, 3).mean, forecast(1.0, 3).samples)
        );
    }

    #[test]
    fn a_delivered_forecast_keeps_its_covering_draws_and_their_spread() {
        // Six draws, five of them near one path: three kept cover both.
        let ends = [1.0, 1.01, 1.02, 1.03, 1.04, -1.0];
        let f = Forecast {
            samples: ends.iter().map(|&y| vec![[1.0, y]]).collect(),
            mean: vec![[1.0, 0.5]],
            gaussians: Vec::new(),
        };
        let chosen = rdb_eval::covering(&f.samples, 3);
        assert_eq!(chosen[0], 0);
        assert!(chosen.contains(&5), "{chosen:?}");
        let want: Vec<_> = chosen.iter().map(|&i| f.samples[i].clone()).collect();
        let k = kept(f.clone(), 3);
        assert_eq!((&k.samples, &k.mean), (&want, &f.mean));
        assert!(k.gaussians.is_empty());
        let d = delivered(f.clone(), 3);
        assert_eq!(d.samples, want);
        assert_eq!(d.gaussians, spread_about(&f.mean, &want));
        // With no more draws than it keeps, its samples are its own.
        assert_eq!(delivered(f.clone(), 6).samples, f.samples);
    }

    #[test]
    fn d_condition_is_the_agents_or_seeded_noise() {
        let agents = [(4, 0.25, 0.5)];
        let mut out = vec![9.0; 6];
        d_condition(&agents, 2, None, &mut out);
        assert_eq!(out, [0.25, 0.5, 1.0, 0.0, 0.0, 0.0]);
        let draw = |seed| {
            let mut v = vec![0.0; 6];
            d_condition(
                &agents,
                2,
                Some(&mut ChaCha8Rng::seed_from_u64(seed)),
                &mut v,
            );
            v
        };
        // D_unsup never sees the positions, and its noise repeats with the seed.
        assert_eq!(draw(1), draw(1));
        assert_ne!(draw(1), draw(2));
        assert!(draw(1).iter().all(|v| v.abs() < 6.0) && !draw(1).contains(&1.0));
    }
}
