//! The LSTM forward pass D and B run, over Burn's `Lstm` parameters.
//!
//! Burn's own forward takes `tanh` from the backend, which on flex is the
//! scalar libm call, about three times the cost of a sigmoid (2x to 3.4x,
//! measured over 21 to 1024 rows of 3072). Here `tanh(x)` is
//! `2 sigmoid(2x) - 1`; the rest is Burn's step. Same parameters, same
//! checkpoints, the same outputs to rounding.
//!
//! Multiplying every step's input by the gates' input weights at once
//! made D's training step 13 % faster but B's 45 % slower (the backward
//! pass of each step's slice of the product fills a zero tensor of the
//! whole sequence), so the input products stay per step. Fusing the four
//! gates into two products a step (weights concatenated, output chunked)
//! made D's and B's steps slower, measured twice (docs/performance.md, "Training"), so
//! each gate keeps its own products.

use burn::nn::{Lstm, LstmState};
use burn::prelude::*;
use burn::tensor::activation::sigmoid;

/// `tanh` through the sigmoid, which flex computes three times faster.
pub(crate) fn tanh(x: Tensor<2>) -> Tensor<2> {
    sigmoid(x.mul_scalar(2.0)).mul_scalar(2.0).sub_scalar(1.0)
}

/// Runs `lstm` (batch first, standard activations, uncoupled gates, no
/// clipping: as D and B configure it) over `input` `[batch, time, d_input]`
/// from `state` (zeros when `None`). Returns the hidden states `[batch,
/// time, d_hidden]` and the final state, as `Lstm::forward` does.
pub(crate) fn forward(
    lstm: &Lstm,
    input: Tensor<3>,
    state: Option<LstmState<2>>,
) -> (Tensor<3>, LstmState<2>) {
    debug_assert!(lstm.batch_first && !lstm.reverse && lstm.clip.is_none());
    let [batch, time, _] = input.dims();
    let device = input.device();
    let (mut cell, mut hidden) = match state {
        Some(s) => (s.cell, s.hidden),
        None => (
            Tensor::zeros([batch, lstm.d_hidden], &device),
            Tensor::zeros([batch, lstm.d_hidden], &device),
        ),
    };
    let forget = lstm
        .forget_gate
        .as_ref()
        .expect("D and B build their LSTMs with a forget gate");
    let gates = [&lstm.input_gate, forget, &lstm.output_gate, &lstm.cell_gate];
    let mut outputs = Vec::with_capacity(time);
    for x in input.split(1, 1) {
        let x = x.squeeze_dim::<2>(1);
        let [i, f, o, c] = gates.map(|g| g.gate_product(x.clone(), hidden.clone()));
        cell = sigmoid(f) * cell + sigmoid(i) * tanh(c);
        hidden = sigmoid(o) * tanh(cell.clone());
        outputs.push(hidden.clone());
    }
    (Tensor::stack(outputs, 1), LstmState::new(cell, hidden))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::LstmConfig;
    use burn::tensor::Distribution;

    #[test]
    fn matches_burns_lstm_from_zero_and_from_a_state() {
        let device = crate::cpu_device();
        let lstm = LstmConfig::new(7, 16, true).init(&device);
        let input = Tensor::<3>::random([5, 4, 7], Distribution::Normal(0.0, 1.0), &device);
        let close = |a: Tensor<3>, b: Tensor<3>| {
            let d: f32 = (a - b).abs().max().into_scalar();
            assert!(d < 1e-5, "largest difference {d}");
        };
        let (ours, state) = forward(&lstm, input.clone(), None);
        let (burns, burn_state) = lstm.forward(input.clone(), None);
        close(ours, burns);
        close(
            state.cell.clone().unsqueeze_dim(1),
            burn_state.cell.clone().unsqueeze_dim(1),
        );
        let (ours, _) = forward(&lstm, input.clone(), Some(state));
        let (burns, _) = lstm.forward(input, Some(burn_state));
        close(ours, burns);
        let x = Tensor::<2>::random([3, 50], Distribution::Normal(0.0, 3.0), &device);
        let d: f32 = (tanh(x.clone()) - x.tanh()).abs().max().into_scalar();
        assert!(d < 1e-6, "tanh differs by {d}");
    }
}
