//! Review logs: the scene log, plus every model's predictions and scores and
//! what R and D see, so that a person scrubs one file in Foxglove or Rerun.

use std::path::Path;

use burn::prelude::*;
use foxglove::messages::{
    CameraCalibration, Color, ImageAnnotations, LinePrimitive, PackedElementField, Point2, Point3,
    PointCloud, PointsAnnotation, Pose, Quaternion, RawImage, SceneEntity, SceneUpdate, Timestamp,
    Vector3, line_primitive, packed_element_field, points_annotation,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rdb_core::TrainConfig;
use rdb_core::{MetricsKind, MetricsMessage, Prediction, topics};
use rdb_eval::{Accumulator, Forecast, Pick, Protocol, Score, Window};
use rdb_log::{ChannelId, McapFile, McapRecording};
use rdb_models::MdnRnn;
use rdb_models::TrainedFold;

use crate::scene::EvalScene;
use crate::{Result, spread_floor};

fn stamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn rgba(c: [u8; 3], a: f64) -> Color {
    Color {
        r: f64::from(c[0]) / 255.0,
        g: f64::from(c[1]) / 255.0,
        b: f64::from(c[2]) / 255.0,
        a,
    }
}

/// Colours of the parts of a prediction.
const OBSERVED: [u8; 3] = [255, 255, 255];
const TRUTH: [u8; 3] = [40, 220, 90];
const SAMPLE: [u8; 3] = [250, 170, 40];
const MEAN: [u8; 3] = [230, 40, 60];

/// Rounds coordinates for the log: 6 decimals of normalised pixels (the
/// paper protocol scores at 4), 0.1 mm in meters.
fn round(protocol: Protocol, p: [f64; 2]) -> [f64; 2] {
    let scale = match protocol {
        Protocol::Paper | Protocol::Robot => 1e6,
        Protocol::Benchmark => 1e4,
    };
    p.map(|v| (v * scale).round() / scale)
}

impl EvalScene {
    /// A point in protocol coordinates as image (row, col) pixels.
    fn to_pixel(&self, p: [f64; 2]) -> Option<(f64, f64)> {
        match self.protocol {
            Protocol::Paper | Protocol::Robot => Some((
                p[0] * f64::from(self.meta.height),
                p[1] * f64::from(self.meta.width),
            )),
            Protocol::Benchmark => self
                .meta
                .homography
                .as_ref()
                .map(|h| h.world_to_pixel(p[0], p[1])),
        }
    }

    /// A point in protocol coordinates on the ground plane (meters), if the scene has one.
    fn to_ground(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        match self.protocol {
            Protocol::Benchmark => Some(p),
            Protocol::Paper | Protocol::Robot => self.meta.homography.as_ref().map(|h| {
                let (x, y) = h.pixel_to_world(
                    p[0] * f64::from(self.meta.height),
                    p[1] * f64::from(self.meta.width),
                );
                [x, y]
            }),
        }
    }
}

struct Channels {
    json: ChannelId,
    overlay: ChannelId,
    world: Option<ChannelId>,
    points: ChannelId,
    image: ChannelId,
}

impl Channels {
    fn add(file: &mut McapFile, model: &str, has_ground: bool) -> Result<Self> {
        Ok(Self {
            json: file.add_json_channel(
                &topics::prediction(model),
                "rdb.Prediction",
                rdb_log::PREDICTION_SCHEMA,
            )?,
            overlay: file
                .add_foxglove_channel::<ImageAnnotations>(&topics::prediction_overlay(model))?,
            world: if has_ground {
                Some(file.add_foxglove_channel::<SceneUpdate>(&topics::prediction_world(model))?)
            } else {
                None
            },
            points: file.add_foxglove_channel::<PointCloud>(&topics::prediction_points(model))?,
            image: file.add_foxglove_channel::<PointCloud>(&topics::prediction_on_camera(model))?,
        })
    }
}

/// Writes the review log `path`: the scene log, every model's predictions
/// and metrics, and the frame channels (R's and D's views from `models`).
pub(crate) fn write(
    path: &Path,
    scene: &EvalScene,
    windows: &[Window],
    by_model: &[(&str, Vec<Vec<Forecast>>)],
    models: &TrainedFold,
    config: &TrainConfig,
) -> Result<()> {
    let mut file = McapFile::create(path)?;
    file.copy_from(&McapRecording::open(&scene.log)?)?;
    write_calibration(&mut file, scene)?;
    let has_ground = scene.to_ground([0.5, 0.5]).is_some();
    let channels = by_model
        .iter()
        .map(|(model, _)| Channels::add(&mut file, model, has_ground))
        .collect::<Result<Vec<_>>>()?;
    let metrics = file.add_json_channel(topics::METRICS, "rdb.Metrics", rdb_log::METRICS_SCHEMA)?;
    for ((model, forecasts), ch) in by_model.iter().zip(&channels) {
        let mut running = Accumulator::default();
        for (w, fs) in windows.iter().zip(forecasts) {
            let t = scene.timestamps[w.start + scene.protocol.observe() - 1];
            write_window(&mut file, scene, model, w, fs, ch, t)?;
            let one = std::slice::from_ref(fs);
            if let Some(msg) = window_metrics(scene.protocol, model, w, one, &mut running) {
                file.write_json(metrics, t, &msg)?;
            }
        }
        if let Some(r) = running.finish() {
            let end = scene.timestamps.last().copied().unwrap_or(0);
            let msg = metrics_message(MetricsKind::Summary, scene.protocol, model, None, &r, None);
            file.write_json(metrics, end, &msg)?;
        }
    }
    write_frames(&mut file, scene, models, config)?;
    file.finish()?;
    Ok(())
}

/// The camera as a pinhole whose focal length is the image width and whose
/// principal point is the image centre: the points of
/// `/camera/prediction/<model>` (pixels at unit depth) then project onto the
/// camera image in viewers that draw 3D points through a calibration, as
/// Rerun's 2D views do with a pinhole. Written once, at the log's first time.
fn write_calibration(file: &mut McapFile, scene: &EvalScene) -> Result<()> {
    let (f, cx, cy) = pinhole(scene);
    let t = scene.timestamps.first().copied().unwrap_or(0);
    let ch = file.add_foxglove_channel::<CameraCalibration>(topics::CAMERA_CALIBRATION)?;
    let msg = CameraCalibration {
        timestamp: Some(stamp(t)),
        frame_id: topics::CAMERA_FRAME_ID.to_string(),
        width: scene.meta.width,
        height: scene.meta.height,
        distortion_model: String::new(),
        d: Vec::new(),
        k: vec![f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    };
    file.write_foxglove(ch, t, &msg)?;
    Ok(())
}

/// One agent's prediction as the `rdb.Prediction` message.
fn prediction_message(
    protocol: Protocol,
    model: &str,
    w: &Window,
    a: &rdb_eval::AgentWindow,
    f: &Forecast,
) -> Prediction {
    let round_all = |ps: &[[f64; 2]]| ps.iter().map(|p| round(protocol, *p)).collect();
    Prediction {
        protocol,
        model: model.to_string(),
        window_start: w.start_frame,
        agent: a.id,
        observed: a
            .observed
            .iter()
            .map(|p| p.map(|p| round(protocol, p)))
            .collect(),
        truth: a
            .truth
            .iter()
            .map(|p| p.map(|p| round(protocol, p)))
            .collect(),
        horizons: w.horizons.clone(),
        samples: f.samples.iter().map(|s| round_all(s)).collect(),
        mean: round_all(&f.mean),
        sigma: f
            .gaussians
            .iter()
            .map(|g| g.sigma.map(|s| (s * 1e6).round() / 1e6))
            .collect(),
        rho: f
            .gaussians
            .iter()
            .map(|g| (g.rho * 1e6).round() / 1e6)
            .collect(),
    }
}

/// The drawn paths of one agent's prediction: observed, truth, each sample, the mean.
fn strokes(a: &rdb_eval::AgentWindow, f: &Forecast) -> Vec<Stroke> {
    let observed: Vec<[f64; 2]> = a.observed.iter().flatten().copied().collect();
    let truth: Vec<[f64; 2]> = a.truth.iter().flatten().copied().collect();
    std::iter::once(Stroke::new(observed.clone(), OBSERVED, 1.0, 2.0))
        .chain(std::iter::once(Stroke::new(truth, TRUTH, 1.0, 2.0)))
        .chain(
            f.samples
                .iter()
                .map(|s| Stroke::new(with_start(&observed, s), SAMPLE, 0.35, 1.0)),
        )
        .chain(std::iter::once(Stroke::new(
            with_start(&observed, &f.mean),
            MEAN,
            1.0,
            3.0,
        )))
        .collect()
}

/// What one window draws, gathered over its agents.
#[derive(Default)]
struct Drawing {
    overlay: ImageAnnotations,
    ground_lines: Vec<LinePrimitive>,
    /// Truth, samples and mean (not the observed path), with their colours.
    cloud: Vec<([f64; 2], [u8; 3])>,
}

impl Drawing {
    fn add(&mut self, scene: &EvalScene, t: u64, strokes: &[Stroke]) {
        for s in strokes {
            let pixels: Vec<Point2> = s
                .line
                .iter()
                .filter_map(|p| scene.to_pixel(*p))
                .map(|(row, col)| Point2 { x: col, y: row })
                .collect();
            if pixels.len() > 1 {
                self.overlay.points.push(PointsAnnotation {
                    timestamp: Some(stamp(t)),
                    r#type: points_annotation::Type::LineStrip as i32,
                    points: pixels,
                    outline_color: Some(rgba(s.colour, s.alpha)),
                    thickness: s.thickness,
                    ..Default::default()
                });
            }
            let ground: Vec<Point3> = s
                .line
                .iter()
                .filter_map(|p| scene.to_ground(*p))
                .map(|g| Point3 {
                    x: g[0],
                    y: g[1],
                    z: 0.05,
                })
                .collect();
            if ground.len() > 1 {
                self.ground_lines.push(LinePrimitive {
                    r#type: line_primitive::Type::LineStrip as i32,
                    pose: Some(identity()),
                    thickness: s.thickness * 0.02,
                    scale_invariant: false,
                    points: ground,
                    color: Some(rgba(s.colour, s.alpha)),
                    ..Default::default()
                });
            }
        }
        for s in strokes.iter().skip(1) {
            self.cloud.extend(s.line.iter().map(|p| (*p, s.colour)));
        }
    }
}

/// One window of one model: each agent's message, then what the window draws.
fn write_window(
    file: &mut McapFile,
    scene: &EvalScene,
    model: &str,
    w: &Window,
    fs: &[Forecast],
    ch: &Channels,
    t: u64,
) -> Result<()> {
    let mut drawing = Drawing::default();
    for (a, f) in w.agents.iter().zip(fs) {
        file.write_json(
            ch.json,
            t,
            &prediction_message(scene.protocol, model, w, a, f),
        )?;
        drawing.add(scene, t, &strokes(a, f));
    }
    file.write_foxglove(ch.overlay, t, &drawing.overlay)?;
    if let Some(world) = ch.world {
        let update = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![SceneEntity {
                timestamp: Some(stamp(t)),
                frame_id: topics::WORLD_FRAME_ID.to_string(),
                id: format!("prediction/{model}"),
                lines: drawing.ground_lines,
                ..Default::default()
            }],
        };
        file.write_foxglove(world, t, &update)?;
    }
    file.write_foxglove(ch.points, t, &point_cloud(scene, t, &drawing.cloud))?;
    file.write_foxglove(ch.image, t, &image_cloud(scene, t, &drawing.cloud))?;
    Ok(())
}

/// The window's own score and the running score of the log so far, at the
/// protocol's longest horizon (none for a window that does not reach it);
/// `forecasts` is the window's one list of forecasts.
fn window_metrics(
    protocol: Protocol,
    model: &str,
    w: &Window,
    forecasts: &[Vec<Forecast>],
    running: &mut Accumulator,
) -> Option<MetricsMessage> {
    let horizon = protocol.max_horizon();
    if !w.horizons.contains(&horizon) {
        return None;
    }
    let mut one = Accumulator::default();
    let scored = rdb_eval::window_scores(
        protocol,
        std::slice::from_ref(w),
        forecasts,
        horizon,
        Pick::First,
        spread_floor(protocol),
    );
    for ws in &scored {
        one.add(protocol, ws, horizon);
        running.add(protocol, ws, horizon);
    }
    let (s, r) = (one.finish()?, running.finish()?);
    Some(metrics_message(
        MetricsKind::Window,
        protocol,
        model,
        Some(w.start_frame),
        &s,
        Some(&r),
    ))
}

/// A `/metrics` message: `score`, and for a window the running score `running`.
fn metrics_message(
    kind: MetricsKind,
    protocol: Protocol,
    model: &str,
    window_start: Option<i64>,
    score: &Score,
    running: Option<&Score>,
) -> MetricsMessage {
    let counts = running.unwrap_or(score);
    MetricsMessage {
        kind,
        protocol,
        model: model.to_string(),
        horizon: protocol.max_horizon(),
        window_start,
        ade: score.ade,
        fde: score.fde,
        running_ade: running.map(|r| r.ade),
        running_fde: running.map(|r| r.fde),
        windows: counts.windows,
        agents: counts.agents,
    }
}

/// One drawn path of a prediction: its points, colour, opacity and width.
struct Stroke {
    line: Vec<[f64; 2]>,
    colour: [u8; 3],
    alpha: f64,
    thickness: f64,
}

impl Stroke {
    fn new(line: Vec<[f64; 2]>, colour: [u8; 3], alpha: f64, thickness: f64) -> Self {
        Self {
            line,
            colour,
            alpha,
            thickness,
        }
    }
}

/// A predicted path drawn from the last observed position.
fn with_start(observed: &[[f64; 2]], path: &[[f64; 2]]) -> Vec<[f64; 2]> {
    observed
        .last()
        .into_iter()
        .copied()
        .chain(path.iter().copied())
        .collect()
}

fn identity() -> Pose {
    Pose {
        position: Some(Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

/// Truth, samples and mean as coloured points: on the ground plane where the
/// scene has one, else in image pixels (x = column, y = row).
fn point_cloud(scene: &EvalScene, t: u64, points: &[([f64; 2], [u8; 3])]) -> PointCloud {
    let ground = scene.to_ground([0.5, 0.5]).is_some();
    let frame_id = if ground {
        topics::WORLD_FRAME_ID
    } else {
        topics::CAMERA_FRAME_ID
    };
    let placed: Vec<([f32; 3], [u8; 3])> = points
        .iter()
        .filter_map(|(p, colour)| {
            let g = if ground {
                scene.to_ground(*p)?
            } else {
                let (r, c) = scene.to_pixel(*p)?;
                [c, r]
            };
            Some(([g[0] as f32, g[1] as f32, 0.0], *colour))
        })
        .collect();
    packed_cloud(t, frame_id, &placed)
}

/// The pinhole of the review log's camera: focal length (the image width)
/// and principal point (the image centre), in pixels.
fn pinhole(scene: &EvalScene) -> (f64, f64, f64) {
    let (w, h) = (f64::from(scene.meta.width), f64::from(scene.meta.height));
    (w, w / 2.0, h / 2.0)
}

/// A `foxglove.PointCloud` of coloured points (x, y, z as f32, RGBA bytes).
fn packed_cloud(t: u64, frame_id: &str, points: &[([f32; 3], [u8; 3])]) -> PointCloud {
    let mut data = Vec::with_capacity(points.len() * 16);
    for (xyz, colour) in points {
        for v in xyz {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&[colour[0], colour[1], colour[2], 255]);
    }
    let field =
        |name: &str, offset: u32, ty: packed_element_field::NumericType| PackedElementField {
            name: name.to_string(),
            offset,
            r#type: ty as i32,
        };
    use packed_element_field::NumericType::{Float32, Uint8};
    PointCloud {
        timestamp: Some(stamp(t)),
        frame_id: frame_id.to_string(),
        pose: Some(identity()),
        point_stride: 16,
        fields: vec![
            field("x", 0, Float32),
            field("y", 4, Float32),
            field("z", 8, Float32),
            field("red", 12, Uint8),
            field("green", 13, Uint8),
            field("blue", 14, Uint8),
            field("alpha", 15, Uint8),
        ],
        data: data.into(),
    }
}

/// Truth, samples and mean in the camera frame at unit depth, `((col - cx)
/// / f, (row - cy) / f, 1)`, so that the pinhole of `write_calibration`
/// projects each onto its pixel.
fn image_cloud(scene: &EvalScene, t: u64, points: &[([f64; 2], [u8; 3])]) -> PointCloud {
    let (f, cx, cy) = pinhole(scene);
    let on_camera: Vec<([f32; 3], [u8; 3])> = points
        .iter()
        .filter_map(|(p, colour)| {
            let (row, col) = scene.to_pixel(*p)?;
            Some((
                [((col - cx) / f) as f32, ((row - cy) / f) as f32, 1.0],
                *colour,
            ))
        })
        .collect();
    packed_cloud(t, topics::CAMERA_FRAME_ID, &on_camera)
}

fn raw_image(t: u64, rgb: Vec<u8>) -> RawImage {
    RawImage {
        timestamp: Some(stamp(t)),
        frame_id: topics::CAMERA_FRAME_ID.to_string(),
        width: 64,
        height: 64,
        encoding: "rgb8".to_string(),
        step: 64 * 3,
        data: rgb.into(),
    }
}

/// `[n, 3, 64, 64]` in [0, 1] to HWC bytes per image.
pub(crate) fn images_of(t: Tensor<4>) -> Result<Vec<Vec<u8>>> {
    let [n, _, h, w] = t.dims();
    let v = rdb_models::host_floats(t)?;
    let plane = h * w;
    Ok((0..n)
        .map(|i| {
            let img = &v[i * 3 * plane..(i + 1) * 3 * plane];
            let mut out = vec![0u8; 3 * plane];
            for p in 0..plane {
                for c in 0..3 {
                    out[p * 3 + c] = (img[c * plane + p].clamp(0.0, 1.0) * 255.0).round() as u8;
                }
            }
            out
        })
        .collect())
}

/// What R and D make of a scene's frames, as RGB8 64x64 images.
pub(crate) struct FrameViews {
    /// R's reconstruction of each frame.
    pub(crate) reconstructions: Vec<Vec<u8>>,
    /// D's imagined next frame after each frame (none before D has observed enough).
    pub(crate) imagined: Vec<Option<Vec<u8>>>,
}

/// R's reconstruction of every frame, and D's imagined next frame after
/// observing the last `observe` frames with their agents.
pub(crate) fn reconstructions_and_imagined(
    scene: &EvalScene,
    models: &TrainedFold,
    config: &TrainConfig,
    frames: &[usize],
) -> Result<FrameViews> {
    let device = rdb_models::cpu_device();
    let latent = scene.latents.first().map_or(0, Vec::len);
    let obs = 4;
    let width = config.max_agents * 3;
    let mut recon = Vec::new();
    let mut imagined = Vec::new();
    let mut noise = ChaCha8Rng::seed_from_u64(config.seed);
    for chunk in frames.chunks(64) {
        let z: Vec<f32> = chunk
            .iter()
            .flat_map(|&t| scene.latents[t].clone())
            .collect();
        let zt = Tensor::<2>::from_data(TensorData::new(z, [chunk.len(), latent]), &device);
        recon.extend(images_of(models.r.decode(zt))?);
        let ready: Vec<usize> = chunk.iter().copied().filter(|&t| t + 1 >= obs).collect();
        let mut zs = Vec::new();
        let mut agents = vec![0f32; ready.len() * obs * width];
        for (i, &t) in ready.iter().enumerate() {
            for (k, f) in (t + 1 - obs..=t).enumerate() {
                zs.extend_from_slice(&scene.latents[f]);
                let a = crate::predict::frame_agents(&scene.norm, f);
                let off = (i * obs + k) * width;
                crate::predict::d_condition(
                    &a,
                    config.max_agents,
                    models.d_noise.then_some(&mut noise),
                    &mut agents[off..off + width],
                );
            }
        }
        let mut dreams = Vec::new();
        if !ready.is_empty() {
            let b = ready.len();
            let (out, _, _) = models.d.forward(
                Tensor::from_data(TensorData::new(zs, [b, obs, latent]), &device),
                Tensor::from_data(TensorData::new(agents, [b, obs, width]), &device),
                None,
            );
            let last = MdnRnn::sample(
                &crate::predict::last_step_of(&out, obs),
                1e-6,
                Tensor::zeros([b, 1, latent], &device).add_scalar(0.5),
                Tensor::zeros([b, 1, latent], &device),
            );
            dreams = images_of(models.r.decode(last.reshape([b, latent])))?;
        }
        let mut it = dreams.into_iter();
        for &t in chunk {
            imagined.push(if t + 1 >= obs { it.next() } else { None });
        }
    }
    Ok(FrameViews {
        reconstructions: recon,
        imagined,
    })
}

fn write_frames(
    file: &mut McapFile,
    scene: &EvalScene,
    models: &TrainedFold,
    config: &TrainConfig,
) -> Result<()> {
    let clahe = file.add_foxglove_channel::<RawImage>(topics::FRAMES_CLAHE)?;
    let recon_ch = file.add_foxglove_channel::<RawImage>(topics::R_RECONSTRUCTION)?;
    let dream_ch = file.add_foxglove_channel::<RawImage>(topics::D_IMAGINED)?;
    let all: Vec<usize> = (0..scene.images.len()).collect();
    let FrameViews {
        reconstructions: recon,
        imagined,
    } = reconstructions_and_imagined(scene, models, config, &all)?;
    for (t, img) in scene.images.iter().enumerate() {
        let ns = scene.timestamps[t];
        file.write_foxglove(clahe, ns, &raw_image(ns, img.clone()))?;
        file.write_foxglove(recon_ch, ns, &raw_image(ns, recon[t].clone()))?;
        // D's dream of frame t + 1 is shown beside frame t + 1.
        if let (Some(Some(dream)), Some(&next)) = (imagined.get(t), scene.timestamps.get(t + 1)) {
            file.write_foxglove(dream_ch, next, &raw_image(next, dream.clone()))?;
        }
    }
    Ok(())
}
