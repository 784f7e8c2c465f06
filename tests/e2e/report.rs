//! `rdb report` on the tiny fixture: metrics.json, review logs whose
//! predictions recompute every metric, figures, documents, determinism and
//! Rerun's view of the predictions.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

use super::train::{TINY, fixture, train_args_with};
use super::{fails, ok, s};

/// TINY with B's ablation variants of Table II, B(s, c), two Bs of each
/// kind (so every prediction checked below is two members' pool), and a
/// small evaluation.
fn config(dir: &Path) -> PathBuf {
    let text = TINY
        .replace(
            "ablations = []\n",
            "ablations = [\"s\", \"s,l\", \"s,h\", \"s,c\"]\n",
        )
        .replace("[b]\n", "[b]\nmembers = 2\n")
        + "[eval]\nsamples = 4\ntemperature = 0.21\ntemperature_sweep = [0.21, 1.0]\nsweep_stride = 8\n";
    let path = dir.join("report.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `rdb report` of fold zara01 with the fixture's tables and logs, and `extra` settings.
fn report_args<'a>(
    dir: &'a Path,
    config: &'a Path,
    checkpoints: &'a Path,
    run: &'a str,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let f = fixture();
    let mut args = vec![
        "report",
        "--fold",
        "zara01",
        "--run",
        run,
        "--config",
        s(config),
        "--tables",
        s(&f.tables),
        "--logs",
        s(&f.logs),
        "--manifest",
        s(&f.manifest),
        "--checkpoints",
        s(checkpoints),
        "--reports",
        s(dir),
    ];
    args.extend_from_slice(extra);
    args
}

fn report(dir: &Path, config: &Path, checkpoints: &Path, run: &str) -> String {
    ok(&report_args(dir, config, checkpoints, run, &[]))
}

/// `rdb train` of fold zara01 with the report's config, as `just train` before `just report`.
fn train(config: &Path, checkpoints: &Path) {
    ok(&train_args_with(
        config,
        &fixture().tables,
        checkpoints,
        &[],
    ));
}

/// The topics a Foxglove layout names: every key or string that starts
/// with `/`, up to a message path's filter or field.
fn layout_topics(v: &Value) -> std::collections::BTreeSet<String> {
    let topic = |s: &str| s.split(['{', '.']).next().unwrap_or(s).to_string();
    let mut out = std::collections::BTreeSet::new();
    match v {
        Value::String(s) if s.starts_with('/') => {
            out.insert(topic(s));
        }
        Value::Array(items) => items.iter().for_each(|x| out.extend(layout_topics(x))),
        Value::Object(map) => {
            for (k, x) in map {
                if k.starts_with('/') {
                    out.insert(topic(k));
                }
                out.extend(layout_topics(x));
            }
        }
        _ => {}
    }
    out
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Every `/prediction/<model>` message of a review log.
fn predictions(log: &Path, model: &str) -> Vec<Value> {
    let rec = rdb_log::McapRecording::open(log).unwrap();
    rec.json_messages::<Value>(&format!("/prediction/{model}"))
        .unwrap()
        .into_iter()
        .map(|(_, v)| v)
        .collect()
}

fn point(v: &Value) -> Option<[f64; 2]> {
    let a = v.as_array()?;
    Some([a[0].as_f64()?, a[1].as_f64()?])
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Which path of a message is scored.
#[derive(Clone, Copy)]
enum Scored {
    First,
    Mean,
    Best,
}

fn path_of(
    msg: &Value,
    which: Scored,
    horizon: usize,
    truth: &[Option<[f64; 2]>],
) -> Vec<[f64; 2]> {
    let parse = |v: &Value| -> Vec<[f64; 2]> {
        v.as_array()
            .unwrap()
            .iter()
            .take(horizon)
            .map(|p| point(p).unwrap())
            .collect()
    };
    match which {
        Scored::First => parse(&msg["samples"][0]),
        Scored::Mean => parse(&msg["mean"]),
        Scored::Best => msg["samples"]
            .as_array()
            .unwrap()
            .iter()
            .map(parse)
            .min_by(|a, b| {
                let ade = |p: &Vec<[f64; 2]>| {
                    let e: Vec<f64> = p
                        .iter()
                        .zip(truth)
                        .filter_map(|(p, t)| t.map(|t| dist(*p, t)))
                        .collect();
                    e.iter().sum::<f64>() / e.len().max(1) as f64
                };
                ade(a).total_cmp(&ade(b))
            })
            .unwrap(),
    }
}

/// ADE under the paper rule, recomputed from the log: per window, each
/// step's mean error over the agents scored at it (0 if none), averaged over
/// the steps; then the sum over windows divided by the windows scored.
fn paper_ade(msgs: &[Value], horizon: usize, which: Scored, windows: f64) -> f64 {
    let mut by_window: BTreeMap<i64, Vec<&Value>> = BTreeMap::new();
    for m in msgs {
        if m["horizons"]
            .as_array()
            .unwrap()
            .iter()
            .any(|h| h.as_u64() == Some(horizon as u64))
        {
            by_window
                .entry(m["window_start"].as_i64().unwrap())
                .or_default()
                .push(m);
        }
    }
    let round = |p: [f64; 2]| p.map(|v| (v * 1e4).round() / 1e4);
    let mut total = 0.0;
    for agents in by_window.values() {
        let mut sum = vec![0.0; horizon];
        let mut n = vec![0usize; horizon];
        for m in agents {
            let truth: Vec<Option<[f64; 2]>> = m["truth"]
                .as_array()
                .unwrap()
                .iter()
                .take(horizon)
                .map(point)
                .collect();
            let path = path_of(m, which, horizon, &truth);
            for (k, (t, p)) in truth.iter().zip(&path).enumerate() {
                if let Some(t) = t {
                    sum[k] += dist(round(*p), round(*t));
                    n[k] += 1;
                }
            }
        }
        total += sum
            .iter()
            .zip(&n)
            .map(|(s, &n)| if n == 0 { 0.0 } else { s / n as f64 })
            .sum::<f64>()
            / horizon as f64;
    }
    total / windows
}

/// ADE and FDE as means over the agents scored over all `horizon` steps
/// (the benchmark and robot rules).
fn scores_over_agents(msgs: &[Value], which: Scored, horizon: usize) -> (f64, f64, usize) {
    let (mut ade, mut fde, mut n) = (0.0, 0.0, 0);
    for m in msgs {
        let truth: Vec<Option<[f64; 2]>> =
            m["truth"].as_array().unwrap().iter().map(point).collect();
        if truth.iter().any(Option::is_none) {
            continue;
        }
        let path = path_of(m, which, horizon, &truth);
        let e: Vec<f64> = path
            .iter()
            .zip(&truth)
            .map(|(p, t)| dist(*p, t.unwrap()))
            .collect();
        ade += e.iter().sum::<f64>() / e.len() as f64;
        let fde_path = match which {
            // The best-of-N FDE takes the sample closest at the final step.
            Scored::Best => m["samples"]
                .as_array()
                .unwrap()
                .iter()
                .map(|s| dist(point(&s[horizon - 1]).unwrap(), truth[horizon - 1].unwrap()))
                .fold(f64::MAX, f64::min),
            _ => e[horizon - 1],
        };
        fde += fde_path;
        n += 1;
    }
    (ade / n as f64, fde / n as f64, n)
}

/// Runs `tests/interop/<script> <arg>` with the tests' Python (`.venv`'s,
/// first on PATH under `just test`).
fn interop_script(script: &str, arg: &Path) -> std::process::Output {
    Command::new("python3")
        .arg(super::project().join("tests/interop").join(script))
        .arg(arg)
        .output()
        .expect("python3 with the interop packages: tests/setup installs them into .venv")
}

/// [`interop_script`], which must succeed (else `what` and its output); its stdout.
fn interop_check(script: &str, arg: &Path, what: &str) -> String {
    let out = interop_script(script, arg);
    assert!(
        out.status.success(),
        "{what}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn report_scores_both_protocols_and_its_logs_recompute_its_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(tmp.path());
    let ck = tmp.path().join("ck");
    let reports = tmp.path().join("reports");
    train(&cfg, &ck);
    let contract = ck.join("zara01/fold.json");
    let trained_at = std::fs::metadata(&contract).unwrap().modified().unwrap();
    let out = report(&reports, &cfg, &ck, "a");
    assert!(out.contains("zara01"), "{out}");
    assert_eq!(
        std::fs::metadata(&contract).unwrap().modified().unwrap(),
        trained_at,
        "the report only reads the fold's contract"
    );
    let run = reports.join("a");
    let m = read_json(&run.join("metrics.json"));
    // The benchmark's Bs trained in metres on the other benchmark log, zara02's.
    let fold = read_json(&contract);
    let spaces: Vec<(&str, &str, u64)> = fold["stages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["role"]["kind"] == "b")
        .map(|s| {
            (
                s["stage"].as_str().unwrap(),
                s["role"]["space"].as_str().unwrap(),
                s["role"]["member"].as_u64().unwrap_or(0),
            )
        })
        .collect();
    for (stage, space) in [
        ("b", "image"),
        ("b_s", "image"),
        ("b_ground", "ground"),
        ("b_s_ground", "ground"),
        ("b_s_c", "image"),
        ("b_s_c_ground", "ground"),
    ] {
        for (name, member) in [(stage.to_string(), 0), (format!("{stage}.1"), 1)] {
            assert!(
                spaces.contains(&(name.as_str(), space, member)),
                "{name} in {space}: {spaces:?}"
            );
        }
    }
    assert!(
        fold["tables"].get("zara02_bench").is_some()
            && fold["tables"].get("zara01_bench").is_none(),
        "the benchmark split is the other scene's log: {}",
        fold["tables"]
    );

    // The layout of metrics.json.
    for (protocol, horizons) in [("paper", &["8", "12"][..]), ("benchmark", &["12"][..])] {
        for scene in ["zara01", "average"] {
            for model in [
                "rdb",
                "rdb@mean",
                "rdb@best4",
                "b_lstm",
                "b_lstm@best4",
                "b_s_l",
                "b_s_h",
                "b_s_c",
                "const_vel",
                "linear",
            ] {
                for h in horizons {
                    let score = &m[protocol][scene][model][h];
                    for field in [
                        "ade",
                        "fde",
                        "windows",
                        "agents",
                        "nll",
                        "coverage_1sigma",
                        "coverage_2sigma",
                    ] {
                        assert!(
                            score.get(field).is_some(),
                            "{protocol}/{scene}/{model}/{h} lacks {field}: {score}"
                        );
                    }
                    assert!(
                        score["ade"].as_f64().unwrap().is_finite(),
                        "{protocol}/{model}/{h}"
                    );
                }
            }
        }
    }
    assert!(
        m["paper"]["zara01"]["rdb@mean"]["12"]["nll"]
            .as_f64()
            .is_some()
    );
    assert!(m["paper"]["zara01"]["const_vel"]["12"]["nll"].is_null());
    // cv_sampled, its noise fitted on the four training scenes: its single
    // prediction is constant velocity's.
    for h in ["8", "12"] {
        let cv = &m["paper"]["zara01"]["const_vel"][h];
        assert_eq!(
            m["paper"]["zara01"]["cv_sampled@mean"][h]["ade"], cv["ade"],
            "{h}"
        );
        assert!(
            m["paper"]["zara01"]["cv_sampled@best4"][h]["ade"]
                .as_f64()
                .unwrap()
                .is_finite()
        );
    }

    // Every metric recomputed from scores.arrow with Python polars.
    let said = interop_check(
        "metrics_from_scores.py",
        &run,
        "metrics.json does not recompute from scores.arrow",
    );
    let entries: usize = said.split_whitespace().next().unwrap().parse().unwrap();
    assert!(entries > 40, "{said}");
    // ... and a metrics.json that is not the table's fails the check.
    let tampered = tmp.path().join("tampered");
    std::fs::create_dir_all(&tampered).unwrap();
    std::fs::copy(run.join("scores.arrow"), tampered.join("scores.arrow")).unwrap();
    let mut changed = m.clone();
    changed["paper"]["zara01"]["rdb@mean"]["12"]["ade"] = serde_json::json!(0.5);
    std::fs::write(tampered.join("metrics.json"), changed.to_string()).unwrap();
    let refused = interop_script("metrics_from_scores.py", &tampered);
    assert!(
        !refused.status.success()
            && String::from_utf8_lossy(&refused.stderr).contains("/paper/zara01/rdb@mean/12/ade"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    eprintln!("scores.arrow: {said}");

    // Every metric recomputed from the review logs alone.
    let paper_log = run.join("review/zara01.mcap");
    for (model, variant, which) in [
        ("const_vel", "const_vel", Scored::First),
        ("rdb", "rdb", Scored::First),
        ("rdb", "rdb@mean", Scored::Mean),
        ("rdb", "rdb@best4", Scored::Best),
        ("b_lstm", "b_lstm@mean", Scored::Mean),
        ("b_s_c", "b_s_c@mean", Scored::Mean),
    ] {
        let msgs = predictions(&paper_log, model);
        for h in [8usize, 12] {
            let score = &m["paper"]["zara01"][variant][h.to_string()];
            let windows = score["windows"].as_f64().unwrap();
            let ours = paper_ade(&msgs, h, which, windows);
            let want = score["ade"].as_f64().unwrap();
            assert!(
                (ours - want).abs() < 1e-4,
                "paper {variant} {h}: log gives {ours}, metrics.json {want}"
            );
        }
    }
    let bench_log = run.join("review/zara01_bench.mcap");
    for (model, variant, which) in [
        ("const_vel", "const_vel", Scored::First),
        ("rdb", "rdb@mean", Scored::Mean),
        ("rdb", "rdb@best4", Scored::Best),
        ("b_s_c", "b_s_c@mean", Scored::Mean),
    ] {
        let (ade, fde, n) = scores_over_agents(&predictions(&bench_log, model), which, 12);
        let score = &m["benchmark"]["zara01"][variant]["12"];
        assert_eq!(n as u64, score["agents"].as_u64().unwrap(), "{variant}");
        assert!(
            (ade - score["ade"].as_f64().unwrap()).abs() < 1e-3,
            "benchmark {variant} ADE {ade} vs {score}"
        );
        assert!(
            (fde - score["fde"].as_f64().unwrap()).abs() < 1e-3,
            "benchmark {variant} FDE {fde} vs {score}"
        );
    }

    // The review log keeps the scene log and adds what R and D see.
    let rec = rdb_log::McapRecording::open(&paper_log).unwrap();
    let topics = rec.topics();
    for t in [
        "/camera/image",
        "/agents",
        "/metrics",
        "/frames/clahe",
        "/r/reconstruction",
        "/d/imagined",
        "/prediction/rdb/overlay",
        "/prediction/rdb/points",
        "/camera/calibration",
        "/camera/prediction/rdb",
    ] {
        assert!(topics.iter().any(|x| x == t), "{t} missing from {topics:?}");
    }
    assert!(rec.attachment("reference.png").unwrap().is_some());
    // Every topic the shipped Foxglove layout shows is in the review log.
    let layout =
        std::fs::read_to_string(super::project().join("docs/viewers/rdb-review.foxglove.json"))
            .unwrap();
    let named = layout_topics(&serde_json::from_str(&layout).unwrap());
    assert!(named.len() >= 8, "{named:?}");
    for t in &named {
        assert!(
            topics.iter().any(|x| x == t),
            "the layout's {t} is not in {topics:?}"
        );
    }

    // The review log opens in Rerun's web viewer (headless chromium) with the
    // shipped blueprint: its views, no errors, predictions over the camera.
    interop_check(
        "rerun_web.py",
        &paper_log,
        "the review log does not open in Rerun's web viewer",
    );

    // Figures and documents.
    for f in [
        "zara01_trajectories",
        "zara01_frames",
        "zara01_losses",
        "error_vs_horizon",
        "scene_bars",
        "temperature",
    ] {
        let png = run.join(format!("figures/{f}.png"));
        let img = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
        assert!(img.width() > 200 && img.height() > 100, "{f}");
    }
    // The error at each step has a panel per protocol: paper and benchmark.
    let horizon = image::open(run.join("figures/error_vs_horizon.png")).unwrap();
    assert_eq!(horizon.width(), 1200);
    let md = std::fs::read_to_string(run.join("report.md")).unwrap();
    for section in [
        "Table I",
        "Table II",
        "Benchmark protocol",
        "Calibration",
        "temperature",
        "Best-of-K rule: every `@best4` number is the per-agent minimum",
        "fitted on the fold's training split",
        "What R keeps of the test scene",
    ] {
        assert!(md.contains(section), "report.md lacks {section}");
    }
    // R's reconstruction error, the foreground apart, is the fold's own.
    let results = read_json(&run.join("folds/zara01.json"));
    let r = &results["reconstruction"];
    let (fg, bg) = (
        r["foreground"].as_f64().unwrap(),
        r["background"].as_f64().unwrap(),
    );
    assert!(
        fg.is_finite() && bg.is_finite() && fg > 0.0 && bg > 0.0,
        "{r}"
    );
    assert!(
        (0.0..1.0).contains(&r["foreground_share"].as_f64().unwrap()),
        "{r}"
    );
    let html = std::fs::read_to_string(run.join("report.html")).unwrap();
    assert!(
        html.contains("data:image/png;base64,"),
        "report.html embeds its figures"
    );

    // A second report of the same fold, with nothing it reads changed,
    // reads the fold back; --rescore scores it again, and the same seed
    // gives the same numbers.
    let fold_file = run.join("folds/zara01.json");
    let (a, fold_a) = (
        std::fs::read_to_string(run.join("metrics.json")).unwrap(),
        std::fs::read(&fold_file).unwrap(),
    );
    let again = report(&reports, &cfg, &ck, "a");
    assert!(
        again.contains("fold zara01: nothing it reads has changed"),
        "{again}"
    );
    assert_eq!(std::fs::read(&fold_file).unwrap(), fold_a);
    let rescored = ok(&report_args(&reports, &cfg, &ck, "a", &["--rescore"]));
    assert!(!rescored.contains("read back"), "{rescored}");
    let b = std::fs::read_to_string(run.join("metrics.json")).unwrap();
    assert_eq!(a, b, "a second report gives other numbers");

    // The report's own settings may change; a training setting may not.
    ok(&report_args(
        &reports,
        &cfg,
        &ck,
        "c",
        &["--set", "eval.samples=2"],
    ));
    let err = fails(&report_args(
        &reports,
        &cfg,
        &ck,
        "d",
        &["--set", "b.hidden=9"],
    ));
    assert!(
        err.contains("fold zara01")
            && err.contains("b.hidden: 16 -> 9")
            && err.contains("just train zara01"),
        "{err}"
    );
    assert!(
        !reports.join("d").exists(),
        "a refused report writes nothing"
    );

    // Rerun draws the predictions: its MCAP import maps the point clouds.
    let rrd = tmp.path().join("zara01.rrd");
    let status = Command::new("rerun")
        .args(["mcap", "convert", s(&paper_log), "-o", s(&rrd)])
        .status();
    let status = status
        .expect("rerun is needed for this test: pip install -r tests/interop/requirements.txt");
    assert!(status.success(), "rerun mcap convert failed");
    let printed = Command::new("rerun")
        .args(["rrd", "print", "--verbose", s(&rrd)])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&printed.stdout);
    assert!(
        text.lines()
            .any(|l| l.contains("/prediction/rdb/points") && l.contains("Points3D:positions")),
        "rerun does not show /prediction/rdb/points as Points3D: {}",
        &text[..text.len().min(2000)]
    );
}

/// `rdb report` of `fold` with no config of its own, into `dir`: it must fail.
fn refused_report(fold: &str, dir: &Path) -> String {
    let f = fixture();
    fails(&[
        "report",
        "--fold",
        fold,
        "--tables",
        s(&f.tables),
        "--logs",
        s(&f.logs),
        "--manifest",
        s(&f.manifest),
        "--checkpoints",
        s(&dir.join("ck")),
        "--reports",
        s(&dir.join("r")),
    ])
}

#[test]
fn report_of_an_untrained_fold_fails_at_once_naming_just_train() {
    let tmp = tempfile::tempdir().unwrap();
    let started = std::time::Instant::now();
    let err = refused_report("eth", tmp.path());
    assert!(
        started.elapsed().as_secs_f64() < 5.0,
        "{:?}",
        started.elapsed()
    );
    assert!(
        err.contains("fold eth is not trained") && err.contains("just train eth"),
        "{err}"
    );
    assert!(
        !tmp.path().join("ck").exists(),
        "the report wrote under the checkpoints"
    );
    assert!(
        !tmp.path().join("r").exists(),
        "the report wrote a run folder"
    );
}

/// Rebuilding the documents of a run that holds no results fails naming
/// the folder, rather than announcing a report it never wrote.
#[test]
fn documents_of_an_empty_run_fail_naming_its_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let reports = tmp.path().join("r");
    let err = fails(&[
        "report",
        "--documents-only",
        "--reports",
        s(&reports),
        "--run",
        "none",
    ]);
    let run = reports.join("none");
    assert!(
        err.contains(&format!("{} holds no fold's", run.display())),
        "{err}"
    );
    assert!(!run.join("report.html").exists());
}

#[test]
fn report_names_a_fold_that_is_not_a_scene() {
    let tmp = tempfile::tempdir().unwrap();
    let err = refused_report("atlantis", tmp.path());
    assert!(err.contains("atlantis"), "{err}");
}

/// The robot fold on short simulated recordings: train on the clockwise
/// configurations, report the anticlockwise one under the robot protocol,
/// and recompute its ADE/FDE from the review log.
/// The robot-protocol ADE/FDE recomputed from `model`'s 47 windows in the
/// review log `log` equal `score` from metrics.json.
fn assert_robot_log_scores(log: &Path, model: &str, which: Scored, score: &Value) {
    let msgs = predictions(log, model);
    assert_eq!(msgs.len(), 47);
    let (ade, fde, n) = scores_over_agents(&msgs, which, 32);
    assert_eq!(n as u64, score["agents"].as_u64().unwrap());
    assert!(
        (ade - score["ade"].as_f64().unwrap()).abs() < 1e-4,
        "{model} ADE {ade} vs {score}"
    );
    assert!(
        (fde - score["fde"].as_f64().unwrap()).abs() < 1e-4,
        "{model} FDE {fde} vs {score}"
    );
}

/// Simulates the gripper recordings of a layout family (90 frames), ingests
/// them into `logs` and builds their tables in `tables`.
fn robot_recordings(dir: &Path, logs: &Path, tables: &Path, layouts: &str) {
    let robot = dir.join("robot");
    ok(&[
        "simulate",
        "robot",
        "--out",
        s(&robot),
        "--frames",
        "90",
        "--layouts",
        layouts,
    ]);
    let pics = dir.join("p");
    let mut written = Vec::new();
    let names = match layouts {
        "paper" => &["cw1", "cw2", "cw3", "cw4", "acw"][..],
        _ => &[
            "untied1",
            "untied2",
            "untied3",
            "untied4",
            "untied_val",
            "untied_acw",
        ],
    };
    for name in names {
        ok(&[
            "ingest",
            "--recording",
            s(&robot.join(format!("{name}.mcap"))),
            "--name",
            &format!("robot_{name}"),
            "--camera-topic",
            "/overhead_camera/image",
            "--position-topic",
            "/gripper/position",
            "--protocol",
            "robot",
            "--logs",
            s(logs),
            "--pictures",
            s(&pics),
        ]);
        written.push(logs.join(format!("robot_{name}.mcap")));
    }
    let written: Vec<&str> = written.iter().map(|p| s(p)).collect();
    ok(&[&["frames"][..], &written, &["--out", s(tables)]].concat());
}

/// TINY for the robot task: one agent slot, B(s) beside RDB, a small evaluation.
fn robot_config(dir: &Path, latent: usize) -> PathBuf {
    let cfg = dir.join("robot.toml");
    let text = TINY
        .replace("ablations = []\n", "ablations = [\"s\"]\nmax_agents = 1\n")
        .replace("max_agents = 8\n", "")
        .replace("latent = 8\n", &format!("latent = {latent}\n"))
        + "[eval]\nsamples = 3\ntemperature = 0.21\ntemperature_sweep = [0.21]\nsweep_stride = 8\n";
    std::fs::write(&cfg, text).unwrap();
    cfg
}

#[test]
fn robot_fold_trains_and_reports_under_the_robot_protocol() {
    robot_fold_reports("paper", "robot", "robot_acw");
}

#[test]
fn untied_robot_fold_trains_and_reports_as_a_scene_of_its_own() {
    robot_fold_reports("untied", "robot-untied", "robot_untied_acw");
}

/// The robot fold of a layout family through `rdb train` and `rdb report`:
/// every model scored under protocol `robot` on the test configuration, and
/// the review log recomputes RDB's and B(s)'s scores.
fn robot_fold_reports(layouts: &str, task: &str, fold: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let (logs, tables) = (tmp.path().join("mcap"), tmp.path().join("tables"));
    robot_recordings(tmp.path(), &logs, &tables, layouts);
    let cfg = robot_config(tmp.path(), 8);
    let manifest = tmp.path().join("manifest.toml");
    std::fs::write(&manifest, "").unwrap();
    let (reports, ck) = (tmp.path().join("reports"), tmp.path().join("ck"));
    let common = [
        "--task",
        task,
        "--fold",
        fold,
        "--config",
        s(&cfg),
        "--tables",
        s(&tables),
        "--checkpoints",
        s(&ck),
    ];
    ok(&[&["train"][..], &common].concat());
    let read = [
        "--logs",
        s(&logs),
        "--manifest",
        s(&manifest),
        "--reports",
        s(&reports),
    ];
    // A crowd report into the same folder left its bars; this one has none.
    let run = reports.join("default");
    std::fs::create_dir_all(run.join("figures")).unwrap();
    std::fs::write(run.join("figures/scene_bars.png"), b"stale").unwrap();
    let out = ok(&[&["report"][..], &common, &read].concat());
    assert!(out.contains(fold), "{out}");
    let m = read_json(&run.join("metrics.json"));
    assert!(
        m.get("paper").is_none() && m.get("benchmark").is_none(),
        "only the robot protocol: {m}"
    );
    for model in [
        "rdb",
        "rdb@mean",
        "rdb@best3",
        "b_lstm",
        "const_vel",
        "linear",
        "still",
    ] {
        let score = &m["robot"][fold][model]["32"];
        assert!(
            score["ade"].as_f64().is_some_and(f64::is_finite),
            "robot {model}: {score}"
        );
    }
    // 90 frames: windows start at 0..=46, each scoring the one gripper.
    assert_eq!(
        m["robot"][fold]["const_vel"]["32"]["windows"].as_u64(),
        Some(47)
    );
    let log = run.join(format!("review/{fold}.mcap"));
    for (model, variant, which) in [
        ("rdb", "rdb", Scored::First),
        ("b_lstm", "b_lstm@mean", Scored::Mean),
    ] {
        let score = &m["robot"][fold][variant]["32"];
        assert_robot_log_scores(&log, model, which, score);
    }
    assert!(
        run.join(format!("figures/{fold}_trajectories.png"))
            .exists()
    );
    let md = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(
        md.contains("Robot task"),
        "report.md lacks the robot section"
    );
    // Its figures show the robot protocol alone: the error at each step in
    // one panel, and no paper-protocol bars with nothing to draw.
    let horizon = image::open(run.join("figures/error_vs_horizon.png")).unwrap();
    assert_eq!(horizon.width(), 600);
    assert!(!md.contains("scene_bars") && !run.join("figures/scene_bars.png").exists());
    // The probe reads the same contract and writes beside the report.
    let out = ok(&[&["probe"][..], &common, &read].concat());
    let probe = read_json(&run.join(format!("probe/{fold}.json")));
    for (frame, expected) in [
        ("scene_frame", &["s", "l", "h", "s,h"][..]),
        ("agent_frame", &["s", "l", "h", "c", "fg", "s,c", "s,h"][..]),
    ] {
        let rows = probe[frame]["rows"].as_array().unwrap();
        let features: Vec<&str> = rows
            .iter()
            .map(|r| r["features"].as_str().unwrap())
            .collect();
        assert_eq!(features, expected, "{out}");
        for r in rows {
            let a = r["test_accuracy"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&a), "{r}");
        }
    }
    // One gripper, 47 windows of 90 frames per configuration.
    assert_eq!(probe["test_windows"].as_u64(), Some(47), "{probe}");
    assert_eq!(probe["train_windows"].as_u64(), Some(4 * 47), "{probe}");
    if layouts == "untied" {
        // The validation fold trains on what the test fold trains on, and
        // neither reads the other's configuration.
        let planned = |fold: &str| -> Vec<String> {
            let mut args = [&["train"][..], &common, &["--plan"]].concat();
            let at = args.iter().position(|a| *a == "--fold").unwrap() + 1;
            args[at] = fold;
            let plan: serde_json::Value = serde_json::from_str(&ok(&args)).unwrap();
            let units = plan["units"].as_array().unwrap().iter();
            let inputs = units.flat_map(|u| u["inputs"].as_array().unwrap().iter());
            inputs.map(|i| i.as_str().unwrap().to_string()).collect()
        };
        let (val, test) = (planned("robot_untied_val"), planned(fold));
        assert!(
            val.iter().all(|i| !i.contains("robot_untied_acw")),
            "{val:?}"
        );
        assert!(
            test.iter().all(|i| !i.contains("robot_untied_val")),
            "{test:?}"
        );
        let tables_of =
            |inputs: &[String], scene: &str| inputs.iter().filter(|i| i.contains(scene)).count();
        for k in 1..=4 {
            let scene = format!("robot_untied{k}.");
            assert!(tables_of(&val, &scene) > 0);
            assert_eq!(tables_of(&val, &scene), tables_of(&test, &scene));
        }
        // With half the configurations held out of D, `h` is also fitted on them alone.
        let held = ["--set", "b.unseen_by_d=0.5"];
        ok(&[&["train"][..], &common, &held].concat());
        let run = ["--run", "held"];
        ok(&[&["probe"][..], &common, &read, &held, &run].concat());
        let probe = read_json(&reports.join(format!("held/probe/{fold}.json")));
        let rows = probe["scene_frame"]["rows"].as_array().unwrap();
        let features: Vec<&str> = rows
            .iter()
            .map(|r| r["features"].as_str().unwrap())
            .collect();
        assert_eq!(features, ["s", "l", "h", "s,h", "h_unseen"]);
        let accuracy = rows[4]["test_accuracy"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&accuracy), "{probe}");
    }
}

/// One unsupervised transfer row, crowd to robot, through ingest, train and
/// report: B trained on the crowd fold predicts the gripper with R and
/// D_unsup trained on the robot's images only, at the crowd's latent size
/// (which differs from the robot config's own); its review log recomputes
/// its metrics.
#[test]
fn transfer_row_crowd_to_robot_runs_and_its_log_recomputes_its_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let f = fixture();
    let (logs, tables) = (tmp.path().join("mcap"), tmp.path().join("tables"));
    for (from, to) in [(&f.logs, &logs), (&f.tables, &tables)] {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let p = e.unwrap().path();
            std::fs::copy(&p, to.join(p.file_name().unwrap())).unwrap();
        }
    }
    robot_recordings(tmp.path(), &logs, &tables, "paper");
    let robot_cfg = robot_config(tmp.path(), 6);
    let crowd_cfg = config(tmp.path());
    let (reports, ck) = (tmp.path().join("reports"), tmp.path().join("ck"));
    let row = "b_src_rtarg_dunsup";
    let common = [
        "--to",
        "robot",
        "--crowd-config",
        s(&crowd_cfg),
        "--robot-config",
        s(&robot_cfg),
        "--tables",
        s(&tables),
        "--logs",
        s(&logs),
        "--manifest",
        s(&f.manifest),
        "--checkpoints",
        s(&ck),
        "--reports",
        s(&reports),
    ];
    let rows = format!("{row},b_src_s");
    let out = ok(&[&["transfer", "--rows", &rows][..], &common].concat());
    assert!(out.contains(row), "{out}");
    let run = reports.join("default");
    let m = read_json(&run.join("metrics.json"));
    let scores = &m["transfer"]["robot"];
    assert!(
        scores.get("b_src_rtarg_dtarg").is_none(),
        "only the rows asked for: {scores}"
    );
    // The robot's own R (latent 6) and R_targ at the crowd's latent size (8).
    let stages: Vec<String> = std::fs::read_dir(ck.join("robot_acw"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        stages.iter().filter(|n| n.starts_with("r-")).count(),
        2,
        "{stages:?}"
    );
    assert_eq!(
        stages.iter().filter(|n| n.starts_with("d-")).count(),
        2,
        "the robot's D and D_unsup: {stages:?}"
    );
    let log = run.join("review/transfer_robot_acw.mcap");
    for name in [row, "b_src_s"] {
        let score = &scores[name]["32"];
        assert_eq!(score["windows"].as_u64(), Some(47), "{name}: {score}");
        assert_robot_log_scores(&log, name, Scored::First, score);
    }
    assert!(run.join("figures/transfer.png").exists());
    assert!(run.join("figures/transfer_robot_trajectories.png").exists());
    let md = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(md.contains("Transfer (Table III)"), "{md}");
    assert!(md.contains(row));
    // A row that is not in the table is named.
    let err = fails(&[&["transfer", "--rows", "b_src_magic"][..], &common].concat());
    assert!(err.contains("b_src_magic"), "{err}");
}
