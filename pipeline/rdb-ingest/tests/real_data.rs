//! Parser counts and projections on the embedded ETH/UCY files.

// Test helpers panic on purpose: a failed fixture is a failed test.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeSet, HashMap};
use std::path::PathBuf;

use rdb_ingest::annotations::{self, Format, Observation, Position};
use rdb_ingest::{SceneOverrides, SceneSource};

fn scene(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../recordings/eth_ucy")
        .join(name)
}

fn read(name: &str, file: &str) -> Vec<Observation> {
    let path = scene(name).join(file);
    annotations::read(&path, Format::of(&path).unwrap(), 10).unwrap()
}

#[test]
fn pixel_pos_frames_and_pedestrians_per_scene() {
    for (name, frames, peds) in [
        ("eth", 876, 360),
        ("hotel", 1168, 390),
        ("univ", 537, 701),
        ("zara01", 872, 148),
        ("zara02", 1052, 204),
    ] {
        let obs = read(name, "pixel_pos.csv");
        let f: BTreeSet<i64> = obs.iter().map(|o| o.frame).collect();
        let p: BTreeSet<i64> = obs.iter().map(|o| o.id).collect();
        assert_eq!((f.len(), p.len()), (frames, peds), "{name}");
    }
}

#[test]
fn world_txt_rows() {
    for (name, rows) in [
        ("eth", 5492),
        ("hotel", 6543),
        ("univ", 17953),
        ("zara01", 5153),
        ("zara02", 9722),
        ("extra/students001", 21813),
        ("extra/uni_examples", 2747),
        ("extra/zara03", 5005),
    ] {
        assert_eq!(read(name, "world.txt").len(), rows, "{name}");
    }
}

#[test]
fn eth_inverse_homography_lands_on_pixel_pos() {
    for name in ["eth", "hotel"] {
        let src = SceneSource::load(&scene(name), &SceneOverrides::default()).unwrap();
        let h = src.homography.as_ref().unwrap();
        let obsmat = read(name, "obsmat.txt");
        let first = obsmat.iter().min_by_key(|o| (o.frame, o.id)).unwrap();
        let Position::World { x, y } = first.position else {
            panic!()
        };
        let (row, col) = h.world_to_pixel(x, y);
        let pix = read(name, "pixel_pos.csv");
        let p = pix
            .iter()
            .find(|o| o.frame == first.frame && o.id == first.id)
            .unwrap();
        let Position::Normalized { row: rn, col: cn } = p.position else {
            panic!()
        };
        let (er, ec) = (rn * f64::from(src.height), cn * f64::from(src.width));
        assert!(
            (row - er).abs() < 0.5 && (col - ec).abs() < 0.5,
            "{name}: ({row}, {col}) vs ({er}, {ec})"
        );
    }
}

#[test]
fn zara_world_is_a_per_axis_map_of_pixel_pos() {
    for (name, expected) in [("zara01", 5153), ("zara02", 9722)] {
        let src = SceneSource::load(
            &scene(name),
            &SceneOverrides {
                annotation: Some("pixel_pos.csv".into()),
                video: None,
            },
        )
        .unwrap();
        let world: HashMap<(i64, i64), (f64, f64)> = read(name, "world.txt")
            .into_iter()
            .map(|o| match o.position {
                Position::World { x, y } => ((o.frame, o.id), (x, y)),
                _ => unreachable!(),
            })
            .collect();
        let mut matched = 0;
        for o in &src.observations {
            let Some(&(wx, wy)) = world.get(&(o.frame, o.id)) else {
                continue;
            };
            let Position::Normalized { row, col } = o.position else {
                panic!()
            };
            // The published map, and the scene's homography, both within a millimetre.
            assert!(
                (15.1535 * col - wx).abs() < 1e-3 && (13.7468 * (1.0 - row) - wy).abs() < 1e-3,
                "{name} {o:?}"
            );
            let s = src.agent_state(o);
            assert!(
                (s.x_m.unwrap() - wx).abs() < 1e-3 && (s.y_m.unwrap() - wy).abs() < 1e-3,
                "{name} {o:?}"
            );
            matched += 1;
        }
        assert_eq!((matched, world.len()), (expected, expected), "{name}");
    }
}

#[test]
fn vsp_sampling_reproduces_ucy_world_txt() {
    for name in ["zara01", "zara02", "univ"] {
        let src = SceneSource::load(
            &scene(name),
            &SceneOverrides {
                annotation: Some("annotation.vsp".into()),
                video: None,
            },
        )
        .unwrap();
        let world = read(name, "world.txt");
        assert_eq!(
            src.observations.len(),
            world.len(),
            "{name}: one sample per world.txt row"
        );
        let by_key: HashMap<(i64, i64), (f64, f64)> = src
            .observations
            .iter()
            .map(|o| {
                ((o.frame, o.id), {
                    let s = src.agent_state(o);
                    (s.x_m.unwrap(), s.y_m.unwrap())
                })
            })
            .collect();
        for w in &world {
            let Position::World { x, y } = w.position else {
                panic!()
            };
            let (ox, oy) = by_key[&(w.frame, w.id)];
            assert!(
                (ox - x).abs() < 1e-3 && (oy - y).abs() < 1e-3,
                "{name} frame {} id {}",
                w.frame,
                w.id
            );
        }
    }
}

/// An error and its causes, as the CLI prints them (`{:#}`).
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s = format!("{s}: {c}");
        cause = c.source();
    }
    s
}

#[test]
fn missing_homography_and_singular_homography_are_named() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(scene("eth").join("world.txt"), dir.path().join("world.txt")).unwrap();
    std::fs::copy(
        scene("eth").join("reference.png"),
        dir.path().join("reference.png"),
    )
    .unwrap();
    let e = SceneSource::load(dir.path(), &SceneOverrides::default()).unwrap_err();
    let e = chain(&e);
    assert!(e.contains("homography") && e.contains("H.txt"), "{e}");
    std::fs::write(dir.path().join("H.txt"), "1 2 3\n2 4 6\n0 0 1\n").unwrap();
    let e = SceneSource::load(dir.path(), &SceneOverrides::default()).unwrap_err();
    let e = chain(&e);
    assert!(
        e.contains("singular homography") && e.contains("H.txt"),
        "{e}"
    );
    std::fs::remove_file(dir.path().join("reference.png")).unwrap();
    std::fs::write(dir.path().join("H.txt"), "1 0 0\n0 1 0\n0 0 1\n").unwrap();
    let e = SceneSource::load(dir.path(), &SceneOverrides::default()).unwrap_err();
    let e = chain(&e);
    assert!(
        e.contains("reference frame not found") && e.contains("reference.png"),
        "{e}"
    );
}
