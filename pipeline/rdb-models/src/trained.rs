//! A trained fold's modules, rebuilt from its contract file: each module's
//! `Config` and saved record, as `rdb train` left them.

use std::path::{Path, PathBuf};

use burn::module::Module;
use rdb_core::fold::{FoldError, FoldFile, Role, StageEntry};
use rdb_core::{BInputs, Space, TrainConfig};

use crate::{AgentLstm, AgentLstmConfig, InfoVae, InfoVaeConfig, MdnRnn, MdnRnnConfig};

/// A fold's trained modules, ready for inference.
#[derive(Debug, Clone)]
pub struct TrainedFold {
    /// R adapted to the test scene.
    pub r: InfoVae,
    /// D, adapted to the test scene if `d_adapt` ran.
    pub d: MdnRnn,
    /// Whether D reads noise in place of the agents (`D_unsup`).
    pub d_noise: bool,
    /// B for `b.inputs` first, then each ablation variant, in normalised
    /// pixels; each with its `b.members` Bs, member 0 first.
    pub b: Vec<(BInputs, Vec<AgentLstm>)>,
    /// The same Bs trained in ground-plane metres for the benchmark
    /// protocol; empty where the fold has no benchmark split.
    pub b_ground: Vec<(BInputs, Vec<AgentLstm>)>,
}

impl TrainedFold {
    /// The Bs that predict in `space`.
    pub fn bs(&self, space: Space) -> &[(BInputs, Vec<AgentLstm>)] {
        match space {
            Space::Image => &self.b,
            Space::Ground => &self.b_ground,
        }
    }

    /// The `b.members` Bs that read `inputs` in `space`, if that kind trained.
    pub fn members(&self, space: Space, inputs: BInputs) -> Option<&[AgentLstm]> {
        let kind = self.bs(space).iter().find(|(i, _)| *i == inputs);
        kind.map(|(_, members)| &members[..])
    }
}

/// `bs` (each B with its inputs, a kind's members in their order) as one
/// entry per kind, in the order each kind first appears.
pub fn members_by_kind(
    bs: impl IntoIterator<Item = (BInputs, AgentLstm)>,
) -> Vec<(BInputs, Vec<AgentLstm>)> {
    let mut out: Vec<(BInputs, Vec<AgentLstm>)> = Vec::new();
    for (inputs, b) in bs {
        match out.iter_mut().find(|(i, _)| *i == inputs) {
            Some((_, members)) => members.push(b),
            None => out.push((inputs, vec![b])),
        }
    }
    out
}

/// The entries of `stages` that are Bs in `space`, each with its inputs,
/// in contract order but each kind's members in member order: member m
/// predicts from seeds of its own, so the order of a contract's lines must
/// not reorder them.
fn b_entries(stages: &[StageEntry], space: Space) -> Vec<(BInputs, &StageEntry)> {
    let mut entries: Vec<_> = (stages.iter())
        .filter_map(|e| match e.role {
            Role::B {
                inputs,
                space: s,
                member,
            } if s == space => Some((member, inputs, e)),
            _ => None,
        })
        .collect();
    entries.sort_by_key(|(member, ..)| *member);
    entries.into_iter().map(|(_, i, e)| (i, e)).collect()
}

/// A contract file, read and checked against the settings asked for, with
/// the folder its stage paths are relative to.
#[derive(Debug, Clone)]
pub struct FoldContract {
    /// The contract.
    pub file: FoldFile,
    /// Its folder.
    pub dir: PathBuf,
}

impl FoldContract {
    /// Reads the contract at `path` for `fold` and checks it trained with
    /// `config` (all but `eval`).
    pub fn open(path: &Path, fold: &str, config: &TrainConfig) -> Result<Self, FoldError> {
        let file = FoldFile::load(path, fold)?;
        file.check_settings(config)?;
        Ok(Self {
            file,
            dir: path.parent().unwrap_or(Path::new(".")).to_path_buf(),
        })
    }

    /// Rebuilds every module the fold predicts with.
    pub fn load(&self) -> Result<TrainedFold, FoldError> {
        let f = &self.file;
        let r = self.module::<InfoVaeConfig, _>(self.entry(Role::RAdapted)?, |c, d| c.init(d))?;
        let d_entry = match f.stage(Role::DAdapted) {
            Some(e) => e,
            None => self.entry(Role::D)?,
        };
        let d = self.module::<MdnRnnConfig, _>(d_entry, |c, d| c.init(d))?;
        Ok(TrainedFold {
            r,
            d,
            d_noise: f.config.d.noise(),
            b: self.bs_in(Space::Image)?,
            b_ground: self.bs_in(Space::Ground)?,
        })
    }

    /// The contract's Bs in `space`, each kind in training order with its
    /// members in theirs.
    fn bs_in(&self, space: Space) -> Result<Vec<(BInputs, Vec<AgentLstm>)>, FoldError> {
        let bs = (b_entries(&self.file.stages, space).into_iter())
            .map(|(inputs, e)| {
                Ok((
                    inputs,
                    self.module::<AgentLstmConfig, _>(e, |c, d| c.init(d))?,
                ))
            })
            .collect::<Result<Vec<_>, FoldError>>()?;
        Ok(members_by_kind(bs))
    }

    fn entry(&self, role: Role) -> Result<&StageEntry, FoldError> {
        self.file.stage(role).ok_or_else(|| FoldError::BadStage {
            fold: self.file.fold.clone(),
            stage: format!("{role:?}"),
            message: "the contract lists no such stage".to_string(),
        })
    }

    /// One module: its `Config` from the contract, its weights from the
    /// record, checked against the hash training recorded.
    fn module<C, M>(
        &self,
        e: &StageEntry,
        init: impl Fn(&C, &burn::prelude::Device) -> M,
    ) -> Result<M, FoldError>
    where
        C: serde::de::DeserializeOwned,
        M: Module,
    {
        let bad = |message: String| FoldError::BadStage {
            fold: self.file.fold.clone(),
            stage: e.stage.clone(),
            message,
        };
        let config: C = serde_json::from_value(e.module.clone())
            .map_err(|err| bad(format!("module config: {err}")))?;
        let device = crate::cpu_device();
        let path = self.dir.join(&e.record);
        let model = init(&config, &device)
            .try_load_file(&path)
            .map_err(|err| bad(format!("{}: {err}", path.display())))?;
        let hash = crate::weights_sha256(&model);
        if hash != e.weights_sha256 {
            return Err(bad(format!(
                "{} holds other weights than the contract names",
                path.display()
            )));
        }
        Ok(model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kinds_members_come_in_member_order_whatever_the_contracts_order() {
        let entry = |stage: &str, inputs, space, member| StageEntry {
            stage: stage.to_string(),
            role: Role::B {
                inputs,
                space,
                member,
            },
            key: String::new(),
            dir: PathBuf::new(),
            record: PathBuf::new(),
            weights_sha256: String::new(),
            module: serde_json::Value::Null,
            epochs: 0,
            losses: Vec::new(),
            validation_losses: Vec::new(),
        };
        let stages = [
            entry("b.1", BInputs::SLH, Space::Image, 1),
            entry("b_s_ground", BInputs::S, Space::Ground, 0),
            entry("b_s.1", BInputs::S, Space::Image, 1),
            entry("b", BInputs::SLH, Space::Image, 0),
            entry("b_s", BInputs::S, Space::Image, 0),
        ];
        let names = |space| -> Vec<&str> {
            (b_entries(&stages, space).into_iter())
                .map(|(_, e)| e.stage.as_str())
                .collect()
        };
        assert_eq!(names(Space::Image), ["b", "b_s", "b.1", "b_s.1"]);
        assert_eq!(names(Space::Ground), ["b_s_ground"]);
    }
}
