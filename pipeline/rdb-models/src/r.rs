//! R: the InfoVAE over 64x64 RGB frames (World Models' ConvVAE layout).

use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{relu, sigmoid};

use crate::loss;

/// Hyper-parameters of R.
#[derive(Config, Debug)]
pub struct InfoVaeConfig {
    /// Latent size: 96 for the crowd scenes, 32 for the robot task.
    #[config(default = 96)]
    pub latent: usize,
    /// Weight of the MMD term against the reconstruction error.
    #[config(default = 1.0)]
    pub mmd_weight: f64,
}

/// Encoder channels; each convolution has kernel 4, stride 2, no padding: 64 -> 31 -> 14 -> 6 -> 2.
const ENCODER: [usize; 5] = [3, 32, 64, 128, 256];
/// Flattened encoder output: 256 channels of 2x2.
const FLAT: usize = 1024;
/// Decoder (channels out, kernel): 1 -> 5 -> 13 -> 30 -> 64 with stride 2, no padding.
const DECODER: [(usize, usize); 4] = [(128, 5), (64, 5), (32, 6), (3, 6)];

/// R: encoder, mean and log-variance heads, and a transposed-convolution decoder.
#[derive(Module, Debug)]
pub struct InfoVae {
    encoder: Vec<Conv2d>,
    mu: Linear,
    logvar: Linear,
    decoder_input: Linear,
    decoder: Vec<ConvTranspose2d>,
    mmd_weight: f64,
}

/// What one forward pass of R gives.
#[derive(Debug, Clone)]
pub struct InfoVaeOutput {
    /// Posterior means `[batch, latent]`: the `l_t` D and B consume.
    pub mu: Tensor<2>,
    /// Posterior log-variances `[batch, latent]`.
    pub logvar: Tensor<2>,
    /// Reparameterised samples `[batch, latent]`.
    pub z: Tensor<2>,
    /// Decoded frames `[batch, 3, 64, 64]` in [0, 1].
    pub reconstruction: Tensor<4>,
}

impl InfoVaeConfig {
    /// Builds R with fresh weights.
    pub fn init(&self, device: &Device) -> InfoVae {
        let encoder = ENCODER
            .windows(2)
            .map(|c| {
                Conv2dConfig::new([c[0], c[1]], [4, 4])
                    .with_stride([2, 2])
                    .init(device)
            })
            .collect();
        let mut channels = FLAT;
        let decoder = DECODER
            .iter()
            .map(|&(out, k)| {
                let layer = ConvTranspose2dConfig::new([channels, out], [k, k])
                    .with_stride([2, 2])
                    .init(device);
                channels = out;
                layer
            })
            .collect();
        InfoVae {
            encoder,
            mu: LinearConfig::new(FLAT, self.latent).init(device),
            logvar: LinearConfig::new(FLAT, self.latent).init(device),
            decoder_input: LinearConfig::new(self.latent, FLAT).init(device),
            decoder,
            mmd_weight: self.mmd_weight,
        }
    }
}

impl InfoVae {
    /// Posterior mean and log-variance of frames `[batch, 3, 64, 64]` in [0, 1].
    pub fn encode(&self, frames: Tensor<4>) -> (Tensor<2>, Tensor<2>) {
        let mut x = frames;
        for conv in &self.encoder {
            x = relu(conv.forward(x));
        }
        let flat: Tensor<2> = x.flatten(1, 3);
        (self.mu.forward(flat.clone()), self.logvar.forward(flat))
    }

    /// Frames `[batch, 3, 64, 64]` decoded from latents `[batch, latent]`.
    pub fn decode(&self, z: Tensor<2>) -> Tensor<4> {
        let [batch, _] = z.dims();
        let mut x: Tensor<4> = self.decoder_input.forward(z).reshape([batch, FLAT, 1, 1]);
        let last = self.decoder.len() - 1;
        for (i, deconv) in self.decoder.iter().enumerate() {
            x = deconv.forward(x);
            x = if i == last { sigmoid(x) } else { relu(x) };
        }
        x
    }

    /// Encodes, samples `z = mu + exp(logvar / 2) * noise` and decodes.
    /// `noise` is `[batch, latent]` standard normal.
    pub fn forward(&self, frames: Tensor<4>, noise: Tensor<2>) -> InfoVaeOutput {
        let (mu, logvar) = self.encode(frames);
        let z = mu.clone() + logvar.clone().mul_scalar(0.5).exp() * noise;
        let reconstruction = self.decode(z.clone());
        InfoVaeOutput {
            mu,
            logvar,
            z,
            reconstruction,
        }
    }

    /// Latent size.
    pub fn latent(&self) -> usize {
        self.mu.weight.dims()[1]
    }

    /// The loss and its two terms `(total, reconstruction, mmd)`: the squared
    /// error summed over pixels and averaged over the batch, plus the weighted
    /// MMD between `z` and `prior` samples drawn independently of the
    /// reparameterisation noise.
    pub fn loss(
        &self,
        frames: Tensor<4>,
        out: &InfoVaeOutput,
        prior: Tensor<2>,
    ) -> (Tensor<1>, Tensor<1>, Tensor<1>) {
        self.weighted_loss(frames, out, prior, None)
    }

    /// [`loss`](Self::loss) with each pixel channel's squared error
    /// multiplied by `weights` `[batch, 3, 64, 64]` where given (see
    /// [`pixel_weights`](crate::pixel_weights)).
    pub fn weighted_loss(
        &self,
        frames: Tensor<4>,
        out: &InfoVaeOutput,
        prior: Tensor<2>,
        weights: Option<Tensor<4>>,
    ) -> (Tensor<1>, Tensor<1>, Tensor<1>) {
        let [batch, ..] = frames.dims();
        let squared = (out.reconstruction.clone() - frames).powi_scalar(2);
        let squared = match weights {
            Some(w) => squared * w,
            None => squared,
        };
        let recon = squared.sum().div_scalar(batch as f64);
        let mmd = loss::mmd(out.z.clone(), prior);
        let total = recon.clone() + mmd.clone().mul_scalar(self.mmd_weight);
        (total, recon, mmd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn shapes() {
        let device = crate::cpu_device();
        let r = InfoVaeConfig::new().with_latent(32).init(&device);
        let x = Tensor::<4>::random([2, 3, 64, 64], Distribution::Uniform(0.0, 1.0), &device);
        let noise = Tensor::<2>::random([2, 32], Distribution::Normal(0.0, 1.0), &device);
        let out = r.forward(x, noise);
        assert_eq!(out.mu.dims(), [2, 32]);
        assert_eq!(out.reconstruction.dims(), [2, 3, 64, 64]);
        assert_eq!(r.latent(), 32);
    }
}
