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

use std::path::{Path, PathBuf};

use burn::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rdb_core::TrainConfig;
use rdb_eval::{Protocol, Window};
use rdb_models::{TrainedFold, host_floats};
use serde::{Deserialize, Serialize};

use crate::predict::{d_condition, frame_agents};
use crate::scene::EvalScene;
use crate::{Error, ReportPaths, Result};

/// A displacement shorter than this (in the protocol's units) is "stays".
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
    /// `s` (the observed track), `l` (l_t), `h` (h_t) or `s,h`.
    pub features: String,
    /// Feature count.
    pub width: usize,
    /// Accuracy on the training scenes' windows it was fitted on.
    pub train_accuracy: f64,
    /// Accuracy on the test scene's windows.
    pub test_accuracy: f64,
}

/// A fold's probe.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProbeResults {
    /// The test scene.
    pub fold: String,
    /// The horizon whose displacement is the target.
    pub horizon: usize,
    /// Training and test windows.
    pub train_windows: usize,
    /// Test windows.
    pub test_windows: usize,
    /// Accuracy on the test scene of always answering the training scenes'
    /// most frequent class.
    pub chance: f64,
    /// Each test class's share, sectors counter-clockwise from +col, then "stays".
    pub test_classes: Vec<f64>,
    /// One row per feature set.
    pub rows: Vec<ProbeRow>,
}

impl ProbeResults {
    /// `probe/<fold>.json` of a run.
    pub fn path(out: &Path, fold: &str) -> PathBuf {
        out.join("probe").join(format!("{fold}.json"))
    }

    /// Writes `probe/<fold>.json` atomically; returns its path.
    pub fn save(&self, out: &Path) -> Result<PathBuf> {
        let path = Self::path(out, &self.fold);
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Data(e.to_string()))?;
        crate::results::write_text(&path, &text)?;
        Ok(path)
    }
}

/// The features of every window of a scene and its targets.
#[derive(Default)]
struct Samples {
    s: Vec<Vec<f32>>,
    l: Vec<Vec<f32>>,
    h: Vec<Vec<f32>>,
    y: Vec<usize>,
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
    let mut protocol = None;
    for name in &config.scenes {
        let log = rdb_log::SceneLog::open(&paths.logs.join(format!("{name}.mcap")))?;
        let p = log.meta().protocol;
        let scene = EvalScene::load(&paths.tables, &paths.logs, name, p, encode)?;
        let into = if name == fold { &mut test } else { &mut train };
        add_scene(into, &scene, &models, config, &device)?;
        protocol = Some(p);
    }
    let protocol = protocol.ok_or_else(|| Error::Data("the config lists no scenes".into()))?;
    if train.y.is_empty() || test.y.is_empty() {
        return Err(Error::Data(format!(
            "fold {fold}: {} training and {} test windows to probe",
            train.y.len(),
            test.y.len()
        )));
    }
    let mut counts = [0usize; CLASSES];
    train.y.iter().for_each(|&c| counts[c] += 1);
    let majority = (0..CLASSES).max_by_key(|&c| counts[c]).unwrap_or(0);
    let share = |c: usize| test.y.iter().filter(|&&y| y == c).count() as f64 / test.y.len() as f64;
    let joined = |a: &[Vec<f32>], b: &[Vec<f32>]| -> Vec<Vec<f32>> {
        a.iter()
            .zip(b)
            .map(|(a, b)| [a.as_slice(), b].concat())
            .collect()
    };
    let sets = [
        ("s", train.s.clone(), test.s.clone()),
        ("l", train.l.clone(), test.l.clone()),
        ("h", train.h.clone(), test.h.clone()),
        ("s,h", joined(&train.s, &train.h), joined(&test.s, &test.h)),
    ];
    let rows = sets
        .into_iter()
        .map(|(features, xt, xs)| {
            let probe = Probe::fit(&xt, &train.y, &device)?;
            Ok(ProbeRow {
                features: features.to_string(),
                width: xt[0].len(),
                train_accuracy: probe.accuracy(&xt, &train.y, &device)?,
                test_accuracy: probe.accuracy(&xs, &test.y, &device)?,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(ProbeResults {
        fold: fold.to_string(),
        horizon: protocol.max_horizon(),
        train_windows: train.y.len(),
        test_windows: test.y.len(),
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

/// Every scored window of one agent's track in `scene`: the observed track
/// relative to its last point (and that point), l_t and h_t at the last
/// observed step, and the class of the displacement at the horizon.
fn add_scene(
    into: &mut Samples,
    scene: &EvalScene,
    models: &TrainedFold,
    config: &TrainConfig,
    device: &Device,
) -> Result<()> {
    let protocol: Protocol = scene.protocol;
    let (obs, horizon) = (protocol.observe(), protocol.max_horizon());
    let windows: Vec<Window> = rdb_eval::windows(protocol, &scene.coords);
    let hidden = d_hidden(scene, &windows, obs, models, config, device)?;
    for (w, h) in windows.iter().zip(hidden) {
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

impl Probe {
    fn standardised(&self, x: &[Vec<f32>], device: &Device) -> Tensor<2> {
        let f = self.mean.len();
        let flat: Vec<f32> = x
            .iter()
            .flat_map(|row| {
                row.iter()
                    .enumerate()
                    .map(|(j, v)| (v - self.mean[j]) / self.std[j])
            })
            .collect();
        Tensor::<2>::from_data(TensorData::new(flat, [x.len(), f]), device)
    }

    /// Full-batch gradient descent from zero weights: the same data give
    /// the same probe.
    fn fit(x: &[Vec<f32>], y: &[usize], device: &Device) -> Result<Self> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn displacements_fall_in_their_sectors() {
        assert_eq!(class_of([0.0, 0.1]), 0, "+col");
        assert_eq!(class_of([-0.1, 0.0]), 2, "up the image");
        assert_eq!(class_of([0.0, -0.1]), 4, "-col");
        assert_eq!(class_of([0.1, 0.0]), 6, "down");
        assert_eq!(class_of([-0.1, 0.1]), 1);
        assert_eq!(class_of([0.001, 0.001]), CLASSES - 1, "stays");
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
}
