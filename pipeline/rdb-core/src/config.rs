//! The training config: one TOML with every hyper-parameter, defaults in
//! code, overridable by a file and by `key=value` settings.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// The most Bs of each kind `b.members` may train: each costs a B's training time.
pub const MAX_MEMBERS: usize = 8;

/// The most times `eval.samples` a sampler may draw (`eval.oversample`):
/// the report's rollouts grow with it.
pub const MAX_OVERSAMPLE: usize = 16;

/// The name of `member` of the Bs named `base` (a training stage, or a
/// model's name where its seeds are drawn): `base` for member 0, the B of
/// `b.members = 1`; `base.1`, `base.2`, ... for the others.
pub fn member_name(base: &str, member: usize) -> String {
    if member == 0 {
        base.to_string()
    } else {
        format!("{base}.{member}")
    }
}

/// Every hyper-parameter of a training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Seed of every random draw (weights, noise, shuffling).
    pub seed: u64,
    /// The scenes of the leave-one-out folds (frame and agent tables of these names).
    pub scenes: Vec<String>,
    /// Scenes of `scenes` that no fold trains on, only ever a fold's test
    /// scene: the robot tasks' validation and test configurations, so that
    /// the fold that chooses settings on one never trains on the other.
    pub test_only: Vec<String>,
    /// D's training window: `seq_len` steps, each predicting the next frame
    /// (B's is `b.seq_len`).
    pub seq_len: usize,
    /// Agent slots of D's conditioning vector.
    pub max_agents: usize,
    /// Fraction of the test scene's frames R adapts on (the first ones).
    pub adapt_fraction: f64,
    /// R on the training scenes.
    pub r: RConfig,
    /// R fine-tuned on the test scene's frames (images only).
    pub adapt: OptimConfig,
    /// D on the training scenes.
    pub d: DConfig,
    /// D fine-tuned on the test scene's frames (images only, so only a D
    /// conditioned on noise can adapt); zero epochs skips the stage.
    pub d_adapt: OptimConfig,
    /// D trains on the test scene's frames beside the training scenes' (the
    /// first `adapt_fraction`, images only: a D conditioned on noise), so
    /// that the D that B learns to read already knows the test dynamics.
    pub d_test_frames: bool,
    /// B on the training scenes, D frozen.
    pub b: BConfig,
    /// Further B variants trained beside `b.inputs` for the ablation
    /// (`s` is the paper's B-LSTM; Table II adds `s,l` and `s,h`).
    #[serde(with = "inputs_labels")]
    #[schemars(with = "Vec<String>")]
    pub ablations: Vec<BInputs>,
    /// Prediction and scoring.
    pub eval: EvalConfig,
}

/// How `rdb report` predicts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Sampled futures per agent and window (best-of-N uses all of them).
    pub samples: usize,
    /// How many times `samples` each sampler (the learned Bs, `cv_sampled`)
    /// draws per agent and window, keeping the `samples` that cover all the
    /// draws best (the first draw, then greedy k-medoids on the mean
    /// distance between paths: `rdb_eval::covering`), so that its samples
    /// spread over what it predicts rather than cluster where it is
    /// densest. 1 keeps plain draws (the robot task's, and a config
    /// written before the setting existed). 4 on the crowd task: on cameras
    /// held out of both protocols it lowered the best of 20 by 9-12 %,
    /// and a fold's report keeps under five minutes (docs/experiments/36).
    #[serde(default = "BConfig::one")]
    pub oversample: usize,
    /// D's sampling temperature during the rollout.
    pub temperature: f64,
    /// Temperatures of the ADE/FDE-against-temperature sweep.
    pub temperature_sweep: Vec<f64>,
    /// Every how many windows the sweep scores (it is a curve, not the headline).
    pub sweep_stride: usize,
    /// A diagnostic, never a result: D steps on R's latents of the true
    /// future frames instead of its own samples, to tell how much of the
    /// rollout's error D's imagined frames cause.
    #[serde(default)]
    pub future_frames: bool,
    /// What of each B's forecast in an agent's frame is averaged with that
    /// of the agent's mirror image across its heading, so that it drifts to
    /// neither side of a straight walk: `off`, `single` (the single
    /// prediction is the two greedy paths' midpoint, the samples are the
    /// track's own) or `all` (the samples also come from the two in turn;
    /// `true` in older configs). The Bs in the scene's axes predict once.
    #[serde(default)]
    pub mirror: Mirror,
    /// How far the paper protocol's Bs' single prediction (normalised
    /// pixels) is drawn from B's greedy path toward constant velocity's: 0
    /// keeps B's, 1 is constant velocity; the samples stay B's. 0.6 by
    /// default, chosen on cameras held out of fold zara01 (docs/experiments/26).
    #[serde(default)]
    pub shrink: f64,
    /// `shrink` for the benchmark protocol's Bs (ground-plane metres). 0 by
    /// default: the held-out cameras choose 1, where the single prediction
    /// would be constant velocity's and no longer B's (docs/experiments/26).
    #[serde(default)]
    pub ground_shrink: f64,
    /// How much wider than B's own Gaussian each sampled step of the paper
    /// protocol's Bs is drawn: its standard deviations are multiplied by
    /// this; the greedy path does not move. 1 by default (B's Gaussian):
    /// the 2 that held-out cameras choose overshoots the calibration band
    /// on the test folds and costs the best of 20 (docs/experiments/27).
    #[serde(default = "BConfig::unit")]
    pub spread: f64,
    /// `spread` for the benchmark protocol's Bs (ground-plane metres), 1
    /// by default for the same reason.
    #[serde(default = "BConfig::unit")]
    pub ground_spread: f64,
    /// How much of each sampled step's noise the paper protocol's Bs carry
    /// over from the step before, as the correlation of a first-order
    /// autoregression with unit variance: 0 draws each step afresh (as B
    /// was trained, one step at a time), 1 keeps one draw for the whole
    /// rollout, so that an error of heading or pace persists as it does in
    /// a walk. Each step's marginal Gaussian stays B's. 0 by default: on
    /// held-out cameras no value moves the best of 20 by more than the
    /// seed does (docs/experiments/28).
    #[serde(default)]
    pub persistence: f64,
    /// `persistence` for the benchmark protocol's Bs (ground-plane metres),
    /// 0 by default for the same reason.
    #[serde(default)]
    pub ground_persistence: f64,
}

/// What of a B's forecast in an agent's frame comes from the track's mirror
/// image across the agent's heading (`eval.mirror`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Mirror {
    /// Nothing: every rollout reads the agent's own track.
    Off,
    /// The single prediction is the midpoint of the greedy paths on the
    /// track and on its mirror image; the samples are the track's own
    /// (the default, chosen on held-out training cameras: experiment 25).
    #[default]
    Single,
    /// As `single`, and the samples come from the two in turn (`true` in
    /// configs written before `single` existed).
    All,
}

impl<'de> Deserialize<'de> for Mirror {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // Experiments 23 and 24 wrote `eval.mirror = true` for what is now `all`.
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Flag(bool),
            Name(String),
        }
        match Raw::deserialize(d)? {
            Raw::Flag(false) => Ok(Self::Off),
            Raw::Flag(true) => Ok(Self::All),
            Raw::Name(name) => match name.as_str() {
                "off" => Ok(Self::Off),
                "single" => Ok(Self::Single),
                "all" => Ok(Self::All),
                other => Err(serde::de::Error::custom(format!(
                    "eval.mirror {other:?}: expected \"off\", \"single\" or \"all\""
                ))),
            },
        }
    }
}

/// Epochs, batch and learning rate of a stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    /// Passes over the stage's data.
    pub epochs: usize,
    /// Samples per step (frames for R, windows for D and B).
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// How the learning rate moves over the stage's batches: `constant`, or
    /// `cosine` (from `lr` down to zero along half a cosine).
    #[serde(default)]
    pub schedule: LrSchedule,
}

/// How a stage's learning rate moves over its batches.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// `lr` at every batch.
    #[default]
    Constant,
    /// From `lr` at the first batch down to zero after the last, along half
    /// a cosine, so that the weights kept are not those of one step at the
    /// full rate.
    Cosine,
}

impl LrSchedule {
    /// The rate of batch `step` of the stage's `steps` (every epoch's),
    /// counted from 0, for the base rate `lr`.
    pub fn rate(self, lr: f64, step: usize, steps: usize) -> f64 {
        match self {
            Self::Constant => lr,
            Self::Cosine => {
                let done = step as f64 / steps.max(1) as f64;
                lr * 0.5 * (1.0 + (std::f64::consts::PI * done).cos())
            }
        }
    }
}

/// R's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RConfig {
    /// Latent size (96 crowds, 32 robot).
    pub latent: usize,
    /// Weight of MMD against reconstruction.
    pub mmd_weight: f64,
    /// How much more the moving foreground counts in R's reconstruction
    /// error (and its adaptation's): pixels away from their scene's
    /// background (its frames' per-pixel median) weigh `1 +` this. 0 weighs
    /// every pixel alike, as the paper does.
    #[serde(default)]
    pub foreground_weight: f64,
    /// Optimisation.
    #[serde(flatten)]
    pub optim: OptimConfig,
}

/// D's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DConfig {
    /// LSTM units.
    pub hidden: usize,
    /// Mixture components.
    pub mixtures: usize,
    /// Agents embedding size.
    pub agent_embedding: usize,
    /// What D is conditioned on: `agents` (D) or `noise` of the same shape
    /// (`D_unsup`, trainable from images alone).
    pub condition: DCondition,
    /// Gradient clipping by value.
    pub clip: f64,
    /// Steps ahead at which D also predicts, from `h_t`, where each agent of
    /// its conditioning vector will be, so that `h_t` carries where the
    /// agents go and not only the next frame; 0, the paper's D, predicts
    /// the next latent alone.
    #[serde(default)]
    pub agent_horizon: usize,
    /// How much the mean distance of those predictions from the agents'
    /// true displacements (normalised pixels) counts against the mixture's
    /// NLL, when `agent_horizon` is set.
    #[serde(default = "BConfig::unit")]
    pub agent_weight: f64,
    /// Optimisation.
    #[serde(flatten)]
    pub optim: OptimConfig,
}

/// B's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BConfig {
    /// What B reads besides the position: `s`, then any of `l` (R's latent), `h` (D's state) and `c` (the agent's crop of the frame): `s,h`, `s,l,h`, `s,c`.
    #[serde(with = "inputs_label")]
    #[schemars(with = "String")]
    pub inputs: BInputs,
    /// Embedding size.
    pub embedding: usize,
    /// LSTM units.
    pub hidden: usize,
    /// Whether B's mean is the previous displacement plus a learned
    /// correction (constant velocity when the head outputs zero).
    #[serde(default)]
    pub residual: bool,
    /// Probability of dropping each element of B's scene vector in training,
    /// for the paper protocol's Bs (normalised pixels).
    #[serde(default)]
    pub scene_dropout: f64,
    /// The same probability for the benchmark protocol's Bs (ground-plane
    /// metres). 0.5 by default: on cameras held out of both protocols it
    /// lowered RDB's single prediction in metres by 7.6 %, where in pixels
    /// it moved it under 1 % and cost the samples' coverage
    /// (docs/experiments/31, 32).
    /// A config written before it existed reads 0.
    #[serde(default)]
    pub ground_scene_dropout: f64,
    /// Whether B standardises its scene embedding before the ReLU, so that
    /// the embedding cannot go silent.
    #[serde(default)]
    pub scene_norm: bool,
    /// Whether B reads the agent's displacements only, not its position.
    #[serde(default)]
    pub relative: bool,
    /// In training, B also runs the last `rollout` steps of each window on
    /// its own means, as a rollout does, and adds their mean distance from
    /// the true positions to its loss; 0 trains on the true positions only.
    #[serde(default)]
    pub rollout: usize,
    /// How much the rolled path's distance counts against the NLL.
    #[serde(default = "BConfig::unit")]
    pub rollout_weight: f64,
    /// Whether each training window turns by a random angle about the
    /// image's centre, drawn afresh every epoch, so that B cannot learn the
    /// training scenes' walking directions.
    #[serde(default)]
    pub rotate: bool,
    /// Whether each training window is mirrored across each agent's
    /// heading with probability one half, drawn afresh every epoch, so that
    /// B cannot learn to drift to one side. Only the Bs in an agent's frame
    /// (see `frame`, `ground_frame`) flip; the crop flips with the track,
    /// `l_t` and `h_t` do not.
    #[serde(default)]
    pub flip: bool,
    /// The frame the paper protocol's Bs (normalised pixels) read and
    /// predict in: `scene` (the protocol's axes), `agent` (origin at the
    /// agent's last observed position, +x along its last heading; an agent
    /// standing still keeps the scene's axes) or `agent_speed` (the agent's,
    /// measured in its own mean observed step).
    #[serde(default)]
    pub frame: crate::BFrame,
    /// The frame of the benchmark protocol's Bs (ground-plane metres), one
    /// of `b.frame`'s: `agent` by default, since each camera's world origin is its own and a
    /// B in the scene's axes reads positions no other camera shares
    /// (docs/experiments/13).
    #[serde(default = "BConfig::agent_frame")]
    pub ground_frame: crate::BFrame,
    /// The learning-rate schedule of the benchmark protocol's Bs (ground-plane
    /// metres); `b.schedule` is the paper protocol's Bs'. `cosine` by default:
    /// a gain in metres on all five folds, where in pixels it cost eth a
    /// fifth (docs/experiments/23, 24).
    #[serde(default = "BConfig::cosine")]
    pub ground_schedule: LrSchedule,
    /// Gradient clipping by global norm.
    pub clip: f64,
    /// Optimisation.
    #[serde(flatten)]
    pub optim: OptimConfig,
    /// B's training window in steps. A rollout runs B over the observed and
    /// the predicted steps (16 or 20), longer than D's `seq_len`.
    #[serde(default = "BConfig::paper_seq_len")]
    pub seq_len: usize,
    /// The share of each training log's frames, at its end, that B does not
    /// train on but scores after every epoch; the epoch of the lowest
    /// training loss there is the one kept. 0 trains on every frame and
    /// keeps the last epoch.
    #[serde(default)]
    pub validation: f64,
    /// The share of the training scenes, the last ones of `scenes`, that D
    /// never trains on and on which alone the pixel-space Bs that read R or
    /// D train, so that they learn to read the states D forms on scenes it
    /// has not seen, as on the test scene. 0 trains D and every B on all of
    /// them; the Bs in metres read the benchmark split either way.
    #[serde(default)]
    pub unseen_by_d: f64,
    /// With `unseen_by_d`, a second D trains on the scenes D never saw, and
    /// the pixel-space Bs that read R or D train on every training scene
    /// again: each window's `h_t` is formed by the D that never saw its
    /// scene (cross-fitting). D, on the first scenes, forms `h_t` on the
    /// test scene as before. So B keeps every layout's windows.
    #[serde(default)]
    pub cross_fit_d: bool,
    /// How many Bs of each kind train, each from its own draw of the
    /// initial weights and batch order (member 0 is the B of `members = 1`);
    /// the report pools them: their greedy paths averaged as the single
    /// prediction, their samples taken in turn. A seed's drift is its own,
    /// so averaging members cancels part of it (docs/experiments/23, 29).
    #[serde(default = "BConfig::one")]
    pub members: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            seed: 123_456,
            scenes: ["eth", "hotel", "univ", "zara01", "zara02"]
                .map(String::from)
                .to_vec(),
            test_only: Vec::new(),
            seq_len: 8,
            max_agents: 50,
            adapt_fraction: 1.0,
            r: RConfig {
                latent: 96,
                mmd_weight: 1.0,
                foreground_weight: 0.0,
                optim: OptimConfig {
                    epochs: 4,
                    batch: 32,
                    lr: 1e-3,
                    schedule: LrSchedule::Constant,
                },
            },
            adapt: OptimConfig {
                epochs: 2,
                batch: 32,
                lr: 5e-4,
                schedule: LrSchedule::Constant,
            },
            d: DConfig {
                hidden: 768,
                mixtures: 5,
                agent_embedding: 100,
                condition: DCondition::Agents,
                clip: 1.0,
                agent_horizon: 0,
                agent_weight: 1.0,
                optim: OptimConfig {
                    epochs: 6,
                    batch: 32,
                    lr: 1e-3,
                    schedule: LrSchedule::Constant,
                },
            },
            d_adapt: OptimConfig {
                epochs: 0,
                batch: 32,
                lr: 5e-4,
                schedule: LrSchedule::Constant,
            },
            d_test_frames: false,
            b: BConfig {
                inputs: BInputs::SLH,
                embedding: 64,
                hidden: 128,
                residual: false,
                scene_dropout: 0.0,
                ground_scene_dropout: 0.5,
                scene_norm: false,
                relative: false,
                rollout: 4,
                rollout_weight: 1.0,
                rotate: false,
                flip: false,
                frame: crate::BFrame::Scene,
                ground_frame: crate::BFrame::Agent,
                ground_schedule: LrSchedule::Cosine,
                clip: 10.0,
                optim: OptimConfig {
                    epochs: 6,
                    batch: 16,
                    lr: 3e-3,
                    schedule: LrSchedule::Constant,
                },
                seq_len: BConfig::paper_seq_len(),
                validation: 0.0,
                unseen_by_d: 0.0,
                cross_fit_d: false,
                members: 1,
            },
            ablations: vec![BInputs::S],
            eval: EvalConfig {
                samples: 20,
                oversample: 4,
                temperature: 0.21,
                temperature_sweep: vec![0.01, 0.1, 0.21, 0.5, 1.0],
                sweep_stride: 4,
                future_frames: false,
                mirror: Mirror::Single,
                shrink: 0.6,
                ground_shrink: 0.0,
                spread: 1.0,
                ground_spread: 1.0,
                persistence: 0.0,
                ground_persistence: 0.0,
            },
        }
    }
}

/// What B reads, parsed from `b.inputs`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct BInputs {
    /// R's latent `l_t`.
    pub latent: bool,
    /// D's hidden state `h_t`.
    pub hidden: bool,
    /// The agent's own crop of the last observed frame, turned with its
    /// frame ([`crate::agent_crop`]). Left out of the contract when unset,
    /// so folds written before it read the same.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub crop: bool,
}

impl BInputs {
    /// B(s): the positions alone, the paper's B-LSTM.
    pub const S: Self = Self {
        latent: false,
        hidden: false,
        crop: false,
    };
    /// B(s, l, h): RDB's B.
    pub const SLH: Self = Self {
        latent: true,
        hidden: true,
        crop: false,
    };

    /// Parses `s` followed by any of `l`, `h`, `c` (`s,h`, `s,c`, `s,l,h`).
    pub fn parse(inputs: &str) -> Result<Self> {
        Self::parsed(inputs).map_err(Error::Config)
    }

    /// [`Self::parse`] with the bare message, for serde to place.
    fn parsed(inputs: &str) -> std::result::Result<Self, String> {
        let parts: Vec<&str> = inputs.split(',').map(str::trim).collect();
        let rest = &parts[1..];
        if parts[0] != "s" || rest.iter().any(|p| !["l", "h", "c"].contains(p)) {
            return Err(format!(
                "B inputs {inputs:?}: expected s, then any of l, h and c (s,l,h; s,c)"
            ));
        }
        Ok(Self {
            latent: rest.contains(&"l"),
            hidden: rest.contains(&"h"),
            crop: rest.contains(&"c"),
        })
    }

    /// Whether B reads R or D (all but B(s) and B(s, c)).
    pub fn reads_scene(self) -> bool {
        self.latent || self.hidden
    }

    /// Whether B's windows need the frame tables besides the agents (all
    /// but B(s)): R and D read the frames, and so does the crop.
    pub fn reads_frames(self) -> bool {
        self.crop || self.reads_scene()
    }

    /// Width of B's scene vector: l_t, h_t and the crop, those it reads.
    pub fn scene_width(self, latent: usize, hidden: usize) -> usize {
        usize::from(self.latent) * latent
            + usize::from(self.hidden) * hidden
            + usize::from(self.crop) * crate::CROP_FEATURES
    }

    /// The model this B is in `metrics.json`, the review logs and the
    /// tables: `rdb` (s, l, h), `b_lstm` (the paper's B(s)), else its
    /// ablation folder's name (`b_s_l`, `b_s_c`).
    pub fn model_name(self) -> &'static str {
        match (self.latent, self.hidden, self.crop) {
            (true, true, false) => "rdb",
            (false, false, false) => "b_lstm",
            _ => self.ablation_stage(),
        }
    }

    /// The checkpoint folder's name of this B as an ablation variant (the
    /// configured B's folder is `b`): `b_s`, `b_s_l`, `b_s_h`, `b_s_l_h`,
    /// each with `_c` where it reads the crop.
    pub fn ablation_stage(self) -> &'static str {
        Self::STAGE_NAMES[self.index()].0
    }

    /// [`Self::ablation_stage`] of the B in metres.
    pub fn ground_stage(self) -> &'static str {
        Self::STAGE_NAMES[self.index()].1
    }

    /// Each variant's folder names in normalised pixels and in metres, at
    /// [`Self::index`].
    const STAGE_NAMES: [(&'static str, &'static str); 8] = [
        ("b_s", "b_s_ground"),
        ("b_s_c", "b_s_c_ground"),
        ("b_s_h", "b_s_h_ground"),
        ("b_s_h_c", "b_s_h_c_ground"),
        ("b_s_l", "b_s_l_ground"),
        ("b_s_l_c", "b_s_l_c_ground"),
        ("b_s_l_h", "b_s_l_h_ground"),
        ("b_s_l_h_c", "b_s_l_h_c_ground"),
    ];

    /// The inputs as the bits `l h c`, indexing [`Self::STAGE_NAMES`].
    fn index(self) -> usize {
        usize::from(self.latent) << 2 | usize::from(self.hidden) << 1 | usize::from(self.crop)
    }

    /// The inputs as written in the config: `s`, `s,l`, `s,h`, `s,l,h`, then `,c`.
    pub fn label(self) -> String {
        let mut s = String::from("s");
        if self.latent {
            s.push_str(",l");
        }
        if self.hidden {
            s.push_str(",h");
        }
        if self.crop {
            s.push_str(",c");
        }
        s
    }
}

impl DConfig {
    /// Whether D reads noise in place of the agents (`D_unsup`).
    pub fn noise(&self) -> bool {
        self.condition == DCondition::Noise
    }

    /// The steps ahead of D's head on the agents' displacements, if it
    /// has one (`agent_horizon` above 0).
    pub fn agent_head(&self) -> Option<usize> {
        (self.agent_horizon > 0).then_some(self.agent_horizon)
    }
}

/// What D is conditioned on beside R's latents (`d.condition`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum DCondition {
    /// Every agent's position: the paper's D.
    Agents,
    /// Noise of the same shape (`D_unsup`), so that D trains from images alone.
    Noise,
}

impl std::fmt::Display for DCondition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Agents => "agents",
            Self::Noise => "noise",
        })
    }
}

/// `b.inputs` as its label (`s,l,h`), the way configs write it.
mod inputs_label {
    use super::BInputs;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(inputs: &BInputs, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&inputs.label())
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BInputs, D::Error> {
        BInputs::parsed(&String::deserialize(d)?).map_err(serde::de::Error::custom)
    }
}

/// `ablations` as labels (`["s", "s,l"]`).
mod inputs_labels {
    use super::BInputs;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(inputs: &[BInputs], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(inputs.iter().map(|i| i.label()))
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<BInputs>, D::Error> {
        Vec::<String>::deserialize(d)?
            .iter()
            .map(|label| BInputs::parsed(label).map_err(serde::de::Error::custom))
            .collect()
    }
}

impl BConfig {
    /// How many of a fold's `train` training scenes, the first ones, D
    /// trains on when the last `unseen_by_d` of them are B's alone, or why
    /// that leaves D or B none.
    pub fn d_scene_count(&self, fold: &str, train: usize) -> Result<usize> {
        let share = self.unseen_by_d;
        let held = (train as f64 * share).round() as usize;
        if share > 0.0 && (held == 0 || held == train) {
            return Err(Error::Config(format!(
                "b.unseen_by_d = {share}: fold {fold:?} has {train} training scenes, of which that share is {held}, which leaves D or B none"
            )));
        }
        Ok(train - held)
    }

    /// The paper's training window, 8 steps.
    fn paper_seq_len() -> usize {
        8
    }

    fn unit() -> f64 {
        1.0
    }

    fn one() -> usize {
        1
    }

    fn agent_frame() -> crate::BFrame {
        crate::BFrame::Agent
    }

    fn cosine() -> LrSchedule {
        LrSchedule::Cosine
    }

    /// The frame of the Bs that train in `space`.
    pub fn frame_in(&self, space: crate::Space) -> crate::BFrame {
        match space {
            crate::Space::Image => self.frame,
            crate::Space::Ground => self.ground_frame,
        }
    }

    /// Whether the Bs of `space` train on mirrored windows: `flip` is set
    /// and their frame is an agent's (the scene's axes have no heading to
    /// mirror across).
    pub fn flips_in(&self, space: crate::Space) -> bool {
        self.flip && self.frame_in(space).has_heading()
    }

    /// The learning-rate schedule of the Bs that train in `space`.
    pub fn schedule_in(&self, space: crate::Space) -> LrSchedule {
        match space {
            crate::Space::Image => self.optim.schedule,
            crate::Space::Ground => self.ground_schedule,
        }
    }

    /// The probability of dropping each element of the scene vector of
    /// the Bs that train in `space`.
    pub fn scene_dropout_in(&self, space: crate::Space) -> f64 {
        match space {
            crate::Space::Image => self.scene_dropout,
            crate::Space::Ground => self.ground_scene_dropout,
        }
    }

    /// The settings as a B of `space` trains with them: its schedule in
    /// `optim` and its dropout in `scene_dropout` (`ground_schedule` and
    /// `ground_scene_dropout` then say nothing more), and `flip` only where
    /// it takes effect.
    pub fn in_space(&self, space: crate::Space) -> Self {
        let mut b = self.clone();
        b.optim.schedule = self.schedule_in(space);
        b.scene_dropout = self.scene_dropout_in(space);
        b.flip = self.flips_in(space);
        b
    }

    /// [`in_space`](Self::in_space) as a B's stage key holds it: the other
    /// space's frame at its default, since a B reads its own space's frame
    /// alone, and in metres no `unseen_by_d` or `cross_fit_d`, which part the pixel-space
    /// training scenes only. So changing one space's frame retrains no B of
    /// the other, and the keys made before (which held both frames) stay
    /// for every config whose other frame is the default.
    pub fn keyed_in(&self, space: crate::Space) -> Self {
        let mut b = self.in_space(space);
        match space {
            crate::Space::Image => b.ground_frame = Self::agent_frame(),
            crate::Space::Ground => {
                b.frame = crate::BFrame::default();
                b.unseen_by_d = 0.0;
                b.cross_fit_d = false;
            }
        }
        b
    }

    /// The settings of the B that reads `inputs`. B(s) has no scene
    /// embedding, so the embedding's settings stay at their defaults there
    /// and changing them never retrains it.
    pub fn for_inputs(&self, inputs: BInputs) -> Self {
        let scene = inputs.reads_scene();
        Self {
            inputs,
            scene_dropout: if scene { self.scene_dropout } else { 0.0 },
            ground_scene_dropout: if scene {
                self.ground_scene_dropout
            } else {
                0.0
            },
            scene_norm: scene && self.scene_norm,
            unseen_by_d: if scene { self.unseen_by_d } else { 0.0 },
            cross_fit_d: scene && self.cross_fit_d,
            ..self.clone()
        }
    }
}

/// A task's defaults: the crowd scenes, or the robot task's configurations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Task {
    /// The five ETH/UCY scenes, leave-one-out.
    #[default]
    Crowd,
    /// The gripper recordings: clockwise configurations train, `robot_acw` tests.
    Robot,
    /// The gripper recordings of the untied layouts (`rdb simulate robot
    /// --layouts untied`), whose training colour orders turn both ways:
    /// `robot_untied1`..`4` train, `robot_untied_acw` tests.
    RobotUntied,
    /// The gripper recordings of the drawn layouts (`rdb simulate robot
    /// --layouts drawn`): sixteen mixed colour orders `robot_drawn01`..`16`
    /// train, `robot_drawn_acw` (the untied family's test recording) tests.
    RobotDrawn,
}

impl Task {
    /// Every task.
    pub const ALL: [Self; 4] = [
        Self::Crowd,
        Self::Robot,
        Self::RobotUntied,
        Self::RobotDrawn,
    ];

    /// The task named `name` (`crowd`, `robot`, `robot-untied`, `robot-drawn`).
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|t| t.name() == name)
            .ok_or_else(|| {
                Error::Config(format!(
                    "task {name:?}: expected crowd, robot, robot-untied or robot-drawn"
                ))
            })
    }

    /// The task's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Crowd => "crowd",
            Self::Robot => "robot",
            Self::RobotUntied => "robot-untied",
            Self::RobotDrawn => "robot-drawn",
        }
    }

    /// What the task changes in the crowd defaults, as TOML layers applied
    /// in order: the untied layouts are the robot task on other recordings.
    fn overrides(self) -> &'static [&'static str] {
        const ROBOT: &str = include_str!("../tasks/robot.toml");
        match self {
            Self::Crowd => &[],
            Self::Robot => &[ROBOT],
            Self::RobotUntied => &[ROBOT, include_str!("../tasks/robot_untied.toml")],
            Self::RobotDrawn => &[ROBOT, include_str!("../tasks/robot_drawn.toml")],
        }
    }
}

impl std::str::FromStr for Task {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        Self::parse(name)
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl TrainConfig {
    /// The task's defaults, overridden by a TOML file and then by `key=value`
    /// settings (dotted keys, TOML values: `r.epochs=2`, `b.inputs="s"`).
    pub fn load(task: Task, file: Option<&Path>, sets: &[String]) -> Result<Self> {
        let mut table =
            toml::Table::try_from(Self::default()).map_err(|e| Error::Config(e.to_string()))?;
        for layer in task.overrides() {
            let task_table: toml::Table = toml::from_str(layer)
                .map_err(|e| Error::Config(format!("the {task:?} task's defaults: {e}")))?;
            merge(&mut table, task_table);
        }
        if let Some(path) = file {
            let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
                op: "read",
                path: path.to_path_buf(),
                source: e,
            })?;
            let over: toml::Table = toml::from_str(&text)
                .map_err(|e| Error::Config(format!("{}: {e}", path.display())))?;
            merge(&mut table, over);
        }
        for set in sets {
            let (key, value) = set
                .split_once('=')
                .ok_or_else(|| Error::Config(format!("--set {set:?}: expected key=value")))?;
            // A bare word is a string; anything else is read as TOML.
            let value = toml::from_str::<toml::Table>(&format!("v = {value}"))
                .ok()
                .and_then(|mut t| t.remove("v"))
                .unwrap_or_else(|| toml::Value::String(value.to_string()));
            let mut node = &mut table;
            let parts: Vec<&str> = key.trim().split('.').collect();
            for part in &parts[..parts.len() - 1] {
                node = node
                    .get_mut(*part)
                    .and_then(toml::Value::as_table_mut)
                    .ok_or_else(|| Error::Config(format!("--set {set:?}: no section {part:?}")))?;
            }
            // A setting the defaults leave out (an option unset) is not in
            // the table: deserialising rejects the names that are no setting.
            node.insert(parts[parts.len() - 1].to_string(), value);
        }
        let config: Self = table.try_into().map_err(|e| Error::Config(e.to_string()))?;
        if let Some(name) = config.test_only.iter().find(|s| !config.scenes.contains(s)) {
            return Err(Error::Config(format!(
                "test_only scene {name:?} is not one of the scenes {:?}",
                config.scenes
            )));
        }
        if config.eval.samples == 0 || config.eval.sweep_stride == 0 {
            return Err(Error::Config(
                "eval.samples and eval.sweep_stride must be positive".to_string(),
            ));
        }
        if !(1..=MAX_OVERSAMPLE).contains(&config.eval.oversample) {
            return Err(Error::Config(format!(
                "eval.oversample = {}: draws that many times eval.samples, from 1 (plain draws) to {MAX_OVERSAMPLE}",
                config.eval.oversample
            )));
        }
        for (used, what) in [
            (config.d_adapt.epochs > 0, "d_adapt"),
            (config.d_test_frames, "d_test_frames"),
        ] {
            if used && !config.d.noise() {
                return Err(Error::Config(format!(
                    "{what}: D sees the test scene's images alone, never its positions, so it must be conditioned on noise (d.condition = \"noise\")"
                )));
            }
        }
        if config.d.agent_horizon > 0 && config.d.noise() {
            return Err(Error::Config(format!(
                "d.agent_horizon = {}: D_unsup (d.condition = \"noise\") never sees the agents, so it cannot predict them",
                config.d.agent_horizon
            )));
        }
        if !(config.d.agent_weight > 0.0 && config.d.agent_weight.is_finite()) {
            return Err(Error::Config(format!(
                "d.agent_weight = {}: must be a finite weight above 0",
                config.d.agent_weight
            )));
        }
        for (name, p) in [
            ("b.scene_dropout", config.b.scene_dropout),
            ("b.ground_scene_dropout", config.b.ground_scene_dropout),
        ] {
            if !(0.0..1.0).contains(&p) {
                return Err(Error::Config(format!(
                    "{name} = {p}: a probability in [0, 1)"
                )));
            }
        }
        if !(0.0..=1.0).contains(&config.adapt_fraction)
            || config.seq_len == 0
            || config.b.seq_len == 0
        {
            return Err(Error::Config(
                "adapt_fraction must be in [0, 1] and seq_len and b.seq_len positive".to_string(),
            ));
        }
        if config.b.rollout >= config.b.seq_len {
            return Err(Error::Config(format!(
                "b.rollout = {}: must be fewer than b.seq_len = {} steps, so B observes at least one",
                config.b.rollout, config.b.seq_len
            )));
        }
        if !(1..=MAX_MEMBERS).contains(&config.b.members) {
            return Err(Error::Config(format!(
                "b.members = {}: must be from 1 to {MAX_MEMBERS} Bs of each kind",
                config.b.members
            )));
        }
        if !(config.r.foreground_weight >= 0.0 && config.r.foreground_weight.is_finite()) {
            return Err(Error::Config(format!(
                "r.foreground_weight = {}: must be a finite weight, 0 or more",
                config.r.foreground_weight
            )));
        }
        if !(0.0..0.5).contains(&config.b.validation) {
            return Err(Error::Config(format!(
                "b.validation = {}: must be a share of each training log's frames in [0, 0.5)",
                config.b.validation
            )));
        }
        if !(0.0..1.0).contains(&config.b.unseen_by_d) {
            return Err(Error::Config(format!(
                "b.unseen_by_d = {}: must be a share of the training scenes in [0, 1)",
                config.b.unseen_by_d
            )));
        }
        if config.b.cross_fit_d && config.b.unseen_by_d == 0.0 {
            return Err(Error::Config(
                "b.cross_fit_d = true needs b.unseen_by_d above 0: that share names the scenes the second D trains on".into(),
            ));
        }
        type Rule = (fn(f64) -> bool, &'static str);
        let share: Rule = (
            |v| (0.0..=1.0).contains(&v),
            "a share in [0, 1] (0 keeps B's path, 1 is constant velocity)",
        );
        let correlation: Rule = (
            |v| (0.0..=1.0).contains(&v),
            "a correlation in [0, 1] (0 draws each step afresh, 1 once per rollout)",
        );
        let factor: Rule = (
            |v| v > 0.0 && v <= 10.0,
            "a factor in (0, 10] on B's standard deviations (1 keeps B's)",
        );
        let e = &config.eval;
        for (key, v, (valid, rule)) in [
            ("eval.shrink", e.shrink, share),
            ("eval.ground_shrink", e.ground_shrink, share),
            ("eval.persistence", e.persistence, correlation),
            ("eval.ground_persistence", e.ground_persistence, correlation),
            ("eval.spread", e.spread, factor),
            ("eval.ground_spread", e.ground_spread, factor),
        ] {
            if !valid(v) {
                return Err(Error::Config(format!("{key} = {v}: must be {rule}")));
            }
        }
        if !(config.b.rollout_weight >= 0.0 && config.b.rollout_weight.is_finite()) {
            return Err(Error::Config(format!(
                "b.rollout_weight = {}: must be a finite weight, 0 or more",
                config.b.rollout_weight
            )));
        }
        Ok(config)
    }

    /// The config as TOML, as saved beside each checkpoint.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// A config from its whole TOML text, as [`Self::to_toml`] writes it.
    pub fn from_toml(text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| Error::Config(e.to_string()))
    }

    /// The scenes fold `fold` trains on, in the order of `scenes`: all but
    /// the fold's own and the `test_only` ones.
    pub fn training_scenes(&self, fold: &str) -> Result<Vec<&str>> {
        if !self.scenes.iter().any(|s| s == fold) {
            return Err(Error::Config(format!(
                "fold {fold:?} is not one of the scenes {:?}",
                self.scenes
            )));
        }
        let train: Vec<&str> = self
            .scenes
            .iter()
            .filter(|s| *s != fold && !self.test_only.contains(s))
            .map(String::as_str)
            .collect();
        if train.is_empty() {
            return Err(Error::Config(format!(
                "fold {fold:?} has no training scene: the others {:?} are test_only",
                self.test_only
            )));
        }
        Ok(train)
    }
}

impl EvalConfig {
    /// The stochastic rollouts each sampler draws, of which it keeps `samples`.
    pub fn draws(&self) -> usize {
        self.samples * self.oversample
    }

    /// The shrink toward constant velocity of the Bs that predict in `space`.
    pub fn shrink_in(&self, space: crate::Space) -> f64 {
        match space {
            crate::Space::Image => self.shrink,
            crate::Space::Ground => self.ground_shrink,
        }
    }

    /// How much of each sampled step's noise the Bs that predict in `space`
    /// carry over from the step before.
    pub fn persistence_in(&self, space: crate::Space) -> f64 {
        match space {
            crate::Space::Image => self.persistence,
            crate::Space::Ground => self.ground_persistence,
        }
    }

    /// The factor on B's standard deviations when the Bs that predict in
    /// `space` draw their samples.
    pub fn spread_in(&self, space: crate::Space) -> f64 {
        match space {
            crate::Space::Image => self.spread,
            crate::Space::Ground => self.ground_spread,
        }
    }

    /// The settings as the `[eval]` table of a config file.
    pub fn to_toml(&self) -> String {
        let mut table = toml::Table::new();
        if let Ok(eval) = toml::Value::try_from(self) {
            table.insert("eval".to_string(), eval);
        }
        toml::to_string(&table).unwrap_or_default()
    }
}

/// The config reference in `docs/training.md`: every setting of the run
/// config, its crowd default as `rdb train --print-config` prints it, and
/// its doc comment, generated from the config's JSON Schema.
pub fn reference() -> String {
    let schema = serde_json::to_value(schemars::schema_for!(TrainConfig)).unwrap_or_default();
    let defaults = serde_json::to_value(TrainConfig::default()).unwrap_or_default();
    let mut rows = Vec::new();
    reference_rows(&schema, &schema, &defaults, "", &mut rows);
    let mut out = String::from("| setting | default | meaning |\n|---|---|---|\n");
    for (key, default, meaning) in rows {
        out.push_str(&format!("| `{key}` | {default} | {meaning} |\n"));
    }
    out
}

fn reference_rows(
    root: &serde_json::Value,
    node: &serde_json::Value,
    defaults: &serde_json::Value,
    prefix: &str,
    rows: &mut Vec<(String, String, String)>,
) {
    let resolve = |v: &serde_json::Value| -> serde_json::Value {
        match v["$ref"].as_str().and_then(|r| r.strip_prefix("#/$defs/")) {
            Some(name) => root["$defs"][name].clone(),
            None => v.clone(),
        }
    };
    let Some(props) = resolve(node)["properties"].as_object().cloned() else {
        return;
    };
    for (name, prop) in props {
        let key = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}.{name}")
        };
        let target = resolve(&prop);
        if target["properties"].is_object() {
            reference_rows(root, &target, &defaults[&name], &key, rows);
            continue;
        }
        let default = match &defaults[&name] {
            serde_json::Value::Null => "(unset)".to_string(),
            v => format!("`{v}`"),
        };
        let meaning = prop["description"]
            .as_str()
            .or(target["description"].as_str())
            .unwrap_or("")
            .replace('\n', " ")
            .replace('|', "\\|");
        rows.push((key, default, meaning));
    }
}

fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The crowd task's config under `--set` lines `sets`.
    fn crowd(sets: &[&str]) -> Result<TrainConfig> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        TrainConfig::load(Task::Crowd, None, &sets)
    }

    /// The default config as a file written before `b.<setting>` existed reads it.
    fn before_b(setting: &str) -> TrainConfig {
        let mut table = toml::Table::try_from(TrainConfig::default()).unwrap();
        let b = table
            .get_mut("b")
            .and_then(toml::Value::as_table_mut)
            .unwrap();
        b.remove(setting);
        table.try_into().unwrap()
    }

    #[test]
    fn each_b_has_one_model_name_one_ablation_folder_and_its_label_parses_back() {
        let all = [
            "s", "s,l", "s,h", "s,l,h", "s,c", "s,l,c", "s,h,c", "s,l,h,c",
        ]
        .map(|s| BInputs::parse(s).unwrap());
        let names: std::collections::BTreeSet<_> = all.iter().map(|b| b.model_name()).collect();
        let folders: std::collections::BTreeSet<_> =
            all.iter().map(|b| b.ablation_stage()).collect();
        let ground: std::collections::BTreeSet<_> = all.iter().map(|b| b.ground_stage()).collect();
        assert_eq!((names.len(), folders.len(), ground.len()), (8, 8, 8));
        assert!(BInputs::parse("s,x").is_err() && BInputs::parse("l,h").is_err());
        assert_eq!(all[3].model_name(), "rdb");
        assert_eq!(all[0].model_name(), "b_lstm");
        for b in all {
            assert_eq!(BInputs::parse(&b.label()).unwrap(), b);
            let folder = format!("b_{}", b.label().replace(',', "_"));
            assert_eq!(b.ablation_stage(), folder);
            assert_eq!(b.ground_stage(), format!("{folder}_ground"));
        }
    }

    #[test]
    fn sets_override_defaults() {
        let c = TrainConfig::load(
            Task::Crowd,
            None,
            &[
                "r.epochs=2".into(),
                "b.inputs=\"s,h\"".into(),
                "seed=7".into(),
            ],
        )
        .unwrap();
        assert_eq!((c.r.optim.epochs, c.seed), (2, 7));
        assert_eq!(
            c.b.inputs,
            BInputs {
                latent: false,
                hidden: true,
                crop: false,
            }
        );
        assert!(TrainConfig::load(Task::Crowd, None, &["r.epoch=2".into()]).is_err());
        assert!(TrainConfig::load(Task::Crowd, None, &["b.epoch=2".into()]).is_err());
        assert!(TrainConfig::load(Task::Crowd, None, &["eval.sample=2".into()]).is_err());
        assert!(TrainConfig::load(Task::Crowd, None, &["sed=2".into()]).is_err());
        assert!(TrainConfig::load(Task::Crowd, None, &["b.inputs=x".into()]).is_err());
        assert!(TrainConfig::load(Task::Crowd, None, &["b.scene_dropout=1.0".into()]).is_err());
        assert!(TrainConfig::load(Task::Crowd, None, &["d.condition=positions".into()]).is_err());
        assert!(
            TrainConfig::load(Task::Crowd, None, &["d.condition=noise".into()])
                .unwrap()
                .d
                .noise()
        );
        // D adapts on images alone: a D that reads positions cannot.
        assert!(TrainConfig::load(Task::Crowd, None, &["d_adapt.epochs=2".into()]).is_err());
        assert!(TrainConfig::load(Task::Crowd, None, &["d_test_frames=true".into()]).is_err());
        assert!(
            TrainConfig::load(
                Task::Crowd,
                None,
                &["d_adapt.epochs=2".into(), "d.condition=noise".into()]
            )
            .is_ok()
        );
    }

    #[test]
    fn b_s_keeps_the_scene_embedding_settings_at_their_defaults() {
        let c = TrainConfig::load(
            Task::Crowd,
            None,
            &["b.scene_norm=true".into(), "b.scene_dropout=0.5".into()],
        )
        .unwrap();
        let plain = BInputs::parse("s").unwrap();
        assert_eq!(
            c.b.for_inputs(plain),
            TrainConfig::default().b.for_inputs(plain)
        );
        let full = c.b.for_inputs(BInputs::parse("s,l").unwrap());
        assert!(full.scene_norm && full.scene_dropout == 0.5 && full.inputs.label() == "s,l");
    }

    #[test]
    fn a_cosine_schedule_falls_from_the_rate_to_zero() {
        let lr = 0.01;
        assert_eq!(LrSchedule::Constant.rate(lr, 7, 10), lr);
        let cosine = |step| LrSchedule::Cosine.rate(lr, step, 10);
        assert_eq!(cosine(0), lr);
        assert!((cosine(5) - lr / 2.0).abs() < 1e-12);
        assert!(cosine(9) > 0.0 && cosine(9) < 0.03 * lr);
        assert!((1..10).all(|s| cosine(s) < cosine(s - 1)));
        let c = TrainConfig::load(Task::Crowd, None, &["b.schedule=\"cosine\"".into()]).unwrap();
        assert_eq!(c.b.optim.schedule, LrSchedule::Cosine);
        assert_eq!(c.d.optim.schedule, LrSchedule::Constant);
    }

    #[test]
    fn default_round_trips_through_toml() {
        let c = TrainConfig::default();
        let text = c.to_toml();
        let back: TrainConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
        // Stage keys hash these settings as written: the typed fields keep
        // the config's spelling, so that typing them retrained nothing.
        for line in [
            "ablations = [\"s\"]",
            "condition = \"agents\"",
            "inputs = \"s,l,h\"",
        ] {
            assert!(text.lines().any(|l| l == line), "{line} not in\n{text}");
        }
    }

    #[test]
    fn b_seq_len_and_rollout_are_checked_and_every_setting_is_printed() {
        let c = TrainConfig::load(Task::Crowd, None, &["b.seq_len=20".into()]).unwrap();
        assert_eq!((c.seq_len, c.b.seq_len), (8, 20));
        assert!(TrainConfig::load(Task::Crowd, None, &["b.seq_len=0".into()]).is_err());
        assert!(TrainConfig::load(Task::Crowd, None, &["b.rollout_weight=-1.0".into()]).is_err());
        assert!(TrainConfig::load(Task::Crowd, None, &["b.rollout=8".into()]).is_err());
        // Settings at their default are printed too (and so keyed).
        let b = toml::to_string(&TrainConfig::default().b).unwrap();
        for line in [
            "rollout = 4\n",
            "rollout_weight = 1.0\n",
            "rotate = false\n",
        ] {
            assert!(b.contains(line), "{line} in {b}");
        }
    }

    #[test]
    fn the_crowd_draws_four_times_its_samples_the_robot_plain_ones() {
        let load = |task, set: &[&str]| {
            let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
            TrainConfig::load(task, None, &set)
        };
        assert_eq!(load(Task::Crowd, &[]).unwrap().eval.draws(), 80);
        assert_eq!(load(Task::Robot, &[]).unwrap().eval.draws(), 20);
        let five = load(Task::Crowd, &["eval.samples=5", "eval.oversample=3"]).unwrap();
        assert_eq!(five.eval.draws(), 15);
        let refused = load(Task::Crowd, &["eval.oversample=0"])
            .unwrap_err()
            .to_string();
        assert!(refused.contains("eval.oversample = 0"), "{refused}");
        // A config written before the setting existed draws plainly.
        let mut old = toml::Table::try_from(TrainConfig::default()).unwrap();
        old["eval"].as_table_mut().unwrap().remove("oversample");
        let old: TrainConfig = old.try_into().unwrap();
        assert_eq!(old.eval.oversample, 1);
    }

    #[test]
    fn the_config_reference_in_the_docs_is_the_generated_one() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/training.md");
        let (begin, end) = (
            "<!-- config-reference:begin -->\n",
            "<!-- config-reference:end -->",
        );
        let mut doc = std::fs::read_to_string(&path).unwrap();
        let (head, rest) = doc.split_once(begin).unwrap();
        let (_, tail) = rest.split_once(end).unwrap();
        let generated = format!("{head}{begin}{}{end}{tail}", reference());
        // `RDB_WRITE_SCHEMAS=1 cargo test -p rdb-core` writes it anew.
        if std::env::var_os("RDB_WRITE_SCHEMAS").is_some() {
            std::fs::write(&path, &generated).unwrap();
            doc = generated.clone();
        }
        assert!(
            doc == generated,
            "docs/training.md's config reference is stale: run RDB_WRITE_SCHEMAS=1 cargo test -p rdb-core"
        );
        // Every setting --print-config prints is in it.
        let printed: toml::Table = toml::from_str(&TrainConfig::default().to_toml()).unwrap();
        for (section, v) in &printed {
            match v.as_table() {
                Some(t) => t.keys().for_each(|k| {
                    assert!(doc.contains(&format!("`{section}.{k}`")), "{section}.{k}")
                }),
                None => assert!(doc.contains(&format!("`{section}`")), "{section}"),
            }
        }
    }

    #[test]
    fn the_bs_in_metres_read_the_agents_frame_and_the_pixel_bs_the_scenes() {
        use crate::{BFrame, Space};
        let c = TrainConfig::default();
        assert_eq!(c.b.frame_in(Space::Image), BFrame::Scene);
        assert_eq!(c.b.frame_in(Space::Ground), BFrame::Agent);
        let set = ["b.ground_frame=\"scene\"".to_string()];
        let scene = TrainConfig::load(Task::Crowd, None, &set).unwrap();
        assert_eq!(scene.b.frame_in(Space::Ground), BFrame::Scene);
        assert_eq!(scene.b.frame_in(Space::Image), BFrame::Scene);
    }

    #[test]
    fn the_bs_in_metres_take_their_own_schedule() {
        use crate::Space;
        let set = |s: &[&str]| crowd(s).unwrap().b;
        let default = set(&[]);
        assert_eq!(default.schedule_in(Space::Image), LrSchedule::Constant);
        assert_eq!(default.schedule_in(Space::Ground), LrSchedule::Cosine);
        let pixels = set(&["b.schedule=\"cosine\"", "b.ground_schedule=\"constant\""]);
        assert_eq!(pixels.schedule_in(Space::Image), LrSchedule::Cosine);
        assert_eq!(pixels.schedule_in(Space::Ground), LrSchedule::Constant);
        // A B trains with its own space's schedule and no other.
        let trained = |b: &BConfig, space| b.in_space(space).optim.schedule;
        assert_eq!(trained(&default, Space::Ground), LrSchedule::Cosine);
        assert_eq!(trained(&pixels, Space::Ground), LrSchedule::Constant);
        assert_eq!(trained(&pixels, Space::Image), LrSchedule::Cosine);
    }

    #[test]
    fn the_bs_in_metres_take_their_own_scene_dropout_and_an_older_config_reads_zero() {
        use crate::Space;
        let set = |s: &[&str]| crowd(s).map(|c| c.b);
        let dropout = |b: &BConfig| {
            let trained = |space| b.in_space(space).scene_dropout;
            (trained(Space::Image), trained(Space::Ground))
        };
        assert_eq!(dropout(&set(&[]).unwrap()), (0.0, 0.5));
        let both = set(&["b.scene_dropout=0.1", "b.ground_scene_dropout=0.3"]).unwrap();
        assert_eq!(dropout(&both), (0.1, 0.3));
        let err = set(&["b.ground_scene_dropout=1"]).unwrap_err().to_string();
        assert!(err.contains("b.ground_scene_dropout = 1: "), "{err}");
        assert_eq!(dropout(&before_b("ground_scene_dropout").b), (0.0, 0.0));
    }

    #[test]
    fn eval_mirror_takes_its_names_and_the_old_flags() {
        let mirror = |v: &str| {
            TrainConfig::load(Task::Crowd, None, &[format!("eval.mirror={v}")])
                .map(|c| c.eval.mirror)
        };
        assert_eq!(mirror("\"off\"").unwrap(), Mirror::Off);
        assert_eq!(mirror("\"single\"").unwrap(), Mirror::Single);
        assert_eq!(mirror("\"all\"").unwrap(), Mirror::All);
        assert_eq!(mirror("true").unwrap(), Mirror::All);
        assert_eq!(mirror("false").unwrap(), Mirror::Off);
        let err = mirror("\"half\"").unwrap_err().to_string();
        assert!(err.contains("\"half\"") && err.contains("single"), "{err}");
        // Written out and read back, the name survives.
        let mut c = TrainConfig::load(Task::Crowd, None, &[]).unwrap();
        c.eval.mirror = Mirror::Single;
        let back: TrainConfig = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back.eval.mirror, Mirror::Single);
    }

    /// One of `[eval]`'s settings that each space takes its own of.
    struct SpaceSetting {
        name: &'static str,
        of: fn(&EvalConfig, crate::Space) -> f64,
        value: f64,
        refused: [&'static str; 3],
        /// The range the error names.
        range: &'static str,
        /// What a config written before the setting existed predicted with.
        before: f64,
    }

    #[test]
    fn the_scenes_held_out_of_d_are_a_share_below_one_and_an_older_config_holds_none() {
        let load = |v: &str| crowd(&[&format!("b.unseen_by_d={v}")]);
        assert_eq!(load("0.5").unwrap().b.unseen_by_d, 0.5);
        for (bad, shown) in [("1.0", "1"), ("-0.1", "-0.1")] {
            let err = load(bad).unwrap_err().to_string();
            assert!(err.contains(&format!("b.unseen_by_d = {shown}: ")), "{err}");
        }
        assert_eq!(before_b("unseen_by_d").b.unseen_by_d, 0.0);
    }

    #[test]
    fn d_keeps_the_first_training_scenes_and_the_bs_reading_it_the_rest() {
        let count = |share: f64, train| {
            let b = BConfig {
                unseen_by_d: share,
                ..TrainConfig::default().b
            };
            b.d_scene_count("eth", train)
        };
        assert_eq!(count(0.5, 64).unwrap(), 32);
        assert_eq!(count(0.25, 4).unwrap(), 3);
        assert_eq!(count(0.0, 4).unwrap(), 4);
        for (train, share) in [(4, 0.1), (2, 0.9)] {
            let e = count(share, train).unwrap_err().to_string();
            assert!(e.contains("b.unseen_by_d") && e.contains("\"eth\""), "{e}");
        }
    }

    #[test]
    fn cross_fitting_needs_scenes_held_out_of_d_and_an_older_config_does_none() {
        let cross = crowd(&["b.unseen_by_d=0.5", "b.cross_fit_d=true"]).unwrap();
        assert!(cross.b.cross_fit_d);
        let err = crowd(&["b.cross_fit_d=true"]).unwrap_err().to_string();
        assert!(
            err.contains("b.cross_fit_d = true needs b.unseen_by_d"),
            "{err}"
        );
        assert!(!before_b("cross_fit_d").b.cross_fit_d);
        // B(s) reads no D, and in metres no scene is held out of D.
        let s = cross.b.for_inputs(BInputs::S);
        assert!(!s.cross_fit_d && cross.b.keyed_in(crate::Space::Image).cross_fit_d);
        assert!(!cross.b.keyed_in(crate::Space::Ground).cross_fit_d);
    }

    #[test]
    fn members_count_from_one_to_the_most_and_an_older_config_trains_one() {
        let load = |v: &str| TrainConfig::load(Task::Crowd, None, &[format!("b.members={v}")]);
        assert_eq!(load("3").unwrap().b.members, 3);
        for bad in ["0".to_string(), (MAX_MEMBERS + 1).to_string()] {
            let err = load(&bad).unwrap_err().to_string();
            assert!(err.contains(&format!("b.members = {bad}: ")), "{err}");
        }
        assert_eq!(before_b("members").b.members, 1);
    }

    #[test]
    fn each_space_takes_its_own_prediction_settings_each_in_its_range() {
        let load = |sets: &[String]| TrainConfig::load(Task::Crowd, None, sets);
        let settings = [
            SpaceSetting {
                name: "shrink",
                of: EvalConfig::shrink_in,
                value: 0.25,
                refused: ["1.5", "-0.1", "nan"],
                range: "[0, 1]",
                before: 0.0,
            },
            SpaceSetting {
                name: "spread",
                of: EvalConfig::spread_in,
                value: 1.5,
                refused: ["0", "-1", "nan"],
                range: "(0, 10]",
                before: 1.0,
            },
            SpaceSetting {
                name: "persistence",
                of: EvalConfig::persistence_in,
                value: 0.5,
                refused: ["1.5", "-0.1", "nan"],
                range: "[0, 1]",
                before: 0.0,
            },
        ];
        for s in settings {
            let (name, v) = (s.name, s.value);
            let keys = [name.to_string(), format!("ground_{name}")];
            let c = load(&[
                format!("eval.{}={v}", keys[0]),
                format!("eval.{}={}", keys[1], v / 2.0),
            ])
            .unwrap();
            assert_eq!((s.of)(&c.eval, crate::Space::Image), v, "{name}");
            assert_eq!((s.of)(&c.eval, crate::Space::Ground), v / 2.0, "{name}");
            for (key, bad) in keys.iter().cycle().zip(s.refused) {
                let err = load(&[format!("eval.{key}={bad}")])
                    .unwrap_err()
                    .to_string();
                assert!(
                    err.contains(&format!("eval.{key} = ")) && err.contains(s.range),
                    "{err}"
                );
            }
            let mut table = toml::Table::try_from(TrainConfig::default()).unwrap();
            let eval = table
                .get_mut("eval")
                .and_then(toml::Value::as_table_mut)
                .unwrap();
            for key in &keys {
                eval.remove(key);
            }
            let older: TrainConfig = table.try_into().unwrap();
            for space in [crate::Space::Image, crate::Space::Ground] {
                assert_eq!((s.of)(&older.eval, space), s.before, "{name}");
            }
        }
    }

    #[test]
    fn the_agents_objective_needs_the_agents_and_a_weight() {
        let load = crowd;
        assert_eq!(load(&[]).unwrap().d.agent_head(), None);
        let ahead = load(&["d.agent_horizon=12", "d.agent_weight=2"]).unwrap();
        assert_eq!(
            (ahead.d.agent_head(), ahead.d.agent_weight),
            (Some(12), 2.0)
        );
        let noise = load(&["d.agent_horizon=12", r#"d.condition="noise""#]).unwrap_err();
        assert!(
            noise.to_string().contains("d.agent_horizon = 12"),
            "{noise}"
        );
        let weightless = load(&["d.agent_weight=0"]).unwrap_err();
        assert!(
            weightless.to_string().contains("d.agent_weight = 0"),
            "{weightless}"
        );
    }

    #[test]
    fn robot_tasks_change_scenes_latent_slots_and_b_only() {
        let c = TrainConfig::load(Task::Robot, None, &["r.epochs=1".into()]).unwrap();
        assert_eq!(c.scenes.last().map(String::as_str), Some("robot_acw"));
        let untied = TrainConfig::load(Task::RobotUntied, None, &["r.epochs=1".into()]).unwrap();
        assert_eq!(
            untied.scenes.last().map(String::as_str),
            Some("robot_untied_acw")
        );
        assert_eq!(
            TrainConfig {
                scenes: c.scenes.clone(),
                test_only: Vec::new(),
                ..untied
            },
            c,
            "the untied task is the robot task on other scenes"
        );
        let drawn = TrainConfig::load(Task::RobotDrawn, None, &["r.epochs=1".into()]).unwrap();
        assert_eq!(drawn.scenes.len(), 18);
        assert_eq!(drawn.scenes[0], "robot_drawn01");
        // Its B's windows and scene dropout were chosen on its validation fold.
        assert_eq!((drawn.b.seq_len, c.b.seq_len), (44, 8));
        assert_eq!((drawn.b.scene_dropout, c.b.scene_dropout), (0.5, 0.0));
        assert_eq!(
            TrainConfig {
                scenes: c.scenes.clone(),
                test_only: Vec::new(),
                b: c.b.clone(),
                ..drawn
            },
            c,
            "the drawn task is the robot task on other scenes"
        );
        assert_eq!((c.r.latent, c.max_agents, c.r.optim.epochs), (32, 1, 1));
        assert_eq!(c.ablations, vec![BInputs::S]);
        assert_eq!(c.b.rollout, 0);
        assert_eq!(c.d, TrainConfig::default().d);
        assert!(Task::parse("boat").is_err());
    }

    #[test]
    fn no_fold_trains_on_a_test_only_scene_and_the_validation_fold_skips_the_test() {
        for task in [Task::RobotUntied, Task::RobotDrawn] {
            let c = TrainConfig::load(task, None, &[]).unwrap();
            let [val, test] = &c.test_only[..] else {
                panic!("{task}: {:?}", c.test_only)
            };
            assert_eq!(c.scenes.last(), Some(test), "{task}: the test stays last");
            for fold in [val, test, &c.scenes[0]] {
                let train = c.training_scenes(fold).unwrap();
                assert!(!train.contains(&val.as_str()) && !train.contains(&test.as_str()));
                assert_eq!(
                    train.len() + 2 + usize::from(fold == &c.scenes[0]),
                    c.scenes.len()
                );
            }
        }
        let crowd = TrainConfig::default();
        assert_eq!(
            crowd.training_scenes("eth").unwrap(),
            ["hotel", "univ", "zara01", "zara02"]
        );
        let err = crowd.training_scenes("boat").unwrap_err().to_string();
        assert!(err.contains("\"boat\" is not one of the scenes"), "{err}");
        let load = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            TrainConfig::load(Task::Crowd, None, &sets)
        };
        let err = load(&[r#"test_only=["zara03"]"#]).unwrap_err().to_string();
        assert!(err.contains("test_only scene \"zara03\""), "{err}");
        let pair = load(&[r#"scenes=["eth","hotel"]"#, r#"test_only=["hotel"]"#]).unwrap();
        let err = pair.training_scenes("eth").unwrap_err().to_string();
        assert!(err.contains("no training scene"), "{err}");
    }
}
