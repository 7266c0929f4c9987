//! The settings of a detector and of one detection call, owned here so that every front end (the
//! CLI, the C ABI, Python) only marshals its own arguments into them.

use crate::error::{Result, UtmError};
use crate::gpu::kernels::Precision;
use crate::post::NmsParams;

/// Which compute device to run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// The fast CPU backend ([`crate::backend::fast::FastCpu`]): GEMMs on packed weights, every core.
    Cpu,
    /// The CPU reference ([`crate::backend::cpu::Cpu`]): readable loops, the oracle of the tests.
    Reference,
    /// A GPU through wgpu (an error where none is available).
    Gpu,
    /// A hardware GPU when one is available, else the fast CPU backend (a software adapter such
    /// as lavapipe shares the CPU's cores and is slower than the fast CPU backend on them, so
    /// `auto` does not pick it).
    Auto,
}

impl std::str::FromStr for Device {
    type Err = UtmError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(Device::Cpu),
            "reference" => Ok(Device::Reference),
            "gpu" => Ok(Device::Gpu),
            "auto" => Ok(Device::Auto),
            other => Err(UtmError::setting("device", format!("`{other}` is not cpu, reference, gpu or auto"))),
        }
    }
}

/// The threads CPU backends use unless told otherwise: `UTM_THREADS`, else the cores this process
/// may use.
pub fn default_threads() -> Result<usize> {
    match std::env::var("UTM_THREADS") {
        Ok(v) => match v.trim().parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(UtmError::setting("UTM_THREADS", format!("`{v}` is not a positive number of threads"))),
        },
        Err(_) => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

/// Test-time Monte-Carlo dropout (UTM checkpoints only): off, or on with a seed for the masks and
/// either the checkpoint's number of passes or a given one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mc {
    /// One deterministic pass, dropout off (the paper's evaluation).
    #[default]
    Off,
    /// The checkpoint's `dropout_T` passes.
    Checkpoint {
        /// Seed of the dropout masks (docs/model.md section 3, the dropout mask).
        seed: u32,
    },
    /// `samples` passes (at least 1).
    Samples {
        /// Number of MC passes T.
        samples: usize,
        /// Seed of the dropout masks (docs/model.md section 3, the dropout mask).
        seed: u32,
    },
}

impl Mc {
    /// From the front ends' three settings: whether MC dropout is on, the passes (None: the
    /// checkpoint's) and the seed. Passes without MC dropout on is an error.
    pub fn from_flags(on: bool, samples: Option<usize>, seed: u32) -> Result<Mc> {
        match (on, samples) {
            (false, Some(_)) => Err(UtmError::setting("samples", "a number of MC samples needs MC dropout on")),
            (false, None) => Ok(Mc::Off),
            (true, None) => Ok(Mc::Checkpoint { seed }),
            (true, Some(0)) => Err(UtmError::setting("samples", "MC dropout needs at least 1 sample")),
            (true, Some(samples)) => Ok(Mc::Samples { samples, seed }),
        }
    }

    /// Whether dropout is on.
    pub fn is_on(self) -> bool {
        self != Mc::Off
    }

    /// The seed of the masks (0 with dropout off).
    pub fn seed(self) -> u32 {
        match self {
            Mc::Off => 0,
            Mc::Checkpoint { seed } | Mc::Samples { seed, .. } => seed,
        }
    }
}

/// Settings of one detection call.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectParams {
    /// Non-maximum suppression settings (default [`NmsParams::DETECT`]).
    pub nms: NmsParams,
    /// Nominal letterbox size for pictures (YOLOv5's `--img`), from the model's largest stride to
    /// [`crate::pre::MAX_SIZE`], rounded up to a multiple of the stride; `None` uses the
    /// checkpoint's training size (`imgsz` metadata), else 640.
    pub size: Option<u32>,
    /// Test-time MC dropout (UTM only).
    pub mc: Mc,
    /// Also return the whole decoded output (on the GPU only the candidates are read back otherwise).
    pub keep_raw: bool,
    /// How the GPU stores activations and weights (f16 on adapters with `SHADER_F16`; the CPU
    /// backends compute f32 only).
    pub precision: Precision,
}

impl Default for DetectParams {
    fn default() -> Self {
        DetectParams { nms: NmsParams::DETECT, size: None, mc: Mc::Off, keep_raw: false, precision: Precision::F32 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mc_from_the_front_ends_flags() {
        assert_eq!(Mc::from_flags(false, None, 3).unwrap(), Mc::Off);
        assert_eq!(Mc::from_flags(true, None, 3).unwrap(), Mc::Checkpoint { seed: 3 });
        assert_eq!(Mc::from_flags(true, Some(7), 3).unwrap(), Mc::Samples { samples: 7, seed: 3 });
        assert!(Mc::from_flags(false, Some(7), 3).is_err());
        assert!(Mc::from_flags(true, Some(0), 3).is_err());
        assert_eq!((Mc::Samples { samples: 2, seed: 9 }.seed(), Mc::Off.seed()), (9, 0));
    }
}
