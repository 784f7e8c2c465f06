//! `metrics.json`: every score of a run, keyed by protocol, scene, model and
//! horizon (a number of steps, written as a JSON key).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::{Protocol, Score};

/// One scene's scores: `model -> horizon (steps) -> score`.
pub type ModelScores = BTreeMap<String, BTreeMap<usize, Score>>;

/// The scene under which `metrics.json` keeps the mean over the folds present.
pub const AVERAGE: &str = "average";

/// A run's `metrics.json`: `protocol -> scene -> model -> horizon -> score`,
/// and the transfer experiment's `target -> row -> horizon -> score` under
/// the key `transfer`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(from = "Sections", into = "Sections")]
pub struct Metrics {
    /// Per protocol, each test scene's scores and their `average`.
    pub protocols: BTreeMap<Protocol, BTreeMap<String, ModelScores>>,
    /// Per transfer target (`crowd`, `robot`), each row's scores.
    pub transfer: BTreeMap<String, ModelScores>,
}

/// The file's top-level keys: the protocols' names, and `transfer`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(untagged)]
enum Section {
    Protocol(Protocol),
    Transfer(TransferKey),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
enum TransferKey {
    Transfer,
}

// A map rather than `#[serde(flatten)]`, which buffers the values and so
// cannot read the horizons back as numbers.
type Sections = BTreeMap<Section, BTreeMap<String, ModelScores>>;

impl From<Sections> for Metrics {
    fn from(sections: Sections) -> Self {
        let mut m = Self::default();
        for (key, scenes) in sections {
            match key {
                Section::Protocol(p) => {
                    m.protocols.insert(p, scenes);
                }
                Section::Transfer(_) => m.transfer = scenes,
            }
        }
        m
    }
}

impl From<Metrics> for Sections {
    fn from(m: Metrics) -> Self {
        let mut sections: Sections = m
            .protocols
            .into_iter()
            .map(|(p, scenes)| (Section::Protocol(p), scenes))
            .collect();
        if !m.transfer.is_empty() {
            sections.insert(Section::Transfer(TransferKey::Transfer), m.transfer);
        }
        sections
    }
}

impl Metrics {
    /// The score of `model` on `scene` (or [`AVERAGE`]) at `horizon` steps.
    pub fn get(
        &self,
        protocol: Protocol,
        scene: &str,
        model: &str,
        horizon: usize,
    ) -> Option<&Score> {
        self.protocols
            .get(&protocol)?
            .get(scene)?
            .get(model)?
            .get(&horizon)
    }

    /// The score of transfer row `row` on `target` at `horizon` steps.
    pub fn transfer_score(&self, target: &str, row: &str, horizon: usize) -> Option<&Score> {
        self.transfer.get(target)?.get(row)?.get(&horizon)
    }

    /// Adds, per protocol, the [`AVERAGE`] scene: for each model and horizon
    /// scored on every scene of the protocol, the mean of each score and the
    /// sum of the counts. Scenes weigh equally, as in the field's tables.
    pub fn add_averages(&mut self) {
        for scenes in self.protocols.values_mut() {
            scenes.remove(AVERAGE);
            let mut pooled: BTreeMap<(&str, usize), Vec<Score>> = BTreeMap::new();
            for models in scenes.values() {
                for (model, horizons) in models {
                    for (h, s) in horizons {
                        pooled.entry((model, *h)).or_default().push(*s);
                    }
                }
            }
            let mut average = ModelScores::new();
            for ((model, h), v) in pooled {
                if v.len() == scenes.len() {
                    average
                        .entry(model.to_string())
                        .or_default()
                        .insert(h, mean_of(&v));
                }
            }
            scenes.insert(AVERAGE.to_string(), average);
        }
    }
}

/// The mean of each score and the sum of the counts; a likelihood or
/// coverage only where every score has one.
fn mean_of(v: &[Score]) -> Score {
    let n = v.len() as f64;
    let mean = |g: fn(&Score) -> f64| v.iter().map(g).sum::<f64>() / n;
    let opt =
        |g: fn(&Score) -> Option<f64>| v.iter().map(g).sum::<Option<f64>>().map(|total| total / n);
    Score {
        ade: mean(|s| s.ade),
        fde: mean(|s| s.fde),
        windows: v.iter().map(|s| s.windows).sum(),
        agents: v.iter().map(|s| s.agents).sum(),
        nll: opt(|s| s.nll),
        coverage_1sigma: opt(|s| s.coverage_1sigma),
        coverage_2sigma: opt(|s| s.coverage_2sigma),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn score(ade: f64, nll: Option<f64>) -> Score {
        Score {
            ade,
            fde: 2.0 * ade,
            windows: 3,
            agents: 5,
            nll,
            coverage_1sigma: None,
            coverage_2sigma: None,
        }
    }

    #[test]
    fn json_keys_are_the_protocol_names_and_horizon_numbers_and_read_back() {
        let mut m = Metrics::default();
        let scene = |a| {
            ModelScores::from([(
                "rdb".to_string(),
                BTreeMap::from([(12, score(a, Some(1.0)))]),
            )])
        };
        let paper = m.protocols.entry(Protocol::Paper).or_default();
        paper.insert("eth".into(), scene(0.1));
        paper.insert("hotel".into(), scene(0.3));
        m.transfer.insert("robot".into(), scene(0.5));
        m.add_averages();
        let text = serde_json::to_string(&m).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["paper"]["average"]["rdb"]["12"]["ade"], 0.2);
        assert_eq!(v["paper"]["average"]["rdb"]["12"]["agents"], 10);
        assert_eq!(v["transfer"]["robot"]["rdb"]["12"]["ade"], 0.5);
        let back: Metrics = serde_json::from_str(&text).unwrap();
        assert_eq!(back, m);
        assert_eq!(
            back.get(Protocol::Paper, "eth", "rdb", 12).unwrap().ade,
            0.1
        );
        assert!(back.get(Protocol::Paper, "eth", "rdb", 8).is_none());
    }

    #[test]
    fn an_average_needs_every_scene_and_a_likelihood_needs_every_score() {
        let mut m = Metrics::default();
        let paper = m.protocols.entry(Protocol::Paper).or_default();
        paper.insert(
            "eth".into(),
            ModelScores::from([
                ("rdb".into(), BTreeMap::from([(12, score(0.1, Some(1.0)))])),
                ("still".into(), BTreeMap::from([(12, score(0.4, None))])),
            ]),
        );
        paper.insert(
            "hotel".into(),
            ModelScores::from([("rdb".into(), BTreeMap::from([(12, score(0.3, None))]))]),
        );
        m.add_averages();
        let avg = &m.protocols[&Protocol::Paper][AVERAGE];
        assert!(!avg.contains_key("still"));
        assert_eq!(avg["rdb"][&12].nll, None);
    }
}
