//! Progress bars and summary tables shared by the commands.

use std::collections::HashMap;
use std::sync::Mutex;

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use rdb_train::{Reporter, StageReport};

/// A bar over `n` items of work, hidden when stderr is not a terminal.
pub(crate) fn bar(n: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(n as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>8} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    bar
}

/// Prints rows as an aligned table with a header rule.
pub(crate) fn print_table(header: &[&str], rows: &[Vec<String>]) {
    let mut widths: Vec<usize> = header.iter().map(|h| h.len()).collect();
    for r in rows {
        for (w, c) in widths.iter_mut().zip(r) {
            *w = (*w).max(c.len());
        }
    }
    let line = |cells: Vec<String>| {
        let parts: Vec<String> = cells
            .iter()
            .zip(&widths)
            .enumerate()
            .map(|(i, (c, w))| {
                if i == 0 {
                    format!("{c:<w$}")
                } else {
                    format!("{c:>w$}")
                }
            })
            .collect();
        println!("{}", parts.join("  "));
    };
    line(header.iter().map(|h| h.to_string()).collect());
    println!(
        "{}",
        widths
            .iter()
            .map(|w| "-".repeat(*w))
            .collect::<Vec<_>>()
            .join("  ")
    );
    for r in rows {
        line(r.clone());
    }
}

/// Draws one bar per training stage (over its remaining batches; B's
/// stages train two at a time, so their bars stack) and one per model
/// predicted by `rdb report` (over its windows).
#[derive(Default)]
pub(crate) struct StageBars {
    bars: MultiProgress,
    stages: Mutex<HashMap<String, ProgressBar>>,
    current: Mutex<Option<ProgressBar>>,
}

impl Reporter for StageBars {
    fn stage_started(&self, stage: &str, epochs: usize, batches: usize, first_epoch: usize) {
        let remaining = (epochs - first_epoch.min(epochs)) * batches;
        let b = self.bars.add(bar(remaining, stage));
        if remaining == 0 {
            b.finish_and_clear();
        }
        if let Ok(mut s) = self.stages.lock() {
            s.insert(stage.to_string(), b);
        }
    }

    fn stage_waiting(&self, stage: &str, lock: &std::path::Path) {
        self.bars.suspend(|| {
            eprintln!(
                "stage {stage}: another run is training it ({} is locked); waiting to reuse it",
                lock.display()
            )
        });
    }

    fn batch_done(&self, stage: &str, epoch: usize, loss: f64) {
        if let Ok(s) = self.stages.lock()
            && let Some(b) = s.get(stage)
        {
            b.inc(1);
            b.set_message(format!("epoch {} loss {loss:.4}", epoch + 1));
        }
    }

    fn stage_done(&self, report: &StageReport) {
        if let Ok(mut s) = self.stages.lock()
            && let Some(b) = s.remove(&report.stage)
        {
            b.finish_and_clear();
        }
    }
}

impl rdb_report::Reporter for StageBars {
    fn predict_started(&self, scene: &str, model: &str, windows: usize) {
        let b = bar(windows, model);
        b.set_message(scene.to_string());
        if let Ok(mut c) = self.current.lock() {
            *c = Some(b);
        }
    }

    fn window_done(&self) {
        if let Ok(c) = self.current.lock()
            && let Some(b) = c.as_ref()
        {
            b.inc(1);
        }
    }

    fn predict_done(&self) {
        if let Ok(mut c) = self.current.lock()
            && let Some(b) = c.take()
        {
            b.finish_and_clear();
        }
    }
}
