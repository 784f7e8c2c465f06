//! Frames rendered over the reference frame when no video is at hand.

use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_filled_ellipse_mut, draw_hollow_circle_mut};
use rdb_core::{AgentState, Homography};

/// Shoulder width and head size of the figure, in meters.
const BODY_HALF_WIDTH_M: f64 = 0.25;
const HEAD_RADIUS_M: f64 = 0.11;
/// Figure half width in pixels where no homography gives the scale.
const DEFAULT_HALF_WIDTH_PX: f64 = 7.0;

/// Draws every agent as a person-sized figure (body and head, seen from
/// above and in front) at its position, in its id's colour.
pub fn render_frame(
    reference: &RgbImage,
    agents: &[AgentState],
    homography: Option<&Homography>,
) -> RgbImage {
    let mut img = reference.clone();
    for a in agents {
        if !(a.row.is_finite() && a.col.is_finite()) {
            continue;
        }
        let half = match homography {
            Some(h) => (BODY_HALF_WIDTH_M * h.pixels_per_meter(a.row, a.col)).clamp(2.0, 60.0),
            None => DEFAULT_HALF_WIDTH_PX,
        };
        let head = (half * HEAD_RADIUS_M / BODY_HALF_WIDTH_M).max(1.5);
        let color = Rgb(rdb_core::agent_rgb(a.id));
        let dark = Rgb(color.0.map(|c| c / 3));
        let (cx, cy) = (a.col.round() as i32, a.row.round() as i32);
        let body_h = (half * 1.3).round() as i32;
        let body_w = half.round() as i32;
        // The annotated point is where the person stands: the body rises above it.
        let body_cy = cy - body_h / 2;
        draw_filled_ellipse_mut(&mut img, (cx, body_cy), body_w, body_h, dark);
        draw_filled_ellipse_mut(
            &mut img,
            (cx, body_cy),
            (body_w - 1).max(1),
            (body_h - 1).max(1),
            color,
        );
        let head_cy = body_cy - body_h - head.round() as i32 + 1;
        draw_filled_circle_mut(
            &mut img,
            (cx, head_cy),
            head.round() as i32,
            Rgb([235, 200, 170]),
        );
        draw_hollow_circle_mut(&mut img, (cx, head_cy), head.round() as i32, dark);
    }
    img
}

/// JPEG at the quality used for camera frames (SIMD encoder: the `image`
/// crate's own encoder was the slowest step of ingest).
pub fn encode_jpeg(img: &RgbImage) -> Result<Vec<u8>, jpeg_encoder::EncodingError> {
    let mut out = Vec::with_capacity(img.len() / 8);
    let (w, h) = img.dimensions();
    let too_big = || jpeg_encoder::EncodingError::BadImageData {
        length: img.len(),
        required: 0,
    };
    let w = u16::try_from(w).map_err(|_| too_big())?;
    let h = u16::try_from(h).map_err(|_| too_big())?;
    jpeg_encoder::Encoder::new(&mut out, JPEG_QUALITY).encode(
        img.as_raw(),
        w,
        h,
        jpeg_encoder::ColorType::Rgb,
    )?;
    Ok(out)
}

/// Quality of camera frames stored as JPEG: high enough that CLAHE on the
/// 64x64 downscale does not see block artefacts.
pub const JPEG_QUALITY: u8 = 90;

#[cfg(test)]
mod tests {
    use super::*;

    fn agent(id: i64, row: f64, col: f64) -> AgentState {
        AgentState {
            id,
            row,
            col,
            row_norm: 0.0,
            col_norm: 0.0,
            x_m: None,
            y_m: None,
        }
    }

    #[test]
    fn renders_deterministically_and_only_near_agents() {
        let base = RgbImage::from_pixel(100, 80, Rgb([10, 10, 10]));
        let agents = [agent(1, 60.0, 30.0), agent(2, 40.0, 80.0)];
        let a = render_frame(&base, &agents, None);
        let b = render_frame(&base, &agents, None);
        assert_eq!(a, b);
        assert_ne!(
            a.get_pixel(30, 55),
            &Rgb([10, 10, 10]),
            "body drawn above the foot point"
        );
        assert_eq!(
            a.get_pixel(5, 5),
            &Rgb([10, 10, 10]),
            "background untouched"
        );
    }
}
