//! `rdb train` on tiny tables of the five real scenes: caching, retraining
//! downstream of a changed table, determinism, resuming after SIGKILL, and
//! stopping on a non-finite loss.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use super::{fails, ok, s, small_scene};

const SCENES: [&str; 5] = ["eth", "hotel", "univ", "zara01", "zara02"];

/// Small enough to train in seconds; the report tests add B's ablation variants.
pub(super) const TINY: &str = include_str!("../tiny.toml");

/// Tiny logs and tables of the five real scenes, built once per test binary.
pub(super) struct Fixture {
    _tmp: tempfile::TempDir,
    /// Scene logs: the five paper logs, `zara01_bench` and `zara02_bench`.
    pub(super) logs: PathBuf,
    /// Their frame and agent tables.
    pub(super) tables: PathBuf,
    /// The tiny training config.
    pub(super) config: PathBuf,
    /// A manifest naming `zara01_bench` and `zara02_bench` the benchmark
    /// logs of folds zara01 and zara02.
    pub(super) manifest: PathBuf,
}

/// The first 150 observations of each scene's `pixel_pos.csv`, and the
/// first 60 annotated frames of zara01's and zara02's `world.txt` as their
/// benchmark logs.
pub(super) fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let (logs, tables) = (tmp.path().join("mcap"), tmp.path().join("tables"));
        let pictures = tmp.path().join("p");
        for scene in SCENES {
            let dir = small_scene(tmp.path(), scene, 150);
            ok(&["ingest", "--scene-dir", s(&dir), "--name", scene, "--logs", s(&logs), "--pictures", s(&pictures)]);
        }
        // Each benchmark log is scored in its scene's fold and trains the
        // others' Bs in metres: zara01's is the test log, zara02's the split.
        let mut manifest_text = String::new();
        for scene in ["zara01", "zara02"] {
            let name = format!("{scene}_bench");
            let bench = tmp.path().join(&name);
            std::fs::create_dir_all(&bench).unwrap();
            let src = super::project().join("recordings/eth_ucy").join(scene);
            for f in ["reference.png", "scene.toml"] {
                std::fs::copy(src.join(f), bench.join(f)).unwrap();
            }
            let world = std::fs::read_to_string(src.join("world.txt")).unwrap();
            let cut: String = world
                .lines()
                .filter(|l| l.split_whitespace().next().and_then(|f| f.parse::<f64>().ok()).is_some_and(|f| f < 600.0))
                .map(|l| format!("{l}\n"))
                .collect();
            std::fs::write(bench.join("world.txt"), cut).unwrap();
            ok(&[
                "ingest", "--scene-dir", s(&bench), "--name", &name, "--annotation", "world.txt",
                "--protocol", "benchmark", "--logs", s(&logs), "--pictures", s(&pictures),
            ]);
            manifest_text.push_str(&format!(
                "[[scene]]\nname = \"{name}\"\ndir = \"{}\"\nannotation = \"world.txt\"\nprotocol = \"benchmark\"\ntest_set = \"{scene}\"\n",
                bench.display()
            ));
        }
        ok(&["frames", "--logs", s(&logs), "--out", s(&tables)]);
        let config = tmp.path().join("tiny.toml");
        std::fs::write(&config, TINY).unwrap();
        let manifest = tmp.path().join("manifest.toml");
        std::fs::write(&manifest, manifest_text).unwrap();
        Fixture { _tmp: tmp, logs, tables, config, manifest }
    })
}

/// A private copy of the tables, for tests that change them.
fn copy_tables(to: &Path) -> PathBuf {
    let tables = &fixture().tables;
    let dst = to.join("tables");
    std::fs::create_dir_all(&dst).unwrap();
    for e in std::fs::read_dir(tables).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, dst.join(p.file_name().unwrap())).unwrap();
    }
    dst
}

/// `rdb train` on the fixture's tiny config, fold zara01.
fn train_args<'a>(tables: &'a Path, checkpoints: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    train_args_with(&fixture().config, tables, checkpoints, extra)
}

/// `rdb train` of fold zara01 with `config`.
pub(super) fn train_args_with<'a>(
    config: &'a Path,
    tables: &'a Path,
    checkpoints: &'a Path,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut args = vec![
        "train",
        "--fold",
        "zara01",
        "--config",
        s(config),
        "--tables",
        s(tables),
        "--checkpoints",
        s(checkpoints),
        "--manifest",
        s(&fixture().manifest),
    ];
    args.extend_from_slice(extra);
    args
}

fn train(tables: &Path, checkpoints: &Path, extra: &[&str]) -> String {
    ok(&train_args(tables, checkpoints, extra))
}

/// A stage's row in the summary table, column by column.
fn row<'a>(out: &'a str, stage: &str) -> Vec<&'a str> {
    let line = out
        .lines()
        .find(|l| l.split_whitespace().next() == Some(stage))
        .unwrap_or_else(|| panic!("{stage} in {out}"));
    line.split_whitespace().collect()
}

/// The outcome column of a stage's row in the summary table.
fn outcome(out: &str, stage: &str) -> String {
    row(out, stage)[1].to_string()
}

/// The checkpoint folder a stage's row in the summary table names.
fn checkpoint(out: &str, stage: &str) -> PathBuf {
    PathBuf::from(row(out, stage).last().unwrap())
}

/// The outcomes of the four stages every run has.
fn outcomes(out: &str) -> Vec<String> {
    ["r", "r_adapt", "d", "b"]
        .iter()
        .map(|stage| outcome(out, stage))
        .collect()
}

/// The folder of fold zara01's stage `stage`, where it has one key (else
/// read the folder a run's summary names, [`checkpoint`]).
fn stage_dir(checkpoints: &Path, stage: &str) -> PathBuf {
    let fold = checkpoints.join("zara01");
    std::fs::read_dir(&fold)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            p.file_name()
                .unwrap()
                .to_str()
                .unwrap()
                .starts_with(&format!("{stage}-"))
        })
        .unwrap()
}

/// The digest of a stage's final weights, as its state.json records it.
fn final_weights(checkpoints: &Path, stage: &str) -> String {
    weights_in(&stage_dir(checkpoints, stage))
}

/// The digest of the final weights in the checkpoint folder `dir`.
fn weights_in(dir: &Path) -> String {
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("state.json")).unwrap()).unwrap();
    let digests = state["weights_sha256"].as_array().unwrap();
    assert_eq!(digests.len() as u64, state["epochs_done"].as_u64().unwrap());
    digests.last().unwrap().as_str().unwrap().to_string()
}

/// The stage units of `rdb train --plan`: (stage, key, upstream keys,
/// done); the last unit, which writes the contract, must need them all.
fn plan(tables: &Path, checkpoints: &Path) -> Vec<(String, String, Vec<String>, bool)> {
    let out = ok(&train_args(tables, checkpoints, &["--plan"]));
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let units = v["units"].as_array().unwrap();
    let (contract, stages) = units.split_last().unwrap();
    assert_eq!(contract["name"], "zara01/contract");
    let keys: Vec<&serde_json::Value> = stages.iter().map(|u| &u["key"]).collect();
    assert_eq!(
        contract["upstream"]
            .as_array()
            .unwrap()
            .iter()
            .collect::<Vec<_>>(),
        keys
    );
    stages
        .iter()
        .map(|u| {
            let up = u["upstream"].as_array().unwrap();
            (
                u["stage"].as_str().unwrap().to_string(),
                u["key"].as_str().unwrap().to_string(),
                up.iter().map(|k| k.as_str().unwrap().to_string()).collect(),
                u["done"].as_bool().unwrap(),
            )
        })
        .collect()
}

/// Each B's planned inputs are the tables it reads: a B(s) the agents
/// tables alone, in either space; a B that reads R and D the frames too.
#[test]
fn a_plan_lists_the_tables_each_b_reads() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let tables = &fixture().tables;
    let inputs = |extra: &[&str]| -> Vec<(String, Vec<String>)> {
        let out = ok(&train_args(tables, &ck, &[&["--plan"], extra].concat()));
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let units = v["units"].as_array().unwrap().iter();
        units
            .filter(|u| u["stage"].as_str().is_some_and(|s| s.starts_with('b')))
            .map(|u| {
                let read = u["inputs"].as_array().unwrap().iter();
                let read = read.map(|p| p.as_str().unwrap().to_string()).collect();
                (u["stage"].as_str().unwrap().to_string(), read)
            })
            .collect()
    };
    let slh = inputs(&[]);
    let s = inputs(&["--set", "b.inputs=\"s\""]);
    assert_eq!(s.len(), 2, "one B in each space: {s:?}");
    for (stage, read) in &slh {
        assert!(
            read.iter().any(|p| p.ends_with(".frames.arrow")),
            "{stage}: {read:?}"
        );
    }
    for (stage, read) in &s {
        let agents_only = read.iter().all(|p| p.ends_with(".agents.arrow"));
        assert!(!read.is_empty() && agents_only, "{stage}: {read:?}");
    }
    assert!(!ck.exists(), "--plan writes nothing");
}

/// With `b.unseen_by_d`, D's plan reads the first training scenes alone,
/// and only D and the Bs that read it change key: R and the B(s) of either
/// space keep theirs.
#[test]
fn d_never_reads_the_training_scenes_held_out_for_the_bs() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let units = |extra: &[&str]| -> Vec<(String, String, Vec<String>)> {
        let args = [&["--plan", "--set", r#"ablations=["s"]"#], extra].concat();
        let v: serde_json::Value =
            serde_json::from_str(&ok(&train_args(&fixture().tables, &ck, &args))).unwrap();
        let units = v["units"].as_array().unwrap().iter();
        units
            .filter_map(|u| {
                let read = u["inputs"]
                    .as_array()?
                    .iter()
                    .map(|p| p.as_str().unwrap().to_string());
                Some((
                    u["stage"].as_str()?.to_string(),
                    u["key"].as_str()?.to_string(),
                    read.collect(),
                ))
            })
            .collect()
    };
    let (all, held) = (units(&[]), units(&["--set", "b.unseen_by_d=0.25"]));
    assert_eq!(all.len(), held.len());
    for ((stage, all_key, all_read), (_, held_key, held_read)) in all.iter().zip(&held) {
        let changes = ["d", "b", "b_ground"].contains(&stage.as_str());
        assert_eq!(all_key != held_key, changes, "{stage}'s key");
        if stage == "d" {
            // One of the four training scenes, the last, is the Bs' alone.
            let gone: Vec<&String> = all_read.iter().filter(|p| !held_read.contains(p)).collect();
            assert_eq!((held_read.len(), gone.len()), (6, 2), "{gone:?}");
            assert!(gone.iter().all(|p| p.contains("zara02.")), "{gone:?}");
        }
    }
}

/// With `b.cross_fit_d`, a second D trains on the training scenes D never
/// saw, and only the pixel-space Bs that read D wait for it and key on it;
/// the fold trains, and its contract names the second D beside D.
#[test]
fn a_second_d_trains_on_the_scenes_d_never_saw_for_the_pixel_bs() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let held = ["--set", r#"ablations=["s"]"#, "--set", "b.unseen_by_d=0.25"];
    let cross = [&held[..], &["--set", "b.cross_fit_d=true"]].concat();
    let units = |extra: &[&str]| -> Vec<serde_json::Value> {
        let args = [&["--plan"], extra].concat();
        let v: serde_json::Value =
            serde_json::from_str(&ok(&train_args(&fixture().tables, &ck, &args))).unwrap();
        v["units"].as_array().unwrap().clone()
    };
    let (before, after) = (units(&held), units(&cross));
    let unit = |units: &[serde_json::Value], stage: &str| {
        let found = units.iter().find(|u| u["stage"] == stage);
        found
            .unwrap_or_else(|| panic!("{stage} in {units:?}"))
            .clone()
    };
    let names: Vec<&str> = after.iter().filter_map(|u| u["stage"].as_str()).collect();
    assert_eq!(names[2..4], ["d", "d_cross"], "{names:?}");
    let second = unit(&after, "d_cross");
    let read: Vec<&str> = (second["inputs"].as_array().unwrap().iter())
        .map(|p| p.as_str().unwrap())
        .collect();
    assert_eq!(read.len(), 2, "{read:?}");
    assert!(read.iter().all(|p| p.contains("zara02.")), "{read:?}");
    assert_eq!(
        second["upstream"],
        serde_json::json!([unit(&after, "r")["key"]])
    );
    let waits = |stage: &str| {
        let up = unit(&after, stage)["upstream"].as_array().unwrap().clone();
        up.contains(&second["key"])
    };
    assert!(waits("b") && !waits("b_ground") && !waits("b_s"));
    for stage in ["r", "d", "b_s", "b_ground", "b_s_ground"] {
        assert_eq!(
            unit(&before, stage)["key"],
            unit(&after, stage)["key"],
            "{stage}"
        );
    }
    assert_ne!(unit(&before, "b")["key"], unit(&after, "b")["key"]);
    // Each unit, the second D's too, trains its own stage alone.
    for u in &after {
        let args = u["args"].as_array().unwrap().iter();
        let out = super::ok_owned(
            &args
                .map(|a| a.as_str().unwrap().to_string())
                .collect::<Vec<_>>(),
        );
        if let Some(stage) = u["stage"].as_str() {
            let trained = out
                .lines()
                .filter(|l| l.split_whitespace().nth(1) == Some("trained"));
            assert_eq!(trained.collect::<Vec<_>>().len(), 1, "{stage}: {out}");
            assert_eq!(outcome(&out, stage), "trained", "{stage}: {out}");
        }
    }
    let contract = |root: &Path| -> serde_json::Value {
        let text = std::fs::read_to_string(root.join("zara01/fold.json")).unwrap();
        serde_json::from_str(&text).unwrap()
    };
    let entry = |root: &Path, stage: &str| {
        let stages = contract(root)["stages"].as_array().unwrap().clone();
        stages.into_iter().find(|s| s["stage"] == stage).unwrap()
    };
    let second_trained = entry(&ck, "d_cross");
    assert_eq!(second_trained["role"]["kind"], "d_cross");
    assert_eq!(second_trained["key"], second["key"]);
    let weights = |root: &Path, stage: &str| entry(root, stage)["weights_sha256"].clone();
    assert_ne!(weights(&ck, "d_cross"), weights(&ck, "d"));
    // The two Ds start from the same weights: with no step taken, they are equal.
    let still = tmp.path().join("still");
    let frozen = [&cross[..], &["--set", "d.lr=0.0"]].concat();
    ok(&train_args(&fixture().tables, &still, &frozen));
    assert_eq!(weights(&still, "d_cross"), weights(&still, "d"));
}

#[test]
fn train_caches_retrains_downstream_and_repeats_its_weights() {
    let tmp = tempfile::tempdir().unwrap();
    let tables = copy_tables(tmp.path());
    let ck = tmp.path().join("ck");
    // The plan names the stages the run trains, under the keys it uses.
    let before = plan(&tables, &ck);
    assert!(before.iter().all(|u| !u.3), "{before:?}");
    assert!(!ck.exists(), "--plan writes nothing");
    assert_eq!(outcomes(&train(&tables, &ck, &[])), ["trained"; 4]);
    let after = plan(&tables, &ck);
    assert!(after.iter().all(|u| u.3), "{after:?}");
    let contract: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ck.join("zara01/fold.json")).unwrap())
            .unwrap();
    let trained: Vec<(String, String)> = contract["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["stage"].as_str().unwrap().into(),
                s["key"].as_str().unwrap().into(),
            )
        })
        .collect();
    let planned: Vec<(String, String)> = after.iter().map(|u| (u.0.clone(), u.1.clone())).collect();
    assert_eq!(planned, trained);
    assert_eq!(
        before.iter().map(|u| &u.1).collect::<Vec<_>>(),
        planned.iter().map(|u| &u.1).collect::<Vec<_>>()
    );
    let key = |stage: &str| after.iter().find(|u| u.0 == stage).unwrap().1.clone();
    let d = after.iter().find(|u| u.0 == "d").unwrap();
    assert_eq!(d.2, [key("r")], "D needs R first");
    assert_eq!(
        outcomes(&train(&tables, &ck, &[])),
        ["cached"; 4],
        "a second run trains nothing"
    );
    // A stage's config.toml is its training run's: a run that reuses it
    // with other settings (none of which it reads) leaves the file alone.
    let r_config = || std::fs::read_to_string(stage_dir(&ck, "r").join("config.toml")).unwrap();
    let trained_with = r_config();
    let out = train(&tables, &ck, &["--set", "eval.samples=3"]);
    assert_eq!(outcomes(&out), ["cached"; 4], "{out}");
    assert_eq!(r_config(), trained_with);
    // B's scores on the test scene come with every run; another scene scores otherwise.
    let test_nll = |out: &str| -> f64 {
        let row = out.lines().find(|l| l.starts_with("b ")).unwrap();
        row.split_whitespace().nth(4).unwrap().parse().unwrap()
    };
    let own = test_nll(&train(&tables, &ck, &[]));
    let other = test_nll(&train(&tables, &ck, &["--score-scene", "hotel"]));
    assert!(
        own.is_finite() && other.is_finite() && own != other,
        "{own} {other}"
    );

    // Same seed, same weights, in another checkpoint folder, where B trains
    // side by side with two ablation variants instead of alone.
    let ck2 = tmp.path().join("ck2");
    let out = train(&tables, &ck2, &["--set", r#"ablations=["s", "s,h"]"#]);
    assert_eq!(outcome(&out, "b_s_h"), "trained", "{out}");
    // b_ground drops out of its scene vector (b.ground_scene_dropout).
    for stage in ["r", "r_adapt", "d", "b", "b_ground"] {
        assert!(
            final_weights(&ck, stage) == final_weights(&ck2, stage),
            "{stage} weights differ between runs"
        );
    }

    // A B with scene dropout draws its masks at every pass: beside another
    // that does too, it trains to the weights it has alone.
    let plain = final_weights(&ck, "b");
    let dropout = ["--set", "b.scene_dropout=0.5"];
    let alone = train(&tables, &ck, &dropout);
    let beside = train(
        &tables,
        &ck2,
        &[&dropout[..], &["--set", r#"ablations=["s", "s,h"]"#]].concat(),
    );
    assert_eq!(outcome(&beside, "b_s_h"), "trained", "{beside}");
    assert_eq!(outcome(&beside, "b_s"), "cached", "{beside}");
    let digest = |out: &str| weights_in(&checkpoint(out, "b"));
    assert_eq!(outcome(&alone, "b"), "trained", "{alone}");
    assert!(digest(&alone) == digest(&beside), "{alone}\n{beside}");
    assert!(digest(&alone) != plain);

    // A second B of each kind reuses the first (the B of one member) and
    // trains from a draw of its own.
    let out = train(&tables, &ck, &["--set", "b.members=2"]);
    assert_eq!(outcomes(&out), ["cached"; 4], "{out}");
    assert_eq!(outcome(&out, "b.1"), "trained", "{out}");
    // ck holds two Bs now (with and without dropout): this run's row names its own.
    assert!(weights_in(&checkpoint(&out, "b.1")) != weights_in(&checkpoint(&out, "b")));

    // B(s) reads neither R nor D, so it needs neither trained: alone in a
    // new folder it trains first, to the weights it had beside D above.
    let ck3 = tmp.path().join("ck3");
    let out = train(
        &tables,
        &ck3,
        &["--set", r#"ablations=["s"]"#, "--stage", "b_s"],
    );
    let trained: Vec<&str> = (out.lines())
        .filter(|l| l.split_whitespace().nth(1) == Some("trained"))
        .collect();
    assert_eq!(trained.len(), 1, "only b_s trains: {out}");
    assert_eq!(outcome(&out, "b_s"), "trained", "{out}");
    assert!(final_weights(&ck3, "b_s") == final_weights(&ck2, "b_s"));

    // The test scene's frames feed only R's adaptation.
    let frames = tables.join("zara01.frames.arrow");
    let mut rows = rdb_core::tables::read_frames(&frames).unwrap();
    rows[0].image[0] ^= 0xff;
    rdb_core::tables::write_frames(&frames, "zara01", &rows).unwrap();
    assert_eq!(
        outcomes(&train(&tables, &ck, &[])),
        ["cached", "trained", "cached", "cached"]
    );

    // A training scene's agents feed D and B.
    let agents = tables.join("hotel.agents.arrow");
    let mut rows = rdb_core::tables::read_agents(&agents).unwrap();
    rows.pop();
    rdb_core::tables::write_agents(&agents, "hotel", &rows).unwrap();
    assert_eq!(
        outcomes(&train(&tables, &ck, &[])),
        ["cached", "cached", "trained", "trained"]
    );

    // D_unsup (conditioned on noise) is another D, and so another B.
    assert_eq!(
        outcomes(&train(&tables, &ck, &["--set", "d.condition=noise"])),
        ["cached", "cached", "trained", "trained"]
    );

    // D adapted to the test scene's images comes after B and retrains
    // nothing upstream; the test scene's frames retrain it with R's adaptation.
    let adapt = ["--set", "d.condition=noise", "--set", "d_adapt.epochs=1"];
    let out = train(&tables, &ck, &adapt);
    assert_eq!(
        (outcomes(&out), outcome(&out, "d_adapt")),
        (vec!["cached".to_string(); 4], "trained".to_string())
    );
    let mut rows = rdb_core::tables::read_frames(&frames).unwrap();
    rows[1].image[0] ^= 0xff;
    rdb_core::tables::write_frames(&frames, "zara01", &rows).unwrap();
    let out = train(&tables, &ck, &adapt);
    assert_eq!(outcomes(&out), ["cached", "trained", "cached", "cached"]);
    assert_eq!(outcome(&out, "d_adapt"), "trained");
    assert!(
        !train(&tables, &ck, &[]).contains("d_adapt"),
        "no adaptation epochs, no stage"
    );

    // A D that also reads the test scene's frames is another D (and B); the
    // test frames then retrain it, and B still trains on the other scenes.
    let joint = ["--set", "d.condition=noise", "--set", "d_test_frames=true"];
    assert_eq!(
        outcomes(&train(&tables, &ck, &joint)),
        ["cached", "cached", "trained", "trained"]
    );
    rows[2].image[0] ^= 0xff;
    rdb_core::tables::write_frames(&frames, "zara01", &rows).unwrap();
    assert_eq!(
        outcomes(&train(&tables, &ck, &joint)),
        ["cached", "trained", "trained", "trained"]
    );

    // --force retrains from the named stage on.
    assert_eq!(
        outcomes(&train(&tables, &ck, &["--force", "d"])),
        ["cached", "cached", "trained", "trained"]
    );
}

#[test]
// Every path kills and waits for the child; clippy cannot see through the loop.
#[allow(clippy::zombie_processes)]
fn a_killed_run_resumes_to_the_same_weights() {
    let tables = &fixture().tables;
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let longer = ["--set", "d.epochs=12"];
    let mut child = Command::new(env!("CARGO_BIN_EXE_rdb"))
        .args(train_args(tables, &ck, &longer))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it with SIGKILL once D has finished an epoch but not all of them.
    let start = Instant::now();
    let killed_at = loop {
        let done = std::fs::read_dir(ck.join("zara01"))
            .ok()
            .and_then(|entries| {
                entries
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .find(|p| {
                        p.file_name()
                            .is_some_and(|n| n.to_string_lossy().starts_with("d-"))
                    })
                    .and_then(|d| std::fs::read_to_string(d.join("state.json")).ok())
                    .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                    .and_then(|v| v["epochs_done"].as_u64())
            });
        if let Some(n) = done.filter(|n| *n >= 1) {
            child.kill().unwrap();
            child.wait().unwrap();
            break n;
        }
        if start.elapsed() > Duration::from_secs(300) {
            child.kill().unwrap();
            child.wait().unwrap();
            panic!("D never finished an epoch");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(killed_at < 12, "the run was killed mid-stage");
    let out = train(tables, &ck, &longer);
    let o = outcomes(&out);
    assert_eq!(
        (o[0].as_str(), o[1].as_str(), o[3].as_str()),
        ("cached", "cached", "trained"),
        "{out}"
    );
    assert!(out.contains("resumed at epoch"), "{out}");

    let reference = tmp.path().join("reference");
    train(tables, &reference, &longer);
    assert!(
        final_weights(&ck, "d") == final_weights(&reference, "d"),
        "resumed D differs from an uninterrupted one"
    );
    assert!(final_weights(&ck, "b") == final_weights(&reference, "b"));
}

#[test]
fn a_non_finite_loss_names_stage_epoch_and_batch_and_keeps_checkpoints() {
    let Fixture { tables, config, .. } = fixture();
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let err = fails(&train_args(tables, &ck, &["--set", "d.lr=1e30"]));
    assert!(
        err.contains("stage d: loss is") && err.contains("at epoch 1, batch"),
        "{err}"
    );
    let fold = ck.join("zara01");
    let dirs: Vec<String> = std::fs::read_dir(&fold)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    let r = dirs.iter().find(|d| d.starts_with("r-")).unwrap();
    assert!(
        fold.join(r).join("state.json").exists(),
        "R's checkpoint is intact"
    );
    let d = dirs.iter().find(|d| d.starts_with("d-")).unwrap();
    assert!(
        !fold.join(d).join("state.json").exists(),
        "no epoch of D was recorded"
    );
    let err = fails(&[
        "train",
        "--fold",
        "nowhere",
        "--config",
        s(config),
        "--tables",
        s(tables),
        "--checkpoints",
        s(&ck),
    ]);
    assert!(err.contains("fold \"nowhere\""), "{err}");
}

/// One stage at a time, as a scheduler runs a plan's units: a stage whose
/// upstream is not trained fails in one line; each unit's arguments train
/// exactly its stage; the stages so trained equal a whole run's.
#[test]
fn train_stage_trains_one_planned_unit_after_its_upstream() {
    let tmp = tempfile::tempdir().unwrap();
    let tables = copy_tables(tmp.path());
    let ck = tmp.path().join("ck");
    let err = super::fails(&train_args(&tables, &ck, &["--stage", "d"]));
    assert!(err.contains("stage d needs [\"r\"] trained first"), "{err}");
    let err = super::fails(&train_args(&tables, &ck, &["--stage", "b_s"]));
    assert!(err.contains("has no stage \"b_s\""), "{err}");
    let out = ok(&train_args(&tables, &ck, &["--plan"]));
    let units: serde_json::Value = serde_json::from_str(&out).unwrap();
    for u in units["units"].as_array().unwrap() {
        let args: Vec<String> = u["args"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_str().unwrap().to_string())
            .collect();
        let out = super::ok_owned(&args);
        if let Some(stage) = u["stage"].as_str() {
            assert_eq!(outcome(&out, stage), "trained", "{stage}: {out}");
            let trained = out
                .lines()
                .filter(|l| l.split_whitespace().nth(1) == Some("trained"));
            assert_eq!(trained.count(), 1, "only {stage} trains: {out}");
        } else {
            assert_eq!(
                outcomes(&out),
                ["cached"; 4],
                "the contract unit trains nothing"
            );
        }
    }
    assert!(plan(&tables, &ck).iter().all(|u| u.3));
    let whole = tmp.path().join("whole");
    train(&tables, &whole, &[]);
    for stage in ["r", "r_adapt", "d", "b"] {
        assert_eq!(
            final_weights(&ck, stage),
            final_weights(&whole, stage),
            "{stage}"
        );
    }
    let contract = |root: &Path| std::fs::read(root.join("zara01/fold.json")).unwrap();
    assert!(contract(&ck) == contract(&whole), "the same contract");
}

/// `b.validation`: B alone retrains; each B keeps the epoch of its lowest
/// validation loss, and the contract names that epoch's weights.
#[test]
fn b_validation_keeps_the_epoch_of_the_lowest_validation_loss() {
    let tables = &fixture().tables;
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    train(tables, &ck, &[]);
    let validate = ["--set", "b.validation=0.2", "--set", "b.epochs=5"];
    assert_eq!(
        outcomes(&train(tables, &ck, &validate)),
        ["cached", "cached", "cached", "trained"]
    );
    let contract: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ck.join("zara01/fold.json")).unwrap())
            .unwrap();
    let bs: Vec<&serde_json::Value> = contract["stages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["role"]["kind"] == "b")
        .collect();
    assert_eq!(bs.len(), 2, "B in pixels and in metres");
    for b in bs {
        let losses: Vec<f64> = b["validation_losses"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(losses.len(), 5);
        assert!(losses.iter().all(|l| l.is_finite()), "{losses:?}");
        let best = (0..5)
            .min_by(|&i, &j| losses[i].total_cmp(&losses[j]))
            .unwrap();
        let dir = ck.join("zara01").join(b["dir"].as_str().unwrap());
        assert_eq!(
            b["record"].as_str().unwrap(),
            format!(
                "{}/epoch-{}/model.bpk",
                b["dir"].as_str().unwrap(),
                best + 1
            )
        );
        assert!(dir.join(format!("epoch-{}/model.bpk", best + 1)).exists());
        assert!(
            dir.join("epoch-5/optim.bpk").exists(),
            "the last epoch stays for a resume"
        );
        let state: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("state.json")).unwrap())
                .unwrap();
        assert_eq!(b["weights_sha256"], state["weights_sha256"][best]);
        let csv = std::fs::read_to_string(dir.join("losses.csv")).unwrap();
        assert!(csv.starts_with("epoch,loss,validation_loss\n"), "{csv}");
    }
    let err = fails(&train_args(tables, &ck, &["--set", "b.validation=0.5"]));
    assert!(err.contains("b.validation = 0.5"), "{err}");
}
