//! The tuner and the profiler on a real adapter: tuned plans compute what the CPU reference
//! computes; picks are written to the cache directory and a second context measures nothing; a
//! damaged cache file is ignored; `UTM_TUNE=off` measures nothing; a profile times every dispatch
//! and counts the frame's FLOPs as the model does.

mod common;

use std::path::PathBuf;

use common::gpu::gpu;
use common::synth::*;
use common::*;
use utm::backend::cpu::Cpu;
use utm::checkpoint::Checkpoint;
use utm::gpu::kernels::Kernel;
use utm::gpu::tune::TuneMode;
use utm::gpu::{GpuContext, GpuOptions, GpuWeights, Plan, PlanRequest};
use utm::model::{ForwardOptions, McOptions, Model};

fn fresh_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn context(dir: Option<PathBuf>, tune: TuneMode) -> GpuContext {
    GpuContext::with_options(&GpuOptions { cache_dir: dir, tune }).unwrap()
}

fn tuned_plan(ctx: &GpuContext, model: &Model, opts: &ForwardOptions) -> Plan {
    let req = PlanRequest { raw: true, maps: true, layers: vec![], conv: None, ..Default::default() };
    Plan::build(ctx, model, &GpuWeights::for_model(model.uid), 64, 96, opts, &req).unwrap()
}

#[test]
fn tuned_plans_match_cpu_and_reuse_cached_picks() {
    if gpu().is_none() {
        return;
    }
    let model = Model::load(&Checkpoint::from_bytes(&tiny_utm("spatial_variance_self_guidence", 31)).unwrap()).unwrap();
    let opts = ForwardOptions { mc: Some(McOptions { samples: 3, seed: 9 }) };
    let x = pattern(&[1, 3, 64, 96]);
    let want = model.forward(&mut Cpu::default(), &x, &opts).unwrap();
    let dir = fresh_dir("tune");

    let first = context(Some(dir.clone()), TuneMode::Measure);
    let plan = tuned_plan(&first, &model, &opts);
    let shapes: Vec<&String> = plan.steps.iter().filter_map(|s| s.shape.as_ref()).collect();
    assert!(first.tuner.measured() > 0 && first.tuner.measured() <= shapes.len(), "{} measured for {} convolutions", first.tuner.measured(), shapes.len());
    let got = plan.run(&first, &x, 9, 0.0).unwrap();
    assert_close("tuned plan raw", &got.raw.unwrap(), &want.raw, RAW);
    let maps = got.maps.unwrap();
    assert_close("tuned plan fused", &maps.fused, &want.maps.as_ref().unwrap().fused, GPU_NET);
    // Every step's kernel is the pick recorded for its shape, and each pick is a measured candidate.
    let picks = first.tuner.picks().unwrap();
    for s in plan.steps.iter().filter(|s| s.shape.is_some()) {
        let p = &picks[s.shape.as_ref().unwrap()];
        assert_eq!(p.kernel, s.kernel.name(), "{}", s.label);
        assert!(p.micros.contains_key(&p.kernel) && p.micros.values().all(|t| *t > 0.0), "{p:?}");
        assert!(Kernel::from_name(&p.kernel).is_some());
    }
    let file = first.tuner.path().unwrap().clone();
    assert!(file.starts_with(&dir) && file.exists(), "{}", file.display());

    // A second start reads the picks: nothing measured, the same kernels.
    let second = context(Some(dir.clone()), TuneMode::Measure);
    let again = tuned_plan(&second, &model, &opts);
    assert_eq!(second.tuner.measured(), 0);
    let kernels = |p: &Plan| p.steps.iter().map(|s| s.kernel).collect::<Vec<_>>();
    assert_eq!(kernels(&again), kernels(&plan));

    // A damaged file is ignored (measured again, rewritten); off measures nothing.
    std::fs::write(&file, b"{ not json").unwrap();
    let third = context(Some(dir.clone()), TuneMode::Measure);
    tuned_plan(&third, &model, &opts);
    assert!(third.tuner.measured() > 0);
    assert!(std::fs::read_to_string(&file).unwrap().contains("\"shapes\""));
    let off = context(None, TuneMode::Off);
    let fixed = tuned_plan(&off, &model, &opts);
    assert_eq!(off.tuner.measured(), 0);
    assert_close("fixed kernels raw", &fixed.run(&off, &x, 9, 0.0).unwrap().raw.unwrap(), &want.raw, RAW);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn profile_times_every_dispatch_by_layer() {
    if gpu().is_none() {
        return;
    }
    let model = Model::load(&Checkpoint::from_bytes(&tiny_utm("vanilla_addition", 32)).unwrap()).unwrap();
    let opts = ForwardOptions { mc: Some(McOptions { samples: 2, seed: 1 }) };
    let ctx = context(None, TuneMode::Off);
    let plan = tuned_plan(&ctx, &model, &opts);
    let x = pattern(&[1, 3, 64, 96]);
    let p = plan.profile(&ctx, &x, 1, 0.25, 2).unwrap();
    assert_eq!(p.steps.len(), plan.dispatches());
    assert!(p.steps.iter().all(|s| s.seconds.is_finite() && s.seconds >= 0.0 && s.bytes > 0));
    assert!(p.steps.iter().any(|s| s.seconds > 0.0));
    let cost = model.frame_cost(64, 96, &opts).unwrap();
    assert_eq!(p.total().flops, cost.conv_flops, "the profile counts FLOPs as the model does");
    let groups: Vec<String> = p.by_group().into_iter().map(|g| g.group).collect();
    for g in ["model.0+aux_encoder.0", "model.4+aux_encoder.4", "fusion", "model.9", "model.24"] {
        assert!(groups.iter().any(|x| x == g), "{g} in {groups:?}");
    }
    assert_eq!(p.by_group().iter().map(|g| g.dispatches).sum::<usize>(), plan.dispatches());
    let text = p.to_string();
    assert!(text.contains("model.6") && text.contains("GFLOP/s") && text.contains("conv"), "{text}");
    assert!(p.frame_seconds > 0.0);
}
