//! Cached, resumable stages: `checkpoints/<fold>/<stage>-<key>/`.
//!
//! A stage's key hashes its config, the hashes of its input tables, the
//! keys of the upstream stages it consumes and its code version, so a
//! checkpoint with that key is reused and a changed input retrains exactly
//! the stages downstream of it. Every epoch is written to its own folder,
//! renamed into place, and only then recorded in `state.json`: a run killed
//! at any point resumes from the last recorded epoch.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use serde::{Deserialize, Serialize};

use crate::{Error, Reporter, Result};

/// How a stage's checkpoint was obtained in this run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Outcome {
    /// Reused: a complete checkpoint with the same key existed.
    Cached,
    /// Continued from the last finished epoch of an interrupted run.
    Resumed {
        /// Epochs that were already done.
        from_epoch: usize,
    },
    /// Trained from scratch.
    Trained,
}

/// What a stage did, for the run's summary.
#[derive(Debug, Clone)]
pub struct StageReport {
    /// Stage name (`r`, `r_adapt`, `d`, `b` and its ablations, `d_adapt`).
    pub stage: String,
    /// Cached, resumed or trained.
    pub outcome: Outcome,
    /// The stage's cache key.
    pub key: String,
    /// Its checkpoint folder.
    pub dir: PathBuf,
    /// Epochs of the stage.
    pub epochs: usize,
    /// Mean training loss of the last epoch.
    pub final_loss: f64,
    /// Mean training loss of every epoch.
    pub losses: Vec<f64>,
    /// Loss on the validation windows after every epoch; empty for a
    /// stage that keeps its last epoch.
    pub validation_losses: Vec<f64>,
    /// The epoch kept: the last, or the one of the lowest validation loss.
    pub kept_epoch: usize,
    /// The kept weights' record (`<dir>/epoch-<kept_epoch>/model.bpk`).
    pub record: PathBuf,
    /// SHA-256 of the kept weights (see `rdb_models::weights_sha256`).
    pub weights_sha256: String,
    /// Wall time in this run.
    pub seconds: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct StageState {
    stage: String,
    key: String,
    epochs: usize,
    epochs_done: usize,
    losses: Vec<f64>,
    /// Validation loss after each epoch, for a stage that validates.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    validation_losses: Vec<f64>,
    /// SHA-256 of the weights after each epoch (see `weights_sha256`).
    weights_sha256: Vec<String>,
}

impl StageState {
    /// The epoch to keep after `done` epochs: the first of the lowest
    /// validation loss, or the last when the stage does not validate.
    fn kept_epoch(&self) -> usize {
        let best = self
            .validation_losses
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| i + 1);
        best.unwrap_or(self.epochs_done)
    }
}

/// One epoch's scores: its mean training loss and, for a stage that
/// validates, its loss on the validation windows.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EpochLoss {
    pub(crate) train: f64,
    pub(crate) validation: Option<f64>,
}

impl From<f64> for EpochLoss {
    fn from(train: f64) -> Self {
        Self {
            train,
            validation: None,
        }
    }
}

/// Everything a stage's weights depend on, and so its cache key: an
/// explicit struct hashed as canonical JSON (object keys sorted, every
/// setting written out), so that neither the order of a config's fields nor
/// a setting left at its default can change a key by accident.
#[derive(Debug, Clone, Serialize)]
pub struct StageKey<'a> {
    /// The layout of this struct ([`KEY_FORMAT`]).
    pub format: u32,
    /// The stage's name.
    pub stage: &'a str,
    /// Its code version: bumped when its training code changes what it computes.
    pub code_version: u32,
    /// The run's seed.
    pub seed: u64,
    /// The settings the stage trains with.
    pub settings: serde_json::Value,
    /// The keys of the upstream stages it consumes.
    pub upstream: Vec<&'a str>,
    /// The SHA-256 of the tables it reads.
    pub tables: Vec<&'a str>,
}

/// The layout of [`StageKey`]; bumping it retrains every stage.
pub const KEY_FORMAT: u32 = 2;

impl StageKey<'_> {
    /// The key as canonical JSON: what its hash is taken over.
    pub fn canonical(&self) -> String {
        // serde_json's maps are sorted by key (no `preserve_order`), so a
        // `Value` prints canonically.
        serde_json::to_value(self).map_or_else(|_| String::new(), |v| v.to_string())
    }

    /// SHA-256 of the canonical JSON.
    pub fn hash(&self) -> String {
        rdb_core::sha256_hex(self.canonical().as_bytes())
    }
}

/// One stage to run.
pub(crate) struct Stage<'a> {
    pub(crate) name: String,
    pub(crate) key: String,
    /// The keys of the stages it consumes, as its key names them.
    pub(crate) upstream: Vec<String>,
    pub(crate) dir: PathBuf,
    pub(crate) epochs: usize,
    pub(crate) batches: usize,
    pub(crate) config_toml: String,
    pub(crate) reporter: &'a dyn Reporter,
}

impl Stage<'_> {
    /// `root/<fold>/<name>-<first 16 hex digits of the key>`.
    pub(crate) fn dir_for(root: &Path, fold: &str, name: &str, key: &str) -> PathBuf {
        root.join(fold).join(format!("{name}-{}", &key[..16]))
    }

    /// Where the final (or latest) weights of this stage are.
    pub(crate) fn model_path(&self, epoch: usize) -> PathBuf {
        self.dir.join(format!("epoch-{epoch}")).join("model.bpk")
    }
}

fn io<'a>(op: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> Error + 'a {
    move |source| {
        Error::Core(rdb_core::Error::Io {
            op,
            path: path.to_path_buf(),
            source,
        })
    }
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    rdb_core::write_atomic::<_, Error>(path, |w| {
        std::io::Write::write_all(w, text.as_bytes()).map_err(io("write", path))
    })
}

fn read_state(dir: &Path) -> Option<StageState> {
    let text = std::fs::read_to_string(dir.join("state.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// Whether the stage has a complete checkpoint that this run will reuse.
pub(crate) fn will_reuse(stage: &Stage, force: bool) -> bool {
    !force
        && read_state(&stage.dir).is_some_and(|s| {
            s.key == stage.key && s.epochs == stage.epochs && s.epochs_done == s.epochs
        })
}

/// Writes `epoch-<n>/` (weights and optimiser state) whole: into a partial
/// folder first, renamed into place only when complete.
fn save_epoch<M: Module>(
    stage: &Stage,
    n: usize,
    model: &M,
    optim: &ModuleOptimizer,
) -> Result<()> {
    let final_dir = stage.dir.join(format!("epoch-{n}"));
    let partial = stage.dir.join(format!(".epoch-{n}.partial"));
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(io("remove", &partial))?;
    }
    std::fs::create_dir_all(&partial).map_err(io("create folder", &partial))?;
    let mpath = partial.join("model.bpk");
    model
        .clone()
        .save_file(&mpath)
        .map_err(|err| Error::Checkpoint {
            path: mpath.clone(),
            message: err.to_string(),
        })?;
    let opath = partial.join("optim.bpk");
    optim.save(&opath).map_err(|err| Error::Checkpoint {
        path: opath.clone(),
        message: err.to_string(),
    })?;
    if final_dir.exists() {
        std::fs::remove_dir_all(&final_dir).map_err(io("remove", &final_dir))?;
    }
    std::fs::rename(&partial, &final_dir).map_err(io("rename into", &final_dir))
}

/// Takes the stage's lock, `.<folder>.lock` beside its folder, waiting
/// while another run (another config of the fold, another worker on the
/// same checkpoint root) trains the same stage; that run's checkpoint is
/// then reused, not trained twice, and neither run removes the other's
/// partial files. The operating system frees the lock when the file is
/// closed, so a killed run never leaves it taken.
fn lock(stage: &Stage) -> Result<std::fs::File> {
    let (Some(parent), Some(name)) = (stage.dir.parent(), stage.dir.file_name()) else {
        return Err(Error::Data(format!(
            "stage folder {} has no parent",
            stage.dir.display()
        )));
    };
    std::fs::create_dir_all(parent).map_err(io("create folder", parent))?;
    let path = parent.join(format!(".{}.lock", name.to_string_lossy()));
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(io("open", &path))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            stage.reporter.stage_waiting(&stage.name, &path);
            file.lock().map_err(io("lock", &path))?;
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io("lock", &path)(e)),
    }
    Ok(file)
}

/// Runs a stage: reuses a complete checkpoint, resumes an interrupted one,
/// or trains from `model` and `optim`; `epoch(model, optim, e)` trains one
/// epoch and returns its losses. The weights handed on are the kept
/// epoch's (see [`StageState::kept_epoch`]).
pub(crate) fn run<M: Module>(
    stage: &Stage,
    force: bool,
    mut model: M,
    mut optim: ModuleOptimizer,
    mut epoch: impl FnMut(M, &mut ModuleOptimizer, usize) -> Result<(M, EpochLoss)>,
) -> Result<(M, StageReport)> {
    let start = Instant::now();
    // Held until this returns: the stage's files are this run's alone.
    let _lock = lock(stage)?;
    if force && stage.dir.exists() {
        std::fs::remove_dir_all(&stage.dir).map_err(io("remove", &stage.dir))?;
    }
    // A run killed mid-write (a lost node) left its temporary files here.
    rdb_core::remove_partials(&stage.dir)?;
    let mut state = read_state(&stage.dir)
        .filter(|s| s.key == stage.key && s.epochs == stage.epochs && s.epochs_done <= s.epochs)
        .unwrap_or(StageState {
            stage: stage.name.clone(),
            key: stage.key.clone(),
            epochs: stage.epochs,
            epochs_done: 0,
            losses: Vec::new(),
            validation_losses: Vec::new(),
            weights_sha256: Vec::new(),
        });
    let done = state.epochs_done;
    if done > 0 {
        model = load(model, &stage.model_path(done))?;
        let opath = stage.model_path(done).with_file_name("optim.bpk");
        optim = optim.load(&opath).map_err(|e| Error::Checkpoint {
            path: opath.clone(),
            message: e.to_string(),
        })?;
    }
    let outcome = match done {
        0 => Outcome::Trained,
        d if d == stage.epochs => Outcome::Cached,
        d => Outcome::Resumed { from_epoch: d },
    };
    std::fs::create_dir_all(&stage.dir).map_err(io("create folder", &stage.dir))?;
    // The config of the run that trains the stage; a run that reuses it
    // may differ in settings the stage does not read.
    if done < stage.epochs {
        write_text(&stage.dir.join("config.toml"), &stage.config_toml)?;
    }
    stage
        .reporter
        .stage_started(&stage.name, stage.epochs, stage.batches, done);
    for e in done..stage.epochs {
        let (trained, loss) = epoch(model, &mut optim, e)?;
        model = trained;
        save_epoch(stage, e + 1, &model, &optim)?;
        state.epochs_done = e + 1;
        state.losses.push(loss.train);
        state.validation_losses.extend(loss.validation);
        state
            .weights_sha256
            .push(rdb_models::weights_sha256(&model));
        write_text(
            &stage.dir.join("state.json"),
            &serde_json::to_string_pretty(&state).map_err(|err| Error::Data(err.to_string()))?,
        )?;
        write_text(&stage.dir.join("losses.csv"), &losses_csv(&state))?;
        // Only the latest epoch, which a resume needs, and the kept one stay.
        let kept = state.kept_epoch();
        for old in 1..=e {
            let folder = stage.dir.join(format!("epoch-{old}"));
            if old != kept && folder.exists() {
                std::fs::remove_dir_all(&folder).map_err(io("remove", &folder))?;
            }
        }
        stage.reporter.epoch_done(&stage.name, e, loss.train);
    }
    // A stage of no epochs hands on the weights it started from; they get a
    // record all the same, so that every stage's final weights are a file.
    if stage.epochs == 0 && !stage.model_path(0).exists() {
        save_epoch(stage, 0, &model, &optim)?;
    }
    let kept = state.kept_epoch();
    if kept != state.epochs_done {
        model = load(model, &stage.model_path(kept))?;
    }
    let weights_sha256 = match kept
        .checked_sub(1)
        .and_then(|i| state.weights_sha256.get(i))
    {
        Some(h) => h.clone(),
        None => rdb_models::weights_sha256(&model),
    };
    let report = StageReport {
        stage: stage.name.clone(),
        outcome,
        key: stage.key.clone(),
        dir: stage.dir.clone(),
        epochs: stage.epochs,
        final_loss: state.losses.last().copied().unwrap_or(f64::NAN),
        losses: state.losses,
        validation_losses: state.validation_losses,
        kept_epoch: kept,
        record: stage.model_path(kept),
        weights_sha256,
        seconds: start.elapsed().as_secs_f64(),
    };
    stage.reporter.stage_done(&report);
    Ok((model, report))
}

fn load<M: Module>(model: M, path: &Path) -> Result<M> {
    model.try_load_file(path).map_err(|e| Error::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// `losses.csv`: each epoch's training loss, and its validation loss where
/// the stage validates.
fn losses_csv(state: &StageState) -> String {
    let validates = !state.validation_losses.is_empty();
    let mut csv = String::from(if validates {
        "epoch,loss,validation_loss\n"
    } else {
        "epoch,loss\n"
    });
    for (i, l) in state.losses.iter().enumerate() {
        match state.validation_losses.get(i).filter(|_| validates) {
            Some(v) => csv.push_str(&format!("{},{l},{v}\n", i + 1)),
            None => csv.push_str(&format!("{},{l}\n", i + 1)),
        }
    }
    csv
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(settings: &str) -> StageKey<'static> {
        StageKey {
            format: KEY_FORMAT,
            stage: "b",
            code_version: 2,
            seed: 1,
            settings: serde_json::from_str(settings).unwrap(),
            upstream: vec!["u"],
            tables: vec!["t"],
        }
    }

    #[test]
    fn a_second_run_of_a_stage_waits_until_the_first_lets_go() {
        use std::sync::Mutex;
        use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
        struct Waits(AtomicUsize);
        impl crate::Reporter for Waits {
            fn stage_waiting(&self, _stage: &str, _lock: &Path) {
                self.0.fetch_add(1, SeqCst);
            }
        }
        let root = tempfile::tempdir().unwrap();
        let waits = Waits(AtomicUsize::new(0));
        let key = "0".repeat(64);
        let stage = Stage {
            name: "b".to_string(),
            dir: Stage::dir_for(root.path(), "fold", "b", &key),
            key,
            upstream: Vec::new(),
            epochs: 1,
            batches: 1,
            config_toml: String::new(),
            reporter: &waits,
        };
        let first = lock(&stage).unwrap();
        let order = Mutex::new(Vec::new());
        std::thread::scope(|s| {
            s.spawn(|| {
                let _second = lock(&stage).unwrap();
                order.lock().unwrap().push("second locked");
            });
            let start = Instant::now();
            while waits.0.load(SeqCst) == 0 && start.elapsed().as_secs() < 10 {
                std::thread::yield_now();
            }
            order.lock().unwrap().push("first let go");
            drop(first);
        });
        assert_eq!(*order.lock().unwrap(), ["first let go", "second locked"]);
        // Once free, the lock is taken at once.
        drop(lock(&stage).unwrap());
        assert_eq!(waits.0.load(SeqCst), 1);
    }

    #[test]
    fn the_kept_epoch_is_the_first_of_the_lowest_validation_loss() {
        let mut state = StageState {
            stage: "b".into(),
            key: "k".into(),
            epochs: 4,
            epochs_done: 4,
            losses: vec![3.0, 2.0, 1.5, 1.0],
            validation_losses: Vec::new(),
            weights_sha256: Vec::new(),
        };
        assert_eq!(state.kept_epoch(), 4);
        assert_eq!(losses_csv(&state), "epoch,loss\n1,3\n2,2\n3,1.5\n4,1\n");
        state.validation_losses = vec![2.5, 2.0, 2.0, 2.2];
        assert_eq!(state.kept_epoch(), 2);
        assert!(losses_csv(&state).starts_with("epoch,loss,validation_loss\n1,3,2.5\n"));
    }

    #[test]
    fn keys_are_canonical_json_of_every_input() {
        // Field order cannot change a key; any value does.
        let ordered = key(r#"{"a":1,"b":{"x":2,"y":[3,4]}}"#);
        assert_eq!(
            ordered.hash(),
            key(r#"{"b":{"y":[3,4],"x":2},"a":1}"#).hash()
        );
        assert_ne!(
            ordered.hash(),
            key(r#"{"a":1,"b":{"x":2,"y":[4,3]}}"#).hash()
        );
        assert_ne!(key(r#"{"a":1}"#).hash(), key(r#"{"a":1.5}"#).hash());
        assert_eq!(
            key(r#"{"a":1}"#).canonical(),
            r#"{"code_version":2,"format":2,"seed":1,"settings":{"a":1},"stage":"b","tables":["t"],"upstream":["u"]}"#
        );
    }
}
