//! The evaluation code against results published outside this project: the
//! Social-GAN window counts and the constant-velocity scores of the
//! benchmark protocol, and constant velocity under the RDB authors' scoring.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use rdb_eval::{
    Accumulator, Forecast, Pick, Protocol, Tracks, constant_velocity, score_into, windows,
};
use rdb_ingest::annotations::{self, Format, Position};

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../recordings/eth_ucy")
        .join(rel)
}

fn tracks(rel: &str, format: Format) -> Tracks {
    let rows = annotations::read(&data(rel), format, 10).unwrap();
    Tracks::from_rows(rows.into_iter().map(|o| {
        let p = match o.position {
            Position::World { x, y } => [x, y],
            Position::Normalized { row, col } => [row, col],
            other => panic!("unexpected position {other:?}"),
        };
        (o.frame, o.id, p)
    }))
}

fn constant_velocity_score(
    protocol: Protocol,
    scenes: &[Tracks],
    horizon: usize,
) -> (f64, f64, usize) {
    let mut acc = Accumulator::default();
    for t in scenes {
        let w = windows(protocol, t);
        let f: Vec<Vec<Forecast>> = w
            .iter()
            .map(|w| {
                w.agents
                    .iter()
                    .map(|a| constant_velocity(a, w.steps))
                    .collect()
            })
            .collect();
        score_into(&mut acc, protocol, &w, &f, horizon, Pick::Mean, 0.0);
    }
    let s = acc.finish().unwrap();
    (s.ade, s.fde, s.agents)
}

/// The five benchmark test sets: ETH, HOTEL, UNIV (students001 + students003), ZARA1, ZARA2.
const BENCHMARK: [(&str, &[&str], usize, f64, f64); 5] = [
    ("eth", &["eth/world.txt"], 181, 1.00, 2.23),
    ("hotel", &["hotel/world.txt"], 1053, 0.32, 0.62),
    (
        "univ",
        &["extra/students001/world.txt", "univ/world.txt"],
        24334,
        0.52,
        1.17,
    ),
    ("zara01", &["zara01/world.txt"], 2253, 0.43, 0.96),
    ("zara02", &["zara02/world.txt"], 5833, 0.33, 0.73),
];

#[test]
fn benchmark_windows_and_constant_velocity_match_published_numbers() {
    let (mut ade_sum, mut fde_sum) = (0.0, 0.0);
    for (name, files, count, ade, fde) in BENCHMARK {
        let scenes: Vec<Tracks> = files.iter().map(|f| tracks(f, Format::World)).collect();
        let (a, f, n) = constant_velocity_score(Protocol::Benchmark, &scenes, 12);
        eprintln!("{name}: {n} pedestrian-windows, ADE {a:.4} FDE {f:.4}");
        assert_eq!(n, count, "{name}: pedestrian-windows");
        assert!((a - ade).abs() < 0.006, "{name}: ADE {a:.4} vs {ade}");
        assert!((f - fde).abs() < 0.006, "{name}: FDE {f:.4} vs {fde}");
        ade_sum += a;
        fde_sum += f;
    }
    assert!(
        (ade_sum / 5.0 - 0.52).abs() < 0.006,
        "average ADE {}",
        ade_sum / 5.0
    );
    assert!(
        (fde_sum / 5.0 - 1.14).abs() < 0.006,
        "average FDE {}",
        fde_sum / 5.0
    );
}

#[test]
fn paper_protocol_constant_velocity_as_the_authors_score_it() {
    let scenes = ["eth", "hotel", "univ", "zara01", "zara02"]
        .map(|s| tracks(&format!("{s}/pixel_pos.csv"), Format::PixelPos));
    for (horizon, want_ade, want_fde) in [(8, 0.029, 0.057), (12, 0.045, 0.089)] {
        let (mut a, mut f) = (0.0, 0.0);
        for t in &scenes {
            let s = constant_velocity_score(Protocol::Paper, std::slice::from_ref(t), horizon);
            a += s.0 / 5.0;
            f += s.1 / 5.0;
        }
        eprintln!("paper horizon {horizon}: ADE {a:.4} FDE {f:.4}");
        assert!(
            (a - want_ade).abs() < 0.002,
            "horizon {horizon}: ADE {a:.4}"
        );
        assert!(
            (f - want_fde).abs() < 0.003,
            "horizon {horizon}: FDE {f:.4}"
        );
    }
}

/// Every benchmark file, the training split of a test set being all but its own.
const BENCHMARK_FILES: [(&str, &str); 8] = [
    ("eth", "eth/world.txt"),
    ("hotel", "hotel/world.txt"),
    ("univ", "extra/students001/world.txt"),
    ("univ", "univ/world.txt"),
    ("zara01", "zara01/world.txt"),
    ("zara02", "zara02/world.txt"),
    ("", "extra/zara03/world.txt"),
    ("", "extra/uni_examples/world.txt"),
];

/// `cv_sampled`'s best of 20 and constant velocity's single ADE / FDE on
/// one test set, its noise fitted on the other files.
fn cv_sampled_scores(test_set: &str, seed: u64) -> ((f64, f64), (f64, f64), rdb_eval::CvNoise) {
    use rand::SeedableRng;
    let load = |keep: &dyn Fn(&str) -> bool| -> Vec<Vec<rdb_eval::Window>> {
        BENCHMARK_FILES
            .iter()
            .filter(|(set, _)| keep(set))
            .map(|(_, f)| windows(Protocol::Benchmark, &tracks(f, Format::World)))
            .collect()
    };
    let train: Vec<rdb_eval::Window> = load(&|s| s != test_set).concat();
    let noise = rdb_eval::CvNoise::fit(&train, 12, 0.05).unwrap();
    let (mut best, mut cv) = (Accumulator::default(), Accumulator::default());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for w in load(&|s| s == test_set) {
        let f: Vec<Vec<Forecast>> = w
            .iter()
            .map(|w| {
                w.agents
                    .iter()
                    .map(|a| rdb_eval::cv_sampled(a, w.steps, &noise, 20, &mut rng))
                    .collect()
            })
            .collect();
        score_into(&mut best, Protocol::Benchmark, &w, &f, 12, Pick::Best, 0.01);
        score_into(&mut cv, Protocol::Benchmark, &w, &f, 12, Pick::Mean, 0.01);
    }
    let (b, c) = (best.finish().unwrap(), cv.finish().unwrap());
    ((b.ade, b.fde), (c.ade, c.fde), noise)
}

#[test]
fn cv_sampled_best_of_20_beats_constant_velocity_on_every_test_set_and_repeats() {
    let (mut best_sum, mut cv_sum) = ((0.0, 0.0), (0.0, 0.0));
    for (set, ..) in BENCHMARK {
        let (best, cv, noise) = cv_sampled_scores(set, 7);
        eprintln!(
            "{set}: noise fitted on {} agent-windows, heading {:.1} deg, log speed {:.3}; \
             cv_sampled@best20 {:.3} / {:.3}, const_vel {:.3} / {:.3}",
            noise.agents,
            noise.heading_sigma.to_degrees(),
            noise.log_speed_sigma,
            best.0,
            best.1,
            cv.0,
            cv.1
        );
        assert!(
            best.0 < cv.0 && best.1 < cv.1,
            "{set}: {best:?} against {cv:?}"
        );
        best_sum = (best_sum.0 + best.0 / 5.0, best_sum.1 + best.1 / 5.0);
        cv_sum = (cv_sum.0 + cv.0 / 5.0, cv_sum.1 + cv.1 / 5.0);
    }
    eprintln!(
        "average: cv_sampled@best20 {:.3} / {:.3}, const_vel {:.3} / {:.3}",
        best_sum.0, best_sum.1, cv_sum.0, cv_sum.1
    );
    assert_eq!(
        cv_sampled_scores("zara01", 7),
        cv_sampled_scores("zara01", 7)
    );
    assert_ne!(
        cv_sampled_scores("zara01", 7).0,
        cv_sampled_scores("zara01", 8).0
    );
}
