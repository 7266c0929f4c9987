//! The `utm` command line: `utm detect` runs a checkpoint on a picture or on sensor data,
//! `utm info` describes a checkpoint, `utm simulate` writes a synthetic dataset,
//! `utm eval` computes the paper's metrics, `utm import` turns a PyTorch `.pt` into safetensors. Errors print one line and exit non-zero.

mod detect;
mod eval;
mod import;
mod info;
mod output;
mod scoring;
mod sequence;
mod simulate;
mod sizes;
mod weights;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "utm", version, about = "UTM thermal + mmWave radar human detection (and plain YOLOv5) on CPU or GPU")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Detect people (or any class of the checkpoint) in one frame or a recorded sequence.
    Detect(Box<detect::DetectArgs>),
    /// Describe a checkpoint: architecture, parameters, GFLOPs, unused keys.
    Info(info::InfoArgs),
    /// Evaluate a checkpoint on a dataset, or saved predictions, with the paper's metrics.
    Eval(Box<eval::EvalArgs>),
    /// Write a synthetic thermal + radar dataset with ground truth.
    Simulate(simulate::SimulateArgs),
    /// Turn a PyTorch checkpoint (best.pt, last.pt, yolov5n.pt, a state_dict) into safetensors.
    Import(import::ImportArgs),
}

/// Mesa's Vulkan device-selection layer connects to Wayland while choosing devices and prints
/// "XDG_RUNTIME_DIR is invalid" on headless machines; it only reorders devices (wgpu picks its
/// own), so it is switched off where no desktop session is visible. Runs before any thread exists.
fn quiet_headless_vulkan() {
    let unset = |k: &str| std::env::var_os(k).is_none();
    if unset("XDG_RUNTIME_DIR") && unset("WAYLAND_DISPLAY") && unset("NODEVICE_SELECT") {
        // SAFETY: called first thing in main, while the process has a single thread.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

/// An error and its causes on one line; a cause whose text its parent already shows is left out
/// (library errors print their source's message as well as exposing it).
fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain().map(|c| c.to_string()) {
        if line.contains(&cause) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&cause);
    }
    line.replace('\n', " ")
}

fn main() -> ExitCode {
    quiet_headless_vulkan();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Detect(a) => detect::run(*a),
        Command::Info(a) => info::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Eval(a) => eval::run(*a),
        Command::Import(a) => import::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("utm: error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}
