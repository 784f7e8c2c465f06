//! Contrast-limited adaptive histogram equalisation of 8-bit images.
//!
//! The algorithm of OpenCV's `cv::CLAHE` (8-bit path), step for step, so
//! that our frames match what a Python user gets from `cv2.createCLAHE` on
//! the same input: per-tile histograms clipped at `clip_limit * tile_area /
//! 256` (at least 1) with the excess spread evenly and the remainder in a
//! stride, a cumulative LUT per tile, and bilinear interpolation between the
//! four nearest tile LUTs in `f32`. Images whose size is not a multiple of
//! the grid are extended by reflection (`BORDER_REFLECT_101`) to compute the
//! histograms, as OpenCV does.

/// CLAHE parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClaheParams {
    /// Contrast limit, relative to a flat histogram (OpenCV's `clipLimit`).
    pub clip_limit: f64,
    /// Tiles across and down (OpenCV's `tileGridSize`).
    pub tiles: (usize, usize),
}

impl Default for ClaheParams {
    /// Clip 2.0 on a 4x4 grid: at 64x64 each tile holds 256 pixels, the
    /// size at which a clip limit of 2 bounds each bin at 2 counts. An 8x8 grid
    /// would leave 64 pixels a tile and clip every bin at 1: almost no change.
    fn default() -> Self {
        Self {
            clip_limit: 2.0,
            tiles: (4, 4),
        }
    }
}

const BINS: usize = 256;

fn reflect_101(i: isize, n: usize) -> usize {
    let n = n as isize;
    if n == 1 {
        return 0;
    }
    let period = 2 * (n - 1);
    let m = i.rem_euclid(period);
    (if m < n { m } else { period - m }) as usize
}

/// Equalises one 8-bit plane (`width * height`, row-major) into `out`.
pub fn clahe_plane(src: &[u8], width: usize, height: usize, params: ClaheParams, out: &mut [u8]) {
    assert_eq!(src.len(), width * height);
    assert_eq!(out.len(), width * height);
    clahe_interleaved(src, width, height, 1, params, out);
}

/// Equalises each channel of an interleaved RGB image independently.
pub fn clahe_rgb(rgb: &[u8], width: usize, height: usize, params: ClaheParams) -> Vec<u8> {
    assert_eq!(rgb.len(), width * height * 3);
    let mut out = vec![0u8; rgb.len()];
    clahe_interleaved(rgb, width, height, 3, params, &mut out);
    out
}

/// CLAHE on every channel of interleaved pixels, without copying planes out:
/// LUTs for all channels first, then one interpolation pass.
fn clahe_interleaved(
    src: &[u8],
    width: usize,
    height: usize,
    channels: usize,
    params: ClaheParams,
    out: &mut [u8],
) {
    let (tx, ty) = params.tiles;
    assert!(tx > 0 && ty > 0, "the tile grid should be at least 1x1");
    // OpenCV extends both sides as soon as either is off the grid, by a whole
    // tile where that side was already on it; matching that keeps us equal.
    let (ext_w, ext_h) = if width.is_multiple_of(tx) && height.is_multiple_of(ty) {
        (width, height)
    } else {
        (width + tx - width % tx, height + ty - height % ty)
    };
    let (tile_w, tile_h) = (ext_w / tx, ext_h / ty);
    let tile_area = tile_w * tile_h;
    let clip = if params.clip_limit > 0.0 {
        ((params.clip_limit * tile_area as f64 / BINS as f64) as usize).max(1)
    } else {
        0
    };
    let lut_scale = (BINS - 1) as f32 / tile_area as f32;
    let row_len = width * channels;

    // luts[((tile_row * tx + tile_col) * channels + c) * BINS + value]
    let mut luts = vec![0u8; tx * ty * channels * BINS];
    let mut hist = vec![0usize; channels * BINS];
    for tj in 0..ty {
        for ti in 0..tx {
            hist.fill(0);
            let (x0, x1) = (ti * tile_w, (ti + 1) * tile_w);
            for y in tj * tile_h..(tj + 1) * tile_h {
                let sy = if y < height {
                    y
                } else {
                    reflect_101(y as isize, height)
                };
                let row = &src[sy * row_len..(sy + 1) * row_len];
                if x1 <= width {
                    for px in row[x0 * channels..x1 * channels].chunks_exact(channels) {
                        for (c, &v) in px.iter().enumerate() {
                            hist[c * BINS + v as usize] += 1;
                        }
                    }
                } else {
                    for x in x0..x1 {
                        let sx = if x < width {
                            x
                        } else {
                            reflect_101(x as isize, width)
                        };
                        for c in 0..channels {
                            hist[c * BINS + row[sx * channels + c] as usize] += 1;
                        }
                    }
                }
            }
            for c in 0..channels {
                let h = &mut hist[c * BINS..(c + 1) * BINS];
                if clip > 0 {
                    clip_histogram(h, clip);
                }
                let lut = &mut luts[((tj * tx + ti) * channels + c) * BINS..][..BINS];
                let mut sum = 0usize;
                for (l, &n) in lut.iter_mut().zip(h.iter()) {
                    sum += n;
                    *l = saturate(sum as f32 * lut_scale);
                }
            }
        }
    }

    // Interpolation weights per column, as OpenCV precomputes them: the
    // offsets of the left and right tile LUTs and the right tile's weight.
    let inv_tw = 1.0f32 / tile_w as f32;
    let inv_th = 1.0f32 / tile_h as f32;
    let tile_lut = channels * BINS;
    let cols: Vec<(usize, usize, f32, f32)> = (0..width)
        .map(|x| {
            let txf = x as f32 * inv_tw - 0.5;
            let t1 = txf.floor();
            let xa = txf - t1;
            let t1 = t1 as isize;
            let c1 = t1.max(0) as usize;
            let c2 = ((t1 + 1) as usize).min(tx - 1);
            (c1 * tile_lut, c2 * tile_lut, xa, 1.0 - xa)
        })
        .collect();
    let plane = tx * tile_lut;
    for (y, (src_row, out_row)) in src
        .chunks_exact(row_len)
        .zip(out.chunks_exact_mut(row_len))
        .enumerate()
    {
        let tyf = y as f32 * inv_th - 0.5;
        let t1 = tyf.floor();
        let ya = tyf - t1;
        let ya1 = 1.0 - ya;
        let t1 = t1 as isize;
        let r1 = t1.max(0) as usize;
        let r2 = ((t1 + 1) as usize).min(ty - 1);
        let plane1 = &luts[r1 * plane..(r1 + 1) * plane];
        let plane2 = &luts[r2 * plane..(r2 + 1) * plane];
        for ((px, o), &(c1, c2, xa, xa1)) in src_row
            .chunks_exact(channels)
            .zip(out_row.chunks_exact_mut(channels))
            .zip(&cols)
        {
            for (c, (&v, o)) in px.iter().zip(o.iter_mut()).enumerate() {
                let v = c * BINS + v as usize;
                let top = f32::from(plane1[c1 + v]) * xa1 + f32::from(plane1[c2 + v]) * xa;
                let bottom = f32::from(plane2[c1 + v]) * xa1 + f32::from(plane2[c2 + v]) * xa;
                *o = saturate(top * ya1 + bottom * ya);
            }
        }
    }
}

/// Clips a histogram at `clip`, spreading the excess evenly and the
/// remainder over a stride of bins, as OpenCV does.
fn clip_histogram(hist: &mut [usize], clip: usize) {
    let mut clipped = 0;
    for h in hist.iter_mut() {
        if *h > clip {
            clipped += *h - clip;
            *h = clip;
        }
    }
    let batch = clipped / BINS;
    let mut residual = clipped - batch * BINS;
    for h in hist.iter_mut() {
        *h += batch;
    }
    if let Some(step) = BINS.checked_div(residual) {
        let step = step.max(1);
        let mut i = 0;
        while i < BINS && residual > 0 {
            hist[i] += 1;
            i += step;
            residual -= 1;
        }
    }
}

/// OpenCV's `saturate_cast<uchar>(float)`: round half to even, then clamp.
///
/// Adding and subtracting 2^23 rounds an f32 in [0, 2^23) to the nearest
/// integer, ties to even, in two instructions; `round_ties_even` is a libm
/// call on x86-64 without SSE4.1 and made this the slowest part of CLAHE.
#[inline]
fn saturate(v: f32) -> u8 {
    const MAGIC: f32 = 8_388_608.0;
    let v = v.clamp(0.0, 255.0);
    ((v + MAGIC) - MAGIC) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_image_maps_to_one_value() {
        let src = vec![100u8; 64 * 64];
        let mut out = vec![0u8; 64 * 64];
        clahe_plane(&src, 64, 64, ClaheParams::default(), &mut out);
        assert!(out.iter().all(|&v| v == out[0]));
    }

    #[test]
    fn stretches_a_low_contrast_ramp() {
        let src: Vec<u8> = (0..64 * 64).map(|i| 100 + ((i % 64) / 8) as u8).collect();
        let mut out = vec![0u8; 64 * 64];
        let params = ClaheParams {
            clip_limit: 40.0,
            tiles: (1, 1),
        };
        clahe_plane(&src, 64, 64, params, &mut out);
        let (lo, hi) = (out.iter().min().unwrap(), out.iter().max().unwrap());
        assert!(
            hi - lo > 200,
            "a global equalisation spreads 8 levels over the range: {lo}..{hi}"
        );
        // Monotone: equalisation never swaps the order of two values.
        for w in src.iter().zip(&out).collect::<Vec<_>>().windows(2) {
            if w[0].0 < w[1].0 {
                assert!(w[0].1 <= w[1].1);
            }
        }
    }

    #[test]
    fn sizes_off_the_grid_use_reflection() {
        let src: Vec<u8> = (0..50 * 37).map(|i| (i * 7 % 256) as u8).collect();
        let mut out = vec![0u8; 50 * 37];
        clahe_plane(
            &src,
            50,
            37,
            ClaheParams {
                clip_limit: 2.0,
                tiles: (8, 8),
            },
            &mut out,
        );
        assert_ne!(src, out);
    }

    #[test]
    fn saturate_rounds_half_to_even_like_opencv() {
        for (v, want) in [
            (0.5, 0),
            (1.5, 2),
            (2.5, 2),
            (254.5, 254),
            (2.49, 2),
            (-3.0, 0),
            (300.0, 255),
        ] {
            assert_eq!(saturate(v), want, "{v}");
        }
        for i in 0..=2550 {
            let v = i as f32 / 10.0;
            assert_eq!(saturate(v), v.round_ties_even() as u8, "{v}");
        }
    }

    #[test]
    fn reflect_101_indices() {
        assert_eq!(reflect_101(5, 5), 3);
        assert_eq!(reflect_101(6, 5), 2);
        assert_eq!(reflect_101(4, 5), 4);
    }
}
