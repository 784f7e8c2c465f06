//! Benchmarks of the pipeline's stages, each returning rows for a printed table.

mod report;
mod train;

pub use report::{ReportBench, ReportBenchConfig, bench_report};
pub use train::{TrainBenchRow, bench_train};

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use image::RgbImage;
use rayon::prelude::*;
use rdb_core::tables::FrameRow;
use rdb_frames::ClaheParams;

/// Passes over the frames for each CLAHE timing (ours and OpenCV's).
const CLAHE_REPEATS: usize = 7;

/// A failure of a benchmark.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Ingest failed on the benchmark scene.
    #[error(transparent)]
    Ingest(#[from] rdb_ingest::Error),
    /// Writing the table failed.
    #[error(transparent)]
    Core(#[from] rdb_core::Error),
    /// The report stage failed.
    #[error(transparent)]
    Report(#[from] rdb_report::Error),
    /// A frame could not be resized.
    #[error(transparent)]
    Resize(#[from] rdb_frames::ResizeError),
    /// Any other step.
    #[error("{0}")]
    Other(String),
}

/// What `bench ingest` measures on.
#[derive(Debug, Clone)]
pub struct IngestBenchConfig {
    /// Scene folder.
    pub scene_dir: PathBuf,
    /// Frames per measurement.
    pub frames: usize,
    /// CLAHE parameters, for ours and OpenCV's.
    pub clahe: ClaheParams,
    /// Python interpreter with OpenCV.
    pub python: String,
}

/// One measured step.
#[derive(Debug, Clone)]
pub struct BenchRow {
    /// Step name.
    pub step: String,
    /// Frames processed.
    pub frames: usize,
    /// Wall seconds.
    pub seconds: f64,
    /// Threads, sizes, comparisons.
    pub note: String,
}

/// A benchmark's table and the machine it ran on.
#[derive(Debug, Clone)]
pub struct BenchReport {
    /// CPU model and core count.
    pub machine: String,
    /// The measurements.
    pub rows: Vec<BenchRow>,
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".to_string());
    format!("{cpu}, {} threads (rayon)", rayon::current_num_threads())
}

fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let start = Instant::now();
    let v = f();
    (v, start.elapsed().as_secs_f64())
}

/// Measures each step of ingest and frames on one scene, and OpenCV's CLAHE beside ours.
pub fn bench_ingest(config: &IngestBenchConfig) -> Result<BenchReport, Error> {
    let src =
        rdb_ingest::SceneSource::load(&config.scene_dir, &rdb_ingest::SceneOverrides::default())?;
    let (reference, _) = src.reference.as_ref().ok_or_else(|| {
        Error::Other(format!(
            "{} has no reference frame",
            config.scene_dir.display()
        ))
    })?;
    let frames: Vec<_> = src
        .frames()
        .into_iter()
        .cycle()
        .take(config.frames)
        .collect();
    let n = frames.len();
    let threads = format!("{} threads", rayon::current_num_threads());
    let (w, h) = reference.dimensions();
    let mut rows = Vec::new();
    let mut row = |step: &str, seconds: f64, note: String| {
        rows.push(BenchRow {
            step: step.to_string(),
            frames: n,
            seconds,
            note,
        })
    };

    let (rendered, s) = timed(|| {
        frames
            .par_iter()
            .map(|(_, agents)| rdb_ingest::render_frame(reference, agents, src.homography.as_ref()))
            .collect::<Vec<RgbImage>>()
    });
    row("render", s, format!("{w}x{h}, {threads}"));
    let dir = tempfile::tempdir().map_err(|e| Error::Other(e.to_string()))?;
    match encode_video(&dir.path().join("bench.mp4"), &rendered) {
        Ok(video) => {
            let wanted: std::collections::BTreeSet<i64> = (0..n as i64).collect();
            let (decoded, s) = timed(|| rdb_ingest::video::decode_frames(&video, &wanted));
            decoded?;
            row(
                "video decode (ffmpeg)",
                s,
                "H.264 of the rendered frames, every frame".to_string(),
            );
        }
        Err(e) => row(
            "video decode (ffmpeg)",
            f64::NAN,
            format!("unavailable: {e}"),
        ),
    }
    let (jpegs, s) = timed(|| {
        rendered
            .par_iter()
            .map(rdb_ingest::encode_jpeg)
            .collect::<Result<Vec<_>, _>>()
    });
    let jpegs = jpegs.map_err(|e| Error::Other(e.to_string()))?;
    row(
        "jpeg encode",
        s,
        format!("quality {}, {threads}", rdb_ingest::JPEG_QUALITY),
    );
    let (decoded, s) = timed(|| {
        jpegs
            .par_iter()
            .map(|j| image::load_from_memory(j).map(|i| i.into_rgb8()))
            .collect::<Result<Vec<_>, _>>()
    });
    let decoded = decoded.map_err(|e| Error::Other(e.to_string()))?;
    row("jpeg decode", s, threads.clone());
    let (small, s) = timed(|| {
        decoded
            .par_iter()
            .map(rdb_frames::resize)
            .collect::<Result<Vec<_>, _>>()
    });
    let small = small?;
    row("resize 64x64", s, format!("triangle, {threads}"));
    // One thread, like the OpenCV run below, so the two compare per core;
    // the best of CLAHE_REPEATS passes, since one pass takes tens of milliseconds.
    let mut ours = Vec::new();
    let mut s = f64::INFINITY;
    for _ in 0..CLAHE_REPEATS {
        let (out, t) = timed(|| {
            small
                .iter()
                .map(|i| rdb_frames::clahe_rgb(i.as_raw(), 64, 64, config.clahe))
                .collect::<Vec<_>>()
        });
        ours = out;
        s = s.min(t);
    }
    let clahe_note = format!(
        "clip {}, {}x{} tiles, 1 thread, best of {CLAHE_REPEATS}",
        config.clahe.clip_limit, config.clahe.tiles.0, config.clahe.tiles.1
    );
    row("CLAHE (ours)", s, clahe_note.clone());
    let table_rows: Vec<FrameRow> = ours
        .iter()
        .enumerate()
        .map(|(i, img)| FrameRow {
            frame: i as i64,
            timestamp_ns: i as u64,
            image: img.clone(),
        })
        .collect();
    let (written, s) = timed(|| {
        rdb_core::tables::write_frames(&dir.path().join("bench.frames.arrow"), "bench", &table_rows)
    });
    written?;
    row("write frames table", s, "Arrow IPC, fsync".to_string());

    let (cv, cv_note) = opencv_clahe(config, dir.path(), &small, &ours);
    match cv {
        Some(seconds) => row("CLAHE (OpenCV)", seconds, cv_note),
        None => row("CLAHE (OpenCV)", f64::NAN, cv_note),
    }
    Ok(BenchReport {
        machine: machine(),
        rows,
    })
}

/// Encodes frames as an H.264 video through ffmpeg, for the decode measurement.
fn encode_video(path: &Path, frames: &[RgbImage]) -> std::io::Result<PathBuf> {
    let (w, h) = frames.first().map_or((0, 0), |f| f.dimensions());
    let mut child = Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            &format!("{w}x{h}"),
            "-r",
            "25",
            "-i",
            "-",
        ])
        .args([
            "-c:v", "libx264", "-preset", "veryfast", "-crf", "18", "-pix_fmt", "yuv420p",
        ])
        .arg(path)
        .stdin(std::process::Stdio::piped())
        .spawn()?;
    if let Some(mut stdin) = child.stdin.take() {
        for f in frames {
            stdin.write_all(f.as_raw())?;
        }
    }
    let status = child.wait()?;
    if !status.success() {
        return Err(std::io::Error::other(format!(
            "ffmpeg exited with {status}"
        )));
    }
    Ok(path.to_path_buf())
}

fn opencv_clahe(
    config: &IngestBenchConfig,
    dir: &Path,
    small: &[RgbImage],
    ours: &[Vec<u8>],
) -> (Option<f64>, String) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../benches/clahe_opencv.py");
    let write = |name: &str, chunks: &mut dyn Iterator<Item = &[u8]>| -> std::io::Result<PathBuf> {
        let p = dir.join(name);
        let mut f = std::io::BufWriter::new(std::fs::File::create(&p)?);
        for c in chunks {
            f.write_all(c)?;
        }
        f.flush()?;
        Ok(p)
    };
    let inputs = write(
        "frames.raw",
        &mut small.iter().map(|i| i.as_raw().as_slice()),
    );
    let outputs = write("ours.raw", &mut ours.iter().map(|o| o.as_slice()));
    let (Ok(inputs), Ok(outputs)) = (inputs, outputs) else {
        return (None, "could not write the frames for OpenCV".to_string());
    };
    let out = Command::new(&config.python)
        .arg(&script)
        .arg(&inputs)
        .arg(&outputs)
        .arg(small.len().to_string())
        .arg(config.clahe.clip_limit.to_string())
        .arg(config.clahe.tiles.0.to_string())
        .arg(CLAHE_REPEATS.to_string())
        .output();
    let out = match out {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            return (
                None,
                format!(
                    "unavailable: {}",
                    err.lines().last().unwrap_or("python failed")
                ),
            );
        }
        Err(e) => return (None, format!("unavailable: {e}")),
    };
    let text = String::from_utf8_lossy(&out.stdout);
    let value: Option<(f64, f64, String)> = serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| {
            Some((
                v["seconds"].as_f64()?,
                v["mad"].as_f64()?,
                v["opencv"].as_str()?.to_string(),
            ))
        });
    match value {
        Some((seconds, mad, version)) => (
            Some(seconds),
            format!(
                "cv2 {version}, 1 thread, best of {CLAHE_REPEATS}, mean |ours - OpenCV| = {mad:.4} grey levels"
            ),
        ),
        None => (None, format!("unreadable output: {}", text.trim())),
    }
}
