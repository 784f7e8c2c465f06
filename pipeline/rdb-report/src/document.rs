//! The run's documents, rebuilt from every fold's results: `metrics.json`,
//! `report.md`, a self-contained `report.html`, and the run-wide figures.

use std::collections::BTreeMap;
use std::path::Path;

use base64::Engine;
use plotters::prelude::*;
use rdb_core::Task;
use rdb_eval::{AVERAGE, Metrics, Protocol, Score};

use crate::figures::{line_key, model_colour, png, s};
use crate::results::{FoldResults, SweepPoint, write_text};
use crate::transfer::{TransferResults, TransferRow};
use crate::{Error, Result};

/// The paper's five test scenes, in its tables' order.
const SCENES: [&str; 5] = ["eth", "hotel", "univ", "zara01", "zara02"];

/// The paper's Table I averages over the five scenes: (model, horizon, ADE, FDE).
const PAPER_TABLE_I: [(&str, usize, f64, f64); 4] = [
    ("rdb", 8, 0.046, 0.088),
    ("rdb", 12, 0.070, 0.137),
    ("b_lstm", 8, 0.064, 0.136),
    ("b_lstm", 12, 0.108, 0.234),
];

/// The paper's robot experiment, ADE on the anticlockwise test (model, ADE).
const PAPER_ROBOT: [(&str, f64); 2] = [("rdb", 0.10), ("b_lstm", 0.28)];

/// The paper's numbers for the transfer rows that are also its Table I and
/// robot experiments (same models): (target, row, ADE). Its Table III's other
/// values are not in the material this project has, so none are shown.
const PAPER_TRANSFER: [(&str, &str, f64); 4] = [
    ("robot", "rdb_targ", 0.10),
    ("robot", "b_targ_s", 0.28),
    ("crowd", "rdb_targ", 0.070),
    ("crowd", "b_targ_s", 0.108),
];

/// Published constant velocity under the benchmark rule, per test set.
const PUBLISHED_CONST_VEL: [(&str, f64, f64); 6] = [
    ("eth", 1.00, 2.23),
    ("hotel", 0.32, 0.62),
    ("univ", 0.52, 1.17),
    ("zara01", 0.43, 0.96),
    ("zara02", 0.33, 0.73),
    (AVERAGE, 0.52, 1.14),
];

/// Published averages on the benchmark (best of 20 unless said).
const PUBLISHED_BENCHMARK: [(&str, f64, f64); 4] = [
    ("Social-GAN, best of 20", 0.61, 1.21),
    ("Social-STGCNN, best of 20", 0.44, 0.75),
    (
        "Trajectron++, best of 20, after its data-leak fix",
        0.32,
        0.55,
    ),
    ("best published single prediction (about)", 0.47, 0.90),
];

/// One block of the report, rendered both to Markdown and to HTML.
enum Block {
    Heading(u8, String),
    Para(String),
    Code(String),
    Table(Vec<String>, Vec<Vec<String>>),
    Figure(String, String),
}

/// `metrics.json` of the folds present, with each protocol's average scene.
fn metrics(folds: &[FoldResults], transfers: &[TransferResults]) -> Metrics {
    let mut m = Metrics::default();
    for f in folds {
        for (protocol, models) in &f.metrics {
            m.protocols
                .entry(*protocol)
                .or_default()
                .insert(f.fold.clone(), models.clone());
        }
    }
    m.add_averages();
    for t in transfers {
        m.transfer.insert(t.target.clone(), t.metrics.clone());
    }
    m
}

fn pair(s: Option<&Score>) -> String {
    s.map_or("–".to_string(), |s| {
        format!("{:.3} / {:.3}", s.ade, s.fde)
    })
}

fn opt3(v: Option<f64>) -> String {
    v.map_or("–".to_string(), |v| format!("{v:.3}"))
}

/// Rebuilds `metrics.json`, the run-wide figures, `report.md` and `report.html` in `out`.
pub fn write_documents(out: &Path) -> Result<()> {
    let folds = FoldResults::load_all(out)?;
    let transfers = TransferResults::load_all(out)?;
    if folds.is_empty() && transfers.is_empty() {
        return Err(Error::Data(format!(
            "{} holds no fold's or transfer's results to build documents from: report a fold into it first",
            out.display()
        )));
    }
    let m = metrics(&folds, &transfers);
    write_text(
        &out.join("metrics.json"),
        &serde_json::to_string_pretty(&m).unwrap_or_default(),
    )?;
    crate::results::write_run_scores(out, &folds)?;
    let mut doc = vec![Block::Heading(
        1,
        "RDB: trajectory prediction report".to_string(),
    )];
    if !folds.is_empty() {
        fold_sections(&mut doc, out, &folds, &m)?;
    }
    if !transfers.is_empty() {
        transfer_section(&mut doc, out, &transfers, &m)?;
    }
    write_text(&out.join("report.md"), &markdown(&doc))?;
    write_text(&out.join("report.html"), &html(&doc, out))?;
    crate::plan::stamp_documents(out)
}

/// What every section of the folds' part of the report reads.
struct FoldDoc<'a> {
    out: &'a Path,
    folds: &'a [FoldResults],
    m: &'a Metrics,
    /// The paper's scenes present, then `average`.
    scenes: Vec<&'a str>,
    /// Whether the paper protocol scored a scene, so the per-scene bars are drawn.
    bars: bool,
    samples: usize,
    /// The best-of-K suffix, `@best<samples>`.
    best: String,
}

/// The sections built from the folds' results: goals, Tables I and II, the
/// benchmark, calibration, the robot task, temperature, figures, speed.
fn fold_sections(
    doc: &mut Vec<Block>,
    out: &Path,
    folds: &[FoldResults],
    m: &Metrics,
) -> Result<()> {
    let fold_names: Vec<&str> = folds.iter().map(|f| f.fold.as_str()).collect();
    let scenes: Vec<&str> = SCENES
        .iter()
        .copied()
        .filter(|s| fold_names.contains(s))
        .chain([AVERAGE])
        .collect();
    let samples = folds[0].samples;
    let best = format!("@best{samples}");
    let complete = scenes.len() == SCENES.len() + 1;

    error_vs_horizon(&out.join("figures/error_vs_horizon.png"), folds)?;
    // Folds of the robot task alone have no paper-protocol scene to bar.
    let bars = !bar_models(m, &scenes).is_empty();
    let bars_png = out.join("figures/scene_bars.png");
    if bars {
        scene_bars(&bars_png, m, &scenes)?;
    } else if bars_png.exists() {
        // An earlier report into this folder drew it; this one has no bars.
        std::fs::remove_file(&bars_png).map_err(|source| {
            Error::Core(rdb_core::Error::Io {
                op: "remove",
                path: bars_png.clone(),
                source,
            })
        })?;
    }
    temperature(&out.join("figures/temperature.png"), folds)?;

    // Only the crowd folds make up the paper's five-scene average.
    let crowd = m.protocols.contains_key(&Protocol::Paper);
    let coverage = match (crowd, complete) {
        (false, _) => "",
        (true, true) => " All five leave-one-out folds are present.",
        (true, false) => {
            " Not every fold is present yet: run `just report-all` (after `just train-all`) for the five-scene averages the paper reports."
        }
    };
    doc.extend([
        Block::Para(format!(
            "Folds reported: {}.{coverage} Every number below is computed by `rdb report` from the review logs' predictions; `average` is the mean over the folds listed{}.",
            fold_names.join(", "),
            if crowd && !complete {
                " (so it is not the paper's five-scene average)"
            } else {
                ""
            }
        )),
        Block::Code(report_commands(folds)),
    ]);
    eval_settings(doc, folds);

    let c = FoldDoc {
        out,
        folds,
        m,
        scenes,
        bars,
        samples,
        best,
    };
    goals(doc, &c);
    if crowd {
        table_i(doc, &c);
        table_ii(doc, &c);
    }
    if m.protocols.contains_key(&Protocol::Benchmark) {
        benchmark(doc, &c);
    }
    calibration(doc, &c);
    reconstruction(doc, &c);
    robot(doc, &c);
    temperature_section(doc, &c);
    figures(doc, &c);
    speed(doc, &c);
    Ok(())
}

/// The commands that report these folds, one per task (without `--task`
/// for results that did not record theirs).
fn report_commands(folds: &[FoldResults]) -> String {
    let mut groups: Vec<(Option<Task>, Vec<&str>)> = Vec::new();
    for f in folds {
        match groups.iter_mut().find(|(t, _)| *t == f.task) {
            Some((_, names)) => names.push(&f.fold),
            None => groups.push((f.task, vec![&f.fold])),
        }
    }
    groups
        .iter()
        .map(|(task, names)| match task {
            Some(t) => format!("rdb report --task {t} --fold {}", names.join(",")),
            None => format!("rdb report --fold {}", names.join(",")),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The evaluation settings the folds were predicted with, once if they
/// share them, else per group of folds.
fn eval_settings(doc: &mut Vec<Block>, folds: &[FoldResults]) {
    let mut groups: Vec<(String, Vec<&str>)> = Vec::new();
    for f in folds {
        let toml = f.config.eval.to_toml();
        match groups.iter_mut().find(|(t, _)| *t == toml) {
            Some((_, names)) => names.push(&f.fold),
            None => groups.push((toml, vec![&f.fold])),
        }
    }
    if let [(toml, _)] = &groups[..] {
        doc.push(Block::Para(
            "The evaluation settings, the run config's `[eval]` table (docs/training.md says what each does):"
                .to_string(),
        ));
        doc.push(Block::Code(toml.trim_end().to_string()));
        return;
    }
    doc.push(Block::Para(
        "The folds were predicted with different evaluation settings, so their averages mix them:"
            .to_string(),
    ));
    for (toml, names) in groups {
        doc.push(Block::Para(format!("Folds {}:", names.join(", "))));
        doc.push(Block::Code(toml.trim_end().to_string()));
    }
}

/// Issue 21's bars: how far below constant velocity the paper protocol's
/// single prediction must be, as a share of it.
const PAPER_BELOW_CV: f64 = 0.05;

/// The benchmark's single prediction at most this (EqMotion's level).
const BENCHMARK_SINGLE_BAR: (f64, f64) = (0.49, 1.03);

/// The benchmark's best of K at most this (AgentFormer's level, about).
const BENCHMARK_BEST_BAR: (f64, f64) = (0.25, 0.44);

/// The 2-sigma coverage of RDB's one rollout a calibrated model lands in.
const COVERAGE_BAND: (f64, f64) = (0.81, 0.91);

/// Issue 21's accuracy goals and issue 24's robot goal, each measured. A
/// row appears only where its scores are present.
fn goals(doc: &mut Vec<Block>, c: &FoldDoc) {
    doc.push(Block::Heading(2, "Goals".to_string()));
    doc.push(Block::Para(format!(
        "The goals of issue 21 (twelve steps unless said, the average over the folds present) and issue 24. A best of {} is the per-agent minimum over the samples, averaged over the agents.",
        c.samples
    )));
    doc.push(Block::Table(
        ["goal", "measured", "bar", "met?", "reference"]
            .map(String::from)
            .to_vec(),
        goal_rows(c.m, &c.scenes, &c.best),
    ));
}

/// The goals table's rows: `scenes` are the folds present, then `average`.
fn goal_rows(m: &Metrics, scenes: &[&str], best: &str) -> Vec<Vec<String>> {
    let mut rows: Vec<Vec<String>> = [8, 12]
        .into_iter()
        .filter_map(|h| paper_goal(m, h))
        .collect();
    rows.extend(benchmark_single_goal(m));
    rows.extend(benchmark_best_goal(m, best));
    let folds: Vec<&str> = scenes.iter().copied().filter(|s| *s != AVERAGE).collect();
    for protocol in [Protocol::Paper, Protocol::Benchmark] {
        rows.extend(scene_modules_goal(m, protocol, &folds));
    }
    for protocol in [Protocol::Paper, Protocol::Benchmark] {
        rows.extend(coverage_goal(m, protocol));
    }
    rows.extend(robot_goal(m));
    rows
}

/// The paper protocol's single prediction at least [`PAPER_BELOW_CV`] below
/// constant velocity at horizon `h`, in ADE and FDE.
fn paper_goal(m: &Metrics, h: usize) -> Option<Vec<String>> {
    let r = m.get(Protocol::Paper, AVERAGE, "rdb@mean", h)?;
    let c = m.get(Protocol::Paper, AVERAGE, "const_vel", h)?;
    let bar = (
        c.ade * (1.0 - PAPER_BELOW_CV),
        c.fde * (1.0 - PAPER_BELOW_CV),
    );
    Some(bar_row(
        format!(
            "paper, {h} steps: RDB's single prediction {:.0} % below constant velocity",
            PAPER_BELOW_CV * 100.0
        ),
        r,
        bar,
        ("CV", c),
        PAPER_TABLE_I
            .iter()
            .find(|p| p.0 == "rdb" && p.1 == h)
            .map_or(String::new(), |p| {
                format!("paper's RDB (one rollout) {:.3} / {:.3}", p.2, p.3)
            }),
    ))
}

/// A goal row where `r` must be at most `bar` in ADE and FDE, a bar set
/// from the baseline `(name, score)`.
fn bar_row(
    goal: String,
    r: &Score,
    bar: (f64, f64),
    (name, baseline): (&str, &Score),
    reference: String,
) -> Vec<String> {
    vec![
        goal,
        pair(Some(r)),
        format!(
            "{:.3} / {:.3} ({name} {})",
            bar.0,
            bar.1,
            pair(Some(baseline))
        ),
        verdict(r.ade <= bar.0 && r.fde <= bar.1, r.ade - bar.0),
        reference,
    ]
}

/// The benchmark's single prediction below constant velocity and at most
/// [`BENCHMARK_SINGLE_BAR`].
fn benchmark_single_goal(m: &Metrics) -> Option<Vec<String>> {
    let r = m.get(Protocol::Benchmark, AVERAGE, "rdb@mean", 12)?;
    let c = m.get(Protocol::Benchmark, AVERAGE, "const_vel", 12)?;
    let bar = (
        BENCHMARK_SINGLE_BAR.0.min(c.ade),
        BENCHMARK_SINGLE_BAR.1.min(c.fde),
    );
    Some(bar_row(
        "benchmark: RDB's single prediction below constant velocity and EqMotion's level"
            .to_string(),
        r,
        bar,
        ("CV", c),
        "EqMotion 0.49 / 1.03, SingularTrajectory 0.47 / 0.90".to_string(),
    ))
}

/// The benchmark's best of K below `cv_sampled`'s and at most
/// [`BENCHMARK_BEST_BAR`].
fn benchmark_best_goal(m: &Metrics, best: &str) -> Option<Vec<String>> {
    let r = m.get(Protocol::Benchmark, AVERAGE, &format!("rdb{best}"), 12)?;
    let c = m.get(
        Protocol::Benchmark,
        AVERAGE,
        &format!("cv_sampled{best}"),
        12,
    )?;
    let bar = (
        BENCHMARK_BEST_BAR.0.min(c.ade),
        BENCHMARK_BEST_BAR.1.min(c.fde),
    );
    Some(bar_row(
        format!(
            "benchmark: RDB's best of {} below `cv_sampled`'s",
            best.trim_start_matches("@best")
        ),
        r,
        bar,
        ("cv_sampled", c),
        "AgentFormer 0.23 / 0.39, SingularTrajectory 0.21 / 0.32".to_string(),
    ))
}

/// R and D help: RDB's single prediction at least as good as B(s)'s (ADE)
/// on all the folds present but one.
fn scene_modules_goal(m: &Metrics, protocol: Protocol, folds: &[&str]) -> Option<Vec<String>> {
    let h = protocol.max_horizon();
    let pairs: Vec<(f64, f64)> = folds
        .iter()
        .filter_map(|f| {
            let r = m.get(protocol, f, "rdb@mean", h)?;
            let b = m.get(protocol, f, "b_lstm@mean", h)?;
            Some((r.ade, b.ade))
        })
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let helped = pairs.iter().filter(|(r, b)| r <= b).count();
    let needed = pairs.len().saturating_sub(1).max(1);
    Some(vec![
        format!("{protocol}: RDB's single prediction at least as good as B(s)'s (ADE)"),
        format!("{helped} of {} folds", pairs.len()),
        format!("{needed} of {}", pairs.len()),
        if helped >= needed { "yes" } else { "no" }.to_string(),
        "the paper's claim, Table II".to_string(),
    ])
}

/// RDB's one rollout puts [`COVERAGE_BAND`] of the truth inside its 2-sigma ellipse.
fn coverage_goal(m: &Metrics, protocol: Protocol) -> Option<Vec<String>> {
    let cover = m
        .get(protocol, AVERAGE, "rdb", protocol.max_horizon())?
        .coverage_2sigma?;
    let (lo, hi) = COVERAGE_BAND;
    Some(vec![
        format!("{protocol}: RDB's 2-sigma coverage near a calibrated 86.5 %"),
        format!("{:.1} %", cover * 100.0),
        format!("{:.0}-{:.0} %", lo * 100.0, hi * 100.0),
        if (lo..=hi).contains(&cover) {
            "yes"
        } else {
            "no"
        }
        .to_string(),
        String::new(),
    ])
}

/// Issue 24's goal: RDB's one rollout at most half of B(s)'s ADE on the robot's test layout.
fn robot_goal(m: &Metrics) -> Option<Vec<String>> {
    let r = m.get(Protocol::Robot, AVERAGE, "rdb", 32)?;
    let b = m.get(Protocol::Robot, AVERAGE, "b_lstm", 32)?;
    Some(vec![
        "robot: RDB (one rollout) at most half of B(s)'s ADE".to_string(),
        pair(Some(r)),
        format!("{:.3} (half of {:.3})", b.ade / 2.0, b.ade),
        verdict(r.ade <= b.ade / 2.0, r.ade - b.ade / 2.0),
        format!(
            "paper: RDB {:.2}, LSTM {:.2}",
            PAPER_ROBOT[0].1, PAPER_ROBOT[1].1
        ),
    ])
}

/// Table I: RDB and B-LSTM on the paper protocol, beside the paper.
fn table_i(doc: &mut Vec<Block>, c: &FoldDoc) {
    let m = c.m;
    let scenes = &c.scenes[..];
    let samples = c.samples;
    let best = c.best.as_str();
    doc.push(Block::Heading(
        2,
        "Table I: paper protocol (normalised pixels, observe 4)".to_string(),
    ));
    doc.push(Block::Para(format!(
        "ADE / FDE in normalised image units (row/H, col/W), scored as the authors' code scores: agents present in the last observed frame and in the truth frame, truth inside [0, 1], a step without such an agent counts 0, windows at stride 1. `rdb` and `b_lstm` are one stochastic rollout (what the paper scores); `@mean` is the single prediction (a rollout that feeds back B's means and D's most probable mixture component); `{best}` is the per-agent best of {samples} rollouts. The paper's per-scene values are not in the material this project has; its five-scene averages are in the last column."
    )));
    let table_i_models = [
        "rdb",
        "rdb@mean",
        &format!("rdb{best}"),
        "b_lstm",
        "b_lstm@mean",
        "const_vel",
        &format!("cv_sampled{best}"),
        "linear",
    ]
    .map(String::from);
    for h in [8, 12] {
        let mut header = vec![format!("model, {h} steps ({:.1} s)", h as f64 * 0.4)];
        header.extend(scenes.iter().map(|s| (*s).to_string()));
        header.push("paper (average)".to_string());
        let rows = table_i_models
            .iter()
            .map(|model| {
                let mut row = vec![model.clone()];
                row.extend(
                    scenes
                        .iter()
                        .map(|sc| pair(m.get(Protocol::Paper, sc, model, h))),
                );
                row.push(
                    PAPER_TABLE_I
                        .iter()
                        .find(|p| p.0 == model && p.1 == h)
                        .map_or(String::new(), |p| format!("{:.3} / {:.3}", p.2, p.3)),
                );
                row
            })
            .collect();
        doc.push(Block::Table(header, rows));
    }
}

/// Table II: the ablation of B's scene inputs.
fn table_ii(doc: &mut Vec<Block>, c: &FoldDoc) {
    let m = c.m;
    doc.push(Block::Heading(
        2,
        "Table II: what each input of B adds (paper protocol)".to_string(),
    ));
    doc.push(Block::Para("B reads its position s and optionally R's latent l and D's hidden state h. One rollout / single prediction, averaged over the folds present.".to_string()));
    let ablation = [
        ("b_lstm", "B(s)"),
        ("b_s_l", "B(s, l)"),
        ("b_s_h", "B(s, h)"),
        ("rdb", "B(s, l, h) = RDB"),
    ];
    // Beyond the paper's four rows, B(s, c) where the run trained it.
    let crop = [("b_s_c", "B(s, c): the agent's crop")]
        .into_iter()
        .filter(|(model, _)| m.get(Protocol::Paper, AVERAGE, model, 12).is_some());
    let rows = ablation
        .into_iter()
        .chain(crop)
        .map(|(model, label)| {
            let mut row = vec![label.to_string()];
            for h in [8, 12] {
                row.push(pair(m.get(Protocol::Paper, AVERAGE, model, h)));
                row.push(pair(m.get(
                    Protocol::Paper,
                    AVERAGE,
                    &format!("{model}@mean"),
                    h,
                )));
            }
            row
        })
        .collect();
    doc.push(Block::Table(
        [
            "B's inputs",
            "8 steps, one rollout",
            "8 steps, single",
            "12 steps, one rollout",
            "12 steps, single",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
}

/// The benchmark protocol beside published constant velocity and methods.
fn benchmark(doc: &mut Vec<Block>, c: &FoldDoc) {
    let folds = c.folds;
    let m = c.m;
    let scenes = &c.scenes[..];
    let samples = c.samples;
    let best = c.best.as_str();
    doc.push(Block::Heading(
        2,
        "Benchmark protocol (meters, observe 8, predict 12)".to_string(),
    ));
    doc.push(Block::Para(format!(
        "The Social-GAN window rule on `world.txt` (UNIV = students001 + students003), ADE / FDE in meters as means over pedestrians. `{best}` takes the minimum over the samples per agent (not Social-GAN's per-scene minimum). RDB runs on the benchmark logs' frames with the fold's R and D and its Bs in meters (trained on the benchmark's standard training split, in the frame `b.ground_frame` names); their predictions and Gaussians are scored in meters as they come, and D reads the agents through each scene's homography."
    )));
    doc.push(Block::Para(cv_sampled_note(folds, best, samples)));
    let bench_models = [
        "rdb",
        "rdb@mean",
        &format!("rdb{best}"),
        "b_lstm@mean",
        &format!("b_lstm{best}"),
        "const_vel",
        &format!("cv_sampled{best}"),
        "linear",
    ]
    .map(String::from);
    let mut header = vec!["model".to_string()];
    header.extend(scenes.iter().map(|s| (*s).to_string()));
    let mut rows: Vec<Vec<String>> = bench_models
        .iter()
        .map(|model| {
            let mut row = vec![model.clone()];
            row.extend(
                scenes
                    .iter()
                    .map(|sc| pair(m.get(Protocol::Benchmark, sc, model, 12))),
            );
            row
        })
        .collect();
    let mut published = vec!["constant velocity, published".to_string()];
    published.extend(scenes.iter().map(|sc| {
        PUBLISHED_CONST_VEL
            .iter()
            .find(|p| p.0 == *sc)
            .map_or(String::new(), |p| format!("{:.2} / {:.2}", p.1, p.2))
    }));
    rows.push(published);
    for (name, a, f) in PUBLISHED_BENCHMARK {
        let mut row = vec![format!("{name}, published")];
        row.extend(scenes.iter().map(|sc| {
            if *sc == AVERAGE {
                format!("{a:.2} / {f:.2}")
            } else {
                String::new()
            }
        }));
        rows.push(row);
    }
    doc.push(Block::Table(header, rows));
    let counts: Vec<Vec<String>> = scenes
        .iter()
        .filter_map(|sc| {
            m.get(Protocol::Benchmark, sc, "const_vel", 12).map(|s| {
                vec![
                    (*sc).to_string(),
                    s.windows.to_string(),
                    s.agents.to_string(),
                ]
            })
        })
        .collect();
    doc.push(Block::Para("Windows and pedestrian-windows scored (the published counts are 181 / 1053 / 24334 / 2253 / 5833):".to_string()));
    doc.push(Block::Table(
        ["scene", "windows", "pedestrian-windows"]
            .map(String::from)
            .to_vec(),
        counts,
    ));
}

/// Calibration of the predicted Gaussians.
fn calibration(doc: &mut Vec<Block>, c: &FoldDoc) {
    let m = c.m;
    let samples = c.samples;
    let best = c.best.as_str();
    doc.push(Block::Heading(
        2,
        "Calibration (average over the folds present: 12 steps, robot 32)".to_string(),
    ));
    doc.push(Block::Para(format!(
        "Negative log-likelihood of the true positions (nats, in each protocol's units) and the share inside the predicted 1-sigma and 2-sigma ellipses; a calibrated Gaussian puts 39.3 % and 86.5 % there. `@mean` uses, per step, a Gaussian centred on the single prediction with the {samples} samples' second moments about it (B's own per-step Gaussians, added up along the path, are far too narrow: a heading error persists); the plain and `{best}` rows use the Gaussian matching the samples' spread."
    )));
    let mut rows = Vec::new();
    for protocol in Protocol::ALL {
        let horizon = protocol.max_horizon();
        for model in [
            "rdb",
            "rdb@mean",
            "b_lstm",
            "b_lstm@mean",
            "b_s_l@mean",
            "b_s_h@mean",
        ] {
            if let Some(sc) = m.get(protocol, AVERAGE, model, horizon) {
                rows.push(vec![
                    protocol.to_string(),
                    model.to_string(),
                    opt3(sc.nll),
                    opt3(sc.coverage_1sigma),
                    opt3(sc.coverage_2sigma),
                ]);
            }
        }
    }
    doc.push(Block::Table(
        [
            "protocol",
            "model",
            "NLL",
            "inside 1 sigma",
            "inside 2 sigma",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
}

/// What R keeps of each test scene: the moving foreground's
/// reconstruction error against the background's.
fn reconstruction(doc: &mut Vec<Block>, c: &FoldDoc) {
    let rows: Vec<Vec<String>> = c
        .folds
        .iter()
        .filter_map(|f| {
            let r = f.reconstruction?;
            Some(vec![
                f.fold.clone(),
                format!("{:.4}", r.foreground),
                format!("{:.4}", r.background),
                format!("{:.1}", r.foreground / r.background.max(1e-12)),
                format!("{:.2} %", r.foreground_share * 100.0),
            ])
        })
        .collect();
    if rows.is_empty() {
        return;
    }
    doc.push(Block::Heading(
        2,
        "What R keeps of the test scene".to_string(),
    ));
    doc.push(Block::Para(format!(
        "The adapted R's squared error per pixel channel (values in [0, 1]) decoding each frame of the test log from its posterior mean: on the foreground (pixels whose chroma, r - g or g - b, is more than {} of 255 from that of the scene's per-pixel median frame: the agents) and on the rest. A ratio far above 1 means R draws the background and drops the agents; `r.foreground_weight` weighs the foreground more in training.",
        rdb_models::FOREGROUND_THRESHOLD
    )));
    doc.push(Block::Table(
        [
            "fold",
            "foreground",
            "background",
            "ratio",
            "foreground pixels",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
}

/// The robot task, where its fold is present.
fn robot(doc: &mut Vec<Block>, c: &FoldDoc) {
    let m = c.m;
    let samples = c.samples;
    let best = c.best.as_str();
    if let Some(robot) = m.protocols.get(&Protocol::Robot) {
        doc.push(Block::Heading(
            2,
            "Robot task (normalised pixels, observe 12, predict 32)".to_string(),
        ));
        doc.push(Block::Para(format!(
            "{} ADE / FDE over every 44-frame window, means over windows; `{best}` is the best of {samples} rollouts; `still` holds the last observed position (the gripper hovers over every gear, so standing still is a floor to beat). The paper reports ADE only; its RDB trained on four clockwise configurations and tested on an anticlockwise one (docs/robot.md).",
            robot_training(c.folds)
        )));
        let test_scenes: Vec<&String> = robot.keys().filter(|k| *k != AVERAGE).collect();
        let mut header = vec!["model".to_string()];
        header.extend(test_scenes.iter().map(|s| (*s).clone()));
        header.push("paper ADE".to_string());
        let rows = [
            "rdb".to_string(),
            "rdb@mean".to_string(),
            format!("rdb{best}"),
            "b_lstm".to_string(),
            "b_lstm@mean".to_string(),
            format!("b_lstm{best}"),
            "const_vel".to_string(),
            "linear".to_string(),
            "still".to_string(),
        ]
        .iter()
        .map(|model| {
            let mut row = vec![model.clone()];
            row.extend(
                test_scenes
                    .iter()
                    .map(|sc| pair(m.get(Protocol::Robot, sc, model, 32))),
            );
            row.push(
                PAPER_ROBOT
                    .iter()
                    .find(|p| p.0 == model)
                    .map_or(String::new(), |p| format!("{:.2}", p.1)),
            );
            row
        })
        .collect();
        doc.push(Block::Table(header, rows));
    }
}

/// What each robot fold trained on, from its config: the configurations
/// that are neither its test nor `test_only`.
fn robot_training(folds: &[FoldResults]) -> String {
    folds
        .iter()
        .filter(|f| f.metrics.contains_key(&Protocol::Robot))
        .filter_map(|f| {
            let train = f.config.training_scenes(&f.fold).ok()?;
            let named = match train.as_slice() {
                [first, .., last] if train.len() > 4 => format!("`{first}` .. `{last}`"),
                _ => train.iter().map(|s| format!("`{s}`")).collect::<Vec<_>>().join(", "),
            };
            Some(format!(
                "Fold `{}` trained on {} configurations ({named}) and is scored on its own configuration.",
                f.fold,
                train.len()
            ))
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// ADE / FDE against D's temperature.
fn temperature_section(doc: &mut Vec<Block>, c: &FoldDoc) {
    let folds = c.folds;
    let samples = c.samples;
    doc.push(Block::Heading(
        2,
        "ADE / FDE against D's temperature".to_string(),
    ));
    let mut rows = Vec::new();
    for f in folds {
        for p in &f.sweep {
            rows.push(vec![
                f.fold.clone(),
                format!("{}", p.temperature),
                format!("{:.4} / {:.4}", p.one.ade, p.one.fde),
                format!("{:.4} / {:.4}", p.best.ade, p.best.fde),
            ]);
        }
    }
    doc.push(Block::Para(format!(
        "RDB on each fold's own test log and protocol (paper: 12 steps; robot: 32), every {}th window (`eval.sweep_stride`).",
        folds[0].sweep_stride
    )));
    doc.push(Block::Table(
        [
            "fold",
            "temperature",
            "one rollout",
            &format!("best of {samples}"),
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
    doc.push(Block::Figure(
        "figures/temperature.png".to_string(),
        "ADE against temperature".to_string(),
    ));
}

/// The figures of every fold.
fn figures(doc: &mut Vec<Block>, c: &FoldDoc) {
    let out = c.out;
    let folds = c.folds;
    doc.push(Block::Heading(2, "Figures".to_string()));
    if c.bars {
        doc.push(Block::Figure(
            "figures/scene_bars.png".to_string(),
            "per-scene ADE against the paper".to_string(),
        ));
    }
    doc.push(Block::Figure(
        "figures/error_vs_horizon.png".to_string(),
        "error against horizon".to_string(),
    ));
    for f in folds {
        for (name, alt) in [
            ("trajectories", "predictions over the reference frame"),
            ("frames", "R and D frames"),
            ("losses", "training losses"),
        ] {
            let rel = format!("figures/{}_{name}.png", f.fold);
            if out.join(&rel).exists() {
                doc.push(Block::Figure(rel, format!("{}: {alt}", f.fold)));
            }
        }
    }
}

/// Prediction throughput and wall time per fold.
fn speed(doc: &mut Vec<Block>, c: &FoldDoc) {
    let folds = c.folds;
    doc.push(Block::Heading(2, "Speed".to_string()));
    let rows = folds
        .iter()
        .map(|f| {
            vec![
                f.fold.clone(),
                format!("{:.0}", f.predict_agent_windows_per_second),
                format!("{:.1}", f.seconds),
            ]
        })
        .collect();
    doc.push(Block::Table(
        [
            "fold",
            "RDB-family agent-windows / s",
            "report wall time (s)",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
}

/// The transfer experiment: Table III with both targets side by side.
fn transfer_section(
    doc: &mut Vec<Block>,
    out: &Path,
    transfers: &[TransferResults],
    m: &Metrics,
) -> Result<()> {
    doc.push(Block::Heading(2, "Transfer (Table III)".to_string()));
    let mut directions = Vec::new();
    for t in transfers {
        directions.push(format!(
            "{} to {} (B_src from fold `{}`, scored on fold `{}`'s test log, {} protocol, {} steps)",
            t.source, t.target, t.source_fold, t.target_fold, t.protocol, t.horizon()
        ));
    }
    doc.push(Block::Para(format!(
        "{}. B_src comes from the source task unchanged; in the unsupervised rows only modules trained from the target's images come from the target: R_targ (trained on the target fold's training frames, adapted to its test frames) and D_unsup_targ (D conditioned on noise in place of positions); D_untrained has random weights. B_src reads `[l_t, h_t]` of the sizes it was trained with, so these target modules are trained at the source's latent and hidden sizes. ADE / FDE of one rollout and of the single prediction (`@mean`), as in Table I. The paper's values shown are the rows that are also its Table I (five-scene averages) and robot experiments; the rest of its Table III is not in the material this project has.",
        directions.join("; ")
    )));
    doc.push(Block::Code("rdb transfer".to_string()));
    let mut header = vec!["row".to_string()];
    for t in transfers {
        let h = t.horizon();
        header.push(format!("{}: one rollout ({h})", t.target));
        header.push(format!("{}: single ({h})", t.target));
        header.push(format!("{}: paper ADE", t.target));
    }
    let mut rows = TransferRow::ALL
        .iter()
        .filter(|row| transfers.iter().any(|t| t.metrics.contains_key(row.name())))
        .map(|row| {
            let mut cells = vec![format!("`{row}`: {}", row.label())];
            for t in transfers {
                let h = t.horizon();
                cells.push(pair(m.transfer_score(&t.target, row.name(), h)));
                cells.push(pair(m.transfer_score(&t.target, &format!("{row}@mean"), h)));
                cells.push(
                    PAPER_TRANSFER
                        .iter()
                        .find(|p| p.0 == t.target && p.1 == row.name())
                        .map_or(String::new(), |p| format!("{:.3}", p.2)),
                );
            }
            cells
        })
        .collect::<Vec<_>>();
    // The target fold's constant velocity, where its report has run, as the bar to beat.
    let mut reference = vec!["constant velocity (the target fold's `rdb report`)".to_string()];
    for t in transfers {
        let h = t.horizon();
        reference.push(pair(m.get(t.protocol, &t.target_fold, "const_vel", h)));
        reference.push(String::new());
        reference.push(String::new());
    }
    rows.push(reference);
    doc.push(Block::Table(header, rows));
    transfer_bars(&out.join("figures/transfer.png"), transfers, m)?;
    doc.push(Block::Figure(
        "figures/transfer.png".to_string(),
        "transfer: ADE per row and target".to_string(),
    ));
    for t in transfers {
        let rel = format!("figures/transfer_{}_trajectories.png", t.target);
        if out.join(&rel).exists() {
            doc.push(Block::Figure(
                rel,
                format!(
                    "transfer to {}: predictions over the reference frame",
                    t.target
                ),
            ));
        }
    }
    Ok(())
}

/// ADE of each transfer row, one panel per target (one rollout solid, single prediction pale).
fn transfer_bars(path: &Path, transfers: &[TransferResults], m: &Metrics) -> Result<()> {
    png(path, (560 * transfers.len() as u32, 460), |root| {
        for (area, t) in root
            .split_evenly((1, transfers.len()))
            .iter()
            .zip(transfers)
        {
            let h = t.horizon();
            let rows: Vec<&str> = TransferRow::ALL
                .map(TransferRow::name)
                .into_iter()
                .filter(|r| t.metrics.contains_key(*r))
                .collect();
            let value = |name: &str| m.transfer_score(&t.target, name, h).map_or(0.0, |s| s.ade);
            let top = rows
                .iter()
                .flat_map(|r| [value(r), value(&format!("{r}@mean"))])
                .fold(1e-3, f64::max)
                * 1.15;
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("{} to {}: ADE, {h} steps", t.source, t.target),
                    ("sans-serif", 17),
                )
                .margin(12)
                .x_label_area_size(30)
                .y_label_area_size(190)
                .build_cartesian_2d(0f64..top, 0f64..rows.len() as f64)
                .map_err(s)?;
            chart
                .configure_mesh()
                .disable_y_mesh()
                .y_labels(rows.len() * 2 + 1)
                .y_label_formatter(&|y| {
                    let i = (*y - 0.5).round();
                    if (y - 0.5 - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < rows.len() {
                        rows[rows.len() - 1 - i as usize].to_string()
                    } else {
                        String::new()
                    }
                })
                .x_desc("ADE (normalised image units)")
                .draw()
                .map_err(s)?;
            let solid = RGBColor(214, 39, 40);
            for (k, (suffix, fill)) in [("", solid.filled()), ("@mean", solid.mix(0.4).filled())]
                .into_iter()
                .enumerate()
            {
                chart
                    .draw_series(rows.iter().enumerate().map(|(i, r)| {
                        let y0 = (rows.len() - 1 - i) as f64 + 0.1 + k as f64 * 0.4;
                        Rectangle::new(
                            [(0.0, y0), (value(&format!("{r}{suffix}")), y0 + 0.36)],
                            fill,
                        )
                    }))
                    .map_err(s)?
                    .label(if suffix.is_empty() {
                        "one rollout"
                    } else {
                        "single prediction"
                    })
                    .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], fill));
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(s)?;
        }
        Ok(())
    })
}

/// What `cv_sampled` is and the noise each fold fitted, beside the
/// best-of-K rule every `@best` number follows.
fn cv_sampled_note(folds: &[FoldResults], best: &str, samples: usize) -> String {
    let fitted: Vec<String> = folds
        .iter()
        .flat_map(|f| {
            f.cv_noise.iter().map(move |(protocol, n)| {
                format!(
                    "{} {protocol}: {:.1} deg, {:.3} over {} agent-windows",
                    f.fold,
                    n.heading_sigma.to_degrees(),
                    n.log_speed_sigma,
                    n.agents
                )
            })
        })
        .collect();
    let draws = folds.first().map_or(samples, |f| f.config.eval.draws());
    let kept = if draws > samples {
        format!(
            " Each sampler draws {draws} rollouts and keeps the {samples} that cover them best (the first draw, then greedy k-medoids on the mean distance between paths; nothing of the truth is read), so its samples spread over its draws rather than cluster where they are densest; the 2-sigma coverage and NLL are those of the kept samples' spread."
        )
    } else {
        String::new()
    };
    format!(
        "Best-of-K rule: every `{best}` number is the per-agent minimum over the {samples} samples (ADE's and FDE's minimum each), averaged as the protocol averages.{kept} `cv_sampled` is the honest anchor for it: constant velocity with {samples} rollouts whose heading is turned by a normal draw and whose speed is scaled by a log-normal one, both spreads fitted on the fold's training split (never its test scenes; fold, protocol: heading sigma, log-speed sigma over the moving agent-windows fitted on): {}. Its `@mean` is plain constant velocity.",
        if fitted.is_empty() {
            "none fitted".to_string()
        } else {
            fitted.join("; ")
        }
    )
}

fn verdict(met: bool, by: f64) -> String {
    if met {
        format!("yes (ADE {by:+.3})")
    } else {
        format!("no (ADE {by:+.3})")
    }
}

fn markdown(doc: &[Block]) -> String {
    let mut s = String::new();
    for b in doc {
        match b {
            Block::Heading(level, t) => {
                s.push_str(&format!("{} {t}\n\n", "#".repeat(usize::from(*level))))
            }
            Block::Para(t) => s.push_str(&format!("{t}\n\n")),
            Block::Code(t) => s.push_str(&format!("```\n{t}\n```\n\n")),
            Block::Table(header, rows) => {
                s.push_str(&format!("| {} |\n", header.join(" | ")));
                s.push_str(&format!("|{}\n", "---|".repeat(header.len())));
                for r in rows {
                    s.push_str(&format!("| {} |\n", r.join(" | ")));
                }
                s.push('\n');
            }
            Block::Figure(path, alt) => s.push_str(&format!("![{alt}]({path})\n\n")),
        }
    }
    s
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Inline code spans of the Markdown text as HTML.
fn inline(t: &str) -> String {
    let mut out = String::new();
    for (i, part) in escape(t).split('`').enumerate() {
        if i % 2 == 1 {
            out.push_str(&format!("<code>{part}</code>"));
        } else {
            out.push_str(part);
        }
    }
    out
}

fn html(doc: &[Block], out: &Path) -> String {
    let mut s = String::from(
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>RDB report</title>\n<style>body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em;color:#222}table{border-collapse:collapse;margin:1em 0;font-size:14px}td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}img{max-width:100%;border:1px solid #ddd}code{background:#f3f3f3;padding:1px 4px}</style></head><body>\n",
    );
    for b in doc {
        match b {
            Block::Heading(level, t) => {
                s.push_str(&format!("<h{level}>{}</h{level}>\n", inline(t)))
            }
            Block::Para(t) => s.push_str(&format!("<p>{}</p>\n", inline(t))),
            Block::Code(t) => s.push_str(&format!("<pre><code>{}</code></pre>\n", escape(t))),
            Block::Table(header, rows) => {
                s.push_str("<table><tr>");
                for h in header {
                    s.push_str(&format!("<th>{}</th>", inline(h)));
                }
                s.push_str("</tr>\n");
                for r in rows {
                    s.push_str("<tr>");
                    for c in r {
                        s.push_str(&format!("<td>{}</td>", inline(c)));
                    }
                    s.push_str("</tr>\n");
                }
                s.push_str("</table>\n");
            }
            Block::Figure(path, alt) => {
                // Self-contained: the PNG goes into the page.
                if let Ok(bytes) = std::fs::read(out.join(path)) {
                    let b64 = base64::engine::general_purpose::STANDARD.encode(bytes);
                    s.push_str(&format!("<figure><img alt=\"{}\" src=\"data:image/png;base64,{b64}\"><figcaption>{}</figcaption></figure>\n", escape(alt), escape(alt)));
                }
            }
        }
    }
    s.push_str("</body></html>\n");
    s
}

/// Mean displacement error at each predicted step, averaged over the folds, per protocol.
fn error_vs_horizon(path: &Path, folds: &[FoldResults]) -> Result<()> {
    // `still` is scored on the robot task alone.
    let models = ["rdb", "rdb@mean", "b_lstm", "const_vel", "linear", "still"];
    let mut curves: BTreeMap<(Protocol, &str), Vec<f64>> = BTreeMap::new();
    for protocol in Protocol::ALL {
        for model in models {
            let per_fold: Vec<&Vec<f64>> = folds
                .iter()
                .filter_map(|f| f.step_errors.get(&protocol)?.get(model))
                .collect();
            if per_fold.is_empty() {
                continue;
            }
            let len = per_fold.iter().map(|v| v.len()).min().unwrap_or(0);
            let mean = (0..len)
                .map(|k| per_fold.iter().map(|v| v[k]).sum::<f64>() / per_fold.len() as f64)
                .collect();
            curves.insert((protocol, model), mean);
        }
    }
    // One panel per protocol scored: the crowd's two, or the robot's.
    let protocols: Vec<Protocol> = Protocol::ALL
        .into_iter()
        .filter(|p| curves.keys().any(|(q, _)| q == p))
        .collect();
    png(path, (600 * protocols.len().max(1) as u32, 460), |root| {
        let panels = root.split_evenly((1, protocols.len().max(1)));
        for (area, &protocol) in panels.iter().zip(&protocols) {
            let (unit, step) = match protocol {
                Protocol::Paper => ("normalised image units", "predicted step (0.4 s each)"),
                Protocol::Benchmark => ("meters", "predicted step (0.4 s each)"),
                Protocol::Robot => (
                    "normalised image units",
                    "predicted step (one recorded frame each)",
                ),
            };
            let here: Vec<(&str, &Vec<f64>)> = models
                .iter()
                .filter_map(|m| curves.get(&(protocol, *m)).map(|c| (*m, c)))
                .collect();
            let top = here
                .iter()
                .flat_map(|(_, c)| c.iter().copied())
                .fold(0.0f64, f64::max)
                * 1.1;
            let steps = here.iter().map(|(_, c)| c.len()).max().unwrap_or(12);
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("{protocol} protocol: error at each predicted step"),
                    ("sans-serif", 18),
                )
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(0.5f64..(steps as f64 + 0.5), 0f64..top.max(1e-6))
                .map_err(s)?;
            chart
                .configure_mesh()
                .x_desc(step)
                .y_desc(unit)
                .draw()
                .map_err(s)?;
            for (model, c) in here {
                let style = model_colour(model).stroke_width(3);
                let pts: Vec<(f64, f64)> = c
                    .iter()
                    .enumerate()
                    .map(|(k, v)| (k as f64 + 1.0, *v))
                    .collect();
                // A model's single prediction is dashed in the model's colour.
                let drawn = if model.contains('@') {
                    chart.draw_series(DashedLineSeries::new(pts, 10, 6, style))
                } else {
                    chart.draw_series(LineSeries::new(pts, style))
                };
                let dashed = model.contains('@');
                (drawn.map_err(s)?.label(model)).legend(move |at| line_key(at, style, dashed));
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(s)?;
        }
        Ok(())
    })
}

/// The models of the per-scene bars that have a score on some scene: a run
/// without ablations has no B(s), and a model without bars would only add
/// an empty legend entry.
fn bar_models(m: &Metrics, scenes: &[&str]) -> Vec<&'static str> {
    ["rdb", "rdb@mean", "b_lstm", "const_vel"]
        .into_iter()
        .filter(|mo| {
            scenes
                .iter()
                .any(|sc| m.get(Protocol::Paper, sc, mo, 12).is_some())
        })
        .collect()
}

/// Per-scene ADE bars of the paper protocol (12 steps), with the paper's averages as lines.
fn scene_bars(path: &Path, m: &Metrics, scenes: &[&str]) -> Result<()> {
    let models = bar_models(m, scenes);
    let values: Vec<Vec<f64>> = scenes
        .iter()
        .map(|sc| {
            models
                .iter()
                .map(|mo| m.get(Protocol::Paper, sc, mo, 12).map_or(0.0, |s| s.ade))
                .collect()
        })
        .collect();
    // The legend sits above the highest bar and line: each of its rows takes
    // about 18 of the plot's 400 pixels.
    let rows = models.len() + PAPER_TABLE_I.iter().filter(|p| p.1 == 12).count();
    let legend = (rows as f64 * 18.0 + 12.0) / 400.0;
    let highest = values.iter().flatten().copied().fold(0.12f64, f64::max);
    let top = highest * 1.05 / (1.0 - legend);
    png(path, (1000, 480), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("paper protocol, 12 steps: ADE per scene (dashed: the paper's RDB and B-LSTM averages)", ("sans-serif", 17))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..scenes.len() as f64, 0f64..top)
            .map_err(s)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(scenes.len() * 2 + 1)
            .x_label_formatter(&|x| {
                let i = (*x - 0.5).round();
                if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < scenes.len() {
                    scenes[i as usize].to_string()
                } else {
                    String::new()
                }
            })
            .y_desc("ADE (normalised image units)")
            .draw()
            .map_err(s)?;
        let width = 0.8 / models.len() as f64;
        for (k, model) in models.iter().enumerate() {
            let colour = model_colour(model);
            let fill = if model.contains('@') {
                colour.mix(0.5).filled()
            } else {
                colour.filled()
            };
            chart
                .draw_series(values.iter().enumerate().map(|(i, v)| {
                    let x0 = i as f64 + 0.1 + k as f64 * width;
                    Rectangle::new([(x0, 0.0), (x0 + width * 0.9, v[k])], fill)
                }))
                .map_err(s)?
                .label(*model)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], fill));
        }
        for (model, _, ade, _) in PAPER_TABLE_I.iter().filter(|p| p.1 == 12) {
            let colour = model_colour(model);
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(0.0, *ade), (scenes.len() as f64, *ade)],
                    8,
                    6,
                    colour.stroke_width(2),
                ))
                .map_err(s)?
                .label(format!("paper {model}"))
                .legend(move |at| line_key(at, colour.stroke_width(2), true));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(s)?;
        Ok(())
    })
}

/// ADE of one rollout and of the best of the samples against D's temperature, per fold.
fn temperature(path: &Path, folds: &[FoldResults]) -> Result<()> {
    let points: Vec<(&str, &[SweepPoint])> = folds
        .iter()
        .filter(|f| !f.sweep.is_empty())
        .map(|f| (f.fold.as_str(), f.sweep.as_slice()))
        .collect();
    if points.is_empty() {
        return Ok(());
    }
    // Relative to each fold's lowest temperature, so that folds of other
    // protocols and units share one axis.
    let relative = |p: &[SweepPoint], pick: fn(&SweepPoint) -> f64| -> Vec<(f64, f64)> {
        let first = p.first().map_or(1.0, pick).max(1e-12);
        p.iter()
            .map(|q| (q.temperature.log10(), pick(q) / first))
            .collect()
    };
    let one_of: fn(&SweepPoint) -> f64 = |q| q.one.ade;
    let best_of: fn(&SweepPoint) -> f64 = |q| q.best.ade;
    let (bottom, top) = points
        .iter()
        .flat_map(|(_, p)| relative(p, one_of).into_iter().chain(relative(p, best_of)))
        .fold((1.0f64, 1.0f64), |(a, b), (_, v)| (a.min(v), b.max(v)));
    let pad = ((top - bottom) * 0.3).max(0.05);
    let (lo, hi) = points
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.temperature.log10()))
        .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    png(path, (760, 440), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(
                "RDB: ADE against D's temperature, relative to the lowest (each fold's protocol, longest horizon)",
                ("sans-serif", 17),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((lo - 0.1)..(hi + 0.1), (bottom - pad)..(top + pad))
            .map_err(s)?;
        chart
            .configure_mesh()
            .x_desc("temperature (log scale)")
            .x_label_formatter(&|x| format!("{:.2}", 10f64.powf(*x)))
            .y_desc("ADE / ADE at the lowest temperature")
            .draw()
            .map_err(s)?;
        for (i, (fold, p)) in points.iter().enumerate() {
            let colour = Palette99::pick(i).to_rgba();
            let one = relative(p, one_of);
            let best = relative(p, best_of);
            chart
                .draw_series(LineSeries::new(one, colour.stroke_width(3)))
                .map_err(s)?
                .label(format!("{fold}: one rollout"))
                .legend(move |at| line_key(at, colour.stroke_width(3), false));
            chart
                .draw_series(DashedLineSeries::new(best, 6, 4, colour.stroke_width(2)))
                .map_err(s)?
                .label(format!("{fold}: best of the samples"))
                .legend(move |at| line_key(at, colour.stroke_width(2), true));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(s)?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_bars_leave_out_the_models_without_scores() {
        let score = Score {
            ade: 0.04,
            fde: 0.08,
            windows: 1,
            agents: 1,
            nll: None,
            coverage_1sigma: None,
            coverage_2sigma: None,
        };
        let mut m = Metrics::default();
        for (scene, model) in [
            ("eth", "rdb"),
            ("zara01", "const_vel"),
            ("zara01", "linear"),
        ] {
            m.protocols
                .entry(Protocol::Paper)
                .or_default()
                .entry(scene.into())
                .or_default()
                .entry(model.into())
                .or_default()
                .insert(12, score);
        }
        assert_eq!(bar_models(&m, &["eth", "zara01"]), ["rdb", "const_vel"]);
        assert_eq!(bar_models(&m, &["zara01"]), ["const_vel"]);
    }

    fn put(m: &mut Metrics, protocol: Protocol, scene: &str, model: &str, ade: f64, cover: f64) {
        let score = Score {
            ade,
            fde: 2.0 * ade,
            windows: 1,
            agents: 1,
            nll: None,
            coverage_1sigma: None,
            coverage_2sigma: Some(cover),
        };
        let h = protocol.max_horizon();
        m.protocols
            .entry(protocol)
            .or_default()
            .entry(scene.into())
            .or_default()
            .entry(model.into())
            .or_default()
            .insert(h, score);
    }

    #[test]
    fn a_robot_fold_alone_shows_its_task_and_no_crowd_table() {
        let config = rdb_core::TrainConfig::load(Task::RobotDrawn, None, &[]).unwrap();
        let mut fold = FoldResults::new("robot_drawn_acw", Task::RobotDrawn, &config);
        let score = Score {
            ade: 0.1,
            fde: 0.2,
            windows: 1,
            agents: 1,
            nll: None,
            coverage_1sigma: None,
            coverage_2sigma: None,
        };
        fold.insert(Protocol::Robot, "rdb", 32, score);
        let folds = [fold];
        let m = metrics(&folds, &[]);
        let out = tempfile::tempdir().unwrap();
        let mut doc = Vec::new();
        fold_sections(&mut doc, out.path(), &folds, &m).unwrap();
        let text = markdown(&doc);
        for crowd in ["## Table I", "## Table II", "## Benchmark", "five-scene"] {
            assert!(!text.contains(crowd), "{crowd} in a robot report:\n{text}");
        }
        assert!(text.contains("rdb report --task robot-drawn --fold robot_drawn_acw"));
        assert!(text.contains("trained on 16 configurations (`robot_drawn01` .. `robot_drawn16`)"));
        assert!(text.contains("| rdb | 0.100 / 0.200 |"), "{text}");
    }

    #[test]
    fn the_eval_settings_are_shown_once_or_per_group_of_folds() {
        let fold = |name: &str, mirror| {
            let mut config = rdb_core::TrainConfig::default();
            config.eval.mirror = mirror;
            FoldResults::new(name, rdb_core::Task::Crowd, &config)
        };
        let codes = |doc: &[Block]| -> Vec<String> {
            doc.iter()
                .filter_map(|b| match b {
                    Block::Code(c) => Some(c.clone()),
                    _ => None,
                })
                .collect()
        };
        let (single, off) = (rdb_core::Mirror::Single, rdb_core::Mirror::Off);
        let mut doc = Vec::new();
        eval_settings(&mut doc, &[fold("eth", single), fold("hotel", single)]);
        let shown = codes(&doc);
        assert_eq!(shown.len(), 1);
        assert!(shown[0].starts_with("[eval]") && shown[0].contains("mirror = \"single\""));

        let mut doc = Vec::new();
        eval_settings(
            &mut doc,
            &[
                fold("eth", single),
                fold("hotel", off),
                fold("univ", single),
            ],
        );
        assert_eq!(codes(&doc).len(), 2);
        assert!(
            doc.iter()
                .any(|b| matches!(b, Block::Para(p) if p == "Folds eth, univ:"))
        );
    }

    #[test]
    fn the_goals_hold_each_bar_to_its_measure() {
        let mut m = Metrics::default();
        // Paper: RDB 3 % below CV, short of the 5 % bar; R and D help on neither fold.
        for (scene, rdb, b) in [("eth", 0.070, 0.060), ("hotel", 0.030, 0.020)] {
            put(&mut m, Protocol::Paper, scene, "rdb@mean", rdb, 0.0);
            put(&mut m, Protocol::Paper, scene, "b_lstm@mean", b, 0.0);
        }
        put(&mut m, Protocol::Paper, AVERAGE, "rdb@mean", 0.058, 0.0);
        put(&mut m, Protocol::Paper, AVERAGE, "const_vel", 0.060, 0.0);
        put(&mut m, Protocol::Paper, AVERAGE, "rdb", 0.06, 0.86);
        // Benchmark: below CV and EqMotion; a best of 20 below cv_sampled but above 0.25.
        for scene in ["eth", "hotel"] {
            put(&mut m, Protocol::Benchmark, scene, "rdb@mean", 0.4, 0.0);
            put(&mut m, Protocol::Benchmark, scene, "b_lstm@mean", 0.5, 0.0);
        }
        put(&mut m, Protocol::Benchmark, AVERAGE, "rdb@mean", 0.45, 0.0);
        put(&mut m, Protocol::Benchmark, AVERAGE, "const_vel", 0.52, 0.0);
        put(
            &mut m,
            Protocol::Benchmark,
            AVERAGE,
            "rdb@best20",
            0.30,
            0.0,
        );
        put(
            &mut m,
            Protocol::Benchmark,
            AVERAGE,
            "cv_sampled@best20",
            0.35,
            0.0,
        );
        put(&mut m, Protocol::Benchmark, AVERAGE, "rdb", 0.7, 0.75);
        let rows = goal_rows(&m, &["eth", "hotel", AVERAGE], "@best20");
        let met: Vec<(&str, &str)> = rows
            .iter()
            .map(|r| (r[0].as_str(), r[3].split(' ').next().unwrap_or("")))
            .collect();
        assert_eq!(
            met,
            [
                (
                    "paper, 12 steps: RDB's single prediction 5 % below constant velocity",
                    "no"
                ),
                (
                    "benchmark: RDB's single prediction below constant velocity and EqMotion's level",
                    "yes"
                ),
                ("benchmark: RDB's best of 20 below `cv_sampled`'s", "no"),
                (
                    "paper: RDB's single prediction at least as good as B(s)'s (ADE)",
                    "no"
                ),
                (
                    "benchmark: RDB's single prediction at least as good as B(s)'s (ADE)",
                    "yes"
                ),
                (
                    "paper: RDB's 2-sigma coverage near a calibrated 86.5 %",
                    "yes"
                ),
                (
                    "benchmark: RDB's 2-sigma coverage near a calibrated 86.5 %",
                    "no"
                ),
            ]
        );
        assert_eq!(rows[0][2], "0.057 / 0.114 (CV 0.060 / 0.120)");
        assert_eq!(rows[2][2], "0.250 / 0.440 (cv_sampled 0.350 / 0.700)");
        assert_eq!(
            (rows[3][1].as_str(), rows[3][2].as_str()),
            ("0 of 2 folds", "1 of 2")
        );
    }
}
