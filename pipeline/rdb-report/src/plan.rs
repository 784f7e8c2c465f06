//! The report's units of work (`rdb report --plan`): one per fold, keyed on
//! the fold's contract and everything the report reads, then one that
//! merges the run's documents once every fold is scored.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rdb_core::plan::{Unit, UnitKind, is_done, key_of, stamp_path, write_stamp};
use rdb_core::{Manifest, Protocol, TrainConfig};

use crate::{FoldResults, ReportPaths, Result};

/// Bump when a fold's report changes for the same inputs, so that the
/// reports written before are planned again.
const REPORT_CODE_VERSION: u32 = 1;

/// Every file a fold's report may read: its contract (which holds the
/// weights' digests), the manifest, and the logs and tables of the config's
/// scenes and of the manifest's benchmark logs (the test scene's windows,
/// and the training split `cv_sampled` is fitted on).
fn inputs(fold: &str, config: &TrainConfig, paths: &ReportPaths) -> Result<Vec<PathBuf>> {
    let mut names = config.scenes.clone();
    names.extend(
        Manifest::load(&paths.manifest)?
            .scene
            .into_iter()
            .filter(|s| s.protocol == Protocol::Benchmark)
            .map(|s| s.name),
    );
    let contract = paths.contract_path(fold);
    if !contract.is_file() {
        let fold = fold.to_string();
        return Err(rdb_core::FoldError::NotTrained {
            fold,
            path: contract,
        }
        .into());
    }
    let mut files = vec![contract, paths.manifest.clone()];
    for name in names {
        let (frames, agents) = (
            paths.tables.join(format!("{name}.frames.arrow")),
            paths.tables.join(format!("{name}.agents.arrow")),
        );
        let log = paths.logs.join(format!("{name}.mcap"));
        files.extend([log, frames, agents].into_iter().filter(|p| p.exists()));
    }
    Ok(files)
}

/// The fold's report key: its settings, this code's version, and the
/// SHA-256 of every file it reads.
pub(crate) fn fold_key(fold: &str, config: &TrainConfig, paths: &ReportPaths) -> Result<String> {
    key_over(fold, config, &inputs(fold, config, paths)?)
}

/// [`fold_key`] over the files it reads.
fn key_over(fold: &str, config: &TrainConfig, files: &[PathBuf]) -> Result<String> {
    let files = digests(files)?;
    Ok(key_of(&serde_json::json!({
        "unit": "report",
        "code_version": REPORT_CODE_VERSION,
        "fold": fold,
        "config": config.to_toml(),
        "files": files,
    })))
}

/// The unit that reports `fold` (its `args` are the planning command's to
/// fill). Its key hashes the fold's contract, so a fold not trained yet
/// cannot be planned: plan the report once training is done.
pub fn fold_unit(fold: &str, config: &TrainConfig, paths: &ReportPaths) -> Result<Unit> {
    let inputs = inputs(fold, config, paths)?;
    let key = key_over(fold, config, &inputs)?;
    let outputs = vec![
        FoldResults::path(&paths.out, fold),
        crate::results::scores_path(&paths.out, fold),
    ];
    Ok(Unit {
        kind: UnitKind::Report,
        name: fold.to_string(),
        fold: Some(fold.to_string()),
        stage: None,
        done: is_done(&outputs, &key),
        key,
        upstream: Vec::new(),
        inputs,
        outputs,
        args: Vec::new(),
    })
}

/// The documents' key: the report keys of every fold of the run, and the
/// content of the transfer results.
fn documents_key(folds: &BTreeMap<String, String>, out: &Path) -> Result<String> {
    let transfers = digests(&json_files(&out.join("transfer")))?;
    Ok(key_of(&serde_json::json!({
        "unit": "documents",
        "code_version": REPORT_CODE_VERSION,
        "folds": folds,
        "transfers": transfers,
    })))
}

/// Each file's SHA-256, by its path.
fn digests(files: &[PathBuf]) -> Result<BTreeMap<String, String>> {
    files
        .iter()
        .map(|p| Ok((p.display().to_string(), rdb_core::sha256_file(p)?)))
        .collect()
}

/// The `.json` files of `dir`, sorted (none if it does not exist).
fn json_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    files
}

/// The report key each fold file of the run was written under.
fn stamped_folds(out: &Path) -> BTreeMap<String, String> {
    json_files(&out.join("folds"))
        .into_iter()
        .filter_map(|p| {
            let fold = p.file_stem()?.to_string_lossy().into_owned();
            let key = std::fs::read_to_string(stamp_path(&p)).unwrap_or_default();
            Some((fold, key.trim().to_string()))
        })
        .collect()
}

/// The unit that merges the run's documents after the planned folds'
/// reports (`upstream`), keyed as [`stamp_documents`] will stamp them.
pub fn documents_unit(out: &Path, reports: &[Unit]) -> Result<Unit> {
    let mut folds = stamped_folds(out);
    for u in reports {
        folds.insert(u.name.clone(), u.key.clone());
    }
    let key = documents_key(&folds, out)?;
    let outputs = ["metrics.json", "report.md", "report.html"].map(|f| out.join(f));
    Ok(Unit {
        kind: UnitKind::Documents,
        name: out.display().to_string(),
        fold: None,
        stage: None,
        done: is_done(&outputs, &key),
        key,
        upstream: reports.iter().map(|u| u.key.clone()).collect(),
        inputs: reports.iter().flat_map(|u| u.outputs.clone()).collect(),
        outputs: outputs.to_vec(),
        args: Vec::new(),
    })
}

/// Stamps the run's freshly written `metrics.json` with the documents' key.
pub(crate) fn stamp_documents(out: &Path) -> Result<()> {
    let key = documents_key(&stamped_folds(out), out)?;
    Ok(write_stamp(&out.join("metrics.json"), &key)?)
}
