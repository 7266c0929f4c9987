//! `utm simulate`: write a seeded synthetic thermal + radar dataset (see `utm::sim::dataset` for
//! the layout). Splits are separate runs with separate seeds.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use utm::sim::dataset;

use crate::output::progress;

#[derive(Args)]
pub struct SimulateArgs {
    /// Output folder (created; existing frames of the same names are overwritten).
    #[arg(long)]
    out: PathBuf,
    /// Number of frames.
    #[arg(long)]
    count: u64,
    /// Seed: the same seed writes the same bytes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores); the output does not depend on it.
    #[arg(long)]
    threads: Option<usize>,
}

pub fn run(a: SimulateArgs) -> Result<()> {
    if a.count == 0 {
        bail!("--count must be at least 1");
    }
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let bar = progress(a.count, "simulating");
    dataset::write_dataset(&a.out, a.count, a.seed, threads, &|| bar.inc(1))?;
    bar.finish_and_clear();
    eprintln!("wrote {} frames (seed {}) to {}", a.count, a.seed, a.out.display());
    Ok(())
}
