//! The training loop of each stage, one explicit loop per module (their
//! losses are custom: MMD, mixture and bivariate negative log-likelihoods).

use std::borrow::Cow;
use std::f64::consts::TAU;
use std::sync::{Condvar, Mutex};

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::Distribution;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rdb_models::{
    AGENT_FEATURES, AgentLstm, InfoVae, MdnRnn, OFFSET_SCALE, agent_features, offset_target,
};

use crate::cache::{EpochLoss, Stage, StageReport, run};
use crate::data::{self, SceneTables, Window};
use crate::{Error, Result};
use rdb_core::config::{BConfig, BInputs, OptimConfig};
use rdb_core::{AgentFrame, BFrame, Space};
use rdb_models::feed::{epoch_seed, seed_init};
use rdb_models::{frames_tensor, host_floats};

fn shuffled(n: usize, seed: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    order
}

fn finite(stage: &str, epoch: usize, batch: usize, loss: &Tensor<1>) -> Result<f64> {
    let v = f64::from(loss.clone().into_scalar::<f32>());
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::NonFinite {
            stage: stage.to_string(),
            epoch: epoch + 1,
            batch: batch + 1,
            value: v,
        })
    }
}

/// Batches per epoch of `n` samples.
pub(crate) fn batches(n: usize, batch: usize) -> usize {
    n.div_ceil(batch.max(1))
}

/// What every stage's loop needs besides its data: the stage, whether it is
/// forced, the autodiff device (and the plain one, for scores without a
/// backward pass), the run's seed, and whether the stage draws from the
/// backend's generator at every pass.
pub(crate) struct Run<'a> {
    pub(crate) stage: &'a Stage<'a>,
    pub(crate) force: bool,
    pub(crate) device: &'a Device,
    pub(crate) plain: &'a Device,
    pub(crate) seed: u64,
    /// The name its epochs' draws are seeded under (its first pass draws
    /// the fresh weights): the stage's own but for the second D's.
    pub(crate) draws_as: &'a str,
    /// Its epochs then hold [`GENERATOR`] throughout, not just through
    /// their first pass (B's scene dropout).
    pub(crate) draws: bool,
}

/// Runs `lead` on the calling thread while `threads - 1` workers take
/// `jobs`, costliest first (by `cost`, highest first, so that the last to
/// finish is a short one); the jobs `lead` returns then join the queue and
/// the calling thread serves it too. Returns `lead`'s value and every
/// job's result, in the order the jobs were given (`jobs`, then `lead`'s).
pub(crate) fn run_beside<J: Send, R: Send, T, C: Ord>(
    jobs: Vec<J>,
    threads: usize,
    cost: impl Fn(&J) -> C + Sync,
    work: impl Fn(J) -> R + Sync,
    lead: impl FnOnce() -> (T, Vec<J>),
) -> (T, Vec<R>) {
    let queue = Queue {
        state: Mutex::new(QueueState {
            jobs: Vec::new(),
            given: 0,
            closed: false,
        }),
        more: Condvar::new(),
    };
    queue.push(jobs, &cost);
    let done = Mutex::new(Vec::new());
    let serve = || {
        while let Some((i, job)) = queue.next() {
            let r = work(job);
            done.lock().unwrap_or_else(|e| e.into_inner()).push((i, r));
        }
    };
    let value = std::thread::scope(|scope| {
        for _ in 1..threads.max(1) {
            scope.spawn(serve);
        }
        // Closed however `lead` ends, so that no worker waits forever.
        let closing = Closing(&queue);
        let (value, later) = lead();
        queue.push(later, &cost);
        drop(closing);
        serve();
        value
    });
    let mut done = done.into_inner().unwrap_or_else(|e| e.into_inner());
    done.sort_by_key(|(i, _)| *i);
    (value, done.into_iter().map(|(_, r)| r).collect())
}

/// The jobs of [`run_beside`] not started yet, in order of cost.
struct Queue<J> {
    state: Mutex<QueueState<J>>,
    more: Condvar,
}

struct QueueState<J> {
    /// Sorted by (cost, reversed index): popped from the back, the
    /// costliest and of equal costs the first given.
    jobs: Vec<(usize, J)>,
    /// How many jobs were given so far: the next job's index.
    given: usize,
    /// No job will join.
    closed: bool,
}

impl<J> Queue<J> {
    fn state(&self) -> std::sync::MutexGuard<'_, QueueState<J>> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn push<C: Ord>(&self, jobs: Vec<J>, cost: impl Fn(&J) -> C) {
        let mut state = self.state();
        for job in jobs {
            let i = state.given;
            state.given += 1;
            state.jobs.push((i, job));
        }
        state
            .jobs
            .sort_by_key(|(i, j)| (cost(j), std::cmp::Reverse(*i)));
        self.more.notify_all();
    }

    /// The costliest job waiting, once there is one; none once the queue
    /// is closed and empty.
    fn next(&self) -> Option<(usize, J)> {
        let mut state = self.state();
        loop {
            if let Some(job) = state.jobs.pop() {
                return Some(job);
            }
            if state.closed {
                return None;
            }
            state = self.more.wait(state).unwrap_or_else(|e| e.into_inner());
        }
    }
}

/// Closes its queue when dropped, `lead` having returned or panicked.
struct Closing<'q, J>(&'q Queue<J>);

impl<J> Drop for Closing<'_, J> {
    fn drop(&mut self) {
        self.0.state().closed = true;
        self.0.more.notify_all();
    }
}

/// Seeds the backend's generator for `stage`'s module ([`seed_init`]) and
/// runs `build` holding it (see [`GENERATOR`]), so that no stage training
/// beside this one reseeds it in between.
pub(crate) fn seeded<T>(device: &Device, seed: u64, stage: &str, build: impl FnOnce() -> T) -> T {
    let _held = GENERATOR.lock().unwrap_or_else(|e| e.into_inner());
    seed_init(device, seed, stage);
    build()
}

/// The backend's one generator, which stages training side by side share.
/// Burn draws a fresh module's parameters lazily, at its first forward
/// pass; so each epoch holds this from its reseed through its first pass,
/// and a module is seeded and built under it ([`seeded`]). A B with scene
/// dropout draws its masks at every pass, so its epochs hold it throughout
/// ([`Run::draws`]): a stage beside it waits only to start an epoch. R's
/// noise and D_unsup's noise draw at every batch outside it, so a stage
/// that draws them never trains beside another.
static GENERATOR: Mutex<()> = Mutex::new(());

/// One epoch of any stage: reseed from (seed, stage, epoch), shuffle the
/// `n` samples, and take one optimiser step per batch on `loss(model, batch)`.
fn epoch<M: Module>(
    ctx: &Run,
    optim: &OptimConfig,
    mut m: M,
    o: &mut ModuleOptimizer,
    e: usize,
    n: usize,
    loss: impl Fn(&M, &[usize]) -> Result<Tensor<1>>,
) -> Result<(M, EpochLoss)> {
    let s = epoch_seed(ctx.seed, ctx.draws_as, e);
    let mut generator = Some(GENERATOR.lock().unwrap_or_else(|e| e.into_inner()));
    ctx.device.seed(s);
    let mut sum = 0.0;
    let per_epoch = batches(n, optim.batch);
    for (b, chunk) in shuffled(n, s).chunks(optim.batch.max(1)).enumerate() {
        let l = loss(&m, chunk)?;
        // Every parameter exists now.
        if !ctx.draws {
            generator.take();
        }
        let v = finite(&ctx.stage.name, e, b, &l)?;
        sum += v;
        ctx.stage.reporter.batch_done(&ctx.stage.name, e, v);
        let grads = GradientsParams::from_grads(l.backward(), &m);
        let step = e * per_epoch + b;
        let lr = optim
            .schedule
            .rate(optim.lr, step, optim.epochs * per_epoch);
        m = o.step(lr, m, grads);
    }
    Ok((m, (sum / per_epoch as f64).into()))
}

/// R's training frames, each with its scene's background when the
/// foreground weighs more in the reconstruction error (`r.foreground_weight`).
pub(crate) struct RFrames<'a> {
    pub(crate) images: Vec<&'a [u8]>,
    /// One per image, empty when `foreground_weight` is 0.
    pub(crate) backgrounds: Vec<&'a [u8]>,
    pub(crate) foreground_weight: f64,
}

/// Trains (or adapts) R on `frames`, starting from `model`.
pub(crate) fn fit_r(
    ctx: &Run,
    optim: &OptimConfig,
    model: InfoVae,
    frames: &RFrames,
) -> Result<(InfoVae, StageReport)> {
    let latent = model.latent();
    let device = ctx.device;
    let images = &frames.images;
    run(
        ctx.stage,
        ctx.force,
        model,
        AdamConfig::new().init(),
        |m, o, e| {
            epoch(ctx, optim, m, o, e, images.len(), |m, chunk| {
                let batch: Vec<&[u8]> = chunk.iter().map(|&i| images[i]).collect();
                let weights = (frames.foreground_weight > 0.0).then(|| {
                    let bgs: Vec<&[u8]> = chunk.iter().map(|&i| frames.backgrounds[i]).collect();
                    rdb_models::pixel_weights(&batch, &bgs, frames.foreground_weight, device)
                });
                let x = frames_tensor(&batch, device);
                let normal = || {
                    Tensor::<2>::random(
                        [batch.len(), latent],
                        Distribution::Normal(0.0, 1.0),
                        device,
                    )
                };
                // The prior samples are drawn apart from the reparameterisation noise.
                let (noise, prior) = (normal(), normal());
                let out = m.forward(x.clone(), noise);
                Ok(m.weighted_loss(x, &out, prior, weights).0)
            })
        },
    )
}

/// The inputs of D for a batch of windows: latents `[b, len, l]` and agents
/// `[b, len - 1, a * 3]`, or standard normal noise of that shape for `D_unsup`.
fn d_batch(windows: &[Window], d: &DData, len: usize, device: &Device) -> (Tensor<3>, Tensor<3>) {
    let (scenes, latents, max_agents) = (d.scenes, d.latents, d.max_agents);
    let l = latents[0][0].len();
    let width = max_agents * 3;
    let mut z = Vec::with_capacity(windows.len() * len * l);
    let mut a = vec![0f32; windows.len() * (len - 1) * width];
    for (w, win) in windows.iter().enumerate() {
        for t in 0..len {
            z.extend_from_slice(&latents[win.scene][win.start + t]);
            if t + 1 < len {
                let off = (w * (len - 1) + t) * width;
                rdb_models::agents_vector(
                    &scenes[win.scene].agents[win.start + t],
                    max_agents,
                    &mut a[off..off + width],
                );
            }
        }
    }
    let b = windows.len();
    let agents = if d.noise {
        Tensor::random([b, len - 1, width], Distribution::Normal(0.0, 1.0), device)
    } else {
        Tensor::from_data(TensorData::new(a, [b, len - 1, width]), device)
    };
    (
        Tensor::from_data(TensorData::new(z, [b, len, l]), device),
        agents,
    )
}

/// Where the agent in each slot of D's conditioning vector, at each of
/// the `len - 1` input steps of a batch of windows, will be `steps` later,
/// as displacements `[b, len - 1, a * 2]` (normalised pixels, as D reads
/// them), and which are known `[b, len - 1, a]`: the slot's agent is
/// present then, before the scene ends. Slots hold agents in each frame's
/// order ([`rdb_models::agent_slots`]), so the agent is found by id.
fn agent_targets(
    windows: &[Window],
    d: &DData,
    len: usize,
    steps: usize,
    device: &Device,
) -> (Tensor<3>, Tensor<3>) {
    let a = d.max_agents;
    let mut target = vec![0f32; windows.len() * (len - 1) * a * 2];
    let mut known = vec![0f32; windows.len() * (len - 1) * a];
    for (w, win) in windows.iter().enumerate() {
        let frames = &d.scenes[win.scene].agents;
        for t in 0..len - 1 {
            let now = win.start + t;
            let Some(later) = frames.get(now + steps) else {
                continue;
            };
            let row = w * (len - 1) + t;
            for (slot, (id, r, c)) in rdb_models::agent_slots(&frames[now], a) {
                if let Some((_, r2, c2)) = later.iter().find(|b| b.0 == *id) {
                    target[(row * a + slot) * 2] = r2 - r;
                    target[(row * a + slot) * 2 + 1] = c2 - c;
                    known[row * a + slot] = 1.0;
                }
            }
        }
    }
    let b = windows.len();
    (
        Tensor::from_data(TensorData::new(target, [b, len - 1, a * 2]), device),
        Tensor::from_data(TensorData::new(known, [b, len - 1, a]), device),
    )
}

/// Everything D trains on.
pub(crate) struct DData<'a> {
    pub(crate) scenes: &'a [SceneTables],
    pub(crate) latents: &'a [Vec<Vec<f32>>],
    pub(crate) seq_len: usize,
    pub(crate) max_agents: usize,
    /// Condition on noise instead of the agents (`D_unsup`).
    pub(crate) noise: bool,
}

/// Trains (or adapts) D on `windows` of `seq_len + 1` frames of `d`'s
/// scenes: each step predicts the next latent and, if D has the agents'
/// head, where the agents will be, at `agent_weight` against the NLL.
pub(crate) fn fit_d(
    ctx: &Run,
    optim: &OptimConfig,
    optimizer: AdamConfig,
    model: MdnRnn,
    d: &DData,
    windows: &[Window],
    agent_weight: f64,
) -> Result<(MdnRnn, StageReport)> {
    let t = d.seq_len;
    run(ctx.stage, ctx.force, model, optimizer.init(), |m, o, e| {
        if windows.is_empty() {
            return Err(Error::Data(format!(
                "stage {}: no window of {} frames to train on",
                ctx.stage.name,
                t + 1
            )));
        }
        epoch(ctx, optim, m, o, e, windows.len(), |m, chunk| {
            let batch: Vec<Window> = chunk.iter().map(|&i| windows[i]).collect();
            let (z, agents) = d_batch(&batch, d, t + 1, ctx.device);
            let (out, h, _) = m.forward(z.clone().narrow(1, 0, t), agents, None);
            let nll = m.loss(&out, z.narrow(1, 1, t));
            let targets = |steps| agent_targets(&batch, d, t + 1, steps, ctx.device);
            Ok(match m.agent_loss(h, targets) {
                Some(distance) => nll + distance.mul_scalar(agent_weight),
                None => nll,
            })
        })
    })
}

/// One window of B's data: R's latent and D's hidden state per step, and
/// the agents' tracks. Every B variant that reads R or D reads its part of
/// the same window, so D runs once per window whatever the variants.
pub(crate) struct BWindow {
    /// `l_t`, `[len - 1][latent]` flattened; empty when no variant reads R or D.
    latent: Vec<f32>,
    /// `h_t`, `[len - 1][hidden]` flattened; empty when no variant reads it.
    hidden: Vec<f32>,
    tracks: data::AgentTracks,
    /// Each agent's crop of the frame at B's reference step,
    /// `[agents][CROP_FEATURES]`; empty when no variant reads it.
    crops: Vec<Vec<f32>>,
}

impl BWindow {
    /// Whether any agent appears in the window: the windows B trains on.
    pub(crate) fn has_agents(&self) -> bool {
        !self.tracks.positions.is_empty()
    }

    /// The scene vector agent `k` reads under `inputs`, `[t][scene]`
    /// flattened: the window's `l_t` and `h_t`, then the agent's crop, which
    /// is the same at every step (as when the report predicts, where the
    /// last observed frame is the one there is), mirrored if `mirror`.
    fn scene(&self, inputs: BInputs, t: usize, k: usize, mirror: bool) -> Vec<f32> {
        let parts = [(inputs.latent, &self.latent), (inputs.hidden, &self.hidden)];
        let crop = inputs.crop.then(|| match mirror {
            true => Cow::Owned(rdb_core::mirror_crop(&self.crops[k])),
            false => Cow::Borrowed(self.crops[k].as_slice()),
        });
        let mut out = Vec::new();
        for step in 0..t {
            for (_, part) in parts.iter().filter(|(used, _)| *used) {
                let width = part.len() / t;
                out.extend_from_slice(&part[step * width..(step + 1) * width]);
            }
            out.extend_from_slice(crop.as_deref().unwrap_or_default());
        }
        out
    }
}

/// What of R and D a set of B's windows carries besides the tracks.
#[derive(Clone, Copy)]
pub(crate) enum Feed<'m> {
    /// Nothing: the windows of Bs that read neither (B(s), B(s, c)).
    Tracks,
    /// R's latents `l_t`.
    Latents,
    /// `l_t` and the frozen D's hidden states `h_t` over them.
    Hidden(&'m MdnRnn),
}

/// Precomputes B's `windows` (of `d.seq_len + 1` frames): as `feed` asks,
/// `l_t` from frozen R latents and `h_t` from D (run from a zero state at
/// each window's start, as the authors do); the tracks in `space` (D always
/// reads normalised pixels); and, given `crop_at` (B's reference step), each
/// agent's crop of that step's frame.
pub(crate) fn b_windows(
    d: &DData,
    windows: &[Window],
    feed: Feed,
    crop_at: Option<usize>,
    space: Space,
    device: &Device,
) -> Result<Vec<BWindow>> {
    let positions: Vec<&[rdb_core::FrameAgents]> = d
        .scenes
        .iter()
        .map(|s| data::positions(s, space))
        .collect::<Result<_>>()?;
    let backgrounds: Vec<Vec<u8>> = match crop_at {
        Some(_) => d
            .scenes
            .iter()
            .map(|s| rdb_models::background(&s.images))
            .collect(),
        None => Vec::new(),
    };
    let t = d.seq_len;
    let mut out = Vec::with_capacity(windows.len());
    for chunk in windows.chunks(64) {
        let (l, h) = match feed {
            Feed::Tracks => (Vec::new(), Vec::new()),
            Feed::Latents | Feed::Hidden(_) => {
                let (z, agents) = d_batch(chunk, d, t + 1, device);
                let z_in = z.narrow(1, 0, t);
                let h = match feed {
                    Feed::Hidden(frozen) => {
                        host_floats(frozen.forward(z_in.clone(), agents, None).1)?
                    }
                    _ => Vec::new(),
                };
                (host_floats(z_in)?, h)
            }
        };
        let (l_per, h_per) = (l.len() / chunk.len(), h.len() / chunk.len());
        for (i, w) in chunk.iter().enumerate() {
            let tracks = data::agent_tracks(positions[w.scene], w.start, t + 1);
            let crops = crop_at.map_or_else(Vec::new, |at| {
                let scene = &d.scenes[w.scene];
                window_crops(
                    scene,
                    &backgrounds[w.scene],
                    w.start,
                    t + 1,
                    at,
                    &tracks.ids,
                )
            });
            out.push(BWindow {
                latent: l[i * l_per..(i + 1) * l_per].to_vec(),
                hidden: h[i * h_per..(i + 1) * h_per].to_vec(),
                tracks,
                crops,
            });
        }
    }
    Ok(out)
}

/// The crop of frame `start + at` for each agent of `ids` in the window of
/// `len` frames from `start`, in the agent's frame over normalised pixels
/// at that step (whatever space B reads: the crop is in the image); zero
/// for an agent not yet seen by then.
fn window_crops(
    scene: &SceneTables,
    background: &[u8],
    start: usize,
    len: usize,
    at: usize,
    ids: &[i64],
) -> Vec<Vec<f32>> {
    let image_tracks = data::agent_tracks(&scene.agents, start, len);
    ids.iter()
        .map(|id| {
            let Ok(k) = image_tracks.ids.binary_search(id) else {
                return vec![0.0; rdb_core::CROP_FEATURES];
            };
            let track: Vec<Option<[f64; 2]>> = (image_tracks.positions[k].iter())
                .zip(&image_tracks.present[k])
                .map(|(p, &here)| here.then(|| [f64::from(p[0]), f64::from(p[1])]))
                .collect();
            if track[..=at].iter().all(Option::is_none) {
                return vec![0.0; rdb_core::CROP_FEATURES];
            }
            let frame = AgentFrame::fit(Space::Image, &track, at);
            rdb_core::agent_crop(&scene.images[start + at], background, &frame)
        })
        .collect()
}

/// How a B sees its windows' tracks: in which space and frame, and which
/// step is the last observed one, whose position and heading fix an
/// agent's frame (the step before the rolled ones).
#[derive(Debug, Clone, Copy)]
pub(crate) struct BView {
    pub(crate) space: Space,
    pub(crate) frame: BFrame,
    pub(crate) reference: usize,
}

impl BView {
    /// The view of a B trained with `config` in `space`.
    pub(crate) fn of(config: &BConfig, space: Space) -> Self {
        let observe = config.seq_len.saturating_sub(config.rollout).max(1);
        Self {
            space,
            frame: config.frame_in(space),
            reference: observe - 1,
        }
    }

    /// `track` (absent where `present` is false) in B's coordinates, in the
    /// mirror image of the agent's frame if `mirror`.
    fn local(&self, track: &[[f32; 2]], present: &[bool], mirror: bool) -> Vec<[f32; 2]> {
        let world: Vec<Option<[f64; 2]>> = track
            .iter()
            .zip(present)
            .map(|(p, &here)| here.then(|| [f64::from(p[0]), f64::from(p[1])]))
            .collect();
        let f = AgentFrame::of(self.frame, self.space, &world, self.reference).mirrored_if(mirror);
        world
            .iter()
            .map(|p| p.map_or([0.0; 2], |p| f.to_local(p).map(|v| v as f32)))
            .collect()
    }
}

/// B's windows: those it trains on and those it validates on (none
/// unless `b.validation` is set).
pub(crate) struct BSets {
    pub(crate) train: Vec<BWindow>,
    pub(crate) validation: Vec<BWindow>,
}

/// Trains B with D frozen, on every agent of each training window; after
/// each epoch it scores the validation windows, if any.
pub(crate) fn fit_b(
    ctx: &Run,
    config: &BConfig,
    optimizer: AdamConfig,
    model: AgentLstm,
    sets: &BSets,
    inputs: BInputs,
    view: BView,
) -> Result<(AgentLstm, StageReport)> {
    let (t, rollout, weight) = (config.seq_len, config.rollout, config.rollout_weight);
    let usable: Vec<&BWindow> = sets.train.iter().filter(|w| w.has_agents()).collect();
    let validation: Vec<&BWindow> = sets.validation.iter().filter(|w| w.has_agents()).collect();
    if config.validation > 0.0 && validation.is_empty() {
        return Err(Error::Data(format!(
            "stage {}: b.validation = {} leaves no agent in the validation windows",
            ctx.stage.name, config.validation
        )));
    }
    run(ctx.stage, ctx.force, model, optimizer.init(), |m, o, e| {
        if usable.is_empty() {
            return Err(Error::Data("no agents in the training windows".to_string()));
        }
        let augments = Augment::epoch(ctx.seed, &ctx.stage.name, config, view.space, e)
            .take(usable.len())
            .collect::<Vec<_>>();
        let (m, loss) = epoch(ctx, &config.optim, m, o, e, usable.len(), |m, chunk| {
            let batch: Vec<&BWindow> = chunk.iter().map(|&k| usable[k]).collect();
            let changes: Vec<Augment> = chunk.iter().map(|&k| augments[k]).collect();
            let (features, scene, next, mask) =
                b_batch(&batch, &changes, inputs, view, t, ctx.device);
            Ok(m.rollout_loss(features, scene, next, mask, rollout, weight))
        })?;
        let validation = (!validation.is_empty())
            .then(|| b_validation_loss(&m.valid(), &validation, config, inputs, view, ctx.plain))
            .transpose()?;
        Ok((m, EpochLoss { validation, ..loss }))
    })
}

/// B's training loss (the rollout loss, without dropout) over every scored
/// (agent, step) of `windows`, without a weight update.
fn b_validation_loss(
    model: &AgentLstm,
    windows: &[&BWindow],
    config: &BConfig,
    inputs: BInputs,
    view: BView,
    device: &Device,
) -> Result<f64> {
    let (mut sum, mut count) = (0.0, 0.0);
    for chunk in windows.chunks(64) {
        let (features, scene, next, mask) =
            b_batch(chunk, &[], inputs, view, config.seq_len, device);
        let scored = f64::from(mask.clone().sum().into_scalar::<f32>());
        let loss = model.rollout_loss(
            features,
            scene,
            next,
            mask,
            config.rollout,
            config.rollout_weight,
        );
        sum += f64::from(loss.into_scalar::<f32>()) * scored;
        count += scored;
    }
    let loss = sum / count.max(1.0);
    if !loss.is_finite() {
        return Err(Error::Data(format!("validation loss {loss}: not finite")));
    }
    Ok(loss)
}

/// How one training window is changed for one epoch.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Augment {
    /// `b.rotate`'s turn about the image's centre.
    angle: Option<f64>,
    /// `b.flip`'s mirror image across each agent's heading.
    mirror: bool,
}

impl Augment {
    /// The training windows' changes in `epoch`, one per window in order,
    /// from the run's seed, the stage and the epoch alone; each setting
    /// draws from a stream of its own, so that turning one on leaves the
    /// other's draws as they were.
    fn epoch(
        seed: u64,
        stage: &str,
        config: &BConfig,
        space: Space,
        epoch: usize,
    ) -> impl Iterator<Item = Self> {
        let rng = |setting: &str| {
            let key = format!("{stage}/{setting}");
            ChaCha8Rng::seed_from_u64(epoch_seed(seed, &key, epoch))
        };
        let mut turns = config.rotate.then(|| rng("rotate"));
        let mut flips = config.flips_in(space).then(|| rng("flip"));
        std::iter::repeat_with(move || Self {
            angle: turns.as_mut().map(|r| r.random::<f64>() * TAU),
            mirror: flips.as_mut().is_some_and(|r| r.random::<bool>()),
        })
    }
}

/// `p` turned by `angle` about the image's centre (normalised pixels).
fn turned(p: [f32; 2], angle: f64) -> [f32; 2] {
    let (sin, cos) = angle.sin_cos();
    let (x, y) = (f64::from(p[0]) - 0.5, f64::from(p[1]) - 0.5);
    [
        (0.5 + cos * x - sin * y) as f32,
        (0.5 + sin * x + cos * y) as f32,
    ]
}

/// B's inputs and targets over every agent of `windows`, each window
/// changed by its `augments` (none: as recorded): features, scene vectors
/// as `inputs` choose (none for B(s)), scaled next displacements and the
/// mask of the (agent, step) pairs scored, each `[agents, t, _]`.
fn b_batch(
    windows: &[&BWindow],
    augments: &[Augment],
    inputs: BInputs,
    view: BView,
    t: usize,
    device: &Device,
) -> (Tensor<3>, Option<Tensor<3>>, Tensor<3>, Tensor<3>) {
    let (mut pos, mut next, mut mask, mut scene) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut n, mut width) = (0, 0);
    for (i, w) in windows.iter().enumerate() {
        let agents = w.tracks.positions.iter().zip(&w.tracks.present);
        for (k, (p, present)) in agents.enumerate() {
            let change = augments.get(i).copied().unwrap_or_default();
            let p: Cow<[[f32; 2]]> = match change.angle {
                Some(a) => p.iter().map(|&q| turned(q, a)).collect(),
                None => Cow::Borrowed(p),
            };
            let p = view.local(&p, present, change.mirror);
            for step in 0..t {
                let previous = (step > 0 && present[step - 1]).then(|| p[step - 1]);
                if present[step] {
                    pos.extend_from_slice(&agent_features(previous, p[step]));
                } else {
                    pos.extend_from_slice(&[0.0; AGENT_FEATURES]);
                }
                let scored = present[step] && present[step + 1];
                next.extend_from_slice(&if scored {
                    offset_target(p[step], p[step + 1])
                } else {
                    [0.0; 2]
                });
                mask.push(if scored { 1.0f32 } else { 0.0 });
            }
            // The window's l_t and h_t are every agent's; the crop is its own.
            let agent_scene = w.scene(inputs, t, k, change.mirror);
            width = agent_scene.len() / t;
            scene.extend_from_slice(&agent_scene);
            n += 1;
        }
    }
    let tensor =
        |v: Vec<f32>, d: usize| Tensor::<3>::from_data(TensorData::new(v, [n, t, d]), device);
    let scene = (width > 0).then(|| tensor(scene, width));
    (
        tensor(pos, AGENT_FEATURES),
        scene,
        tensor(next, 2),
        tensor(mask, 1),
    )
}

/// B's scores over every scored (agent, step) of `windows`, without a
/// weight update: its training loss, and the error of its mean.
pub(crate) fn b_scores(
    model: &AgentLstm,
    windows: &[BWindow],
    inputs: BInputs,
    view: BView,
    t: usize,
    device: &Device,
) -> Result<crate::BScores> {
    let usable: Vec<&BWindow> = windows.iter().filter(|w| w.has_agents()).collect();
    let (mut nll, mut error, mut count) = (0.0, 0.0, 0.0);
    let (mut active, mut rows) = (0.0, 0.0);
    for chunk in usable.chunks(64) {
        let (features, scene, next, mask) = b_batch(chunk, &[], inputs, view, t, device);
        let scored = f64::from(mask.clone().sum().into_scalar::<f32>());
        let n = features.dims()[0] as f64;
        if let Some(a) = scene.clone().and_then(|s| model.scene_activity(s)) {
            active += a * n;
        }
        rows += n;
        let (g, _) = model.forward(features, scene, None);
        let miss = (g.mu.clone() - next.clone())
            .powi_scalar(2)
            .sum_dim(2)
            .sqrt();
        error += f64::from((miss * mask.clone()).sum().into_scalar::<f32>());
        nll += f64::from(model.loss(&g, next, mask).into_scalar::<f32>()) * scored;
        count += scored;
    }
    if count == 0.0 {
        return Err(Error::Data(
            "no agent present at two steps of a window".to_string(),
        ));
    }
    Ok(crate::BScores {
        nll: nll / count,
        step_error: error / count / f64::from(OFFSET_SCALE) * view.space.unit(),
        scene_activity: model.uses_scene().then(|| active / rows),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rdb_models::AgentLstmConfig;

    #[test]
    fn jobs_start_costliest_first_and_return_in_the_order_given() {
        let started = Mutex::new(Vec::new());
        let (lead, out) = run_beside(
            vec![(0, 1), (1, 3), (2, 2), (3, 3)],
            1,
            |&(_, cost)| cost,
            |(job, cost)| {
                started.lock().unwrap().push(job);
                job * 10 + cost
            },
            || ("lead", vec![(4, 5)]),
        );
        // One thread: the lead first, then every job by cost.
        assert_eq!(lead, "lead");
        assert_eq!(started.into_inner().unwrap(), vec![4, 1, 3, 2, 0]);
        assert_eq!(out, vec![1, 13, 22, 33, 45]);
    }

    #[test]
    fn a_second_thread_serves_the_jobs_while_the_lead_runs() {
        use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
        let ran = AtomicUsize::new(0);
        let (seen, out) = run_beside(
            (0..3).collect(),
            2,
            |&j| j,
            |j| {
                ran.fetch_add(1, SeqCst);
                j * j
            },
            || {
                let start = std::time::Instant::now();
                while ran.load(SeqCst) < 3 && start.elapsed().as_secs() < 10 {
                    std::thread::yield_now();
                }
                (ran.load(SeqCst), (3..7).collect())
            },
        );
        assert_eq!(seen, 3, "the worker ran every first job during the lead");
        assert_eq!(out, (0..7).map(|j| j * j).collect::<Vec<_>>());
    }

    #[test]
    fn a_lead_that_panics_lets_the_workers_go() {
        let result = std::panic::catch_unwind(|| {
            run_beside(
                vec![1, 2],
                2,
                |&j| j,
                |j| j,
                || -> ((), Vec<i32>) { panic!("lead failed") },
            )
        });
        assert!(result.is_err());
    }

    /// `windows` windows of `t + 1` steps, agent counts cycling 0 to 2, one
    /// agent missing its last step, so chunks differ in what they score; a
    /// latent of `latent` and a hidden state of 1 per step.
    fn windows(n: usize, t: usize, latent: usize) -> Vec<BWindow> {
        (0..n)
            .map(|i| {
                let agents = i % 3;
                let positions = (0..agents)
                    .map(|a| {
                        (0..=t)
                            .map(|s| {
                                [
                                    0.1 * a as f32 + 0.01 * s as f32,
                                    0.5 - 0.003 * (i + s) as f32,
                                ]
                            })
                            .collect()
                    })
                    .collect();
                let present = (0..agents)
                    .map(|a| (0..=t).map(|s| a == 0 || s < t).collect())
                    .collect();
                BWindow {
                    latent: (0..t * latent)
                        .map(|k| ((i + k) % 7) as f32 / 7.0)
                        .collect(),
                    hidden: (0..t).map(|k| -(k as f32)).collect(),
                    crops: (0..agents)
                        .map(|a| vec![10.0 + a as f32; rdb_core::CROP_FEATURES])
                        .collect(),
                    tracks: data::AgentTracks {
                        ids: (0..agents as i64).collect(),
                        positions,
                        present,
                    },
                }
            })
            .collect()
    }

    #[test]
    fn test_scores_weight_every_scored_step_alike_across_chunks() {
        let device = rdb_models::cpu_device();
        let (t, latent) = (4, 2);
        let all_inputs = BInputs {
            latent: true,
            hidden: true,
            crop: false,
        };
        let b = AgentLstmConfig::new(latent + 1)
            .with_embedding(8)
            .with_hidden(8)
            .init(&device);
        let all = windows(150, t, latent);
        let chunked = b_scores(&b, &all, all_inputs, SCENE, t, &device)
            .unwrap()
            .nll;
        let refs: Vec<&BWindow> = all.iter().filter(|w| w.has_agents()).collect();
        let (features, scene, next, mask) = b_batch(&refs, &[], all_inputs, SCENE, t, &device);
        let (g, _) = b.forward(features, scene, None);
        let whole = f64::from(b.loss(&g, next, mask).into_scalar::<f32>());
        assert!(
            (chunked - whole).abs() < 1e-4 * whole.abs().max(1.0),
            "{chunked} against {whole}"
        );
        let empty = &windows(3, t, latent)[..1];
        assert!(b_scores(&b, empty, all_inputs, SCENE, t, &device).is_err());
    }

    #[test]
    fn turned_windows_keep_their_step_lengths_and_change_their_headings() {
        let device = rdb_models::cpu_device();
        let all = windows(6, 4, 2);
        let refs: Vec<&BWindow> = all.iter().filter(|w| w.has_agents()).collect();
        let inputs = BInputs::parse("s").unwrap();
        let angles = turns(0, refs.len());
        assert_eq!(angles, turns(0, refs.len()));
        assert_ne!(angles, turns(1, refs.len()));
        assert!(angles.iter().all(|a| {
            let a = a.angle.unwrap();
            (0.0..TAU).contains(&a)
        }));
        assert!(angles.iter().all(|a| !a.mirror), "b.flip is off");
        let host = |x: Tensor<3>| host_floats(x).unwrap();
        let (f0, _, n0, m0) = b_batch(&refs, &[], inputs, SCENE, 4, &device);
        let (f1, _, n1, m1) = b_batch(&refs, &angles, inputs, SCENE, 4, &device);
        assert_eq!(host(m0), host(m1));
        let lengths = |v: Vec<f32>| -> Vec<f32> { v.chunks(2).map(|d| d[0].hypot(d[1])).collect() };
        let (before, after) = (lengths(host(n0.clone())), lengths(host(n1.clone())));
        assert!(before.iter().zip(&after).all(|(a, b)| (a - b).abs() < 1e-3));
        assert_ne!(host(n0), host(n1.clone()));
        // The input's displacement is the target of the step before it.
        let (f1, n1) = (host(f1), host(n1));
        assert!((f1[AGENT_FEATURES + 2] - n1[0]).abs() < 1e-4);
        assert_ne!(host(f0), f1);
        // Half a turn about the centre.
        let p = turned([0.2, 0.4], std::f64::consts::PI);
        assert!((p[0] - 0.8).abs() < 1e-6 && (p[1] - 0.6).abs() < 1e-6);
    }

    /// `b.rotate`'s turns of `windows` windows in `epoch`, at seed 7.
    fn turns(epoch: usize, windows: usize) -> Vec<Augment> {
        let config = BConfig {
            rotate: true,
            ..rdb_core::TrainConfig::default().b
        };
        let turns = Augment::epoch(7, "b", &config, Space::Image, epoch);
        turns.take(windows).collect()
    }

    /// The protocol's own frame in normalised pixels: what B read before frames.
    const SCENE: BView = BView {
        space: Space::Image,
        frame: BFrame::Scene,
        reference: 0,
    };

    #[test]
    fn in_the_agents_frame_a_turned_window_reads_the_same() {
        let device = rdb_models::cpu_device();
        let all = windows(6, 4, 2);
        let refs: Vec<&BWindow> = all.iter().filter(|w| w.has_agents()).collect();
        let inputs = BInputs::parse("s").unwrap();
        let angles = turns(0, refs.len());
        let agent = BView {
            frame: BFrame::Agent,
            reference: 2,
            ..SCENE
        };
        let host = |x: Tensor<3>| host_floats(x).unwrap();
        let (f0, _, n0, _) = b_batch(&refs, &[], inputs, agent, 4, &device);
        let (f1, _, n1, _) = b_batch(&refs, &angles, inputs, agent, 4, &device);
        let same = |a: Vec<f32>, b: Vec<f32>| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-3);
        assert!(same(host(f0.clone()), host(f1)));
        assert!(same(host(n0.clone()), host(n1)));
        // At the reference step every present agent sits at the origin.
        let f = host(f0);
        let at_reference: Vec<&[f32]> = f
            .chunks(4 * AGENT_FEATURES)
            .map(|agent| &agent[2 * AGENT_FEATURES..2 * AGENT_FEATURES + 2])
            .collect();
        assert!(
            at_reference
                .iter()
                .all(|p| p[0].abs() < 1e-6 && p[1].abs() < 1e-6)
        );
        let (_, _, s0, _) = b_batch(&refs, &[], inputs, SCENE, 4, &device);
        assert!(
            !same(host(n0), host(s0)),
            "the agent frame turns the targets"
        );
    }

    #[test]
    fn a_flipped_window_mirrors_across_the_heading_only_in_an_agents_frame() {
        let device = rdb_models::cpu_device();
        let all = windows(6, 4, 2);
        let refs: Vec<&BWindow> = all.iter().filter(|w| w.has_agents()).collect();
        let inputs = BInputs::parse("s").unwrap();
        let config = BConfig {
            flip: true,
            frame: BFrame::Agent,
            ..rdb_core::TrainConfig::default().b
        };
        let flips = |space, epoch| -> Vec<Augment> {
            let all = Augment::epoch(7, "b", &config, space, epoch);
            all.take(refs.len()).collect()
        };
        assert_eq!(flips(Space::Image, 0), flips(Space::Image, 0));
        assert_ne!(flips(Space::Image, 0), flips(Space::Image, 1));
        assert!(flips(Space::Image, 0).iter().all(|a| a.angle.is_none()));
        // The scene's axes have no heading: the benchmark's Bs, here in
        // them, do not flip.
        let scene_ground = BConfig {
            ground_frame: BFrame::Scene,
            ..config.clone()
        };
        assert!(!scene_ground.flips_in(Space::Ground) && config.flips_in(Space::Image));
        let agent = BView {
            frame: BFrame::Agent,
            reference: 2,
            ..SCENE
        };
        let every = vec![
            Augment {
                angle: None,
                mirror: true
            };
            refs.len()
        ];
        let host = |x: Tensor<3>| host_floats(x).unwrap();
        let (f0, _, n0, m0) = b_batch(&refs, &[], inputs, agent, 4, &device);
        let (f1, _, n1, m1) = b_batch(&refs, &every, inputs, agent, 4, &device);
        assert_eq!(host(m0), host(m1));
        // Along the heading as before, across it negated: the same path's
        // mirror image.
        // (Features: position, then displacement, across at 1 and 3.)
        let mirror = |v: Vec<f32>, width: usize, across: &[usize]| -> Vec<f32> {
            let mut v = v;
            for c in v.chunks_mut(width) {
                across.iter().for_each(|&i| c[i] = -c[i]);
            }
            v
        };
        let (n0, n1) = (host(n0), host(n1));
        assert!(n0.iter().any(|&v| v != 0.0) && n0 != n1);
        let near = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-4);
        assert!(near(&mirror(n0, 2, &[1]), &n1));
        let f0 = mirror(host(f0), AGENT_FEATURES, &[1, 3]);
        assert!(near(&f0, &host(f1)));
    }

    #[test]
    fn each_variant_reads_its_part_of_the_scene_vector_step_by_step() {
        let w = &windows(2, 2, 2)[1];
        let read = |latent, hidden, crop, k| {
            w.scene(
                BInputs {
                    latent,
                    hidden,
                    crop,
                },
                2,
                k,
                false,
            )
        };
        let (l, h) = (&w.latent, &w.hidden);
        assert_eq!(
            read(true, true, false, 0),
            [l[0], l[1], h[0], l[2], l[3], h[1]]
        );
        assert_eq!(read(true, false, false, 0), l[..]);
        assert_eq!(read(false, true, false, 0), h[..]);
        assert!(read(false, false, false, 0).is_empty());
        // The crop follows l_t and h_t at every step, and is the agent's own.
        let n = rdb_core::CROP_FEATURES;
        let with_crop = read(false, true, true, 0);
        assert_eq!(with_crop.len(), 2 * (1 + n));
        assert_eq!(
            (with_crop[0], with_crop[1], with_crop[n + 1]),
            (h[0], 10.0, h[1])
        );
        assert_eq!(read(false, false, true, 0), vec![10.0; 2 * n]);
        // A mirrored window's crop is mirrored; l_t and h_t stay.
        let mut w = windows(2, 2, 2).remove(1);
        w.crops[0] = (0..n).map(|v| v as f32).collect();
        let inputs = BInputs::parse("s,h,c").unwrap();
        let crop = rdb_core::mirror_crop(&w.crops[0]);
        assert_ne!(crop, w.crops[0]);
        let mirrored = w.scene(inputs, 2, 0, true);
        assert_eq!(mirrored[..1 + n], [&[w.hidden[0]], &crop[..]].concat());
    }

    #[test]
    fn each_agent_gets_its_own_crop_and_one_not_yet_seen_gets_zeros() {
        use rdb_core::tables::FRAME_BYTES;
        let mut image = vec![128u8; FRAME_BYTES];
        image[(32 * 64 + 40) * 3] = 255;
        let scene = SceneTables {
            name: "s".into(),
            frames: vec![0, 10, 20],
            images: vec![image.clone(); 3],
            agents: vec![
                vec![(1, 0.5, 0.49)],
                vec![(1, 0.5, 0.5), (2, 0.2, 0.2)],
                vec![(2, 0.2, 0.21)],
            ],
            ground: None,
            frames_sha256: String::new(),
            agents_sha256: String::new(),
        };
        let bg = vec![128u8; FRAME_BYTES];
        let crops = window_crops(&scene, &bg, 0, 3, 1, &[1, 2]);
        let frame = |track: &[Option<[f64; 2]>]| AgentFrame::fit(Space::Image, track, 1);
        let one = [Some([0.5, 0.49]), Some([0.5, 0.5]), None];
        let two = [None, Some([0.2, 0.2]), Some([0.2, 0.21])];
        assert_eq!(crops[0], rdb_core::agent_crop(&image, &bg, &frame(&one)));
        assert_eq!(crops[1], rdb_core::agent_crop(&image, &bg, &frame(&two)));
        assert_ne!(crops[0], crops[1]);
        // At step 0 agent 2 has not appeared.
        let early = window_crops(&scene, &bg, 0, 3, 0, &[1, 2]);
        assert!(early[1].iter().all(|&v| v == 0.0) && early[0].iter().any(|&v| v != 0.0));
    }

    #[test]
    fn d_predicts_each_slots_agent_by_id_and_only_where_it_is_known() {
        let scene = SceneTables {
            name: "s".into(),
            frames: vec![0, 10, 20, 30],
            images: vec![Vec::new(); 4],
            // Agent 2 takes slot 0 at frame 2, agent 1 is gone by frame 3.
            agents: vec![
                vec![(1, 0.1, 0.1), (2, 0.5, 0.5)],
                vec![(1, 0.2, 0.1), (2, 0.5, 0.6)],
                vec![(2, 0.5, 0.8), (1, 0.4, 0.1)],
                vec![(2, 0.5, 0.9)],
            ],
            ground: None,
            frames_sha256: String::new(),
            agents_sha256: String::new(),
        };
        let latents = [vec![vec![0f32; 2]; 4]];
        let d = DData {
            scenes: std::slice::from_ref(&scene),
            latents: &latents,
            seq_len: 3,
            max_agents: 2,
            noise: false,
        };
        let device = rdb_models::cpu_device();
        let window = [Window { scene: 0, start: 0 }];
        let (target, known) = agent_targets(&window, &d, 4, 2, &device);
        let target: Vec<f32> = target.into_data().try_to_vec::<f32>().unwrap();
        let known: Vec<f32> = known.into_data().try_to_vec::<f32>().unwrap();
        // Step 0 finds both agents two frames on; step 1 sees agent 2 only (agent
        // 1 has left by frame 3); step 2 looks past the scene's end.
        assert_eq!(known, [1., 1., 0., 1., 0., 0.]);
        let expected = [0.3, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0];
        for (t, e) in target.iter().zip(expected) {
            assert!((t - e).abs() < 1e-6, "{target:?}");
        }
    }
}
