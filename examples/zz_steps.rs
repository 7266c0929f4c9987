use utm::checkpoint::Checkpoint;
use utm::gpu::{GpuContext, GpuWeights, Plan, PlanRequest};
use utm::gpu::kernels::ConvFamily;
use utm::model::{ForwardOptions, McOptions, Model};
use utm::synthetic::{random_checkpoint, yolov5_meta};
fn main() -> anyhow::Result<()> {
    let bytes = random_checkpoint(yolov5_meta(0.33, 0.5, 1, Some("spatial_variance_self_guidence")), Some(5), 7)?;
    let model = Model::load(&Checkpoint::from_bytes(&bytes)?)?;
    let opts = ForwardOptions { mc: Some(McOptions { samples: 5, seed: 1 }) };
    let ctx = GpuContext::new()?;
    let weights = GpuWeights::for_model(model.uid);
    let req = PlanRequest { raw: false, maps: true, layers: vec![], conv: Some(ConvFamily::Register) };
    let plan = Plan::build(&ctx, &model, &weights, 512, 640, &opts, &req)?;
    for s in &plan.steps { if !format!("{:?}", s.kernel).starts_with("Conv") { println!("{:?} {} {}", s.kernel, s.group, s.label); } }
    println!("{} dispatches, {:.1} MB", plan.dispatches(), ctx.allocated_bytes() as f64 / 1e6);
    Ok(())
}
