//! A command's units of work as `--plan` prints them: what a scheduler
//! (the Ray driver of issue 23, or a person) needs to place each unit, order
//! it after its upstream units and skip the ones already done.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// What a unit runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum UnitKind {
    /// One stage of a fold's training.
    Train,
}

/// One unit of work.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Unit {
    /// What it runs.
    pub kind: UnitKind,
    /// The fold it belongs to.
    pub fold: String,
    /// The stage's name (its checkpoint folder's prefix: `r`, `b_s_l`, ...).
    pub stage: String,
    /// Its content key: the stage cache's key, a SHA-256 over its settings,
    /// its upstream keys and the tables it reads.
    pub key: String,
    /// The keys of the units it needs done first.
    pub upstream: Vec<String>,
    /// The files it reads.
    pub inputs: Vec<PathBuf>,
    /// What it writes (a stage's checkpoint folder).
    pub outputs: Vec<PathBuf>,
    /// Whether its outputs are complete already (it would not run).
    pub done: bool,
}

/// The units a command would run, in an order that runs upstream first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(title = "rdb.Plan")]
pub struct Plan {
    /// Every unit.
    pub units: Vec<Unit>,
}
