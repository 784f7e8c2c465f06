//! A simulator of the RDB paper's tabletop task, whose data was never published.
//!
//! A top-down camera looks at a table with five coloured gears. A gripper
//! visits the gears in a fixed colour order, hovering over each for a few
//! steps and hiding it. In the paper's layouts four configurations place the
//! gears so that the visiting order runs clockwise around the table, the
//! fifth anticlockwise; the untied layouts ([`Layouts::Untied`]) train on
//! orders that turn both ways, so that colour order and turning direction
//! come apart, and the drawn layouts ([`Layouts::Drawn`]) on sixteen (or
//! [`SimConfig::drawn`]) such orders drawn from the seed. Those two families
//! also write a validation configuration ([`Part::Validation`]), of the
//! test's kind on a ring of its own, to choose settings on.
//! Each configuration is written as the MCAP recording a robot logger would
//! produce: a camera channel of `foxglove.RawImage` and a gripper position
//! channel in pixels. Everything is drawn from the seed: same seed, same bytes.

use std::collections::BTreeMap;
use std::f64::consts::TAU;
use std::path::{Path, PathBuf};

use foxglove::messages::{RawImage, Timestamp};
use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_line_segment_mut};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use rdb_log::{GRIPPER_POSITION_SCHEMA, McapFile};
use serde::Serialize;

/// Camera topic of the simulated recordings.
pub const CAMERA_TOPIC: &str = "/overhead_camera/image";
/// Gripper position topic of the simulated recordings.
pub const POSITION_TOPIC: &str = "/gripper/position";

/// The gear colours, in the order the gripper visits them.
pub const GEAR_COLORS: [[u8; 3]; 5] = [
    [220, 40, 40],  // red
    [240, 200, 30], // yellow
    [40, 170, 60],  // green
    [40, 90, 220],  // blue
    [160, 60, 190], // purple
];

/// Which family of table layouts the configurations come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Layouts {
    /// The paper's: four configurations whose colour order runs clockwise
    /// round the ring of gears (`cw1`..`cw4`, training), one anticlockwise
    /// (`acw`, test). In training, "the next gear clockwise" and "the next
    /// gear in colour order" are always the same gear.
    #[default]
    Paper,
    /// Training configurations whose colour order turns clockwise at some
    /// steps and anticlockwise (or across the ring) at others
    /// (`untied1`..`untied4`), and a test configuration anticlockwise all
    /// the way round (`untied_acw`), as the paper's: only the colour rule
    /// reaches the test.
    Untied,
    /// [`SimConfig::drawn`] training configurations whose colour orders
    /// are drawn from the seed among the mixed ones (`drawn01`..), sharing
    /// the untied family's training frames, tested on the untied family's
    /// own `untied_acw`: so many layouts that memorising each costs more
    /// than reading the colours.
    Drawn,
}

/// Training configurations of [`Layouts::Drawn`] by default.
pub const DRAWN_CONFIGURATIONS: usize = 16;

/// The most drawn training configurations.
pub const MAX_DRAWN_CONFIGURATIONS: usize = 256;

/// The rng stream of the test configuration, the same in every family so
/// that the untied and drawn families share it.
const TEST_STREAM: u64 = 4;

/// The rng stream of the validation configuration, past every training
/// stream of every family (the drawn ones end at `TEST_STREAM + 256`).
const VALIDATION_STREAM: u64 = 1 << 20;

impl Layouts {
    /// The name in the recordings' metadata and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Untied => "untied",
            Self::Drawn => "drawn",
        }
    }

    /// The ring slot of each colour of training configuration `i`, in
    /// fifths of a turn anticlockwise on screen. The paper's run backwards
    /// round the ring (clockwise); the untied ones mix steps of +1, -1 and
    /// ±2 slots, each training order turning both ways; the drawn ones are
    /// any order but the two that run one way all round.
    fn slots(self, i: usize, rng: &mut ChaCha8Rng) -> [i32; 5] {
        // Negative, not 4, 3, ...: the same angles to the last bit as the
        // recordings made before the untied layouts existed.
        const PAPER_CW: [i32; 5] = [0, -1, -2, -3, -4];
        const UNTIED: [[i32; 5]; 4] = [
            [0, 2, 1, 4, 3],
            [0, 1, 3, 2, 4],
            [0, 3, 4, 2, 1],
            [0, 4, 2, 3, 1],
        ];
        match self {
            Self::Paper => PAPER_CW,
            Self::Untied => UNTIED[i],
            Self::Drawn => loop {
                let mut slots = [0, 1, 2, 3, 4];
                slots[1..].shuffle(rng);
                if slots != ACW && slots != [0, 4, 3, 2, 1] {
                    break slots;
                }
            },
        }
    }

    /// Name of training configuration `i`.
    fn training_name(self, i: usize) -> String {
        match self {
            Self::Paper => format!("cw{}", i + 1),
            Self::Untied => format!("untied{}", i + 1),
            Self::Drawn => format!("drawn{:02}", i + 1),
        }
    }

    /// The family whose test configuration this one tests on, and its name.
    fn test(self) -> (Self, &'static str) {
        match self {
            Self::Paper => (Self::Paper, "acw"),
            Self::Untied | Self::Drawn => (Self::Untied, "untied_acw"),
        }
    }

    /// The family whose validation configuration this one writes, and its
    /// name: the untied and drawn families share one, as they share the
    /// test; the paper's has none, as the paper's experiment had none.
    fn validation(self) -> Option<(Self, &'static str)> {
        match self {
            Self::Paper => None,
            Self::Untied | Self::Drawn => Some((Self::Untied, "untied_val")),
        }
    }
}

/// What a configuration is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Part {
    /// Trained on.
    Training,
    /// Never trained on; settings are chosen on it, so that nothing is
    /// chosen on the test. Of the test's kind (anticlockwise all the way
    /// round) on a ring of its own.
    Validation,
    /// Scored.
    Test,
}

impl Part {
    /// The name in `rdb simulate`'s table.
    pub fn name(self) -> &'static str {
        match self {
            Self::Training => "training",
            Self::Validation => "validation",
            Self::Test => "test",
        }
    }
}

/// Every test configuration's slots: anticlockwise all the way round.
const ACW: [i32; 5] = [0, 1, 2, 3, 4];

impl std::str::FromStr for Layouts {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(Self::Paper),
            "untied" => Ok(Self::Untied),
            "drawn" => Ok(Self::Drawn),
            other => Err(format!(
                "layouts {other:?}: expected paper, untied or drawn"
            )),
        }
    }
}

/// Knobs of the simulation.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// Seed of every random draw.
    pub seed: u64,
    /// Frames of the test configuration, and by default of the training
    /// ones together divided by four (the paper's and the untied families'
    /// four training configurations have this many each).
    pub frames: usize,
    /// Frames the training configurations share, when not four times
    /// `frames`: more drawn layouts need more frames for as many windows.
    pub training_frames: Option<usize>,
    /// Side of the square camera image in pixels.
    pub size: u32,
    /// Camera rate.
    pub fps: f64,
    /// Steps the gripper hovers over each gear.
    pub hover_steps: usize,
    /// Gripper speed between gears, pixels per step.
    pub speed: f64,
    /// The family of table layouts.
    pub layouts: Layouts,
    /// Training configurations of [`Layouts::Drawn`], 1 to
    /// [`MAX_DRAWN_CONFIGURATIONS`]; the other families have four.
    pub drawn: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 7,
            frames: 1000,
            training_frames: None,
            size: 128,
            fps: 10.0,
            hover_steps: 6,
            speed: 3.5,
            layouts: Layouts::Paper,
            drawn: DRAWN_CONFIGURATIONS,
        }
    }
}

/// Why a simulation could not run.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The drawn family asks for no layouts or more than it can place.
    #[error("{0} drawn layouts: expected 1 to {MAX_DRAWN_CONFIGURATIONS}")]
    Drawn(usize),
    /// Fewer training frames than training configurations to share them.
    #[error(
        "{frames} training frames cannot be shared by {configurations} configurations: give it more training frames"
    )]
    TrainingFrames {
        /// The training frames.
        frames: usize,
        /// The configurations that share them.
        configurations: usize,
    },
    /// A recording could not be written.
    #[error(transparent)]
    Log(#[from] rdb_log::Error),
}

impl SimConfig {
    /// Whether the family's layouts can be drawn and each given frames.
    pub fn check(&self) -> Result<(), Error> {
        if self.layouts == Layouts::Drawn && !(1..=MAX_DRAWN_CONFIGURATIONS).contains(&self.drawn) {
            return Err(Error::Drawn(self.drawn));
        }
        let (frames, configurations) = (self.training_frames(), self.training_configurations());
        if frames < configurations {
            return Err(Error::TrainingFrames {
                frames,
                configurations,
            });
        }
        Ok(())
    }

    /// Frames the training configurations share.
    pub fn training_frames(&self) -> usize {
        self.training_frames.unwrap_or(4 * self.frames)
    }

    /// How many training configurations the family has.
    pub fn training_configurations(&self) -> usize {
        match self.layouts {
            Layouts::Paper | Layouts::Untied => 4,
            Layouts::Drawn => self.drawn,
        }
    }
}

/// One table layout.
#[derive(Debug, Clone, Serialize)]
pub struct Configuration {
    /// Recording name (`cw1`..`cw4`, `acw`; `untied1`..`untied4`,
    /// `untied_acw`; `drawn01`..).
    pub name: String,
    /// The family whose recording this is, in its metadata.
    pub layouts: Layouts,
    /// Training, validation or test.
    pub part: Part,
    /// Frames of its recording.
    pub frames: usize,
    /// Gear centres (row, col) in visiting order.
    pub gears: [(f64, f64); 5],
}

/// A family's configurations, training ones first, then the validation
/// one if the family has it, the test one last: the gears on a jittered
/// ring, each colour at its slot of [`Layouts`].
pub fn configurations(sim: &SimConfig) -> Vec<Configuration> {
    let n = sim.training_configurations();
    // The drawn family's streams start after the test's, so that no training
    // configuration shares the test's ring.
    let first = match sim.layouts {
        Layouts::Drawn => TEST_STREAM + 1,
        Layouts::Paper | Layouts::Untied => 0,
    };
    let mut configs: Vec<Configuration> = (0..n)
        .map(|i| {
            let mut rng = stream_rng(sim, first + i as u64);
            let slots = sim.layouts.slots(i, &mut rng);
            Configuration {
                name: sim.layouts.training_name(i),
                layouts: sim.layouts,
                part: Part::Training,
                frames: sim.training_frames() / n,
                gears: ring(sim, slots, &mut rng),
            }
        })
        .collect();
    let held_out = sim
        .layouts
        .validation()
        .map(|v| (v, Part::Validation, VALIDATION_STREAM))
        .into_iter()
        .chain([(sim.layouts.test(), Part::Test, TEST_STREAM)]);
    for ((family, name), part, stream) in held_out {
        let mut rng = stream_rng(sim, stream);
        configs.push(Configuration {
            name: name.to_string(),
            layouts: family,
            part,
            frames: sim.frames,
            gears: ring(sim, ACW, &mut rng),
        });
    }
    configs
}

fn stream_rng(sim: &SimConfig, stream: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(sim.seed.wrapping_mul(1_000_003).wrapping_add(stream))
}

/// The gear centres of a ring whose colours sit at `slots`.
fn ring(sim: &SimConfig, slots: [i32; 5], rng: &mut ChaCha8Rng) -> [(f64, f64); 5] {
    let c = f64::from(sim.size) / 2.0;
    let phase = rng.random::<f64>() * TAU;
    std::array::from_fn(|k| {
        // Screen angle: increasing phi turns anticlockwise (row grows downwards).
        let phi = phase + TAU / 5.0 * f64::from(slots[k]) + (rng.random::<f64>() - 0.5) * 0.35;
        let r = c * (0.58 + (rng.random::<f64>() - 0.5) * 0.12);
        (c - r * phi.sin(), c + r * phi.cos())
    })
}

/// The gear reached first from gear `k` turning round the table centre,
/// clockwise on screen or not, told from the gears' positions alone.
fn next_round(config: &Configuration, k: usize, clockwise: bool, size: u32) -> usize {
    let c = f64::from(size) / 2.0;
    let angle = |&(row, col): &(f64, f64)| (c - row).atan2(col - c);
    let from = angle(&config.gears[k]);
    // Anticlockwise on screen is increasing angle.
    let turn = |j: usize| {
        let d = angle(&config.gears[j]) - from;
        if clockwise { -d } else { d }.rem_euclid(TAU)
    };
    (0..5)
        .filter(|&j| j != k)
        .min_by(|&a, &b| turn(a).total_cmp(&turn(b)))
        .unwrap_or(k)
}

/// How the colour order turns round the table: `clockwise` or
/// `anticlockwise` at every step, else `mixed`.
pub fn order(config: &Configuration, size: u32) -> &'static str {
    let all = |cw: bool| (0..5).all(|k| next_round(config, k, cw, size) == (k + 1) % 5);
    if all(true) {
        "clockwise"
    } else if all(false) {
        "anticlockwise"
    } else {
        "mixed"
    }
}

/// Of the colour-order transitions of the training configurations, the
/// share whose next gear in colour order is not the next gear clockwise,
/// told from the gears' positions alone: 0 for the paper's layouts, where
/// no training window can tell the colour rule from the turning direction.
pub fn untied_share(configs: &[Configuration], size: u32) -> f64 {
    let training: Vec<&Configuration> = configs
        .iter()
        .filter(|c| c.part == Part::Training)
        .collect();
    let differ: usize = training
        .iter()
        .map(|c| {
            (0..5)
                .filter(|&k| next_round(c, k, true, size) != (k + 1) % 5)
                .count()
        })
        .sum();
    differ as f64 / (5 * training.len()).max(1) as f64
}

/// The gripper's path: glide to the next gear in colour order, hover, repeat.
pub fn gripper_path(
    config: &Configuration,
    sim: &SimConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<(f64, f64)> {
    let mut path = Vec::with_capacity(config.frames);
    let mut at = 0usize;
    let noise = |rng: &mut ChaCha8Rng| (rng.random::<f64>() - 0.5) * 0.6;
    while path.len() < config.frames {
        let (r0, c0) = config.gears[at];
        for _ in 0..sim.hover_steps {
            path.push((r0 + noise(rng), c0 + noise(rng)));
        }
        let next = (at + 1) % 5;
        let (r1, c1) = config.gears[next];
        let dist = ((r1 - r0).powi(2) + (c1 - c0).powi(2)).sqrt();
        let steps = (dist / sim.speed).ceil().max(2.0) as usize;
        for s in 1..steps {
            // Smoothstep: the arm accelerates away and slows down over the target.
            let t = s as f64 / steps as f64;
            let e = t * t * (3.0 - 2.0 * t);
            path.push((
                r0 + e * (r1 - r0) + noise(rng),
                c0 + e * (c1 - c0) + noise(rng),
            ));
        }
        at = next;
    }
    path.truncate(config.frames);
    path
}

/// A fixed wood-grain table texture, drawn from the seed.
fn table(sim: &SimConfig) -> RgbImage {
    let mut rng = ChaCha8Rng::seed_from_u64(sim.seed ^ 0x7ab1e);
    let grain: Vec<f64> = (0..sim.size).map(|_| rng.random::<f64>() * 14.0).collect();
    RgbImage::from_fn(sim.size, sim.size, |x, y| {
        let g = grain[y as usize] + ((f64::from(x) * 0.21 + f64::from(y) * 0.05).sin() * 4.0);
        Rgb([
            (165.0 + g) as u8,
            (125.0 + g * 0.8) as u8,
            (85.0 + g * 0.5) as u8,
        ])
    })
}

fn draw_gear(img: &mut RgbImage, (row, col): (f64, f64), color: [u8; 3], radius: f64) {
    let (cx, cy) = (col.round() as i32, row.round() as i32);
    for t in 0..8 {
        let a = TAU * f64::from(t) / 8.0;
        let tooth = (
            (col + radius * a.cos()).round() as i32,
            (row + radius * a.sin()).round() as i32,
        );
        draw_filled_circle_mut(img, tooth, (radius * 0.28).round() as i32, Rgb(color));
    }
    draw_filled_circle_mut(img, (cx, cy), (radius * 0.85).round() as i32, Rgb(color));
    draw_filled_circle_mut(
        img,
        (cx, cy),
        (radius * 0.25).round() as i32,
        Rgb([60, 60, 60]),
    );
}

fn draw_gripper(img: &mut RgbImage, (row, col): (f64, f64), radius: f64) {
    let (cx, cy) = (col.round() as i32, row.round() as i32);
    // Shadow, body, then the two fingers.
    draw_filled_circle_mut(
        img,
        (cx + 2, cy + 2),
        radius.round() as i32,
        Rgb([90, 70, 50]),
    );
    draw_filled_circle_mut(img, (cx, cy), radius.round() as i32, Rgb([70, 72, 78]));
    draw_filled_circle_mut(
        img,
        (cx, cy),
        (radius * 0.55).round() as i32,
        Rgb([120, 124, 130]),
    );
    let f = radius as f32;
    for dx in [-0.45f32, 0.45] {
        let x = col as f32 + dx * f;
        draw_line_segment_mut(
            img,
            (x, row as f32 - f),
            (x, row as f32 + f),
            Rgb([230, 230, 235]),
        );
    }
}

/// The camera image at one step.
pub fn render(
    background: &RgbImage,
    config: &Configuration,
    gripper: (f64, f64),
    size: u32,
) -> RgbImage {
    let mut img = background.clone();
    let gear_r = f64::from(size) * 0.055;
    for (k, &g) in config.gears.iter().enumerate() {
        draw_gear(&mut img, g, GEAR_COLORS[k], gear_r);
    }
    // Drawn last and larger than a gear: hovering hides the gear under it.
    draw_gripper(&mut img, gripper, gear_r * 1.45);
    img
}

#[derive(Serialize)]
struct GripperPosition {
    frame: i64,
    row: f64,
    col: f64,
}

/// Writes one configuration's recording.
pub fn simulate(config: &Configuration, sim: &SimConfig, path: &Path) -> rdb_log::Result<()> {
    // Each configuration's motion noise is its own stream of the run's seed.
    let stream = config.name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    let mut rng = ChaCha8Rng::seed_from_u64(sim.seed ^ stream);
    let path_px = gripper_path(config, sim, &mut rng);
    let background = table(sim);
    let images: Vec<RgbImage> = path_px
        .par_iter()
        .map(|&g| render(&background, config, g, sim.size))
        .collect();
    let mut file = McapFile::create(path)?;
    let camera = file.add_foxglove_channel::<RawImage>(CAMERA_TOPIC)?;
    let position = file.add_json_channel(
        POSITION_TOPIC,
        "rdb.GripperPosition",
        GRIPPER_POSITION_SCHEMA,
    )?;
    let mut info = BTreeMap::new();
    info.insert("seed".to_string(), sim.seed.to_string());
    info.insert("configuration".to_string(), config.name.clone());
    info.insert("layouts".to_string(), config.layouts.name().to_string());
    info.insert(
        "gears_rowcol".to_string(),
        serde_json::to_string(&config.gears).unwrap_or_default(),
    );
    info.insert("fps".to_string(), sim.fps.to_string());
    file.write_metadata("simulation", info)?;
    for (i, (img, &(row, col))) in images.into_iter().zip(&path_px).enumerate() {
        let t = (i as f64 * 1e9 / sim.fps).round() as u64;
        let msg = RawImage {
            timestamp: Some(Timestamp::new(
                (t / 1_000_000_000) as u32,
                (t % 1_000_000_000) as u32,
            )),
            frame_id: "overhead_camera".to_string(),
            width: sim.size,
            height: sim.size,
            encoding: "rgb8".to_string(),
            step: sim.size * 3,
            data: img.into_raw().into(),
        };
        file.write_foxglove(camera, t, &msg)?;
        let pos = GripperPosition {
            frame: i as i64,
            row,
            col,
        };
        file.write_json(position, t, &pos)?;
    }
    file.finish()
}

/// Writes all the family's configurations into `dir` (`<name>.mcap`), in
/// parallel, once `sim` passes [`SimConfig::check`].
pub fn simulate_all(dir: &Path, sim: &SimConfig) -> Result<Vec<PathBuf>, Error> {
    sim.check()?;
    let configs = configurations(sim);
    let paths = configs.par_iter().map(|c| {
        let path = dir.join(format!("{}.mcap", c.name));
        simulate(c, sim, &path).map(|()| path)
    });
    Ok(paths.collect::<rdb_log::Result<_>>()?)
}

/// Every configuration's table side by side, each with one round of the
/// gripper's path drawn from gear to gear in colour order (red, yellow,
/// green, blue, purple) and the step into the first gear marked by a white
/// dot: the picture of the layouts in docs/robot.md.
pub fn layouts_picture(sim: &SimConfig) -> RgbImage {
    let configs = configurations(sim);
    let scale = 2u32;
    let side = sim.size * scale;
    let gap = 8;
    // Rows of at most six panels, the held-out configurations last.
    let columns = configs.len().min(6) as u32;
    let rows = (configs.len() as u32).div_ceil(columns);
    let (width, height) = (columns * (side + gap) - gap, rows * (side + gap) - gap);
    let mut out = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let background = table(sim);
    for (i, config) in configs.iter().enumerate() {
        let (column, row) = (i as u32 % columns, i as u32 / columns);
        let far = (-100.0, -100.0);
        let panel = image::imageops::resize(
            &render(&background, config, far, sim.size),
            side,
            side,
            image::imageops::FilterType::Nearest,
        );
        let (x0, y0) = (column * (side + gap), row * (side + gap));
        image::imageops::replace(&mut out, &panel, i64::from(x0), i64::from(y0));
        let at = |(row, col): (f64, f64)| {
            (
                x0 as f32 + (col * f64::from(scale)) as f32,
                y0 as f32 + (row * f64::from(scale)) as f32,
            )
        };
        for k in 0..5 {
            let (a, b) = (at(config.gears[k]), at(config.gears[(k + 1) % 5]));
            draw_line_segment_mut(&mut out, a, b, Rgb([255, 255, 255]));
            draw_line_segment_mut(
                &mut out,
                (a.0, a.1 + 1.0),
                (b.0, b.1 + 1.0),
                Rgb([255, 255, 255]),
            );
            // A dot a fifth of the way from each gear shows which way it leaves.
            let (dx, dy) = ((b.0 - a.0) * 0.2, (b.1 - a.1) * 0.2);
            let dot = ((a.0 + dx).round() as i32, (a.1 + dy).round() as i32);
            draw_filled_circle_mut(&mut out, dot, 3, Rgb([255, 255, 255]));
        }
    }
    out
}

/// Total signed angle (radians) the path sweeps around the image centre,
/// positive anticlockwise on screen: how the tests tell the direction from
/// positions alone.
pub fn swept_angle(path: &[(f64, f64)], size: u32) -> f64 {
    let c = f64::from(size) / 2.0;
    let angle = |&(row, col): &(f64, f64)| (c - row).atan2(col - c);
    path.windows(2)
        .map(|w| {
            let d = angle(&w[1]) - angle(&w[0]);
            (d + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> SimConfig {
        SimConfig {
            frames: 120,
            ..SimConfig::default()
        }
    }

    #[test]
    fn a_simulation_refuses_layouts_it_cannot_draw_or_give_frames_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let drawn = |n| SimConfig {
            layouts: Layouts::Drawn,
            drawn: n,
            ..small()
        };
        for n in [0, MAX_DRAWN_CONFIGURATIONS + 1] {
            let err = simulate_all(dir.path(), &drawn(n)).unwrap_err().to_string();
            assert_eq!(err, format!("{n} drawn layouts: expected 1 to 256"));
        }
        let starved = SimConfig {
            training_frames: Some(3),
            ..small()
        };
        let err = simulate_all(dir.path(), &starved).unwrap_err().to_string();
        assert!(
            err.starts_with("3 training frames cannot be shared by 4 configurations"),
            "{err}"
        );
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        assert!(drawn(MAX_DRAWN_CONFIGURATIONS).check().is_ok() && small().check().is_ok());
    }

    #[test]
    fn same_seed_same_bytes_and_other_seed_differs() {
        let dir = tempfile::tempdir().unwrap();
        let sim = small();
        let c = &configurations(&sim)[0];
        let (a, b, d) = (
            dir.path().join("a.mcap"),
            dir.path().join("b.mcap"),
            dir.path().join("d.mcap"),
        );
        simulate(c, &sim, &a).unwrap();
        simulate(c, &sim, &b).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let other = SimConfig { seed: 8, ..small() };
        simulate(&configurations(&other)[0], &other, &d).unwrap();
        assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&d).unwrap());
    }

    #[test]
    fn four_clockwise_one_anticlockwise_from_positions() {
        let sim = SimConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let swept: Vec<f64> = configurations(&sim)
            .iter()
            .map(|c| swept_angle(&gripper_path(c, &sim, &mut rng), sim.size))
            .collect();
        for s in &swept[..4] {
            assert!(
                *s < -4.0 * TAU,
                "clockwise configurations sweep negative: {swept:?}"
            );
        }
        assert!(
            swept[4] > 4.0 * TAU,
            "the test configuration sweeps positive: {swept:?}"
        );
    }

    #[test]
    fn only_the_untied_layouts_tell_colour_order_from_turning_direction() {
        let paper = SimConfig::default();
        assert_eq!(untied_share(&configurations(&paper), paper.size), 0.0);
        let untied = SimConfig {
            layouts: Layouts::Untied,
            ..SimConfig::default()
        };
        let configs = configurations(&untied);
        let share = untied_share(&configs, untied.size);
        assert!(share > 0.4, "{share}");
        let orders: Vec<&str> = configs.iter().map(|c| order(c, untied.size)).collect();
        assert_eq!(
            orders,
            [
                "mixed",
                "mixed",
                "mixed",
                "mixed",
                "anticlockwise",
                "anticlockwise"
            ]
        );
        let paper_orders: Vec<&str> = configurations(&paper)
            .iter()
            .map(|c| order(c, paper.size))
            .collect();
        assert_eq!(paper_orders[..4], ["clockwise"; 4]);
        // Its test configuration is the paper's: anticlockwise all the way.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let test = swept_angle(&gripper_path(&configs[5], &untied, &mut rng), untied.size);
        assert!(test > 4.0 * TAU, "{test}");
        assert_eq!(configs[5].name, "untied_acw");
    }

    #[test]
    fn untied_layouts_same_seed_same_bytes_and_their_metadata_says_so() {
        let dir = tempfile::tempdir().unwrap();
        let sim = SimConfig {
            layouts: Layouts::Untied,
            ..small()
        };
        let c = &configurations(&sim)[1];
        let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
        simulate(c, &sim, &a).unwrap();
        simulate(c, &sim, &b).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let meta = rdb_log::McapRecording::open(&a)
            .unwrap()
            .metadata("simulation")
            .unwrap()
            .unwrap();
        assert_eq!(meta["layouts"], "untied");
        assert_eq!(meta["configuration"], "untied2");
    }

    #[test]
    fn drawn_layouts_are_many_mixed_orders_tested_on_the_untied_test_itself() {
        let dir = tempfile::tempdir().unwrap();
        let drawn = SimConfig {
            layouts: Layouts::Drawn,
            ..small()
        };
        let configs = configurations(&drawn);
        assert_eq!(configs.len(), DRAWN_CONFIGURATIONS + 2);
        assert_eq!(configs[0].name, "drawn01");
        let training = &configs[..DRAWN_CONFIGURATIONS];
        assert!(training.iter().all(|c| order(c, drawn.size) == "mixed"));
        assert!(training.iter().all(|c| c.frames == drawn.frames / 4));
        let share = untied_share(&configs, drawn.size);
        assert!(share > 0.4, "{share}");
        // More distinct colour orders than the untied family's four.
        let mut orders: Vec<Vec<i64>> = training
            .iter()
            .map(|c| {
                let c0 = f64::from(drawn.size) / 2.0;
                let a0 = (c0 - c.gears[0].0).atan2(c.gears[0].1 - c0);
                c.gears
                    .iter()
                    .map(|&(r, col)| {
                        let a = (c0 - r).atan2(col - c0) - a0;
                        (a.rem_euclid(TAU) / (TAU / 5.0)).round() as i64 % 5
                    })
                    .collect()
            })
            .collect();
        orders.sort();
        orders.dedup();
        assert!(orders.len() > 8, "{orders:?}");
        // The test recording is the untied family's, to the byte.
        let untied = SimConfig {
            layouts: Layouts::Untied,
            ..small()
        };
        let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
        for k in [1, 2] {
            let theirs = configurations(&untied);
            simulate(&configs[configs.len() - k], &drawn, &a).unwrap();
            simulate(&theirs[theirs.len() - k], &untied, &b).unwrap();
            assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        }
        let meta = |path: &Path| {
            rdb_log::McapRecording::open(path)
                .unwrap()
                .metadata("simulation")
                .unwrap()
                .unwrap()
        };
        simulate(&configs[2], &drawn, &a).unwrap();
        assert_eq!(meta(&a)["layouts"], "drawn");
        assert_eq!(meta(&a)["configuration"], "drawn03");
        // Same seed, same layouts.
        let again = configurations(&drawn);
        assert!(configs.iter().zip(&again).all(|(x, y)| x.gears == y.gears));
    }

    #[test]
    fn more_drawn_layouts_extend_the_sixteen_and_share_their_frames() {
        let sixteen = SimConfig {
            layouts: Layouts::Drawn,
            ..SimConfig::default()
        };
        let many = SimConfig {
            drawn: 64,
            ..sixteen.clone()
        };
        let (a, b) = (configurations(&sixteen), configurations(&many));
        assert_eq!(b.len(), 66);
        assert_eq!(b[63].name, "drawn64");
        assert!(a[..16].iter().zip(&b).all(|(x, y)| x.gears == y.gears));
        assert!(b[..64].iter().all(|c| c.frames == many.frames * 4 / 64));
        assert!(b[..64].iter().all(|c| order(c, many.size) == "mixed"));
        // The held-out configurations are the same whatever the count.
        assert_eq!(a[16..].len(), 2);
        assert!(
            a[16..]
                .iter()
                .zip(&b[64..])
                .all(|(x, y)| x.gears == y.gears)
        );
        assert!(
            a[16..]
                .iter()
                .zip(&b[64..])
                .all(|(x, y)| x.frames == y.frames)
        );
        // More frames to share, the same layouts and test.
        let longer = SimConfig {
            training_frames: Some(8000),
            ..many.clone()
        };
        let c = configurations(&longer);
        assert!(c[..64].iter().all(|c| c.frames == 125));
        assert!(b.iter().zip(&c).all(|(x, y)| x.gears == y.gears));
        assert_eq!(c[65].frames, b[65].frames);
    }

    #[test]
    fn the_validation_layout_is_of_the_test_s_kind_on_a_ring_of_its_own() {
        let paper = configurations(&SimConfig::default());
        assert!(paper.iter().all(|c| c.part != Part::Validation));
        let drawn = SimConfig {
            layouts: Layouts::Drawn,
            drawn: MAX_DRAWN_CONFIGURATIONS,
            ..SimConfig::default()
        };
        let configs = configurations(&drawn);
        let parts: Vec<Part> = configs[configs.len() - 2..]
            .iter()
            .map(|c| c.part)
            .collect();
        assert_eq!(parts, [Part::Validation, Part::Test]);
        let (val, test) = (&configs[configs.len() - 2], &configs[configs.len() - 1]);
        assert_eq!(val.name, "untied_val");
        assert_eq!(order(val, drawn.size), "anticlockwise");
        assert_eq!(val.frames, test.frames);
        // Its own ring: no other configuration has all five gears, colour
        // by colour, within 3 pixels of its own.
        let same = |a: &Configuration, b: &Configuration| {
            a.gears
                .iter()
                .zip(&b.gears)
                .all(|(x, y)| (x.0 - y.0).hypot(x.1 - y.1) < 3.0)
        };
        assert!(
            configs
                .iter()
                .filter(|c| c.name != val.name)
                .all(|c| !same(c, val))
        );
        // Only the training configurations count in the tie-breaking share.
        let training: Vec<Configuration> = configs
            .iter()
            .filter(|c| c.part == Part::Training)
            .cloned()
            .collect();
        assert_eq!(
            untied_share(&configs, drawn.size),
            untied_share(&training, drawn.size)
        );
    }

    #[test]
    fn hovering_hides_the_gear() {
        let sim = SimConfig::default();
        let c = &configurations(&sim)[0];
        let bg = table(&sim);
        let g = c.gears[2];
        let hidden = render(&bg, c, g, sim.size);
        let (x, y) = (g.1.round() as u32, g.0.round() as u32);
        let px = hidden.get_pixel(x + 2, y + 2).0;
        assert_ne!(
            px, GEAR_COLORS[2],
            "the gear's colour is not visible under the gripper"
        );
        let far = render(&bg, c, (5.0, 5.0), sim.size);
        assert_eq!(far.get_pixel(x + 2, y + 2).0, GEAR_COLORS[2]);
    }
}
