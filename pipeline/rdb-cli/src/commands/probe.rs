use std::path::PathBuf;

use anyhow::Context;

use super::report::ReportInputs;
use crate::progress::print_table;

/// Probe a trained fold: how well a linear classifier reads where the agent
/// goes from the observed track, l_t and h_t (reports/<run>/probe/).
#[derive(Debug, clap::Args)]
pub(crate) struct ProbeCommand {
    /// The fold (test scene) to probe.
    #[arg(long)]
    fold: String,
    /// The run's name: the probe goes to `<reports>/<run>/probe/<fold>.json`.
    #[arg(long, default_value = "default")]
    run: String,
    /// Reports root.
    #[arg(long, default_value = "reports")]
    reports: PathBuf,
    #[command(flatten)]
    inputs: ReportInputs,
}

impl ProbeCommand {
    pub(crate) fn run(self) -> anyhow::Result<()> {
        let config = self.inputs.config()?;
        let out = self.reports.join(&self.run);
        let paths = self.inputs.data.paths(out.clone());
        let fold = &self.fold;
        let p = rdb_report::probe::probe_fold(fold, &config, &paths)
            .with_context(|| format!("probing fold {fold}"))?;
        let path = p.save(&out)?;
        for (title, table) in [
            ("in the image's axes", &p.scene_frame),
            ("in the agent's frame", &p.agent_frame),
        ] {
            println!("direction {title}:");
            let mut header = vec!["features", "width", "train accuracy", "test accuracy"];
            if table.rows.iter().any(|r| r.cv_error_explained.is_some()) {
                header.push("CV error explained");
            }
            print_table(&header, &rows(table));
            println!(
                "chance (the training majority class) {:.1} % on the test scene",
                table.chance * 100.0
            );
        }
        println!(
            "direction of the displacement at step {} (8 sectors and \"stays\"): {} training windows, {} test windows. Written: {}",
            p.horizon,
            p.train_windows,
            p.test_windows,
            path.display()
        );
        Ok(())
    }
}

/// A probe table's rows as printed.
fn rows(table: &rdb_report::probe::ProbeTable) -> Vec<Vec<String>> {
    table
        .rows
        .iter()
        .map(|r| {
            let mut row = vec![
                r.features.clone(),
                r.width.to_string(),
                format!("{:.1} %", r.train_accuracy * 100.0),
                format!("{:.1} %", r.test_accuracy * 100.0),
            ];
            row.extend(r.cv_error_explained.map(|e| format!("{:.1} %", e * 100.0)));
            row
        })
        .collect()
}
