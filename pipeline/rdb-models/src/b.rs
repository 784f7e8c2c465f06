//! B: the per-agent LSTM with a bivariate Gaussian head.

use burn::nn::{Linear, LinearConfig, Lstm, LstmConfig, LstmState};
use burn::prelude::*;
use burn::tensor::activation::{relu, tanh};

use crate::loss;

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
}

/// B: position and scene embeddings, one LSTM shared by all agents, a head
/// to `(mu_x, mu_y, sigma_x, sigma_y, rho)`.
#[derive(Module, Debug)]
pub struct AgentLstm {
    position: Linear,
    scene: Option<Linear>,
    lstm: Lstm,
    head: Linear,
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
            position: LinearConfig::new(2, self.embedding).init(device),
            scene,
            lstm: LstmConfig::new(input, self.hidden, true).init(device),
            head: LinearConfig::new(self.hidden, 5).init(device),
        }
    }
}

impl AgentLstm {
    /// Runs B over `positions` `[agents, time, 2]` with the frame's `scene`
    /// vector `[agents, time, scene]` (the same row for every agent of a
    /// frame); one LSTM state per agent, so any number of agents.
    pub fn forward(
        &self,
        positions: Tensor<3>,
        scene: Option<Tensor<3>>,
        state: Option<LstmState<2>>,
    ) -> (Bivariate, LstmState<2>) {
        let mut input = relu(self.position.forward(positions));
        if let (Some(layer), Some(scene)) = (&self.scene, scene) {
            input = Tensor::cat(vec![input, relu(layer.forward(scene))], 2);
        }
        let (h, state) = self.lstm.forward(input, state);
        let out = self.head.forward(h);
        let g = Bivariate {
            mu: out.clone().narrow(2, 0, 2),
            sigma: out.clone().narrow(2, 2, 2).exp(),
            rho: tanh(out.narrow(2, 4, 1)),
        };
        (g, state)
    }

    /// Whether B reads a scene vector (false for B(s)).
    pub fn uses_scene(&self) -> bool {
        self.scene.is_some()
    }

    /// Mean negative log-likelihood of `next` `[agents, time, 2]` over the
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
    use burn::tensor::Distribution;

    #[test]
    fn shapes_for_any_number_of_agents() {
        let device = crate::cpu_device();
        let b = AgentLstmConfig::new(10).init(&device);
        for agents in [1, 7] {
            let p = Tensor::<3>::random([agents, 8, 2], Distribution::Uniform(0.0, 1.0), &device);
            let s = Tensor::<3>::random([agents, 8, 10], Distribution::Normal(0.0, 1.0), &device);
            let (g, _) = b.forward(p.clone(), Some(s), None);
            assert_eq!(g.mu.dims(), [agents, 8, 2]);
            assert_eq!(g.rho.dims(), [agents, 8, 1]);
            let mask = Tensor::<3>::ones([agents, 8, 1], &device);
            assert!(b.loss(&g, p, mask).into_scalar::<f32>().is_finite());
        }
        assert!(!AgentLstmConfig::new(0).init(&device).uses_scene());
    }
}
