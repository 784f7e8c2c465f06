//! `rdb`: the command line of the RDB trajectory pipeline.
//!
//! Parses arguments and calls the stage crates; nothing else lives here.

mod commands;
mod progress;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    keep_freed_memory();
    let cli = commands::Cli::parse();
    match cli.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// Tells glibc's allocator to keep freed memory instead of handing it back
/// to the kernel. Burn allocates and frees a fresh buffer for nearly every
/// tensor of a training step; with glibc's defaults the large ones are
/// mapped and unmapped each time, and every page of them faults again: a
/// fifth of a B step went to page faults. Both thresholds are needed (either
/// alone faults more than the defaults). `rdb bench train` is the measure.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; it is called before
    // any thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}
