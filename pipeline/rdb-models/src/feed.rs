//! What training and the report both need to feed the modules and keep
//! them reproducible: frames and agents as tensors, R's latents, tensors read
//! back to the host, seeds, weight hashes, and each module's `Config` from
//! the run config.

use burn::module::Module;
use burn::prelude::*;
use rdb_core::tables::{FRAME_BYTES, FRAME_SIDE};
use rdb_core::{BInputs, Space, TrainConfig};

use crate::{AgentLstm, AgentLstmConfig, Error, InfoVae, InfoVaeConfig, MdnRnn, MdnRnnConfig};

/// Frames `[n, 3, 64, 64]` in [0, 1] from HWC bytes.
pub fn frames_tensor(images: &[&[u8]], device: &Device) -> Tensor<4> {
    let n = images.len();
    let plane = FRAME_SIDE * FRAME_SIDE;
    let mut data = vec![0f32; n * FRAME_BYTES];
    for (i, img) in images.iter().enumerate() {
        let out = &mut data[i * FRAME_BYTES..(i + 1) * FRAME_BYTES];
        for (p, px) in img.chunks_exact(3).enumerate() {
            for c in 0..3 {
                out[c * plane + p] = f32::from(px[c]) / 255.0;
            }
        }
    }
    Tensor::from_data(
        TensorData::new(data, [n, 3, FRAME_SIDE, FRAME_SIDE]),
        device,
    )
}

/// The agents of one frame that D's conditioning vector holds, each with
/// its slot: the first `max_agents`, in the frame's order.
pub fn agent_slots(
    agents: &[(i64, f32, f32)],
    max_agents: usize,
) -> impl Iterator<Item = (usize, &(i64, f32, f32))> {
    agents.iter().take(max_agents).enumerate()
}

/// D's conditioning vector of one frame: (row, col, present) for up to
/// `max_agents` agents in id order ([`agent_slots`]), zero-padded.
pub fn agents_vector(agents: &[(i64, f32, f32)], max_agents: usize, out: &mut [f32]) {
    out.fill(0.0);
    for (slot, (_, row, col)) in agent_slots(agents, max_agents) {
        out[slot * 3] = *row;
        out[slot * 3 + 1] = *col;
        out[slot * 3 + 2] = 1.0;
    }
}

/// A tensor's values on the host, row-major.
pub fn host_floats<const N: usize>(x: Tensor<N>) -> Result<Vec<f32>, Error> {
    x.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| Error::Tensor(format!("{e:?}")))
}

/// Posterior means of every image, `[frames][latent]`.
pub fn encode_all(
    r: &InfoVae,
    images: &[Vec<u8>],
    device: &Device,
) -> Result<Vec<Vec<f32>>, Error> {
    let mut out = Vec::with_capacity(images.len());
    for chunk in images.chunks(64) {
        let batch: Vec<&[u8]> = chunk.iter().map(Vec::as_slice).collect();
        let (mu, _) = r.encode(frames_tensor(&batch, device));
        let [n, l] = mu.dims();
        let flat = host_floats(mu)?;
        out.extend((0..n).map(|i| flat[i * l..(i + 1) * l].to_vec()));
    }
    Ok(out)
}

/// SHA-256 of a module's weights: every float parameter's values in visit
/// order. The checkpoint files themselves carry random parameter ids, so
/// two runs with the same seed write the same weights in different bytes.
pub fn weights_sha256<M: Module>(model: &M) -> String {
    struct Collect(Vec<u8>);
    impl burn::module::ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
            let data = param.val().into_data();
            self.0.extend_from_slice(data.as_bytes());
        }
    }
    let mut c = Collect(Vec::new());
    model.visit(&mut c);
    rdb_core::sha256_hex(&c.0)
}

/// The seed of one epoch of one stage: a resumed run draws exactly what an
/// uninterrupted one would have.
pub fn epoch_seed(seed: u64, stage: &str, epoch: usize) -> u64 {
    let digest = rdb_core::sha256_hex(format!("{seed}/{stage}/{epoch}").as_bytes());
    u64::from_str_radix(&digest[..16], 16).unwrap_or(seed)
}

/// Seeds the device for a stage's fresh weights, so they depend on the
/// run's seed and the stage alone.
pub fn seed_init(device: &Device, seed: u64, stage: &str) {
    device.seed(epoch_seed(seed, &format!("{stage}/init"), 0));
}

/// R's `Config` under the run config.
pub fn r_config(config: &TrainConfig) -> InfoVaeConfig {
    InfoVaeConfig::new()
        .with_latent(config.r.latent)
        .with_mmd_weight(config.r.mmd_weight)
}

/// D's `Config` under the run config.
pub fn d_config(config: &TrainConfig) -> MdnRnnConfig {
    MdnRnnConfig::new()
        .with_latent(config.r.latent)
        .with_hidden(config.d.hidden)
        .with_mixtures(config.d.mixtures)
        .with_max_agents(config.max_agents)
        .with_agent_embedding(config.d.agent_embedding)
        .with_agent_horizon(config.d.agent_head())
}

/// The `Config` of the B reading `inputs` in `space` under the run config.
pub fn b_config(config: &TrainConfig, inputs: BInputs, space: Space) -> AgentLstmConfig {
    AgentLstmConfig::new(inputs.scene_width(config.r.latent, config.d.hidden))
        .with_embedding(config.b.embedding)
        .with_hidden(config.b.hidden)
        .with_residual(config.b.residual)
        .with_scene_dropout(config.b.scene_dropout_in(space))
        .with_scene_norm(config.b.scene_norm)
        .with_relative(config.b.relative)
}

/// `D_untrained`: D of `config`'s shape with the random weights its training
/// would start from.
pub fn untrained_d(config: &TrainConfig) -> MdnRnn {
    let device = crate::cpu_device();
    seed_init(&device, config.seed, "d");
    d_config(config).init(&device)
}

/// B reading `inputs` in `space` with the random weights its training would
/// start from.
pub fn untrained_b(config: &TrainConfig, inputs: BInputs, space: Space) -> AgentLstm {
    let device = crate::cpu_device();
    seed_init(&device, config.seed, "b");
    b_config(config, inputs, space).init(&device)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agents_vector_pads_and_truncates() {
        let mut v = vec![9.0; 6];
        agents_vector(&[(3, 0.1, 0.2), (5, 0.3, 0.4), (7, 0.5, 0.6)], 2, &mut v);
        assert_eq!(v, vec![0.1, 0.2, 1.0, 0.3, 0.4, 1.0]);
        agents_vector(&[], 2, &mut v);
        assert_eq!(v, vec![0.0; 6]);
    }
}
