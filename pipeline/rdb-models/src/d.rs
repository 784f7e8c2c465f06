//! D: the MDN-RNN over R's latent space, conditioned on every agent.

use burn::nn::{Linear, LinearConfig, Lstm, LstmConfig, LstmState};
use burn::prelude::*;
use burn::tensor::activation::{relu, softmax};

use crate::loss;

/// Hyper-parameters of D.
#[derive(Config, Debug)]
pub struct MdnRnnConfig {
    /// Latent size of R.
    #[config(default = 96)]
    pub latent: usize,
    /// LSTM units.
    #[config(default = 768)]
    pub hidden: usize,
    /// Mixture components per latent dimension.
    #[config(default = 5)]
    pub mixtures: usize,
    /// Agent slots of the conditioning vector (padded, with a presence mask).
    #[config(default = 50)]
    pub max_agents: usize,
    /// Size of the agents' embedding.
    #[config(default = 100)]
    pub agent_embedding: usize,
    /// Steps ahead at which a second head predicts each slot's displacement
    /// from `h_t`; `None`, the paper's D, has no such head (and a config
    /// saved before it existed reads `None`).
    pub agent_horizon: Option<usize>,
}

/// D: agents embedding, LSTM, mixture head.
#[derive(Module, Debug)]
pub struct MdnRnn {
    agents: Linear,
    lstm: Lstm,
    head: Linear,
    /// The agents' displacements `agent_horizon` steps ahead, `(row, col)` per slot.
    future: Option<Linear>,
    agent_horizon: usize,
    latent: usize,
    mixtures: usize,
}

/// The mixture over `l_{t+1}`, per latent dimension.
#[derive(Debug, Clone)]
pub struct MdnOutput {
    /// Component logits `[batch, time, latent, mixtures]`.
    pub logits: Tensor<4>,
    /// Component means.
    pub mu: Tensor<4>,
    /// Component log standard deviations.
    pub log_sigma: Tensor<4>,
}

impl MdnRnnConfig {
    /// Width of the agents vector: (row, col, present) per slot.
    pub fn agents_width(&self) -> usize {
        self.max_agents * 3
    }

    /// Builds D with fresh weights (also what `D_untrained` is).
    pub fn init(&self, device: &Device) -> MdnRnn {
        MdnRnn {
            agents: LinearConfig::new(self.agents_width(), self.agent_embedding).init(device),
            lstm: LstmConfig::new(self.latent + self.agent_embedding, self.hidden, true)
                .init(device),
            head: LinearConfig::new(self.hidden, self.latent * self.mixtures * 3).init(device),
            future: self
                .agent_horizon
                .map(|_| LinearConfig::new(self.hidden, self.max_agents * 2).init(device)),
            agent_horizon: self.agent_horizon.unwrap_or(0),
            latent: self.latent,
            mixtures: self.mixtures,
        }
    }
}

impl MdnRnn {
    /// Runs D over `latents` `[batch, time, latent]` and `agents`
    /// `[batch, time, max_agents * 3]` (or noise of that shape, for
    /// `D_unsup`). Returns the mixture over the next latent, the hidden
    /// states `h_t` `[batch, time, hidden]` and the final state.
    pub fn forward(
        &self,
        latents: Tensor<3>,
        agents: Tensor<3>,
        state: Option<LstmState<2>>,
    ) -> (MdnOutput, Tensor<3>, LstmState<2>) {
        let embedded = relu(self.agents.forward(agents));
        let (h, state) =
            crate::lstm::forward(&self.lstm, Tensor::cat(vec![latents, embedded], 2), state);
        let [batch, time, _] = h.dims();
        let head: Tensor<4> =
            self.head
                .forward(h.clone())
                .reshape([batch, time, self.latent, self.mixtures * 3]);
        let k = self.mixtures;
        let out = MdnOutput {
            logits: head.clone().narrow(3, 0, k),
            mu: head.clone().narrow(3, k, k),
            log_sigma: head.narrow(3, 2 * k, k),
        };
        (out, h, state)
    }

    /// Mean negative log-likelihood of `next` `[batch, time, latent]` over
    /// batch, time and latent dimensions.
    pub fn loss(&self, out: &MdnOutput, next: Tensor<3>) -> Tensor<1> {
        loss::mixture_nll(
            next,
            out.logits.clone(),
            out.mu.clone(),
            out.log_sigma.clone(),
        )
        .mean()
    }

    /// Mean distance of the agents' predicted displacements from the
    /// targets `targets(agent_horizon)` returns, `[batch, time, max_agents
    /// * 2]`, over the slots its mask `[batch, time, max_agents]` marks 1
    /// (an agent present now and then); `None` for a D without the head.
    pub fn agent_loss(
        &self,
        h: Tensor<3>,
        targets: impl FnOnce(usize) -> (Tensor<3>, Tensor<3>),
    ) -> Option<Tensor<1>> {
        let head = self.future.as_ref()?;
        let (target, mask) = targets(self.agent_horizon);
        let [batch, time, width] = target.dims();
        let shape = [batch, time, width / 2, 2];
        let error = head.forward(h).reshape(shape) - target.reshape(shape);
        // The small constant keeps the gradient of a zero distance finite.
        let distance = error
            .powi_scalar(2)
            .sum_dim(3)
            .squeeze_dim::<3>(3)
            .add_scalar(1e-12)
            .sqrt();
        let count = mask.clone().sum().clamp_min(1.0);
        Some((distance * mask).sum() / count)
    }

    /// Samples the next latent `[batch, time, latent]` at temperature `tau`:
    /// logits divided by `tau`, one component per dimension by inverse CDF of
    /// `uniform` `[batch, time, latent]`, then `mu + sigma * sqrt(tau) * normal`.
    pub fn sample(out: &MdnOutput, tau: f64, uniform: Tensor<3>, normal: Tensor<3>) -> Tensor<3> {
        let probs = softmax(out.logits.clone().div_scalar(tau), 3);
        let [b, t, l, k] = probs.dims();
        let cdf = probs.cumsum(3);
        let u: Tensor<4> = uniform.unsqueeze_dim(3);
        // The chosen component is the number of CDF steps below u (clamped for rounding at 1).
        let index = cdf
            .lower(u.expand([b, t, l, k]))
            .int()
            .sum_dim(3)
            .clamp(0, k as i64 - 1);
        let mu = out.mu.clone().gather(3, index.clone()).squeeze_dim::<3>(3);
        let sigma = out
            .log_sigma
            .clone()
            .gather(3, index)
            .squeeze_dim::<3>(3)
            .exp();
        mu + sigma * normal.mul_scalar(tau.sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn shapes_and_sampling() {
        let device = crate::cpu_device();
        let config = MdnRnnConfig::new()
            .with_latent(8)
            .with_hidden(16)
            .with_max_agents(4);
        let d = config.init(&device);
        let z = Tensor::<3>::random([2, 5, 8], Distribution::Normal(0.0, 1.0), &device);
        let a = Tensor::<3>::random(
            [2, 5, config.agents_width()],
            Distribution::Uniform(0.0, 1.0),
            &device,
        );
        let (out, h, _) = d.forward(z.clone(), a, None);
        assert_eq!(out.logits.dims(), [2, 5, 8, 5]);
        assert_eq!(h.dims(), [2, 5, 16]);
        let u = Tensor::<3>::random([2, 5, 8], Distribution::Uniform(0.0, 1.0), &device);
        let s = MdnRnn::sample(&out, 0.21, u, z);
        assert_eq!(s.dims(), [2, 5, 8]);
        assert!(d.loss(&out, s).into_scalar::<f32>().is_finite());
        let mask = Tensor::<3>::ones([2, 5, 4], &device);
        let targets = |_| (Tensor::zeros([2, 5, 8], &device), mask);
        assert!(d.agent_loss(h, targets).is_none());
    }

    /// A small D of two agent slots with the agents' head `horizon` steps ahead.
    fn small_with_agents_head(horizon: usize) -> MdnRnnConfig {
        MdnRnnConfig::new()
            .with_latent(4)
            .with_hidden(6)
            .with_max_agents(2)
            .with_agent_horizon(Some(horizon))
    }

    #[test]
    fn the_agents_loss_is_the_mean_distance_over_the_present_slots() {
        let device = crate::cpu_device();
        let config = small_with_agents_head(3);
        let d = config.init(&device);
        let z = Tensor::<3>::zeros([1, 2, 4], &device);
        let a = Tensor::<3>::zeros([1, 2, config.agents_width()], &device);
        let (_, h, _) = d.forward(z, a, None);
        let predicted = d.future.as_ref().unwrap().forward(h.clone());
        let values: Vec<f32> = predicted.clone().into_data().try_to_vec::<f32>().unwrap();
        // The target is 5 from the prediction in slot 0 at step 0 and on it
        // in slot 1 at step 1; the other two slots, 9 off, are masked out.
        let offsets = [3.0, 4.0, 9.0, 9.0, 9.0, 9.0, 0.0, 0.0];
        let target: Vec<f32> = values.iter().zip(offsets).map(|(v, o)| v + o).collect();
        let target = Tensor::<3>::from_data(TensorData::new(target, [1, 2, 4]), &device);
        let mask =
            Tensor::<3>::from_data(TensorData::new(vec![1f32, 0., 0., 1.], [1, 2, 2]), &device);
        let mut asked = None;
        let targets = |steps| {
            asked = Some(steps);
            (target, mask)
        };
        let loss: f32 = d.agent_loss(h, targets).unwrap().into_scalar();
        assert_eq!(asked, Some(3));
        assert!((loss - 2.5).abs() < 1e-4, "{loss}");
    }

    #[test]
    fn a_saved_d_keeps_its_agents_head_and_an_old_config_reads_without_one() {
        let device = crate::cpu_device();
        let config = small_with_agents_head(12);
        let d = config.init(&device);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.bpk");
        d.clone().save_file(&path).unwrap();
        let json = serde_json::to_value(&config).unwrap();
        let read: MdnRnnConfig = serde_json::from_value(json.clone()).unwrap();
        let loaded = read.init(&device).try_load_file(&path).unwrap();
        assert_eq!(loaded.agent_horizon, 12);
        assert_eq!(crate::weights_sha256(&loaded), crate::weights_sha256(&d));
        // A contract written before the head existed has no such field.
        let mut old = json;
        old.as_object_mut().unwrap().remove("agent_horizon");
        let old: MdnRnnConfig = serde_json::from_value(old).unwrap();
        assert_eq!(old.agent_horizon, None);
        assert!(old.init(&device).future.is_none());
    }
}
