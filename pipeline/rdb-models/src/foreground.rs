//! What moves in a scene's frames: the pixels that differ from the scene's
//! background. R's reconstruction error can weigh them (`r.foreground_weight`),
//! and the report scores how well R keeps them.

use burn::prelude::*;
use rdb_core::tables::{FRAME_BYTES, FRAME_SIDE};

use crate::{Error, InfoVae, frames_tensor, host_floats};

/// How far (of 255) a pixel's chroma, `r - g` or `g - b`, must be from the
/// background's to be foreground. The agents are drawn in saturated colours;
/// CLAHE's contrast, which changes as they pass, moves a static pixel's
/// brightness far more than its chroma (at 24 on every channel instead,
/// a tenth of hotel's pixels were foreground, most of them flicker).
pub const FOREGROUND_THRESHOLD: u8 = 40;

/// Frames the background's median is taken over, evenly spaced: enough
/// that an agent standing still for a tenth of the log stays foreground.
const BACKGROUND_SAMPLES: usize = 201;

/// The scene's background: the per-byte median of up to
/// [`BACKGROUND_SAMPLES`] of its frames, evenly spaced; what stays when the
/// agents, each at one place for a short time, are taken out.
pub fn background(images: &[Vec<u8>]) -> Vec<u8> {
    let n = images.len();
    if n == 0 {
        return vec![0; FRAME_BYTES];
    }
    let picks: Vec<&[u8]> = (0..n.min(BACKGROUND_SAMPLES))
        .map(|i| images[i * n / n.min(BACKGROUND_SAMPLES)].as_slice())
        .collect();
    let mut column = vec![0u8; picks.len()];
    (0..FRAME_BYTES)
        .map(|b| {
            for (c, img) in column.iter_mut().zip(&picks) {
                *c = img[b];
            }
            column.sort_unstable();
            column[column.len() / 2]
        })
        .collect()
}

/// Whether each pixel (`FRAME_SIDE`² of them, row-major) of `image` is
/// foreground against `background`: its chroma moved by more than
/// [`FOREGROUND_THRESHOLD`].
pub fn foreground(image: &[u8], background: &[u8]) -> Vec<bool> {
    image
        .chunks_exact(3)
        .zip(background.chunks_exact(3))
        .map(|(p, q)| {
            let chroma = |x: &[u8]| {
                [
                    i16::from(x[0]) - i16::from(x[1]),
                    i16::from(x[1]) - i16::from(x[2]),
                ]
            };
            let (a, b) = (chroma(p), chroma(q));
            (a[0] - b[0]).abs().max((a[1] - b[1]).abs()) > i16::from(FOREGROUND_THRESHOLD)
        })
        .collect()
}

/// The weights `[n, 3, 64, 64]` of R's squared error for `images`, each
/// against its own scene's background: 1, and `1 + weight` on foreground.
pub fn pixel_weights(
    images: &[&[u8]],
    backgrounds: &[&[u8]],
    weight: f64,
    device: &Device,
) -> Tensor<4> {
    let plane = FRAME_SIDE * FRAME_SIDE;
    let mut data = vec![1f32; images.len() * FRAME_BYTES];
    for (i, (img, bg)) in images.iter().zip(backgrounds).enumerate() {
        let out = &mut data[i * FRAME_BYTES..(i + 1) * FRAME_BYTES];
        for (p, fg) in foreground(img, bg).into_iter().enumerate() {
            if fg {
                for c in 0..3 {
                    out[c * plane + p] = (1.0 + weight) as f32;
                }
            }
        }
    }
    Tensor::from_data(
        TensorData::new(data, [images.len(), 3, FRAME_SIDE, FRAME_SIDE]),
        device,
    )
}

/// How well R reconstructs a scene's frames from their posterior means.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReconstructionError {
    /// Mean squared error (values in [0, 1]) over the foreground's pixel channels.
    pub foreground: f64,
    /// The same over the background's.
    pub background: f64,
    /// The share of pixels that are foreground.
    pub foreground_share: f64,
}

/// R's reconstruction error on `images`, the foreground against the
/// scene's own background (taken from these frames).
pub fn reconstruction_error(
    r: &InfoVae,
    images: &[Vec<u8>],
    device: &Device,
) -> Result<ReconstructionError, Error> {
    let bg = background(images);
    let plane = FRAME_SIDE * FRAME_SIDE;
    let (mut sums, mut counts) = ([0.0f64; 2], [0usize; 2]);
    for chunk in images.chunks(64) {
        let batch: Vec<&[u8]> = chunk.iter().map(Vec::as_slice).collect();
        let (mu, _) = r.encode(frames_tensor(&batch, device));
        let decoded = host_floats(r.decode(mu))?;
        for (i, img) in batch.iter().enumerate() {
            let out = &decoded[i * FRAME_BYTES..(i + 1) * FRAME_BYTES];
            for (p, fg) in foreground(img, &bg).into_iter().enumerate() {
                let part = usize::from(!fg);
                for c in 0..3 {
                    let truth = f64::from(img[p * 3 + c]) / 255.0;
                    sums[part] += (f64::from(out[c * plane + p]) - truth).powi(2);
                }
                counts[part] += 3;
            }
        }
    }
    let mean = |k: usize| sums[k] / counts[k].max(1) as f64;
    Ok(ReconstructionError {
        foreground: mean(0),
        background: mean(1),
        foreground_share: counts[0] as f64 / (counts[0] + counts[1]).max(1) as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grey frame with a red pixel at `at`.
    fn frame(at: Option<usize>) -> Vec<u8> {
        let mut img = vec![100u8; FRAME_BYTES];
        if let Some(p) = at {
            img[p * 3..p * 3 + 3].copy_from_slice(&[220, 30, 30]);
        }
        img
    }

    #[test]
    fn an_agent_that_moves_is_foreground_and_the_rest_is_not() {
        let images: Vec<Vec<u8>> = (0..50).map(|i| frame(Some(i * 7))).collect();
        let bg = background(&images);
        assert_eq!(bg, frame(None), "the median drops what passes by");
        let fg = foreground(&images[3], &bg);
        assert_eq!(fg.iter().filter(|&&f| f).count(), 1);
        assert!(fg[21]);
        let w = pixel_weights(&[&images[3]], &[&bg], 9.0, &crate::cpu_device());
        let w = host_floats(w).unwrap();
        let plane = FRAME_SIDE * FRAME_SIDE;
        assert_eq!(
            (w[21], w[plane + 21], w[2 * plane + 21], w[22]),
            (10.0, 10.0, 10.0, 1.0)
        );
        assert_eq!(w.iter().sum::<f32>(), (FRAME_BYTES + 27) as f32);
    }
}
