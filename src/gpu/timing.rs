//! GPU time of recorded steps, for the profiler and the tuner: timestamp queries around each
//! dispatch (each in its own compute pass) where the adapter has `TIMESTAMP_QUERY`, else the wall
//! clock of one submit per dispatch (which then includes the submit's own cost).

use web_time::Instant;

use crate::error::Result;
use crate::gpu::context::GpuContext;
use crate::gpu::recorder::finish::Step;
use crate::gpu::recorder::run::{map_all, staging, wait};
pub use crate::profile::Clock;

/// The clock `ctx` measures with.
pub fn clock_of(ctx: &GpuContext) -> Clock {
    if ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
        Clock::Timestamps
    } else {
        Clock::WallClock
    }
}

/// Seconds each step takes, the least of `reps` runs (steps run in order, as in a frame).
pub fn time_steps(ctx: &GpuContext, steps: &[Step], reps: usize) -> Result<Vec<f64>> {
    let mut best = vec![f64::INFINITY; steps.len()];
    for _ in 0..reps.max(1) {
        let times = match clock_of(ctx) {
            Clock::Timestamps => timestamps(ctx, steps)?,
            Clock::WallClock | Clock::Ops => wall_clock(ctx, steps)?,
        };
        for (b, t) in best.iter_mut().zip(times) {
            *b = b.min(t);
        }
    }
    Ok(best)
}

fn encode_one(enc: &mut wgpu::CommandEncoder, step: &Step, writes: Option<wgpu::ComputePassTimestampWrites<'_>>) {
    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(&step.label), timestamp_writes: writes });
    pass.set_pipeline(&step.pipeline);
    pass.set_bind_group(0, &step.bind_group, &[]);
    pass.dispatch_workgroups(step.groups.0, step.groups.1, 1);
}

fn timestamps(ctx: &GpuContext, steps: &[Step]) -> Result<Vec<f64>> {
    let period_ns = f64::from(ctx.queue.get_timestamp_period());
    let mut out = Vec::with_capacity(steps.len());
    for chunk in steps.chunks((wgpu::QUERY_SET_MAX_QUERIES / 2) as usize) {
        let count = 2 * chunk.len() as u32;
        let times = ctx.scoped("timing steps", || {
            let set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor { label: Some("step times"), ty: wgpu::QueryType::Timestamp, count });
            let bytes = u64::from(count) * wgpu::QUERY_SIZE as u64;
            let resolve = ctx.buffer("timestamps", bytes, wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC)?;
            let read = staging(ctx, "timestamp readback", bytes)?;
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("timed steps") });
            for (i, step) in chunk.iter().enumerate() {
                let i = 2 * i as u32;
                let writes = wgpu::ComputePassTimestampWrites { query_set: &set, beginning_of_pass_write_index: Some(i), end_of_pass_write_index: Some(i + 1) };
                encode_one(&mut enc, step, Some(writes));
            }
            enc.resolve_query_set(&set, 0..count, &resolve, 0);
            enc.copy_buffer_to_buffer(&resolve, 0, &read, 0, bytes);
            ctx.queue.submit([enc.finish()]);
            let data = map_all(ctx, &[(&read, bytes)])?;
            let ticks: Vec<u64> = data[0].chunks_exact(8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8]))).collect();
            Ok(ticks.chunks_exact(2).map(|t| t[1].saturating_sub(t[0]) as f64 * period_ns * 1e-9).collect::<Vec<f64>>())
        })?;
        out.extend(times);
    }
    Ok(out)
}

fn wall_clock(ctx: &GpuContext, steps: &[Step]) -> Result<Vec<f64>> {
    let mut out = Vec::with_capacity(steps.len());
    for step in steps {
        let t0 = Instant::now();
        ctx.scoped("timing a step", || {
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("timed step") });
            encode_one(&mut enc, step, None);
            ctx.queue.submit([enc.finish()]);
            wait(ctx)
        })?;
        out.push(t0.elapsed().as_secs_f64());
    }
    Ok(out)
}
