use std::path::PathBuf;

use anyhow::Context;

use super::ClaheArgs;

/// Apply CLAHE (each RGB channel) to an image and write a PNG.
#[derive(Debug, clap::Args)]
pub(crate) struct ClaheCommand {
    /// Input image (any format the image crate reads).
    input: PathBuf,
    /// Output PNG.
    output: PathBuf,
    #[command(flatten)]
    clahe: ClaheArgs,
}

impl ClaheCommand {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        rdb_frames::clahe_file(&self.input, &self.output, self.clahe.params()?)
            .with_context(|| format!("applying CLAHE to {}", self.input.display()))
    }
}
