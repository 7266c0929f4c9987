//! A frame's profile: the time of each of its steps (GPU dispatches, or the fast CPU backend's
//! ops) with its arithmetic and traffic, grouped by the model part it belongs to, and printed as
//! the table of `utm detect --profile`. The GPU plan ([`crate::gpu::Plan::profile`]) and the fast
//! CPU backend ([`crate::backend::fast::FastCpu`]) fill it.

use std::fmt;

/// How a profile's step times were measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Clock {
    /// GPU timestamps written at the start and end of each dispatch's pass.
    Timestamps,
    /// Host time from submit to completion of each dispatch alone.
    WallClock,
    /// Host time of each CPU op as it runs in a frame.
    Ops,
}

/// One step of the frame: a GPU dispatch, or an op of the fast CPU backend.
#[derive(Clone, Debug)]
pub struct StepTime {
    /// The step's label: the convolutions' checkpoint names, or the op.
    pub label: String,
    /// The kernel it runs ([`crate::gpu::kernels::Kernel::name`], or the CPU op).
    pub kernel: &'static str,
    /// The layer (checkpoint key prefix such as `model.6`), `fusion`, `input` or `candidates`.
    pub group: String,
    /// Its time in seconds, the least of the runs ([`Profile::clock`] says how it was measured).
    pub seconds: f64,
    /// Its arithmetic in FLOPs (a multiply-add counts two); 0 except for convolutions and matmuls.
    pub flops: u64,
    /// Bytes of the buffers the step binds (each read or written once).
    pub bytes: u64,
}

/// Per-step times of one frame and the frame's own wall time.
#[derive(Clone, Debug)]
pub struct Profile {
    /// The device: the adapter as [`crate::gpu::GpuContext::describe`] writes it, or the CPU backend's name.
    pub adapter: String,
    /// How the step times were measured.
    pub clock: Clock,
    /// Every step of the frame, in order.
    pub steps: Vec<StepTime>,
    /// Wall time of the whole frame run normally (on a GPU: one submit, readback included), the least of the runs.
    pub frame_seconds: f64,
}

/// Totals of one group of steps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GroupTime {
    /// What the steps share: a layer, a kernel's name, or `total`.
    pub group: String,
    /// Steps summed.
    pub dispatches: usize,
    /// Their time in seconds.
    pub seconds: f64,
    /// Their arithmetic in FLOPs.
    pub flops: u64,
    /// Bytes of the buffers they bind.
    pub bytes: u64,
}

impl GroupTime {
    fn add(&mut self, s: &StepTime) {
        self.dispatches += 1;
        self.seconds += s.seconds;
        self.flops += s.flops;
        self.bytes += s.bytes;
    }
}

impl Profile {
    /// The steps summed by group, in the order the groups first run.
    pub fn by_group(&self) -> Vec<GroupTime> {
        self.sum_by(|s| s.group.clone())
    }

    /// The steps summed by kernel, slowest first.
    pub fn by_kernel(&self) -> Vec<GroupTime> {
        let mut out = self.sum_by(|s| s.kernel.to_string());
        out.sort_by(|a, b| b.seconds.total_cmp(&a.seconds));
        out
    }

    /// The steps summed by `key`, in the order the keys first appear.
    fn sum_by(&self, key: impl Fn(&StepTime) -> String) -> Vec<GroupTime> {
        let mut out: Vec<GroupTime> = Vec::new();
        for s in &self.steps {
            let k = key(s);
            match out.iter_mut().find(|g| g.group == k) {
                Some(g) => g.add(s),
                None => {
                    let mut g = GroupTime { group: k, ..Default::default() };
                    g.add(s);
                    out.push(g);
                }
            }
        }
        out
    }

    /// Every step together.
    pub fn total(&self) -> GroupTime {
        let mut t = GroupTime { group: "total".into(), ..Default::default() };
        self.steps.iter().for_each(|s| t.add(s));
        t
    }
}

fn row(f: &mut fmt::Formatter<'_>, g: &GroupTime, total: f64) -> fmt::Result {
    let rate = |x: u64| if g.seconds > 0.0 { x as f64 / g.seconds / 1e9 } else { 0.0 };
    let gflops = if g.flops > 0 { format!("{:>9.2}", rate(g.flops)) } else { format!("{:>9}", "-") };
    writeln!(
        f,
        "{:<20} {:>5} {:>10.3} {:>6.1}% {} {:>8.2}",
        g.group,
        g.dispatches,
        g.seconds * 1e3,
        100.0 * g.seconds / total.max(1e-12),
        gflops,
        rate(g.bytes)
    )
}

impl fmt::Display for Profile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let total = self.total();
        let clock = match self.clock {
            Clock::Timestamps => "GPU timestamps",
            Clock::WallClock => "wall clock per dispatch (no TIMESTAMP_QUERY)",
            Clock::Ops => "wall clock per op, inside a normal frame",
        };
        writeln!(f, "profile on {}, {clock}", self.adapter)?;
        let head = |f: &mut fmt::Formatter<'_>, what: &str| writeln!(f, "{what:<20} {:>5} {:>10} {:>7} {:>9} {:>8}", "disp", "ms", "share", "GFLOP/s", "GB/s");
        head(f, "layer")?;
        for g in self.by_group() {
            row(f, &g, total.seconds)?;
        }
        writeln!(f)?;
        head(f, "kernel")?;
        for g in self.by_kernel() {
            row(f, &g, total.seconds)?;
        }
        writeln!(f)?;
        row(f, &total, total.seconds)?;
        let frame = if self.clock == Clock::Ops { "frame" } else { "frame (one submit, readback included)" };
        write!(f, "{frame}: {:.3} ms; {:.2} GFLOP", self.frame_seconds * 1e3, total.flops as f64 / 1e9)
    }
}
