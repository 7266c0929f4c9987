//! The GPU profiler: the time of every dispatch of a planned frame ([`Plan::profile`]) as a
//! [`Profile`].

use web_time::Instant;

use crate::error::Result;
use crate::gpu::context::GpuContext;
use crate::gpu::plan::Plan;
use crate::gpu::timing::time_steps;
use crate::profile::{Profile, StepTime};
use crate::tensor::Tensor;

impl Plan {
    /// Run the frame normally `reps` times (after one warm-up), then time each dispatch alone
    /// `reps` times; every time is the least of its runs.
    pub fn profile(&self, ctx: &GpuContext, input: &Tensor, seed: u32, conf: f32, reps: usize) -> Result<Profile> {
        self.run(ctx, input, seed, conf)?;
        let mut frame_seconds = f64::INFINITY;
        for _ in 0..reps.max(1) {
            let t0 = Instant::now();
            self.run(ctx, input, seed, conf)?;
            frame_seconds = frame_seconds.min(t0.elapsed().as_secs_f64());
        }
        let times = time_steps(ctx, &self.steps, reps)?;
        let steps = self
            .steps
            .iter()
            .zip(times)
            .map(|(s, seconds)| StepTime { label: s.label.clone(), kernel: s.kernel.name(), group: s.group.clone(), seconds, flops: s.flops, bytes: s.bytes })
            .collect();
        Ok(Profile { adapter: ctx.describe(), clock: crate::gpu::timing::clock_of(ctx), steps, frame_seconds })
    }
}
