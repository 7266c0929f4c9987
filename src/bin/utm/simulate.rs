//! `utm simulate`: write a seeded synthetic thermal + radar dataset (see `utm::sim::dataset` for
//! the layout), or the same frames as a ROS 2 bag (`utm::sim::bag`). Splits are separate runs
//! with separate seeds.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use utm::sim::dataset;

use crate::output::progress;

#[derive(Args)]
pub struct SimulateArgs {
    /// Output folder (created; existing frames of the same names are overwritten).
    #[arg(long, required_unless_present = "bag")]
    out: Option<PathBuf>,
    /// Also (or instead) write the frames as a ROS 2 bag (MCAP): /thermal/image (mono16, 9 Hz),
    /// /thermal/camera_info, /radar/points (10 Hz) and /tf_static.
    #[arg(long)]
    bag: Option<PathBuf>,
    /// Number of frames.
    #[arg(long)]
    count: u64,
    /// Seed: the same seed writes the same bytes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Add the paper's thermal failures to scenes, each with a probability per frame:
    /// `outdoor:P` (a street by day or night instead of a room), `glass:P` (a glass or plastic sheet in front of someone, opaque to the camera, transparent
    /// to the radar), `insulated:P` (people under blankets or in thick clothing), `curtain:P` (a
    /// curtain over part of someone, which the radar sees through), `reflection:P`
    /// (a glossy floor mirroring people's heat), `agc:P` (a real camera's gain curve: plateau
    /// equalisation, clipped linear, or a false-colour palette read back), `sensor:P` (fixed-
    /// pattern noise drift, dead pixels, motion blur), `camera:P` (another camera: a 640x512,
    /// 320x256 or 160x120 sensor, its blur, vignetting and noise, black-hot, JPEG), and for the radar
    /// `still:P` (people keeping still, barely seen with static clutter removal),
    /// `multipath:P` (narrow rooms smearing bodies into the side walls) and `longrange:P` (a 77 GHz
    /// long-range radar seeing to 50 m instead of the 12 m room radar), and for both `fog:P` (fog or
    /// mist: thermal contrast fading with distance, 5% left at 20-80 m, the radar unaffected); e.g.
    /// `glass:0.3,insulated:0.2,agc:0.5`. Without it the frames are those the seed always gave.
    #[arg(long, default_value = "")]
    conditions: String,
    /// The calibration's `max_range`, metres: the depth written as a full radar channel in the
    /// pseudo-RGB `images/` and in `calib.json` (default 12, the room radar's range and the shipped
    /// weights'; 50 keeps the long-range radar's returns apart beyond 12 m). A bag stores the raw
    /// points, and its reader takes the scale (`utm detect --bag --max-range`).
    #[arg(long, default_value_t = utm::pre::calib::DEFAULT_MAX_RANGE)]
    max_range: f64,
    /// The radar's angle noise, one sigma, degrees: `AZIMUTH,ELEVATION` (default 1.2,3, both
    /// modelled radars'; e.g. 0.3,0.75 for a sensor four times finer). Recorded in each frame's
    /// `meta/` as `radar_angle_noise`; the bag's points carry it too.
    #[arg(long, value_parser = angle_noise)]
    radar_angle_noise: Option<(f64, f64)>,
    /// Worker threads (default: all cores); the output does not depend on it.
    #[arg(long)]
    threads: Option<usize>,
}

/// `AZIMUTH,ELEVATION` in degrees (the range is the rig's to check).
fn angle_noise(s: &str) -> Result<(f64, f64), String> {
    let parse = |v: &str| v.trim().parse::<f64>().map_err(|_| format!("{v:?} is not a number of degrees"));
    match s.split_once(',') {
        Some((az, el)) => Ok((parse(az)?, parse(el)?)),
        None => Err(format!("expected AZIMUTH,ELEVATION in degrees (e.g. 0.3,0.75), got {s:?}")),
    }
}

pub fn run(a: SimulateArgs) -> Result<()> {
    if a.count == 0 {
        bail!("--count must be at least 1");
    }
    let mut rig = dataset::rig(a.seed);
    if let Some((az, el)) = a.radar_angle_noise {
        rig = rig.with_angle_noise(az, el)?;
    }
    let mix = utm::sim::Mix::parse(&a.conditions)?;
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if let Some(dir) = &a.out {
        let bar = progress(a.count, "simulating");
        let rig = rig.clone().with_max_range(a.max_range)?;
        dataset::write_dataset(dir, a.count, a.seed, &rig, &mix, threads, &|| bar.inc(1))?;
        bar.finish_and_clear();
        eprintln!("wrote {} frames (seed {}) to {}", a.count, a.seed, dir.display());
    }
    if let Some(path) = &a.bag {
        let bar = progress(a.count, "simulating a bag");
        utm::sim::bag::write_bag(path, a.count, a.seed, &rig, &mix, threads, &|| bar.inc(1))?;
        bar.finish_and_clear();
        eprintln!("wrote {} frames (seed {}) as a ROS 2 bag to {}", a.count, a.seed, path.display());
    }
    Ok(())
}
