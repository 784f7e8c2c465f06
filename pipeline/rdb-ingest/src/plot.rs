//! The picture that proves a projection right: every trajectory over the reference frame.

use std::collections::BTreeMap;

use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_line_segment_mut};
use rdb_core::AgentState;

/// Pictures are at least this many pixels across: small cameras (the robot's
/// 128x128) are enlarged so that a person can read the paths.
const MIN_SIDE: u32 = 512;

/// Draws each agent's path in its colour over a dimmed reference frame, with
/// a dot where it starts.
pub fn draw_trajectories(reference: &RgbImage, frames: &[(i64, Vec<AgentState>)]) -> RgbImage {
    let (w, h) = reference.dimensions();
    let scale = (MIN_SIDE / w.max(h).max(1)).max(1);
    let mut img = if scale > 1 {
        image::imageops::resize(
            reference,
            w * scale,
            h * scale,
            image::imageops::FilterType::Nearest,
        )
    } else {
        reference.clone()
    };
    let k = scale as f32;
    // Dim the photo so that thin coloured paths stand out on any background.
    for p in img.pixels_mut() {
        p.0 = p.0.map(|c| (u16::from(c) * 11 / 20) as u8);
    }
    let mut paths: BTreeMap<i64, Vec<(f32, f32)>> = BTreeMap::new();
    for (_, agents) in frames {
        for a in agents
            .iter()
            .filter(|a| a.row.is_finite() && a.col.is_finite())
        {
            // Pixel centres map to pixel-block centres in an enlarged picture.
            let at = |v: f64| (v as f32 + 0.5) * k - 0.5;
            paths.entry(a.id).or_default().push((at(a.col), at(a.row)));
        }
    }
    let thick = (img.width().max(img.height()) / 400).max(1) as i32;
    for (id, path) in &paths {
        let color = Rgb(rdb_core::agent_rgb(*id));
        for w in path.windows(2) {
            for d in -thick / 2..=thick / 2 {
                let o = d as f32;
                draw_line_segment_mut(&mut img, (w[0].0 + o, w[0].1), (w[1].0 + o, w[1].1), color);
                draw_line_segment_mut(&mut img, (w[0].0, w[0].1 + o), (w[1].0, w[1].1 + o), color);
            }
        }
        if let Some(&(x, y)) = path.first() {
            draw_filled_circle_mut(
                &mut img,
                (x.round() as i32, y.round() as i32),
                thick + 1,
                color,
            );
        }
    }
    img
}
