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
}

/// D: agents embedding, LSTM, mixture head.
#[derive(Module, Debug)]
pub struct MdnRnn {
    agents: Linear,
    lstm: Lstm,
    head: Linear,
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
    }
}
