//! A scene folder: its `scene.toml` (or the ETH defaults) resolved into the
//! files and conventions ingest needs.

use std::path::{Path, PathBuf};

use image::RgbImage;
use rdb_core::{AgentState, Homography, PixelConvention};
use serde::Deserialize;

use crate::annotations::{self, Format, Observation, Position};
use crate::{Error, Result};

/// `scene.toml`: what a scene folder holds and how to read it. Every field is
/// optional; a folder without the file is read with the ETH conventions.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneConfig {
    /// Rate of the annotation's frame numbers (default 25: ETH/UCY video frames).
    pub fps: Option<f64>,
    /// Frame grid on which splines are sampled (default 10: 2.5 fps of 25 fps video).
    pub annotation_step: Option<i64>,
    /// Image width; default from the reference frame or the video.
    pub width: Option<u32>,
    /// Image height; default from the reference frame or the video.
    pub height: Option<u32>,
    /// The annotation file that feeds `/agents` (default: the first of
    /// obsmat.txt, pixel_pos.csv, world.txt, annotation.vsp present).
    pub annotation: Option<String>,
    /// Homography file (default `H.txt` if present).
    pub homography: Option<String>,
    /// Homography given inline, row-major (instead of a file).
    pub homography_matrix: Option<[[f64; 3]; 3]>,
    /// Which pixel coordinates the homography multiplies (default `row-col`, ETH).
    pub homography_convention: Option<PixelConvention>,
    /// The reference frame (default `reference.png`).
    pub reference: Option<String>,
    /// A video of the scene (default: a video file in the folder, if any).
    pub video: Option<String>,
    /// Camera topic of an MCAP recording source.
    pub camera_topic: Option<String>,
    /// Position topic of an MCAP recording source.
    pub position_topic: Option<String>,
}

impl SceneConfig {
    /// Reads `dir/scene.toml`, or the defaults when it is absent.
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join("scene.toml");
        if !path.exists() {
            return Ok(Self::default());
        }
        let text = std::fs::read_to_string(&path).map_err(|e| rdb_core::Error::Io {
            op: "read",
            path: path.clone(),
            source: e,
        })?;
        toml::from_str(&text).map_err(|e| Error::Config {
            path,
            message: e.to_string(),
        })
    }
}

const VIDEO_EXTENSIONS: [&str; 5] = ["avi", "mp4", "mkv", "mov", "webm"];
const DEFAULT_ANNOTATIONS: [&str; 4] =
    ["obsmat.txt", "pixel_pos.csv", "world.txt", "annotation.vsp"];

/// A scene folder resolved: annotations parsed, image size, homography and
/// reference frame loaded.
#[derive(Debug, Clone)]
pub struct SceneSource {
    /// The scene folder.
    pub dir: PathBuf,
    /// Frame-number rate.
    pub fps: f64,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Image to ground plane, if known.
    pub homography: Option<Homography>,
    /// The annotation file.
    pub annotation: PathBuf,
    /// Its observations, sorted by (frame, id).
    pub observations: Vec<Observation>,
    /// The reference frame, if present.
    pub reference: Option<(RgbImage, Vec<u8>)>,
    /// A video to decode frames from.
    pub video: Option<PathBuf>,
}

/// What the caller overrides on top of `scene.toml`.
#[derive(Debug, Clone, Default)]
pub struct SceneOverrides {
    /// Annotation file name in the folder.
    pub annotation: Option<String>,
    /// Video file.
    pub video: Option<PathBuf>,
}

fn find_video(dir: &Path) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| VIDEO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        })
        .collect();
    found.sort();
    found.into_iter().next()
}

fn read_reference(path: &Path) -> Result<(RgbImage, Vec<u8>)> {
    let bytes = std::fs::read(path).map_err(|_| Error::Missing {
        what: "reference frame",
        path: path.to_path_buf(),
    })?;
    let image = image::load_from_memory(&bytes)
        .map_err(|source| Error::Image {
            path: path.to_path_buf(),
            source,
        })?
        .into_rgb8();
    // The attachment is always PNG, whatever the reference file's format.
    let png = if bytes.starts_with(b"\x89PNG") {
        bytes
    } else {
        let mut out = Vec::new();
        image
            .write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
            .map_err(|source| Error::Image {
                path: path.to_path_buf(),
                source,
            })?;
        out
    };
    Ok((image, png))
}

impl SceneSource {
    /// Resolves a scene folder.
    pub fn load(dir: &Path, overrides: &SceneOverrides) -> Result<Self> {
        let config = SceneConfig::load(dir)?;
        let annotation = match overrides.annotation.as_ref().or(config.annotation.as_ref()) {
            Some(name) => dir.join(name),
            None => DEFAULT_ANNOTATIONS
                .iter()
                .map(|n| dir.join(n))
                .find(|p| p.exists())
                .ok_or_else(|| Error::Missing {
                    what: "annotation file (obsmat.txt, pixel_pos.csv, world.txt or annotation.vsp)",
                    path: dir.to_path_buf(),
                })?,
        };
        if !annotation.exists() {
            return Err(Error::Missing {
                what: "annotation file",
                path: annotation,
            });
        }
        let format = Format::of(&annotation).ok_or_else(|| Error::Config {
            path: annotation.clone(),
            message: "unknown annotation format (expected obsmat.txt, world.txt, *.csv or *.vsp)"
                .to_string(),
        })?;
        let video = overrides
            .video
            .clone()
            .or_else(|| config.video.as_ref().map(|v| dir.join(v)))
            .or_else(|| find_video(dir));

        let reference_path = dir.join(config.reference.as_deref().unwrap_or("reference.png"));
        let reference = if reference_path.exists() || video.is_none() {
            // Without a video the frames are rendered over the reference: it must exist.
            Some(read_reference(&reference_path)?)
        } else {
            None
        };
        let (width, height) = match (config.width, config.height, &reference, &video) {
            (Some(w), Some(h), _, _) => (w, h),
            (_, _, Some((img, _)), _) => img.dimensions(),
            (_, _, None, Some(v)) => crate::video::probe(v)?,
            _ => unreachable!("a reference frame is required without a video"),
        };

        let matrix = match (&config.homography_matrix, &config.homography) {
            (Some(m), _) => Some((*m, dir.join("scene.toml"))),
            (None, Some(file)) => {
                let p = dir.join(file);
                Some((annotations::read_matrix(&p)?, p))
            }
            (None, None) => {
                let p = dir.join("H.txt");
                p.exists()
                    .then(|| annotations::read_matrix(&p).map(|m| (m, p)))
                    .transpose()?
            }
        };
        let convention = config
            .homography_convention
            .unwrap_or(PixelConvention::RowCol);
        let homography = matrix
            .map(|(m, path)| {
                Homography::new(m, convention, width, height)
                    .map_err(|source| Error::Homography { path, source })
            })
            .transpose()?;

        let needs_homography = matches!(format, Format::Obsmat | Format::World);
        if needs_homography && homography.is_none() {
            return Err(Error::Missing {
                what: "homography (world coordinates need one to find pixels)",
                path: dir.join("H.txt"),
            });
        }
        let observations =
            annotations::read(&annotation, format, config.annotation_step.unwrap_or(10))?;
        if observations.is_empty() {
            return Err(Error::Parse {
                path: annotation,
                line: 1,
                message: "no observations".to_string(),
            });
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            fps: config.fps.unwrap_or(25.0),
            width,
            height,
            homography,
            annotation,
            observations,
            reference,
            video,
        })
    }

    /// The agent state of an observation in every coordinate system.
    pub fn agent_state(&self, o: &Observation) -> AgentState {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let (row, col) = match o.position {
            Position::Pixel { row, col } => (row, col),
            Position::Normalized { row, col } => (row * h, col * w),
            Position::Centered { x, y } => (h / 2.0 - y, x + w / 2.0),
            Position::World { x, y } => self
                .homography
                .as_ref()
                .map(|hm| hm.world_to_pixel(x, y))
                .unwrap_or((f64::NAN, f64::NAN)),
        };
        let (x_m, y_m) = match (o.position, &self.homography) {
            (Position::World { x, y }, _) => (Some(x), Some(y)),
            (_, Some(hm)) => {
                let (x, y) = hm.pixel_to_world(row, col);
                (Some(x), Some(y))
            }
            (_, None) => (None, None),
        };
        AgentState {
            id: o.id,
            row,
            col,
            row_norm: row / h,
            col_norm: col / w,
            x_m,
            y_m,
        }
    }

    /// Every annotated frame with its agents, sorted by frame then id.
    pub fn frames(&self) -> Vec<(i64, Vec<AgentState>)> {
        let mut out: Vec<(i64, Vec<AgentState>)> = Vec::new();
        for o in &self.observations {
            let state = self.agent_state(o);
            match out.last_mut() {
                Some((f, agents)) if *f == o.frame => agents.push(state),
                _ => out.push((o.frame, vec![state])),
            }
        }
        for (_, agents) in &mut out {
            agents.sort_by_key(|a| a.id);
        }
        out
    }
}
