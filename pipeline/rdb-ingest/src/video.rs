//! Exactly the annotated frames of a real video, decoded through ffmpeg.

use std::collections::BTreeSet;
use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};

use image::RgbImage;

use crate::{Error, Result};

fn video_err(path: &Path, message: impl Into<String>) -> Error {
    Error::Video {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Width and height of a video's first stream, through ffprobe.
pub fn probe(path: &Path) -> Result<(u32, u32)> {
    let out = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=width,height",
            "-of",
            "csv=p=0",
        ])
        .arg(path)
        .output()
        .map_err(|e| {
            video_err(
                path,
                format!("cannot run ffprobe (is ffmpeg installed?): {e}"),
            )
        })?;
    let text = String::from_utf8_lossy(&out.stdout);
    let dims: Vec<u32> = text
        .trim()
        .split(',')
        .filter_map(|v| v.trim().parse().ok())
        .collect();
    if !out.status.success() || dims.len() != 2 {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let reason = stderr.lines().last().unwrap_or("no video stream");
        return Err(video_err(path, format!("ffmpeg cannot open it: {reason}")));
    }
    Ok((dims[0], dims[1]))
}

/// Decodes the frames whose 0-based index is in `wanted`, in order.
///
/// Frame indices count decoded frames of the first video stream, the
/// numbering ETH/UCY annotations use. Errors when the video ends before the
/// last wanted frame.
pub fn decode_frames(path: &Path, wanted: &BTreeSet<i64>) -> Result<Vec<(i64, RgbImage)>> {
    let (w, h) = probe(path)?;
    let Some(&last) = wanted.last() else {
        return Ok(Vec::new());
    };
    if let Some(&first) = wanted.first()
        && first < 0
    {
        return Err(video_err(
            path,
            format!("annotated frame {first} is negative"),
        ));
    }
    let mut child = Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-i"])
        .arg(path)
        .args([
            "-map",
            "0:v:0",
            "-fps_mode",
            "passthrough",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| video_err(path, format!("cannot run ffmpeg: {e}")))?;
    let mut stdout = child
        .stdout
        .take()
        .ok_or_else(|| video_err(path, "no ffmpeg output"))?;
    let size = w as usize * h as usize * 3;
    let mut buf = vec![0u8; size];
    let mut out = Vec::with_capacity(wanted.len());
    let mut index = 0i64;
    while index <= last {
        if stdout.read_exact(&mut buf).is_err() {
            break;
        }
        if wanted.contains(&index) {
            let img = RgbImage::from_raw(w, h, buf.clone())
                .ok_or_else(|| video_err(path, "bad frame size"))?;
            out.push((index, img));
        }
        index += 1;
    }
    // We may stop reading before the end: ffmpeg then dies of a broken pipe, which is expected.
    drop(stdout);
    let _ = child.kill();
    let status = child.wait().map_err(|e| video_err(path, e.to_string()))?;
    if index <= last {
        let mut stderr = String::new();
        if let Some(mut e) = child.stderr.take() {
            let _ = e.read_to_string(&mut stderr);
        }
        let reason = match stderr.lines().last() {
            Some(l) if !status.success() => format!(" (ffmpeg: {l})"),
            _ => String::new(),
        };
        let missing = wanted.range(index..).next().copied().unwrap_or(last);
        return Err(video_err(
            path,
            format!("has {index} frames; annotated frame {missing} is missing{reason}"),
        ));
    }
    Ok(out)
}
