//! An agent-centric view of the scene: the frame around an agent, sampled on
//! a grid attached to the agent's frame, so that "ahead" is the same samples
//! whatever the agent's heading or the camera. R's latent and D's state are
//! one vector per frame, shared by its agents; this is one per agent.

use crate::AgentFrame;
use crate::tables::FRAME_SIDE;

/// Samples along each side of the crop (odd: the middle one is the agent).
pub const CROP_SIDE: usize = 9;
/// Half the crop's side in normalised pixels: the crop spans a quarter of
/// the frame, a few strides of a walker in the crowd scenes.
pub const CROP_HALF: f64 = 0.125;
/// Features of one crop: each sample's brightness, then each sample's
/// foreground strength.
pub const CROP_FEATURES: usize = 2 * CROP_SIDE * CROP_SIDE;

/// Bump when [`agent_crop`] computes something else, so that the Bs that
/// read it (and only those) retrain. (Pooling each sample over its cell,
/// measured in experiment 20, was worse on held-out cameras.)
pub const CROP_VERSION: u32 = 1;

/// The crop of `image` (a 64x64 RGB frame) around the origin of `frame` (an
/// agent's frame over normalised pixels), turned with it: sample `(i, j)`
/// lies `i` steps along the agent's heading and `j` across it, from
/// `-CROP_HALF` to `CROP_HALF`. Each sample is its nearest pixel's mean
/// brightness, then how far its chroma is from `background`'s (the agents
/// are what differ), both in [0, 1] and 0 outside the image.
pub fn agent_crop(image: &[u8], background: &[u8], frame: &AgentFrame) -> Vec<f32> {
    let n = CROP_SIDE * CROP_SIDE;
    let mut out = vec![0f32; CROP_FEATURES];
    let step = 2.0 * CROP_HALF / (CROP_SIDE - 1) as f64;
    for i in 0..CROP_SIDE {
        for j in 0..CROP_SIDE {
            let local = [-CROP_HALF + i as f64 * step, -CROP_HALF + j as f64 * step];
            let Some(p) = pixel(frame.to_world(local)) else {
                continue;
            };
            let (px, bg) = (&image[p * 3..p * 3 + 3], &background[p * 3..p * 3 + 3]);
            let k = i * CROP_SIDE + j;
            out[k] = px.iter().map(|&v| f32::from(v)).sum::<f32>() / (3.0 * 255.0);
            out[n + k] = f32::from(chroma_distance(px, bg)) / 255.0;
        }
    }
    out
}

/// `crop` (an [`agent_crop`]) as the same frame's mirror image across the
/// agent's heading would sample it: sample `(i, j)` becomes `(i, -j)`.
pub fn mirror_crop(crop: &[f32]) -> Vec<f32> {
    let mut out = crop.to_vec();
    for (channel, mirrored) in crop
        .chunks(CROP_SIDE * CROP_SIDE)
        .zip(out.chunks_mut(CROP_SIDE * CROP_SIDE))
    {
        for (row, into) in channel
            .chunks(CROP_SIDE)
            .zip(mirrored.chunks_mut(CROP_SIDE))
        {
            into.iter_mut()
                .zip(row.iter().rev())
                .for_each(|(o, &v)| *o = v);
        }
    }
    out
}

/// The index of the pixel holding a point of normalised (row, col), if any.
fn pixel(p: [f64; 2]) -> Option<usize> {
    let side = FRAME_SIDE as f64;
    let (r, c) = ((p[0] * side).floor(), (p[1] * side).floor());
    ((0.0..side).contains(&r) && (0.0..side).contains(&c))
        .then(|| r as usize * FRAME_SIDE + c as usize)
}

/// The larger change of `r - g` and `g - b` between two pixels, which
/// CLAHE's brightness changes move little (as R's foreground test does).
fn chroma_distance(p: &[u8], q: &[u8]) -> u8 {
    let chroma = |x: &[u8]| {
        [
            i16::from(x[0]) - i16::from(x[1]),
            i16::from(x[1]) - i16::from(x[2]),
        ]
    };
    let (a, b) = (chroma(p), chroma(q));
    let d = (a[0] - b[0]).abs().max((a[1] - b[1]).abs());
    d.min(255) as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Space;
    use crate::tables::FRAME_BYTES;

    /// A grey frame with a red pixel at (row, col).
    fn frame_with_red(row: usize, col: usize) -> Vec<u8> {
        let mut img = vec![128u8; FRAME_BYTES];
        let p = (row * FRAME_SIDE + col) * 3;
        img[p..p + 3].copy_from_slice(&[255, 0, 0]);
        img
    }

    /// The sample of the crop holding the most foreground.
    fn strongest(crop: &[f32]) -> (usize, usize) {
        let n = CROP_SIDE * CROP_SIDE;
        let k = (0..n)
            .max_by(|&a, &b| crop[n + a].total_cmp(&crop[n + b]))
            .unwrap();
        (k / CROP_SIDE, k % CROP_SIDE)
    }

    /// The frame of an agent at `at` that last moved along `heading`.
    fn agent(at: [f64; 2], heading: [f64; 2]) -> AgentFrame {
        let before = [at[0] - heading[0] * 0.01, at[1] - heading[1] * 0.01];
        AgentFrame::fit(Space::Image, &[Some(before), Some(at)], 1)
    }

    #[test]
    fn what_lies_ahead_reads_the_same_whatever_the_heading() {
        let bg = vec![128u8; FRAME_BYTES];
        let centre = [32.5 / 64.0, 32.5 / 64.0];
        // A red pixel 0.125 of the frame (8 pixels) from the agent, and the
        // agent heading straight at it, from four directions.
        for (red, heading) in [
            ((32, 40), [0.0, 1.0]),
            ((32, 24), [0.0, -1.0]),
            ((40, 32), [1.0, 0.0]),
            ((24, 32), [-1.0, 0.0]),
        ] {
            let crop = agent_crop(&frame_with_red(red.0, red.1), &bg, &agent(centre, heading));
            assert_eq!(strongest(&crop), (CROP_SIDE - 1, CROP_SIDE / 2), "{red:?}");
            assert!(crop[CROP_SIDE * CROP_SIDE..].iter().any(|&v| v > 0.9));
        }
    }

    #[test]
    fn a_mirrored_crop_is_the_crop_of_the_mirrored_frame() {
        let bg = vec![128u8; FRAME_BYTES];
        let image = frame_with_red(30, 36);
        let f = agent([32.5 / 64.0, 32.5 / 64.0], [0.0, 1.0]);
        let crop = agent_crop(&image, &bg, &f);
        let (i, j) = strongest(&crop);
        assert_ne!(j, CROP_SIDE / 2, "the red pixel lies to one side");
        assert_eq!(mirror_crop(&crop), agent_crop(&image, &bg, &f.mirrored()));
        assert_eq!(strongest(&mirror_crop(&crop)), (i, CROP_SIDE - 1 - j));
        assert_eq!(mirror_crop(&mirror_crop(&crop)), crop);
    }

    #[test]
    fn outside_the_image_is_zero_and_a_plain_frame_has_no_foreground() {
        let bg = vec![128u8; FRAME_BYTES];
        let crop = agent_crop(&bg, &bg, &agent([0.01, 0.01], [0.0, 1.0]));
        let n = CROP_SIDE * CROP_SIDE;
        assert_eq!(crop[0], 0.0, "behind and to the side of a corner agent");
        let ahead = (CROP_SIDE - 1) * CROP_SIDE;
        assert!((crop[ahead] - 128.0 / 255.0).abs() < 1e-6, "ahead, inside");
        assert!(crop[n..].iter().all(|&v| v == 0.0));
    }
}
