//! What R's latent `l_t` and D's hidden state `h_t` carry about where the
//! agent goes: a linear probe (softmax regression) trained on the training
//! scenes' windows and scored on the test scene's.
//!
//! The target is the direction of the agent's displacement over the
//! protocol's longest horizon, from its last observed position, in eight
//! 45-degree sectors, or a ninth class when it moves less than
//! [`STILL`]. For the robot task that is the next gear the gripper heads to.
//! A probe above chance on the test scene says the features hold the plan;
//! B then either uses it or not, which the ADE tells.
//!
//! Twice: with the direction in the image's axes, and in the agent's frame
//! at its last observed step (as B reads it), where a scene input attached
//! to the agent, its crop of the frame ([`rdb_core::agent_crop`]), can say
//! "a person ahead" the same way in every scene.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rdb_core::{AgentFrame, Space, TrainConfig};
use rdb_eval::{Protocol, Window};
use rdb_models::{TrainedFold, host_floats};
use serde::{Deserialize, Serialize};

use crate::predict::{d_condition, frame_agents};
use crate::scene::EvalScene;
use crate::{Error, ReportPaths, Result};

/// A displacement shorter than this (normalised pixels) is "stays".
pub const STILL: f64 = 0.02;
/// Eight sectors and "stays".
const CLASSES: usize = 9;
/// Gradient steps of the softmax regression (full batch, from zero).
const STEPS: usize = 400;
/// Its step size, on standardised features.
const LEARNING_RATE: f32 = 0.5;
/// Its L2 penalty.
const L2: f32 = 1e-3;

/// One set of features and how well a linear probe reads the target from it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProbeRow {
    /// `s` (the observed track), `l` (l_t), `h` (h_t), `c` (the agent's
    /// crop), `fg` (its foreground half), or two of them joined (`s,h`);
    /// `h_unseen` is `h` fitted on the training scenes D never saw alone
    /// (`b.unseen_by_d`), as the Bs that read D learn from them.
    pub features: String,
    /// Feature count.
    pub width: usize,
    /// Accuracy on the training scenes' windows it was fitted on.
    pub train_accuracy: f64,
    /// Accuracy on the test scene's windows.
    pub test_accuracy: f64,
    /// In the agent's frame: the share of constant velocity's squared error
    /// at the horizon (on the test scene, against the training scenes' mean
    /// correction) that a linear correction read from these features removes;
    /// above 0 when they say where the agent goes besides straight on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cv_error_explained: Option<f64>,
}

/// The probes of one target: the direction in one frame.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProbeTable {
    /// Accuracy on the test scene of always answering the training scenes'
    /// most frequent class.
    pub chance: f64,
    /// Each test class's share, the eight sectors counter-clockwise, then "stays".
    pub test_classes: Vec<f64>,
    /// One row per feature set.
    pub rows: Vec<ProbeRow>,
}

/// A fold's probe.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProbeResults {
    /// The test scene.
    pub fold: String,
    /// The horizon whose displacement is the target.
    pub horizon: usize,
    /// Training windows.
    pub train_windows: usize,
    /// Test windows.
    pub test_windows: usize,
    /// The direction in the image's axes (sector 0 along +col), read from
    /// the track relative to its last point (and that point), `l_t`, `h_t`.
    pub scene_frame: ProbeTable,
    /// The direction in the agent's frame at its last observed step (sector
    /// 0 straight ahead), read from the track in that frame, `l_t`, `h_t`
    /// and the agent-centric crop of the last observed frame.
    pub agent_frame: ProbeTable,
}

impl ProbeResults {
    /// `probe/<fold>.json` of a run.
    pub fn path(out: &Path, fold: &str) -> PathBuf {
        out.join("probe").join(format!("{fold}.json"))
    }

    /// `probe/<fold>_crops.png` of a run: what B(s, c) reads on the test scene.
    pub fn crops_path(out: &Path, fold: &str) -> PathBuf {
        out.join("probe").join(format!("{fold}_crops.png"))
    }

    /// Writes `probe/<fold>.json` atomically; returns its path.
    pub fn save(&self, out: &Path) -> Result<PathBuf> {
        let path = Self::path(out, &self.fold);
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Data(e.to_string()))?;
        crate::results::write_text(&path, &text)?;
        Ok(path)
    }
}

/// The features of every window of a scene and its targets, in the image's
/// axes and in the agent's frame.
#[derive(Default)]
struct Samples {
    s: Vec<Vec<f32>>,
    l: Vec<Vec<f32>>,
    h: Vec<Vec<f32>>,
    y: Vec<usize>,
    /// The observed track in the agent's frame.
    s_agent: Vec<Vec<f32>>,
    /// The agent-centric crop of the last observed frame.
    c: Vec<Vec<f32>>,
    y_agent: Vec<usize>,
    /// Where the agent is at the horizon less where constant velocity puts
    /// it, in the agent's frame.
    cv_residual: Vec<[f32; 2]>,
}

/// Rows of a table: a name and its features on the training and test windows.
type FeatureSets = Vec<(&'static str, Vec<Vec<f32>>, Vec<Vec<f32>>)>;

/// Constant velocity's residuals on the training and the test windows.
type Residuals<'a> = (&'a [[f32; 2]], &'a [[f32; 2]]);

/// The crops' foreground strengths alone: what differs from the background
/// (the agents), without the scene's own brightness.
fn foreground_half(crops: &[Vec<f32>]) -> Vec<Vec<f32>> {
    let half = rdb_core::CROP_FEATURES / 2;
    crops.iter().map(|c| c[half..].to_vec()).collect()
}

/// Probes the trained fold `fold` (its contract as the report reads it).
pub fn probe_fold(fold: &str, config: &TrainConfig, paths: &ReportPaths) -> Result<ProbeResults> {
    let contract = crate::open_fold(fold, config, paths)?;
    let models = contract.load()?;
    let device = rdb_models::cpu_device();
    let encode = |images: &[Vec<u8>]| -> Result<Vec<Vec<f32>>> {
        Ok(rdb_models::encode_all(&models.r, images, &device)?)
    };
    let (mut train, mut test) = (Samples::default(), Samples::default());
    let training = config.training_scenes(fold)?;
    let trains_d = config.b.d_scene_count(fold, training.len())?;
    let load = |name: &str| EvalScene::load_own(&paths.tables, &paths.logs, name, encode);
    // Where the training scenes D never saw start among the training samples.
    let mut unseen_from = None;
    for (i, name) in training.iter().enumerate() {
        if i == trains_d {
            unseen_from = Some(train.y.len());
        }
        add_scene(&mut train, &load(name)?, &models, config, &device)?;
    }
    let scene = load(fold)?;
    let protocol = scene.protocol;
    let windows = rdb_eval::windows(protocol, &scene.norm);
    crate::figures::crops(
        &ProbeResults::crops_path(&paths.out, fold),
        &scene,
        &windows,
    )?;
    add_scene(&mut test, &scene, &models, config, &device)?;
    if train.y.is_empty() || test.y.is_empty() {
        return Err(Error::Data(format!(
            "fold {fold}: {} training and {} test windows to probe",
            train.y.len(),
            test.y.len()
        )));
    }
    let joined = |a: &[Vec<f32>], b: &[Vec<f32>]| -> Vec<Vec<f32>> {
        a.iter()
            .zip(b)
            .map(|(a, b)| [a.as_slice(), b].concat())
            .collect()
    };
    let scene_sets: FeatureSets = vec![
        ("s", train.s.clone(), test.s.clone()),
        ("l", train.l.clone(), test.l.clone()),
        ("h", train.h.clone(), test.h.clone()),
        ("s,h", joined(&train.s, &train.h), joined(&test.s, &test.h)),
    ];
    let agent_sets: FeatureSets = vec![
        ("s", train.s_agent.clone(), test.s_agent.clone()),
        ("l", train.l.clone(), test.l.clone()),
        ("h", train.h.clone(), test.h.clone()),
        ("c", train.c.clone(), test.c.clone()),
        ("fg", foreground_half(&train.c), foreground_half(&test.c)),
        (
            "s,c",
            joined(&train.s_agent, &train.c),
            joined(&test.s_agent, &test.c),
        ),
        (
            "s,h",
            joined(&train.s_agent, &train.h),
            joined(&test.s_agent, &test.h),
        ),
    ];
    let mut scene_frame = table(scene_sets, &train.y, &test.y, None, &device)?;
    if let Some(from) = unseen_from {
        let probe = Probe::fit(&train.h[from..], &train.y[from..], &device)?;
        scene_frame.rows.push(ProbeRow {
            features: "h_unseen".to_string(),
            width: train.h[0].len(),
            train_accuracy: probe.accuracy(&train.h[from..], &train.y[from..], &device)?,
            test_accuracy: probe.accuracy(&test.h, &test.y, &device)?,
            cv_error_explained: None,
        });
    }
    Ok(ProbeResults {
        fold: fold.to_string(),
        horizon: protocol.max_horizon(),
        train_windows: train.y.len(),
        test_windows: test.y.len(),
        scene_frame,
        agent_frame: table(
            agent_sets,
            &train.y_agent,
            &test.y_agent,
            Some((&train.cv_residual, &test.cv_residual)),
            &device,
        )?,
    })
}

/// A probe fitted on each set's training features for `y_train`, scored
/// on its test features for `y_test`; and, given constant velocity's
/// residuals (training, test), a ridge regression of them.
fn table(
    sets: FeatureSets,
    y_train: &[usize],
    y_test: &[usize],
    residuals: Option<Residuals>,
    device: &Device,
) -> Result<ProbeTable> {
    let mut counts = [0usize; CLASSES];
    y_train.iter().for_each(|&c| counts[c] += 1);
    let majority = (0..CLASSES).max_by_key(|&c| counts[c]).unwrap_or(0);
    let share = |c: usize| y_test.iter().filter(|&&y| y == c).count() as f64 / y_test.len() as f64;
    let rows = sets
        .into_iter()
        .map(|(features, xt, xs)| {
            let probe = Probe::fit(&xt, y_train, device)?;
            Ok(ProbeRow {
                features: features.to_string(),
                width: xt[0].len(),
                train_accuracy: probe.accuracy(&xt, y_train, device)?,
                test_accuracy: probe.accuracy(&xs, y_test, device)?,
                cv_error_explained: residuals
                    .map(|(rt, rs)| Ridge::fit(&xt, rt, device).map(|r| r.explained(&xs, rs)))
                    .transpose()?,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(ProbeTable {
        chance: share(majority),
        test_classes: (0..CLASSES).map(share).collect(),
        rows,
    })
}

/// The class of a displacement: its 45-degree sector, or "stays".
fn class_of(d: [f64; 2]) -> usize {
    if d[0].hypot(d[1]) < STILL {
        return CLASSES - 1;
    }
    // Positions are (row, col): +col is 0 degrees, -row (up) is 90.
    let angle = (-d[0]).atan2(d[1]).rem_euclid(std::f64::consts::TAU);
    ((angle / std::f64::consts::FRAC_PI_4).round() as usize) % 8
}

/// The class of a displacement `local` in an agent's frame (first axis
/// along the heading): sector 0 is straight ahead, the sectors turn towards
/// the second axis.
fn class_ahead(local: [f64; 2]) -> usize {
    class_of([-local[1], local[0]])
}

/// Every scored window of one agent's track in `scene`: the observed track
/// relative to its last point (and that point) and in the agent's frame at
/// that point, the agent-centric crop of the last observed frame, l_t and
/// h_t at the last observed step, and the class of the displacement at the
/// horizon in the image's axes and in the agent's frame.
fn add_scene(
    into: &mut Samples,
    scene: &EvalScene,
    models: &TrainedFold,
    config: &TrainConfig,
    device: &Device,
) -> Result<()> {
    let protocol: Protocol = scene.protocol;
    let (obs, horizon) = (protocol.observe(), protocol.max_horizon());
    let windows: Vec<Window> = rdb_eval::windows(protocol, &scene.norm);
    let hidden = d_hidden(scene, &windows, obs, models, config, device)?;
    let background = rdb_models::background(&scene.images);
    for (w, h) in windows.iter().zip(hidden) {
        let image = &scene.images[w.start + obs - 1];
        for a in &w.agents {
            let (Some(Some(last)), Some(Some(end))) = (a.observed.last(), a.truth.get(horizon - 1))
            else {
                continue;
            };
            let mut s: Vec<f32> = a
                .observed
                .iter()
                .flat_map(|p| {
                    p.map_or([0.0, 0.0], |p| {
                        [(p[0] - last[0]) as f32, (p[1] - last[1]) as f32]
                    })
                })
                .collect();
            s.extend([last[0] as f32, last[1] as f32]);
            into.s.push(s);
            into.l.push(scene.latents[w.start + obs - 1].clone());
            into.h.push(h.clone());
            into.y.push(class_of([end[0] - last[0], end[1] - last[1]]));
            // Normalised pixels, whose unit is 1: local offsets are image heights.
            let frame = AgentFrame::fit(Space::Image, &a.observed, obs - 1);
            into.s_agent.push(
                a.observed
                    .iter()
                    .flat_map(|p| p.map_or([0.0; 2], |p| frame.to_local(p).map(|v| v as f32)))
                    .collect(),
            );
            into.c
                .push(rdb_core::agent_crop(image, &background, &frame));
            let local_end = frame.to_local(*end);
            into.y_agent.push(class_ahead(local_end));
            let cv = frame.to_local(rdb_eval::constant_velocity(a, horizon).mean[horizon - 1]);
            into.cv_residual
                .push([(local_end[0] - cv[0]) as f32, (local_end[1] - cv[1]) as f32]);
        }
    }
    Ok(())
}

/// D's hidden state at each window's last observed step, after a warm-up
/// on its observed steps from a zero state, as the report's rollouts start.
fn d_hidden(
    scene: &EvalScene,
    windows: &[Window],
    obs: usize,
    models: &TrainedFold,
    config: &TrainConfig,
    device: &Device,
) -> Result<Vec<Vec<f32>>> {
    let width = config.max_agents * 3;
    let latent = scene.latents.first().map_or(0, Vec::len);
    let mut out = Vec::with_capacity(windows.len());
    for chunk in windows.chunks(256) {
        let mut z = Vec::with_capacity(chunk.len() * obs * latent);
        let mut a = vec![0f32; chunk.len() * obs * width];
        for (i, win) in chunk.iter().enumerate() {
            let mut rng = ChaCha8Rng::seed_from_u64(win.start as u64);
            for t in 0..obs {
                let frame = win.start + t;
                z.extend_from_slice(&scene.latents[frame]);
                let agents = frame_agents(&scene.norm, frame);
                let off = (i * obs + t) * width;
                let noise = models.d_noise.then_some(&mut rng);
                d_condition(&agents, config.max_agents, noise, &mut a[off..off + width]);
            }
        }
        let n = chunk.len();
        let z = Tensor::<3>::from_data(TensorData::new(z, [n, obs, latent]), device);
        let a = Tensor::<3>::from_data(TensorData::new(a, [n, obs, width]), device);
        let (_, h, _) = models.d.forward(z, a, None);
        let hidden = h.dims()[2];
        let last = h
            .slice([0..n, obs - 1..obs, 0..hidden])
            .reshape([n, hidden]);
        let flat = host_floats(last)?;
        out.extend(flat.chunks(hidden).map(<[f32]>::to_vec));
    }
    Ok(out)
}

/// A softmax regression on standardised features.
struct Probe {
    mean: Vec<f32>,
    std: Vec<f32>,
    w: Tensor<2>,
    b: Tensor<2>,
}

/// Each feature's mean and standard deviation (at least 1e-6, so a
/// constant feature stays finite).
fn moments(x: &[Vec<f32>]) -> (Vec<f32>, Vec<f32>) {
    let (n, f) = (x.len(), x[0].len());
    let mean: Vec<f32> = (0..f)
        .map(|j| x.iter().map(|r| r[j]).sum::<f32>() / n as f32)
        .collect();
    let std: Vec<f32> = (0..f)
        .map(|j| {
            let var = x.iter().map(|r| (r[j] - mean[j]).powi(2)).sum::<f32>() / n as f32;
            var.sqrt().max(1e-6)
        })
        .collect();
    (mean, std)
}

/// `x` standardised by `mean` and `std`, `[n, features]`.
fn standardised(x: &[Vec<f32>], mean: &[f32], std: &[f32], device: &Device) -> Tensor<2> {
    let flat: Vec<f32> = x
        .iter()
        .flat_map(|row| row.iter().enumerate().map(|(j, v)| (v - mean[j]) / std[j]))
        .collect();
    Tensor::<2>::from_data(TensorData::new(flat, [x.len(), mean.len()]), device)
}

impl Probe {
    fn standardised(&self, x: &[Vec<f32>], device: &Device) -> Tensor<2> {
        standardised(x, &self.mean, &self.std, device)
    }

    /// Full-batch gradient descent from zero weights: the same data give
    /// the same probe.
    fn fit(x: &[Vec<f32>], y: &[usize], device: &Device) -> Result<Self> {
        let (n, f) = (x.len(), x[0].len());
        let (mean, std) = moments(x);
        let mut probe = Self {
            mean,
            std,
            w: Tensor::<2>::zeros([f, CLASSES], device),
            b: Tensor::<2>::zeros([1, CLASSES], device),
        };
        let xs = probe.standardised(x, device);
        let mut onehot = vec![0f32; n * CLASSES];
        y.iter()
            .enumerate()
            .for_each(|(i, &c)| onehot[i * CLASSES + c] = 1.0);
        let targets = Tensor::<2>::from_data(TensorData::new(onehot, [n, CLASSES]), device);
        for _ in 0..STEPS {
            let logits = xs.clone().matmul(probe.w.clone()) + probe.b.clone();
            let g = burn::tensor::activation::softmax(logits, 1) - targets.clone();
            let gw = xs.clone().transpose().matmul(g.clone()) / n as f32 + probe.w.clone() * L2;
            let gb = g.sum_dim(0) / n as f32;
            probe.w = probe.w - gw * LEARNING_RATE;
            probe.b = probe.b - gb * LEARNING_RATE;
        }
        Ok(probe)
    }

    fn accuracy(&self, x: &[Vec<f32>], y: &[usize], device: &Device) -> Result<f64> {
        let logits = self.standardised(x, device).matmul(self.w.clone()) + self.b.clone();
        let scores = host_floats(logits)?;
        let right = scores
            .chunks(CLASSES)
            .zip(y)
            .filter(|&(row, &c)| {
                let best = (0..CLASSES).max_by(|&i, &j| row[i].total_cmp(&row[j]));
                best == Some(c)
            })
            .count();
        Ok(right as f64 / y.len() as f64)
    }
}

/// Its L2 penalty, on standardised features.
const RIDGE: f64 = 1e-2;

/// A ridge regression of a 2-D target on standardised features, solved
/// exactly (normal equations, Cholesky) so that the same data give the
/// same fit.
struct Ridge {
    mean: Vec<f32>,
    std: Vec<f32>,
    /// `[features][2]`.
    w: Vec<[f64; 2]>,
    /// The training targets' mean.
    b: [f64; 2],
}

impl Ridge {
    fn fit(x: &[Vec<f32>], y: &[[f32; 2]], device: &Device) -> Result<Self> {
        let (n, f) = (x.len(), x[0].len());
        let (mean, std) = moments(x);
        let b = [0, 1].map(|k| y.iter().map(|v| f64::from(v[k])).sum::<f64>() / n as f64);
        let xs = standardised(x, &mean, &std, device);
        let centred: Vec<f32> = y
            .iter()
            .flat_map(|v| [v[0] - b[0] as f32, v[1] - b[1] as f32])
            .collect();
        let yc = Tensor::<2>::from_data(TensorData::new(centred, [n, 2]), device);
        let gram = host_floats(xs.clone().transpose().matmul(xs.clone()) / n as f32)?;
        let xty = host_floats(xs.transpose().matmul(yc) / n as f32)?;
        let mut a: Vec<f64> = gram.iter().map(|&v| f64::from(v)).collect();
        (0..f).for_each(|i| a[i * f + i] += RIDGE);
        let w = solve_spd(&mut a, f, &xty)?;
        Ok(Self { mean, std, w, b })
    }

    /// 1 less the squared error of the fit over that of the training mean alone, on `(x, y)`.
    fn explained(&self, x: &[Vec<f32>], y: &[[f32; 2]]) -> f64 {
        let (mut fit, mut mean_only) = (0.0, 0.0);
        for (row, target) in x.iter().zip(y) {
            let mut p = self.b;
            for (j, v) in row.iter().enumerate() {
                let z = f64::from((v - self.mean[j]) / self.std[j]);
                p[0] += z * self.w[j][0];
                p[1] += z * self.w[j][1];
            }
            for k in 0..2 {
                let t = f64::from(target[k]);
                fit += (t - p[k]).powi(2);
                mean_only += (t - self.b[k]).powi(2);
            }
        }
        1.0 - fit / mean_only.max(f64::MIN_POSITIVE)
    }
}

/// Solves `a w = rhs` for a symmetric positive definite `a` (`f` by `f`,
/// row-major, overwritten by its Cholesky factor) and two right-hand sides
/// (`rhs` is `[f][2]`).
fn solve_spd(a: &mut [f64], f: usize, rhs: &[f32]) -> Result<Vec<[f64; 2]>> {
    for j in 0..f {
        let d = a[j * f + j] - (0..j).map(|k| a[j * f + k].powi(2)).sum::<f64>();
        if d <= 0.0 || !d.is_finite() {
            return Err(Error::Data(format!(
                "ridge probe: normal equations not positive definite at {j}"
            )));
        }
        let d = d.sqrt();
        a[j * f + j] = d;
        for i in j + 1..f {
            let s = a[i * f + j] - (0..j).map(|k| a[i * f + k] * a[j * f + k]).sum::<f64>();
            a[i * f + j] = s / d;
        }
    }
    let mut w = vec![[0.0; 2]; f];
    for k in 0..2 {
        // L z = rhs, then L^T w = z.
        let mut z = vec![0.0; f];
        for i in 0..f {
            let s = f64::from(rhs[i * 2 + k]) - (0..i).map(|j| a[i * f + j] * z[j]).sum::<f64>();
            z[i] = s / a[i * f + i];
        }
        for i in (0..f).rev() {
            let s = z[i] - (i + 1..f).map(|j| a[j * f + i] * w[j][k]).sum::<f64>();
            w[i][k] = s / a[i * f + i];
        }
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn displacements_fall_in_their_sectors() {
        assert_eq!(class_of([0.0, 0.1]), 0, "+col");
        assert_eq!(class_of([-0.1, 0.0]), 2, "up the image");
        assert_eq!(class_of([0.0, -0.1]), 4, "-col");
        assert_eq!(class_of([0.1, 0.0]), 6, "down");
        assert_eq!(class_of([-0.1, 0.1]), 1);
        assert_eq!(class_of([0.001, 0.001]), CLASSES - 1, "stays");
        assert_eq!(class_ahead([0.1, 0.0]), 0, "straight ahead");
        assert_eq!(class_ahead([0.0, 0.1]), 2, "a quarter turn");
        assert_eq!(class_ahead([-0.1, 0.0]), 4, "back");
    }

    #[test]
    fn the_probe_reads_a_linear_rule_and_not_noise() {
        let device = rdb_models::cpu_device();
        // Class 0 where the first feature is positive, else class 4; the
        // second feature is a constant (zero variance must not break it).
        let x: Vec<Vec<f32>> = (0..200)
            .map(|i| vec![(i as f32 - 99.5) / 50.0, 1.0])
            .collect();
        let y: Vec<usize> = x.iter().map(|r| if r[0] > 0.0 { 0 } else { 4 }).collect();
        let probe = Probe::fit(&x, &y, &device).unwrap();
        assert!(probe.accuracy(&x, &y, &device).unwrap() > 0.97);
        let flipped: Vec<usize> = y.iter().map(|&c| 4 - c).collect();
        assert!(probe.accuracy(&x, &flipped, &device).unwrap() < 0.03);
    }

    #[test]
    fn the_ridge_probe_explains_a_linear_rule_and_not_noise() {
        let device = rdb_models::cpu_device();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let x: Vec<Vec<f32>> = (0..300)
            .map(|_| (0..3).map(|_| rng.random::<f32>() - 0.5).collect())
            .collect();
        let rule: Vec<[f32; 2]> = x
            .iter()
            .map(|r| [2.0 * r[0] - r[1], 0.5 * r[2] + 1.0])
            .collect();
        let ridge = Ridge::fit(&x, &rule, &device).unwrap();
        assert!(ridge.explained(&x, &rule) > 0.99);
        let noise: Vec<[f32; 2]> = (0..300).map(|_| [rng.random(), rng.random()]).collect();
        let on_noise = Ridge::fit(&x, &noise, &device).unwrap();
        let fresh: Vec<[f32; 2]> = (0..300).map(|_| [rng.random(), rng.random()]).collect();
        assert!(on_noise.explained(&x, &fresh) < 0.05);
    }
}
