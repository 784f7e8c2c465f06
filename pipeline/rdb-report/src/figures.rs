//! PNG figures through plotters, drawn into a buffer and encoded by `image`.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use rdb_core::TrainConfig;
use rdb_core::fold::FoldFile;
use rdb_eval::{Forecast, Window};
use rdb_models::TrainedFold;

use crate::scene::EvalScene;
use crate::{Error, Result};

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// The series colours, one per model, shared by every figure.
pub(crate) fn model_colour(model: &str) -> RGBColor {
    match model.split('@').next().unwrap_or(model) {
        "rdb" => RGBColor(214, 39, 40),
        "b_lstm" => RGBColor(31, 119, 180),
        "b_s_l" => RGBColor(148, 103, 189),
        "b_s_h" => RGBColor(140, 86, 75),
        "b_s_c" => RGBColor(255, 127, 14),
        "const_vel" => RGBColor(44, 160, 44),
        "linear" => RGBColor(127, 127, 127),
        "still" => RGBColor(23, 190, 207),
        _ => RGBColor(0, 0, 0),
    }
}

/// A line's legend key at `(x, y)`, 20 pixels wide: solid, or two dashes
/// for a dashed series, so that the key looks like the line it names.
pub(crate) fn line_key<'a, DB: DrawingBackend + 'a>(
    (x, y): (i32, i32),
    style: ShapeStyle,
    dashed: bool,
) -> impl IntoDynElement<'a, DB, (i32, i32)> + 'a {
    let (gap_from, gap_to) = if dashed { (8, 12) } else { (10, 10) };
    EmptyElement::at((x, y))
        + PathElement::new(vec![(0, 0), (gap_from, 0)], style)
        + PathElement::new(vec![(gap_to, 0), (20, 0)], style)
}

fn err(path: &Path) -> impl Fn(String) -> Error + '_ {
    move |message| Error::Figure {
        path: path.to_path_buf(),
        message,
    }
}

/// Draws into a `width x height` RGB buffer with `draw`, then writes the PNG atomically.
pub(crate) fn png(
    path: &Path,
    (width, height): (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> std::result::Result<(), String>,
) -> Result<()> {
    REGISTER.call_once(|| {
        // The font is embedded and known to parse; a failure would show as missing text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
    let mut buf = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path)(e.to_string()))?;
        draw(&root).map_err(err(path))?;
        root.present().map_err(|e| err(path)(e.to_string()))?;
    }
    let img = image::RgbImage::from_raw(width, height, buf)
        .ok_or_else(|| err(path)("buffer size".to_string()))?;
    rdb_core::write_atomic::<_, Error>(path, |w| {
        img.write_to(w, image::ImageFormat::Png)
            .map_err(|e| err(path)(e.to_string()))
    })
}

/// plotters' errors as text.
pub(crate) fn s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// The figures of one fold, from its paper-protocol test log.
pub(crate) fn fold_figures(
    out: &Path,
    scene: &EvalScene,
    windows: &[Window],
    by_model: &[(&str, Vec<Vec<Forecast>>)],
    contract: &FoldFile,
    models: &TrainedFold,
    config: &TrainConfig,
) -> Result<()> {
    let dir = out.join("figures");
    let fold = &contract.fold;
    trajectories(
        &dir.join(format!("{fold}_trajectories.png")),
        scene,
        windows,
        by_model,
        &["rdb", "b_lstm", "const_vel"],
    )?;
    frames(
        &dir.join(format!("{fold}_frames.png")),
        scene,
        models,
        config,
    )?;
    let curves: Vec<(String, Vec<f64>)> = contract
        .stages
        .iter()
        .map(|st| (st.stage.clone(), st.losses.clone()))
        .collect();
    losses(&dir.join(format!("{fold}_losses.png")), fold, &curves)
}

/// The window whose agents best show the models apart: the most agents
/// scored over the whole longest horizon, at most six, the earliest on ties.
fn showcase(windows: &[Window], horizon: usize) -> Option<&Window> {
    windows
        .iter()
        .filter(|w| w.horizons.contains(&horizon))
        .max_by_key(|w| {
            let full = w
                .agents
                .iter()
                .filter(|a| a.truth.iter().take(horizon).all(Option::is_some))
                .count();
            (full.min(6), std::cmp::Reverse(w.start))
        })
}

/// The same agents of one showcase window over the reference frame, one
/// panel per model of `shown` (those present in `by_model`).
pub(crate) fn trajectories(
    path: &Path,
    scene: &EvalScene,
    windows: &[Window],
    by_model: &[(&str, Vec<Vec<Forecast>>)],
    shown: &[&str],
) -> Result<()> {
    let horizon = scene.protocol.max_horizon();
    let Some(w) = showcase(windows, horizon) else {
        return Ok(());
    };
    let index = windows.iter().position(|x| std::ptr::eq(x, w)).unwrap_or(0);
    let background = rdb_log::SceneLog::open(&scene.log)?
        .reference_png()?
        .and_then(|png| image::load_from_memory(&png).ok())
        .map(|i| i.to_rgb8());
    let (iw, ih) = (scene.meta.width, scene.meta.height);
    let shown: Vec<&str> = shown
        .iter()
        .copied()
        .filter(|m| by_model.iter().any(|(n, _)| n == m))
        .collect();
    if shown.is_empty() {
        return Ok(());
    }
    let panel_w = 520u32;
    let panel_h = (f64::from(panel_w) * f64::from(ih) / f64::from(iw)) as u32 + 40;
    let scale = f64::from(panel_w) / f64::from(iw);
    let agents: Vec<usize> = w
        .agents
        .iter()
        .enumerate()
        .filter(|(_, a)| a.truth.iter().take(horizon).all(Option::is_some))
        .map(|(i, _)| i)
        .take(6)
        .collect();
    let samples = by_model
        .iter()
        .find(|(n, _)| Some(n) == shown.first())
        .and_then(|(_, f)| f.get(index)?.first())
        .map_or(0, |f| f.samples.len());
    png(path, (panel_w * shown.len() as u32, panel_h + 30), |root| {
        let (title, body) = root.split_vertically(30);
        title
            .draw(&Text::new(
                format!(
                    "{}: window at frame {}, observe {} (white), truth {horizon} (green), {} samples (orange), single prediction (red)",
                    scene.name,
                    w.start_frame,
                    scene.protocol.observe(),
                    samples
                ),
                (8, 8),
                ("sans-serif", 15),
            ))
            .map_err(s)?;
        let panels = body.split_evenly((1, shown.len()));
        for (panel, model) in panels.iter().zip(&shown) {
            let forecasts = &by_model
                .iter()
                .find(|(n, _)| n == model)
                .map(|(_, f)| f)
                .ok_or("model missing")?[index];
            let (cap, img) = panel.split_vertically(40);
            cap.draw(&Text::new(
                (*model).to_string(),
                (8, 10),
                ("sans-serif", 20),
            ))
            .map_err(s)?;
            if let Some(bg) = &background {
                let small = image::imageops::resize(
                    bg,
                    panel_w,
                    panel_h - 40,
                    image::imageops::FilterType::Triangle,
                );
                if let Some(el) = BitMapElement::with_owned_buffer(
                    (0, 0),
                    (panel_w, panel_h - 40),
                    small.into_raw(),
                ) {
                    img.draw(&el).map_err(s)?;
                }
            }
            let px = |p: [f64; 2]| -> (i32, i32) {
                (
                    (p[1] * f64::from(iw) * scale) as i32,
                    (p[0] * f64::from(ih) * scale) as i32,
                )
            };
            for &i in &agents {
                let a = &w.agents[i];
                let f = &forecasts[i];
                let observed: Vec<(i32, i32)> =
                    a.observed.iter().flatten().map(|p| px(*p)).collect();
                let start = observed.last().copied();
                let from_start = |path: &[[f64; 2]]| -> Vec<(i32, i32)> {
                    start
                        .into_iter()
                        .chain(path.iter().map(|p| px(*p)))
                        .collect()
                };
                for sample in &f.samples {
                    img.draw(&PathElement::new(
                        from_start(sample),
                        RGBColor(250, 170, 40).mix(0.45).stroke_width(1),
                    ))
                    .map_err(s)?;
                }
                let truth: Vec<[f64; 2]> = a.truth.iter().flatten().copied().collect();
                img.draw(&PathElement::new(
                    from_start(&truth),
                    RGBColor(40, 220, 90).stroke_width(3),
                ))
                .map_err(s)?;
                img.draw(&PathElement::new(
                    from_start(&f.mean),
                    RGBColor(230, 40, 60).stroke_width(3),
                ))
                .map_err(s)?;
                img.draw(&PathElement::new(observed.clone(), WHITE.stroke_width(3)))
                    .map_err(s)?;
                if let Some(p) = start {
                    img.draw(&Circle::new(p, 4, WHITE.filled())).map_err(s)?;
                }
            }
        }
        Ok(())
    })
}

/// CLAHE frames, R's reconstructions and D's imagined next frames of eight frames across the log.
fn frames(
    path: &Path,
    scene: &EvalScene,
    models: &TrainedFold,
    config: &TrainConfig,
) -> Result<()> {
    let n = scene.images.len();
    if n < 8 {
        return Ok(());
    }
    let picks: Vec<usize> = (0..8)
        .map(|i| 4 + i * (n - 6) / 8)
        .map(|t| t.min(n - 2))
        .collect();
    let crate::review::FrameViews {
        reconstructions: recon,
        imagined,
    } = crate::review::reconstructions_and_imagined(scene, models, config, &picks)?;
    let cell = 64 * 3;
    let label_w = 190;
    png(
        path,
        (label_w + 8 * (cell + 6), 3 * (cell + 6) + 36),
        |root| {
            root.draw(&Text::new(
                format!(
                    "{}: what R sees, what R decodes, what D imagines next (64x64, shown 3x)",
                    scene.name
                ),
                (8, 8),
                ("sans-serif", 15),
            ))
            .map_err(s)?;
            let rows: [(&str, Vec<Option<&Vec<u8>>>); 3] = [
                (
                    "CLAHE frame t",
                    picks.iter().map(|&t| Some(&scene.images[t])).collect(),
                ),
                ("R: reconstruction", recon.iter().map(Some).collect()),
                (
                    "D: imagined t+1",
                    imagined.iter().map(Option::as_ref).collect(),
                ),
            ];
            for (r, (label, imgs)) in rows.iter().enumerate() {
                let y = 36 + r as i32 * (cell as i32 + 6);
                root.draw(&Text::new(
                    (*label).to_string(),
                    (6, y + cell as i32 / 2),
                    ("sans-serif", 16),
                ))
                .map_err(s)?;
                for (c, img) in imgs.iter().enumerate() {
                    let Some(img) = img else { continue };
                    let big = image::imageops::resize(
                        &image::RgbImage::from_raw(64, 64, (*img).clone()).ok_or("frame size")?,
                        cell,
                        cell,
                        image::imageops::FilterType::Nearest,
                    );
                    let x = label_w as i32 + c as i32 * (cell as i32 + 6);
                    if let Some(el) =
                        BitMapElement::with_owned_buffer((x, y), (cell, cell), big.into_raw())
                    {
                        root.draw(&el).map_err(s)?;
                    }
                }
            }
            Ok(())
        },
    )
}

/// Training loss per epoch of every stage of the fold (stages of no
/// epochs have no curve).
fn losses(path: &Path, fold: &str, stages: &[(String, Vec<f64>)]) -> Result<()> {
    let curves: Vec<&(String, Vec<f64>)> = stages.iter().filter(|(_, l)| !l.is_empty()).collect();
    if curves.is_empty() {
        return Ok(());
    }
    let cols = curves.len().min(4);
    let rows = curves.len().div_ceil(cols);
    png(path, (cols as u32 * 330, rows as u32 * 260 + 30), |root| {
        let (title, body) = root.split_vertically(30);
        title
            .draw(&Text::new(
                format!("fold {fold}: training loss per epoch"),
                (8, 8),
                ("sans-serif", 16),
            ))
            .map_err(s)?;
        for (area, (stage, l)) in body.split_evenly((rows, cols)).iter().zip(curves) {
            let (lo, hi) = l
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
            let pad = ((hi - lo) * 0.1).max(1e-6);
            let mut chart = ChartBuilder::on(area)
                .caption(stage, ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(60)
                .build_cartesian_2d(0.5f64..(l.len() as f64 + 0.5), (lo - pad)..(hi + pad))
                .map_err(s)?;
            chart
                .configure_mesh()
                .x_desc("epoch")
                .y_labels(5)
                .x_labels(l.len().min(10))
                // Epochs are counts: "2", not "2.0".
                .x_label_formatter(&|x| format!("{x:.0}"))
                .draw()
                .map_err(s)?;
            let pts: Vec<(f64, f64)> = l
                .iter()
                .enumerate()
                .map(|(i, v)| (i as f64 + 1.0, *v))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), BLUE.stroke_width(2)))
                .map_err(s)?;
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 3, BLUE.filled())))
                .map_err(s)?;
        }
        Ok(())
    })
}

/// One half of a crop as a `CROP_SIDE`-pixel square, ahead up and the
/// agent's left on the left: grey for brightness, orange for foreground.
fn crop_tile(part: &[f32], foreground: bool) -> image::RgbImage {
    use rdb_core::CROP_SIDE;
    let mut img = image::RgbImage::new(CROP_SIDE as u32, CROP_SIDE as u32);
    for i in 0..CROP_SIDE {
        for j in 0..CROP_SIDE {
            let v = (part[i * CROP_SIDE + j].clamp(0.0, 1.0) * 255.0) as u8;
            let rgb = if foreground { [v, v / 3, 0] } else { [v, v, v] };
            let (row, col) = (CROP_SIDE - 1 - i, CROP_SIDE - 1 - j);
            img.put_pixel(col as u32, row as u32, image::Rgb(rgb));
        }
    }
    img
}

/// What B(s, c) reads: the showcase window's last observed frame (shown
/// 6x) with each agent's crop outlined, turned with its heading, and for up
/// to six agents the crop itself, brightness and foreground strength, its
/// rows running ahead (up) and its columns to the agent's left and right.
pub(crate) fn crops(path: &Path, scene: &EvalScene, windows: &[Window]) -> Result<()> {
    use rdb_core::{AgentFrame, CROP_HALF, CROP_SIDE, Space};
    let horizon = scene.protocol.max_horizon();
    let Some(w) = showcase(windows, horizon) else {
        return Ok(());
    };
    let obs = scene.protocol.observe();
    let image = &scene.images[w.start + obs - 1];
    let background = rdb_models::background(&scene.images);
    let agents: Vec<(i64, AgentFrame)> = w
        .agents
        .iter()
        .filter(|a| a.observed.last().is_some_and(Option::is_some))
        .take(6)
        .map(|a| (a.id, AgentFrame::fit(Space::Image, &a.observed, obs - 1)))
        .collect();
    let (big, cell) = (384u32, 90u32);
    let panel_x = big as i32 + 24;
    png(
        path,
        (panel_x as u32 + 2 * (cell + 10) + 70, big + 60),
        |root| {
            root.draw(&Text::new(
            format!(
                "{}: each agent's crop of its last observed frame (frame {}), turned with its heading",
                scene.name,
                scene.norm.frames[w.start + obs - 1]
            ),
            (8, 8),
            ("sans-serif", 15),
        ))
        .map_err(s)?;
            let frame = image::RgbImage::from_raw(64, 64, image.clone()).ok_or("frame size")?;
            let shown =
                image::imageops::resize(&frame, big, big, image::imageops::FilterType::Nearest);
            if let Some(el) =
                BitMapElement::with_owned_buffer((0, 36), (big, big), shown.into_raw())
            {
                root.draw(&el).map_err(s)?;
            }
            // (row, col) in normalised pixels to the shown frame's (x, y).
            let at = |p: [f64; 2]| ((p[1] * big as f64) as i32, 36 + (p[0] * big as f64) as i32);
            for (k, (id, f)) in agents.iter().enumerate() {
                let colour = rdb_core::agent_rgb(*id);
                let colour = RGBColor(colour[0], colour[1], colour[2]);
                let h = CROP_HALF;
                let corners = [[-h, -h], [h, -h], [h, h], [-h, h], [-h, -h]];
                let outline: Vec<(i32, i32)> = corners.iter().map(|&c| at(f.to_world(c))).collect();
                root.draw(&PathElement::new(outline, colour.stroke_width(2)))
                    .map_err(s)?;
                let ahead = vec![at(f.to_world([0.0, 0.0])), at(f.to_world([h, 0.0]))];
                root.draw(&PathElement::new(ahead, colour.stroke_width(3)))
                    .map_err(s)?;
                let crop = rdb_core::agent_crop(image, &background, f);
                let n = CROP_SIDE * CROP_SIDE;
                let y = 36 + k as i32 * (big as i32 / 6);
                for (c, part) in [&crop[..n], &crop[n..]].into_iter().enumerate() {
                    let img = crop_tile(part, c == 1);
                    let side = (big / 6 - 8).min(cell);
                    let scaled = image::imageops::resize(
                        &img,
                        side,
                        side,
                        image::imageops::FilterType::Nearest,
                    );
                    let x = panel_x + 40 + c as i32 * (cell as i32 + 10);
                    if let Some(el) =
                        BitMapElement::with_owned_buffer((x, y), (side, side), scaled.into_raw())
                    {
                        root.draw(&el).map_err(s)?;
                    }
                }
                root.draw(&Rectangle::new(
                    [(panel_x, y + 8), (panel_x + 24, y + 32)],
                    colour.filled(),
                ))
                .map_err(s)?;
            }
            root.draw(&Text::new(
                "brightness      foreground".to_string(),
                (panel_x + 40, big as i32 + 42),
                ("sans-serif", 14),
            ))
            .map_err(s)?;
            Ok(())
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn losses_draws_every_stage_with_a_loss_curve() {
        let dir = tempfile::tempdir().unwrap();
        let stage = |name: &str, losses: &[f64]| (name.to_string(), losses.to_vec());
        let stages = [
            stage("r", &[400.0, 55.0, 35.0, 30.0]),
            stage("r_adapt", &[750.0, 280.0]),
            stage("b", &[1.7, 1.0, 0.9, 0.85, 0.8, 0.74]),
            stage("d_adapt", &[]),
        ];
        let png_path = dir.path().join("losses.png");
        losses(&png_path, "test", &stages).unwrap();
        let image = image::open(&png_path).unwrap();
        // Four columns at most, one row here.
        assert_eq!((image.width(), image.height()), (3 * 330, 260 + 30));
    }
}
