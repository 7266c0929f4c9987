//! Every adapter wgpu sees on this machine, with its backend, device type and the optional
//! features the engine uses; exits with status 2 when none is a hardware GPU (for
//! `benches/device.sh`, which then says so instead of benchmarking a software rasteriser).
//!
//! `cargo run --release --example adapters`

fn main() {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    if adapters.is_empty() {
        println!("wgpu sees no adapter at all (no Vulkan, Metal or DX12 driver, or none it can open)");
    }
    let mut hardware = false;
    for a in &adapters {
        let i = a.get_info();
        let f = a.features();
        let has = |x: wgpu::Features, name: &'static str| if f.contains(x) { name } else { "" };
        let features: Vec<&str> = [
            has(wgpu::Features::SHADER_F16, "SHADER_F16"),
            has(wgpu::Features::SUBGROUP, "SUBGROUP"),
            has(wgpu::Features::TIMESTAMP_QUERY, "TIMESTAMP_QUERY"),
            has(wgpu::Features::PIPELINE_CACHE, "PIPELINE_CACHE"),
        ]
        .into_iter()
        .filter(|s| !s.is_empty())
        .collect();
        println!("{} ({:?}, {:?}; driver {} {}) [{}]", i.name, i.backend, i.device_type, i.driver, i.driver_info, features.join(", "));
        hardware |= matches!(i.device_type, wgpu::DeviceType::DiscreteGpu | wgpu::DeviceType::IntegratedGpu | wgpu::DeviceType::VirtualGpu);
    }
    if !hardware {
        println!("no hardware GPU adapter: only software or no adapters are visible to wgpu");
        std::process::exit(2);
    }
}
