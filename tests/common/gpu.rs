//! The GPU for tests: skipped with a printed reason where no adapter exists, a failure instead when
//! `UTM_REQUIRE_GPU=1` (CI sets it and installs lavapipe, so the WGSL really runs).
#![allow(dead_code)]

use utm::gpu::GpuContext;

pub fn gpu() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(ctx) => {
            eprintln!("GPU: {}", ctx.describe());
            Some(ctx)
        }
        Err(e) if std::env::var("UTM_REQUIRE_GPU").as_deref() == Ok("1") => panic!("UTM_REQUIRE_GPU=1 but {e}"),
        Err(e) => {
            eprintln!("skipping GPU test: {e}");
            None
        }
    }
}
