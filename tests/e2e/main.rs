//! End-to-end tests: the `rdb` binary on small real data, as a user runs it.

// Test helpers panic on purpose: a failed fixture is a failed test.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use rdb_core::FramesSource;
use rdb_log::SceneLog;

mod report;
mod train;

fn project() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn rdb(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rdb"))
        .args(args)
        .output()
        .expect("rdb should run")
}

fn ok(args: &[&str]) -> String {
    let out = rdb(args);
    assert!(
        out.status.success(),
        "rdb {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs a command that must fail; returns its error line.
fn fails(args: &[&str]) -> String {
    let out = rdb(args);
    assert_eq!(
        out.status.code(),
        Some(2),
        "rdb {args:?} should fail with exit 2"
    );
    let stderr = String::from_utf8_lossy(&out.stderr).trim().to_string();
    assert_eq!(stderr.lines().count(), 1, "one clear line: {stderr}");
    stderr
}

fn ok_owned(args: &[String]) -> String {
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

fn fails_owned(args: &[String]) -> String {
    fails(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A copy of a real scene folder with its annotation cut to the first `n` columns/rows.
fn small_scene(dir: &Path, scene: &str, n: usize) -> PathBuf {
    let src = project().join("recordings/eth_ucy").join(scene);
    let dst = dir.join(scene);
    std::fs::create_dir_all(&dst).unwrap();
    for f in ["H.txt", "reference.png", "scene.toml"] {
        if src.join(f).exists() {
            std::fs::copy(src.join(f), dst.join(f)).unwrap();
        }
    }
    let text = std::fs::read_to_string(src.join("pixel_pos.csv")).unwrap();
    let cut: Vec<String> = text
        .lines()
        .map(|l| l.split(',').take(n).collect::<Vec<_>>().join(","))
        .collect();
    std::fs::write(dst.join("pixel_pos.csv"), cut.join("\n") + "\n").unwrap();
    dst
}

fn no_partial_files(dir: &Path) {
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries {
            let name = e.unwrap().file_name().into_string().unwrap();
            assert!(
                !name.starts_with(".rdb-partial"),
                "partial file left behind: {name}"
            );
        }
    }
}

#[test]
fn scene_folder_to_log_to_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), "zara01", 300);
    let (logs, pics, tables) = (
        tmp.path().join("mcap"),
        tmp.path().join("pics"),
        tmp.path().join("tables"),
    );
    let out = ok(&[
        "ingest",
        "--scene-dir",
        s(&scene),
        "--name",
        "tiny",
        "--logs",
        s(&logs),
        "--pictures",
        s(&pics),
    ]);
    assert!(out.contains("tiny"), "{out}");
    let log = SceneLog::open(&logs.join("tiny.mcap")).unwrap();
    let meta = log.meta();
    assert_eq!(
        (meta.width, meta.height, meta.frames_source),
        (720, 576, FramesSource::Rendered)
    );
    assert!(meta.homography.is_some());
    let states = log.agent_states().unwrap();
    assert_eq!(states.iter().map(|s| s.agents.len()).sum::<usize>(), 300);
    assert_eq!(log.camera_frames().unwrap().len(), states.len());
    assert!(log.reference_png().unwrap().is_some());
    assert!(pics.join("tiny.png").exists());

    ok(&["frames", "--logs", s(&logs), "--out", s(&tables)]);
    let frames = rdb_core::tables::read_frames(&tables.join("tiny.frames.arrow")).unwrap();
    let agents = rdb_core::tables::read_agents(&tables.join("tiny.agents.arrow")).unwrap();
    assert_eq!(frames.len(), states.len());
    assert_eq!(agents.len(), 300);
    let first = &agents[0].state;
    assert!((first.x_m.unwrap() - 15.1535 * first.col_norm).abs() < 1e-3);
    no_partial_files(&logs);
    no_partial_files(&tables);
}

#[test]
fn folder_without_scene_toml_reads_obsmat_with_eth_conventions_deterministically() {
    let tmp = tempfile::tempdir().unwrap();
    let src = project().join("recordings/eth_ucy/eth");
    let scene = tmp.path().join("biwi");
    std::fs::create_dir_all(&scene).unwrap();
    for f in ["H.txt", "reference.png"] {
        std::fs::copy(src.join(f), scene.join(f)).unwrap();
    }
    let obsmat = std::fs::read_to_string(src.join("obsmat.txt")).unwrap();
    std::fs::write(
        scene.join("obsmat.txt"),
        obsmat.lines().take(120).collect::<Vec<_>>().join("\n"),
    )
    .unwrap();
    let run = |logs: &Path| {
        ok(&[
            "ingest",
            "--scene-dir",
            s(&scene),
            "--name",
            "b",
            "--logs",
            s(logs),
            "--pictures",
            s(&tmp.path().join("p")),
        ])
    };
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run(&a);
    run(&b);
    let bytes = std::fs::read(a.join("b.mcap")).unwrap();
    assert_eq!(
        bytes,
        std::fs::read(b.join("b.mcap")).unwrap(),
        "same input, same log bytes"
    );
    let log = SceneLog::open(&a.join("b.mcap")).unwrap();
    let meta = log.meta();
    assert!(meta.annotation_file.ends_with("obsmat.txt"));
    assert_eq!(
        (meta.fps, meta.homography.as_ref().unwrap().convention),
        (25.0, rdb_core::PixelConvention::RowCol)
    );
    // The first obsmat point lands on the pixel pixel_pos.csv gives for it (frame 780, agent 1).
    let first = &log.agent_states().unwrap()[0];
    assert_eq!((first.frame, first.timestamp_ns), (780, 31_200_000_000));
    let a1 = &first.agents[0];
    assert!(
        (a1.row - 327.0).abs() < 0.5 && (a1.col - 276.0).abs() < 0.5,
        "{a1:?}"
    );
}

#[test]
fn bad_annotation_fails_with_the_line_and_keeps_the_good_log() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), "hotel", 50);
    let (logs, pics) = (tmp.path().join("mcap"), tmp.path().join("pics"));
    let args = [
        "ingest",
        "--scene-dir",
        s(&scene),
        "--name",
        "h",
        "--logs",
        s(&logs),
        "--pictures",
        s(&pics),
    ];
    ok(&args);
    let good = std::fs::read(logs.join("h.mcap")).unwrap();
    let csv = scene.join("pixel_pos.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[2] = lines[2].replacen(',', ",x0.5q,", 1);
    std::fs::write(&csv, lines.join("\n")).unwrap();
    let err = fails(&args);
    assert!(err.contains("pixel_pos.csv:3:"), "{err}");
    assert_eq!(
        std::fs::read(logs.join("h.mcap")).unwrap(),
        good,
        "the good log is untouched"
    );
    no_partial_files(&logs);
    // A truncated file: one row missing.
    std::fs::write(&csv, text.lines().take(3).collect::<Vec<_>>().join("\n")).unwrap();
    let err = fails(&args);
    assert!(err.contains("pixel_pos.csv:3: expected 4 rows"), "{err}");
}

#[test]
fn unwritable_output_folder_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), "eth", 30);
    let blocker = tmp.path().join("not-a-folder");
    std::fs::write(&blocker, "").unwrap();
    let err = fails(&[
        "ingest",
        "--scene-dir",
        s(&scene),
        "--name",
        "e",
        "--logs",
        s(&blocker),
        "--pictures",
        s(&tmp.path().join("p")),
    ]);
    assert!(err.contains("not-a-folder"), "{err}");
}

fn mean_abs_diff(a: &image::RgbImage, b: &image::RgbImage) -> f64 {
    let sum: f64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).abs())
        .sum();
    sum / a.len() as f64
}

fn ffmpeg_available() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn real_video_frames_are_decoded_and_a_missing_frame_is_an_error() {
    assert!(
        ffmpeg_available(),
        "ffmpeg is required (tests/setup installs it)"
    );
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("cam");
    std::fs::create_dir_all(&scene).unwrap();
    // 60 frames of a moving test pattern at the scene's size, frame number burnt in by ffmpeg's testsrc.
    let video = scene.join("clip.mp4");
    let st = Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-y",
            "-f",
            "lavfi",
            "-i",
            "testsrc2=size=320x240:rate=25:duration=2.4",
            "-pix_fmt",
            "yuv420p",
            "-c:v",
            "libx264",
            "-crf",
            "10",
        ])
        .arg(&video)
        .status()
        .unwrap();
    assert!(st.success());
    std::fs::write(
        scene.join("pixel_pos.csv"),
        "0,10,20,50\n1,1,1,1\n0.5,0.5,0.5,0.5\n0.2,0.3,0.4,0.6\n",
    )
    .unwrap();
    let (logs, pics) = (tmp.path().join("mcap"), tmp.path().join("pics"));
    let args = [
        "ingest",
        "--scene-dir",
        s(&scene),
        "--name",
        "v",
        "--logs",
        s(&logs),
        "--pictures",
        s(&pics),
    ];
    ok(&args);
    let log = SceneLog::open(&logs.join("v.mcap")).unwrap();
    assert_eq!(log.meta().frames_source, FramesSource::Video);
    let frames = log.camera_frames().unwrap();
    assert_eq!(frames.len(), 4);
    // The decoded frames are the annotated ones: compare with ffmpeg's own extraction of frame 20.
    let expected = tmp.path().join("f20.png");
    let st = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-i"])
        .arg(&video)
        .args([
            "-vf",
            "select=eq(n\\,20)",
            "-fps_mode",
            "passthrough",
            "-frames:v",
            "1",
        ])
        .arg(&expected)
        .status()
        .unwrap();
    assert!(st.success());
    let want = image::open(&expected).unwrap().into_rgb8();
    let got = &frames[2].image;
    let mad = mean_abs_diff(&want, got);
    assert!(
        mad < 3.0,
        "frame 20 matches ffmpeg's (JPEG storage only): {mad}"
    );
    let other = &frames[3].image;
    let diff = mean_abs_diff(&want, other);
    assert!(
        diff > mad * 2.0,
        "frame 50 is another frame: {diff} vs {mad}"
    );

    // An annotated frame past the end of the video.
    std::fs::write(
        scene.join("pixel_pos.csv"),
        "0,100\n1,1\n0.5,0.5\n0.2,0.3\n",
    )
    .unwrap();
    let good = std::fs::read(logs.join("v.mcap")).unwrap();
    let err = fails(&args);
    assert!(
        err.contains("clip.mp4") && err.contains("annotated frame 100 is missing"),
        "{err}"
    );
    assert_eq!(std::fs::read(logs.join("v.mcap")).unwrap(), good);

    // A file ffmpeg cannot open.
    std::fs::write(&video, b"not a video").unwrap();
    let err = fails(&args);
    assert!(
        err.contains("clip.mp4") && err.contains("ffmpeg cannot open it"),
        "{err}"
    );
}

#[test]
fn drawn_layouts_by_count_and_their_refusals() {
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("drawn");
    let sim = |extra: &[&str]| -> Vec<String> {
        let all = [&["simulate", "robot", "--out", s(&out_dir)][..], extra].concat();
        all.into_iter().map(String::from).collect()
    };
    let out = ok_owned(&sim(&[
        "--layouts",
        "drawn",
        "--drawn",
        "3",
        "--frames",
        "40",
        "--training-frames",
        "90",
    ]));
    assert!(out.contains("5 recordings"), "{out}");
    for name in ["drawn01", "drawn02", "drawn03", "untied_val", "untied_acw"] {
        assert!(out_dir.join(format!("{name}.mcap")).is_file(), "{name}");
    }
    assert!(!out_dir.join("drawn04.mcap").exists());
    let log = rdb_log::McapRecording::open(&out_dir.join("drawn02.mcap")).unwrap();
    assert_eq!(log.messages("/gripper/position").unwrap().len(), 30);

    let err = fails_owned(&sim(&["--drawn", "3"]));
    assert!(err.contains("--drawn") && err.contains("paper"), "{err}");
    let err = fails_owned(&sim(&["--layouts", "drawn", "--drawn", "300"]));
    assert!(err.contains("300"), "{err}");
    let err = fails_owned(&sim(&[
        "--layouts",
        "drawn",
        "--drawn",
        "3",
        "--training-frames",
        "2",
    ]));
    assert!(err.contains("--training-frames"), "{err}");
}

#[test]
fn robot_recording_to_log_and_bad_recordings() {
    let tmp = tempfile::tempdir().unwrap();
    let robot = tmp.path().join("robot");
    let out = ok(&["simulate", "robot", "--out", s(&robot), "--frames", "80"]);
    assert!(out.contains("anticlockwise"), "{out}");
    let (logs, pics) = (tmp.path().join("mcap"), tmp.path().join("pics"));
    let rec = robot.join("acw.mcap");
    let base = ["--logs", s(&logs), "--pictures", s(&pics)];
    let ingest = |extra: &[&str]| -> Vec<String> {
        let all = [&["ingest", "--recording"][..], extra, &base].concat();
        all.into_iter().map(String::from).collect()
    };
    // Without topics given anywhere, the error lists the file's topics.
    let err = fails_owned(&ingest(&[s(&rec), "--name", "r"]));
    assert!(
        err.contains("no camera topic") && err.contains("/overhead_camera/image"),
        "{err}"
    );
    // Topics from a scene.toml beside the recording.
    std::fs::write(
        robot.join("scene.toml"),
        "camera_topic = \"/overhead_camera/image\"\nposition_topic = \"/gripper/position\"\n",
    )
    .unwrap();
    ok_owned(&ingest(&[s(&rec), "--name", "r", "--protocol", "robot"]));
    let log = SceneLog::open(&logs.join("r.mcap")).unwrap();
    assert_eq!(log.meta().frames_source, FramesSource::Recording);
    let states = log.agent_states().unwrap();
    assert_eq!(states.len(), 80);
    assert!(
        states
            .iter()
            .all(|s| s.agents.len() == 1 && s.agents[0].x_m.is_none())
    );
    assert!((log.meta().fps - 10.0).abs() < 1e-6);

    let err = fails_owned(&ingest(&[
        s(&rec),
        "--name",
        "r2",
        "--camera-topic",
        "/nope",
    ]));
    assert!(
        err.contains("acw.mcap") && err.contains("no channel \"/nope\""),
        "{err}"
    );

    let bytes = std::fs::read(&rec).unwrap();
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = fails_owned(&ingest(&[s(&cut), "--name", "r3"]));
    assert!(err.contains("cut.mcap is truncated"), "{err}");
    assert!(!logs.join("r2.mcap").exists() && !logs.join("r3.mcap").exists());
    no_partial_files(&logs);
}
