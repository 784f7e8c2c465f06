//! B: the per-agent LSTM with a bivariate Gaussian head.

use burn::nn::{Linear, LinearConfig, Lstm, LstmConfig, LstmState};
use burn::prelude::*;
use burn::tensor::Distribution;
use burn::tensor::activation::{relu, tanh};

use crate::loss;

/// Scale of displacements in B's inputs and outputs. A step moves a
/// pedestrian 0.002-0.02 image heights; scaled, displacements are of order
/// one, which the embedding and the Gaussian head learn far better than
/// absolute positions to three decimals.
pub const OFFSET_SCALE: f32 = 100.0;

/// Width of B's input per step: the position (2), the scaled displacement
/// since the previous step (2), and whether there was a previous step (1).
pub const AGENT_FEATURES: usize = 5;

/// B's input at one step; an agent absent at the step reads all zeros.
pub fn agent_features(previous: Option<[f32; 2]>, current: [f32; 2]) -> [f32; AGENT_FEATURES] {
    match previous {
        Some(p) => [
            current[0],
            current[1],
            (current[0] - p[0]) * OFFSET_SCALE,
            (current[1] - p[1]) * OFFSET_SCALE,
            1.0,
        ],
        None => [current[0], current[1], 0.0, 0.0, 0.0],
    }
}

/// [`agent_features`] of agents `[agents, 1, 2]` that reached `position`
/// by the scaled `offset`, on the device: the input of a step B takes from
/// its own prediction.
fn features_after(position: Tensor<3>, offset: Tensor<3>) -> Tensor<3> {
    let had_previous = Tensor::ones([position.dims()[0], 1, 1], &position.device());
    Tensor::cat(vec![position, offset, had_previous], 2)
}

/// B's target: the scaled displacement from `current` to `next`.
pub fn offset_target(current: [f32; 2], next: [f32; 2]) -> [f32; 2] {
    [
        (next[0] - current[0]) * OFFSET_SCALE,
        (next[1] - current[1]) * OFFSET_SCALE,
    ]
}

/// Hyper-parameters of B. `scene = 0` is B(s), the paper's B-LSTM; the
/// ablations B(s, l), B(s, h), B(s, l, h) differ only in what the training
/// stage puts in the scene vector, and so in its width.
#[derive(Config, Debug)]
pub struct AgentLstmConfig {
    /// Width of the scene vector `[l_t, h_t]` (or a part of it); 0 for B(s).
    pub scene: usize,
    /// Size of each embedding (position, scene).
    #[config(default = 64)]
    pub embedding: usize,
    /// LSTM units.
    #[config(default = 128)]
    pub hidden: usize,
    /// Whether the head predicts a correction to the previous displacement
    /// (constant velocity) rather than the displacement itself.
    #[config(default = false)]
    pub residual: bool,
    /// Probability of zeroing each element of the scene vector in training.
    #[config(default = 0.0)]
    pub scene_dropout: f64,
    /// Whether the scene embedding's pre-activations are standardised per
    /// row before the ReLU, so that about half of its units fire whatever
    /// the scene: a plain ReLU embedding learns to go silent.
    #[config(default = false)]
    pub scene_norm: bool,
    /// Whether B reads only the agent's displacements and not where it is,
    /// so that it predicts the same anywhere in the image: positions in a
    /// test scene's camera mean nothing learned from the training scenes.
    #[config(default = false)]
    pub relative: bool,
}

/// B: input and scene embeddings, one LSTM shared by all agents, a head
/// to `(mu_x, mu_y, sigma_x, sigma_y, rho)` of the next scaled displacement.
#[derive(Module, Debug)]
pub struct AgentLstm {
    position: Linear,
    scene: Option<Linear>,
    lstm: Lstm,
    head: Linear,
    residual: bool,
    scene_dropout: f64,
    scene_norm: bool,
    relative: bool,
}

/// A bivariate Gaussian per agent and step.
#[derive(Debug, Clone)]
pub struct Bivariate {
    /// Means `[agents, time, 2]`.
    pub mu: Tensor<3>,
    /// Standard deviations `[agents, time, 2]` (exp of the head).
    pub sigma: Tensor<3>,
    /// Correlations `[agents, time, 1]` (tanh of the head).
    pub rho: Tensor<3>,
}

impl AgentLstmConfig {
    /// Builds B with fresh weights.
    pub fn init(&self, device: &Device) -> AgentLstm {
        let scene =
            (self.scene > 0).then(|| LinearConfig::new(self.scene, self.embedding).init(device));
        let input = self.embedding * if self.scene > 0 { 2 } else { 1 };
        AgentLstm {
            position: LinearConfig::new(AGENT_FEATURES, self.embedding).init(device),
            scene,
            lstm: LstmConfig::new(input, self.hidden, true).init(device),
            head: LinearConfig::new(self.hidden, 5).init(device),
            residual: self.residual,
            scene_dropout: self.scene_dropout,
            scene_norm: self.scene_norm,
            relative: self.relative,
        }
    }
}

impl AgentLstm {
    /// Runs B over `features` `[agents, time, AGENT_FEATURES]` (see
    /// [`agent_features`]) with the frame's `scene`
    /// vector `[agents, time, scene]` (the same row for every agent of a
    /// frame); one LSTM state per agent, so any number of agents.
    pub fn forward(
        &self,
        features: Tensor<3>,
        scene: Option<Tensor<3>>,
        state: Option<LstmState<2>>,
    ) -> (Bivariate, LstmState<2>) {
        // The previous scaled displacement, zero where there was none.
        let previous = self.residual.then(|| features.clone().narrow(2, 2, 2));
        let features = if self.relative {
            // The position is the first two of `agent_features`.
            let device = features.device();
            let keep = Tensor::<1>::from_floats([0.0, 0.0, 1.0, 1.0, 1.0], &device);
            features * keep.reshape([1, 1, AGENT_FEATURES])
        } else {
            features
        };
        let mut input = relu(self.position.forward(features));
        if let (Some(layer), Some(scene)) = (&self.scene, scene) {
            let scene = self.drop_scene(scene);
            input = Tensor::cat(vec![input, relu(self.scene_units(layer, scene))], 2);
        }
        let (h, state) = crate::lstm::forward(&self.lstm, input, state);
        let out = self.head.forward(h);
        let mut mu = out.clone().narrow(2, 0, 2);
        if let Some(previous) = previous {
            mu = mu + previous;
        }
        let g = Bivariate {
            mu,
            sigma: out.clone().narrow(2, 2, 2).exp(),
            rho: tanh(out.narrow(2, 4, 1)),
        };
        (g, state)
    }

    /// Dropout on the scene vector, only where a backward pass can follow.
    /// By hand rather than `nn::Dropout`, whose training flag would enter
    /// the record and break loading the checkpoints saved without it.
    fn drop_scene(&self, scene: Tensor<3>) -> Tensor<3> {
        if self.scene_dropout == 0.0 || !scene.device().is_autodiff() {
            return scene;
        }
        let keep = 1.0 - self.scene_dropout;
        let mask = scene.random_like(Distribution::Bernoulli(keep));
        scene * mask / keep
    }

    /// The scene embedding's pre-activations, standardised over the units
    /// when `scene_norm` is set.
    fn scene_units(&self, layer: &Linear, scene: Tensor<3>) -> Tensor<3> {
        let x = layer.forward(scene);
        if !self.scene_norm {
            return x;
        }
        let centred = x.clone() - x.mean_dim(2);
        let scale = centred
            .clone()
            .powi_scalar(2)
            .mean_dim(2)
            .add_scalar(1e-5)
            .sqrt();
        centred / scale
    }

    /// The share of the scene embedding's ReLU units that fire on `scene`
    /// `[agents, time, scene]`; `None` for B(s). At zero, B reads nothing
    /// of the scene, whatever the scene vector says.
    pub fn scene_activity(&self, scene: Tensor<3>) -> Option<f64> {
        let layer = self.scene.as_ref()?;
        let fired = self
            .scene_units(layer, scene)
            .greater_elem(0.0)
            .float()
            .mean();
        Some(f64::from(fired.into_scalar::<f32>()))
    }

    /// Whether B reads a scene vector (false for B(s)).
    pub fn uses_scene(&self) -> bool {
        self.scene.is_some()
    }

    /// The teacher-forced [`loss`](Self::loss) plus the mean distance
    /// (scaled, as the displacements) between where B's means put each
    /// agent and where it is, over the last `rollout` steps of each window
    /// run on B's own means as a rollout does. Only the means learn from
    /// the drift they pile up; the Gaussians stay one-step, so sampled
    /// rollouts keep their spread. `rollout = 0` is the plain loss; the
    /// distance counts `weight` times against the NLL.
    pub fn rollout_loss(
        &self,
        features: Tensor<3>,
        scene: Option<Tensor<3>>,
        next: Tensor<3>,
        mask: Tensor<3>,
        rollout: usize,
        weight: f64,
    ) -> Tensor<1> {
        let t = features.dims()[1];
        let observe = t.saturating_sub(rollout).max(1);
        let steps = |x: &Tensor<3>, from: usize, len: usize| x.clone().narrow(1, from, len);
        let later = |x: &Tensor<3>| steps(x, observe, t - observe);
        let (observed, state) = self.forward(
            steps(&features, 0, observe),
            scene.as_ref().map(|x| steps(x, 0, observe)),
            None,
        );
        if observe == t {
            return self.loss(&observed, next, mask);
        }
        let scene_later = scene.as_ref().map(later);
        let (rest, _) = self.forward(later(&features), scene_later.clone(), Some(state.clone()));
        // Where each agent truly is one step after each later step.
        let truth = (features.clone().narrow(2, 0, 2) + next.clone().div_scalar(OFFSET_SCALE))
            .narrow(1, observe, t - observe);
        let offset = steps(&observed.mu, observe - 1, 1);
        let start = steps(&features, observe - 1, 1).narrow(2, 0, 2)
            + offset.clone().div_scalar(OFFSET_SCALE);
        let misses = self.mean_path_misses(start, offset, state, scene_later, truth);
        // A later step counts where the agent was there when the path began
        // and is there at both ends of the step.
        let scored = later(&mask) * steps(&mask, observe - 1, 1);
        let drift = (misses * scored.clone()).sum() / scored.sum().clamp_min(1.0);
        let forced = Bivariate {
            mu: Tensor::cat(vec![observed.mu, rest.mu], 1),
            sigma: Tensor::cat(vec![observed.sigma, rest.sigma], 1),
            rho: Tensor::cat(vec![observed.rho, rest.rho], 1),
        };
        self.loss(&forced, next, mask) + drift.mul_scalar(weight)
    }

    /// B run on its own means from `position` (reached by the scaled
    /// `offset`) and LSTM `state`, one step per row of `scene`: the scaled
    /// distance `[agents, steps, 1]` from each step's end to `truth`.
    fn mean_path_misses(
        &self,
        mut position: Tensor<3>,
        mut offset: Tensor<3>,
        mut state: LstmState<2>,
        scene: Option<Tensor<3>>,
        truth: Tensor<3>,
    ) -> Tensor<3> {
        let len = truth.dims()[1];
        let mut misses = Vec::with_capacity(len);
        for step in 0..len {
            let input = features_after(position.clone(), offset);
            let row = scene.as_ref().map(|x| x.clone().narrow(1, step, 1));
            let (g, next_state) = self.forward(input, row, Some(state));
            state = next_state;
            offset = g.mu;
            position = position + offset.clone().div_scalar(OFFSET_SCALE);
            let miss =
                (truth.clone().narrow(1, step, 1) - position.clone()).mul_scalar(OFFSET_SCALE);
            // The small floor keeps the distance's gradient finite at zero.
            misses.push(miss.powi_scalar(2).sum_dim(2).add_scalar(1e-6).sqrt());
        }
        Tensor::cat(misses, 1)
    }

    /// Mean negative log-likelihood of the scaled displacements `next`
    /// `[agents, time, 2]` (see [`offset_target`]) over the
    /// (agent, step) pairs where `mask` `[agents, time, 1]` is 1: agents
    /// present at both steps.
    pub fn loss(&self, g: &Bivariate, next: Tensor<3>, mask: Tensor<3>) -> Tensor<1> {
        let nll = loss::bivariate_nll(next, g.mu.clone(), g.sigma.clone(), g.rho.clone());
        let count = mask.clone().sum().clamp_min(1.0);
        (nll * mask).sum() / count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_for_any_number_of_agents() {
        let device = crate::cpu_device();
        let b = AgentLstmConfig::new(10).init(&device);
        for agents in [1, 7] {
            let p = Tensor::<3>::random(
                [agents, 8, AGENT_FEATURES],
                Distribution::Uniform(0.0, 1.0),
                &device,
            );
            let s = Tensor::<3>::random([agents, 8, 10], Distribution::Normal(0.0, 1.0), &device);
            let (g, _) = b.forward(p.clone(), Some(s), None);
            assert_eq!(g.mu.dims(), [agents, 8, 2]);
            assert_eq!(g.rho.dims(), [agents, 8, 1]);
            let mask = Tensor::<3>::ones([agents, 8, 1], &device);
            assert!(
                b.loss(&g, p.narrow(2, 0, 2), mask)
                    .into_scalar::<f32>()
                    .is_finite()
            );
        }
        assert!(!AgentLstmConfig::new(0).init(&device).uses_scene());
    }

    #[test]
    fn residual_mean_is_the_previous_displacement_plus_the_plain_mean() {
        let device = crate::cpu_device();
        let plain = AgentLstmConfig::new(0).init(&device);
        let residual = AgentLstmConfig::new(0)
            .with_residual(true)
            .init(&device)
            .load_record(plain.clone().into_record());
        let f: Vec<f32> = [0.5, 0.5, 0.0, 0.0, 0.0, 0.51, 0.49, 1.0, -1.0, 1.0].to_vec();
        let f = Tensor::<3>::from_data(TensorData::new(f, [1, 2, AGENT_FEATURES]), &device);
        let (a, _) = plain.forward(f.clone(), None, None);
        let (b, _) = residual.forward(f, None, None);
        let diff: Vec<f32> = (b.mu - a.mu).into_data().try_to_vec().unwrap();
        let expected = [0.0, 0.0, 1.0, -1.0];
        for (d, e) in diff.iter().zip(expected) {
            assert!((d - e).abs() < 1e-5, "{diff:?}");
        }
        assert_eq!(
            a.sigma.into_data().try_to_vec::<f32>().unwrap(),
            b.sigma.into_data().try_to_vec::<f32>().unwrap()
        );
    }

    #[test]
    fn relative_b_predicts_the_same_wherever_the_agent_is() {
        let device = crate::cpu_device();
        let plain = AgentLstmConfig::new(0).init(&device);
        let relative = AgentLstmConfig::new(0)
            .with_relative(true)
            .init(&device)
            .load_record(plain.clone().into_record());
        let at = |x: f32, y: f32| {
            let f = [x, y, 0.0, 0.0, 0.0, x + 0.01, y - 0.01, 1.0, -1.0, 1.0].to_vec();
            Tensor::<3>::from_data(TensorData::new(f, [1, 2, AGENT_FEATURES]), &device)
        };
        let mu = |b: &AgentLstm, f: Tensor<3>| -> Vec<f32> {
            b.forward(f, None, None)
                .0
                .mu
                .into_data()
                .try_to_vec()
                .unwrap()
        };
        assert_eq!(mu(&relative, at(0.2, 0.3)), mu(&relative, at(0.7, 0.9)));
        assert_ne!(mu(&plain, at(0.2, 0.3)), mu(&plain, at(0.7, 0.9)));
    }

    #[test]
    fn rollout_drift_reads_only_the_observed_steps_and_the_truth_after_them() {
        let device = crate::cpu_device();
        let b = AgentLstmConfig::new(4).init(&device);
        let random = |dims: [usize; 3], seed: u64| {
            device.seed(seed);
            Tensor::<3>::random(dims, Distribution::Uniform(-1.0, 1.0), &device)
        };
        let (features, scene, next) = (
            random([3, 6, 5], 1),
            random([3, 6, 4], 2),
            random([3, 6, 2], 3),
        );
        let mask = Tensor::<3>::ones([3, 6, 1], &device);
        let forced = |f: &Tensor<3>, n: &Tensor<3>| {
            let (g, _) = b.forward(f.clone(), Some(scene.clone()), None);
            b.loss(&g, n.clone(), mask.clone()).into_scalar::<f32>()
        };
        let loss = |f: &Tensor<3>, n: &Tensor<3>, rollout| {
            b.rollout_loss(
                f.clone(),
                Some(scene.clone()),
                n.clone(),
                mask.clone(),
                rollout,
                1.0,
            )
            .into_scalar::<f32>()
        };
        assert_eq!(loss(&features, &next, 0), forced(&features, &next));
        let drift = |f: &Tensor<3>, n: &Tensor<3>| loss(f, n, 3) - forced(f, n);
        // The last 3 steps' inputs moved, their targets kept at the same
        // true next positions: B's mean path never reads them.
        let shift = random([3, 6, 5], 4).narrow(1, 3, 3);
        let moved = features.clone().slice_assign(
            [0..3, 3..6, 0..5],
            features.clone().narrow(1, 3, 3) + shift.clone(),
        );
        let kept = next.clone().slice_assign(
            [0..3, 3..6, 0..2],
            next.clone().narrow(1, 3, 3) - shift.narrow(2, 0, 2).mul_scalar(OFFSET_SCALE),
        );
        let d = drift(&features, &next);
        assert!(d > 0.0);
        assert!((drift(&moved, &kept) - d).abs() < 1e-3 * d.max(1.0), "{d}");
        // Where the agents truly go after the observed steps is scored.
        assert!((drift(&features, &kept) - d).abs() > 1e-2);
    }

    #[test]
    fn scene_dropout_acts_in_training_only() {
        let plain = crate::cpu_device();
        let train = plain.clone().autodiff();
        let config = AgentLstmConfig::new(32).with_scene_dropout(0.5);
        let b = config.init(&train);
        let ones = |device: &Device| Tensor::<3>::ones([3, 4, 32], device);
        let dropped: Vec<f32> = b.drop_scene(ones(&train)).into_data().try_to_vec().unwrap();
        // Kept elements are scaled by 1 / (1 - p) so the layer's input keeps its mean.
        assert!(dropped.iter().all(|v| *v == 0.0 || (*v - 2.0).abs() < 1e-6));
        let zeros = dropped.iter().filter(|v| **v == 0.0).count();
        assert!((96..288).contains(&zeros), "{zeros} of 384 dropped");
        let eval: Vec<f32> = b
            .valid()
            .drop_scene(ones(&plain))
            .into_data()
            .try_to_vec()
            .unwrap();
        assert!(eval.iter().all(|v| *v == 1.0));
    }

    #[test]
    fn scene_norm_keeps_units_firing_where_plain_relu_is_silent() {
        let device = crate::cpu_device();
        let silenced = |norm: bool| {
            let mut b = AgentLstmConfig::new(16).with_scene_norm(norm).init(&device);
            let layer = b.scene.as_mut().unwrap();
            // A bias far below every weighted input: no plain unit can fire.
            layer.bias = Some(burn::module::Param::from_tensor(Tensor::full(
                [64],
                -100.0,
                &device,
            )));
            b
        };
        let scene = Tensor::<3>::random([5, 3, 16], Distribution::Normal(0.0, 1.0), &device);
        assert_eq!(silenced(false).scene_activity(scene.clone()), Some(0.0));
        let b = silenced(true);
        let firing = b.scene_activity(scene.clone()).unwrap();
        assert!((0.3..0.7).contains(&firing), "{firing}");
        let units = b.scene_units(b.scene.as_ref().unwrap(), scene);
        let mean: Vec<f32> = units.clone().mean_dim(2).into_data().try_to_vec().unwrap();
        let square: Vec<f32> = units
            .powi_scalar(2)
            .mean_dim(2)
            .into_data()
            .try_to_vec()
            .unwrap();
        assert!(mean.iter().all(|m| m.abs() < 1e-4), "{mean:?}");
        assert!(square.iter().all(|v| (v - 1.0).abs() < 1e-3), "{square:?}");
    }

    #[test]
    fn features_carry_scaled_displacements() {
        let f = agent_features(Some([0.5, 0.5]), [0.51, 0.49]);
        assert!((f[2] - 1.0).abs() < 1e-4 && (f[3] + 1.0).abs() < 1e-4 && f[4] == 1.0);
        assert_eq!(agent_features(None, [0.3, 0.4]), [0.3, 0.4, 0.0, 0.0, 0.0]);
        let t = offset_target([0.5, 0.5], [0.52, 0.5]);
        assert!((t[0] - 2.0).abs() < 1e-4 && t[1].abs() < 1e-6);
    }
}
