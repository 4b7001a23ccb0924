//! What a compute pass costs the CPU beyond its dispatches (a benchmark,
//! not a test): the same 28 small dispatches recorded as 28 passes, as 14
//! (two a pass, about the PSF job's split today) and as one pass, each
//! variant's encoder finished and submitted, the thread CPU time of
//! recording, finishing and submitting measured over `REPEAT` frames
//! (default 400) and the medians printed. Every dispatch writes the same
//! storage buffer, so that wgpu orders each after the one before in every
//! variant. `cargo bench --features test-utils --bench pass_overhead`.

use windshield_optics::cpu_clock::CpuSpan;

const DISPATCHES: usize = 28;

const SHADER: &str = "
@group(0) @binding(0) var<storage, read_write> data: array<f32>;
@compute @workgroup_size(64)
fn bump(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < arrayLength(&data) { data[id.x] = data[id.x] + 1.0; }
}";

fn main() {
    let (device, queue, info) = match bevy_windshield_diffraction::test_utils::vulkan_device() {
        Ok(d) => d,
        Err(e) => return eprintln!("no Vulkan adapter: {e}"),
    };
    let repeat: usize = std::env::var("REPEAT").ok().and_then(|v| v.parse().ok()).unwrap_or(400);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: None,
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: None,
        layout: None,
        module: &module,
        entry_point: Some("bump"),
        compilation_options: Default::default(),
        cache: None,
    });
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 4 * 256,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() }],
    });
    println!("{} ({:?}), {DISPATCHES} dispatches a frame, {repeat} frames each:", info.name, info.device_type);
    println!("| passes a frame | CPU µs a frame (median): record | finish | submit | total |");
    println!("|---|---|---|---|---|");
    let mut results = vec![Vec::new(); 3];
    // Interleaved, so that the machine's slow spells fall on every variant.
    for _ in 0..repeat {
        for (v, per_pass) in [1, 2, DISPATCHES].into_iter().enumerate() {
            let t = CpuSpan::start();
            let mut encoder = device.create_command_encoder(&Default::default());
            for _ in 0..DISPATCHES / per_pass {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("windshield:pass_overhead"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&pipeline);
                for _ in 0..per_pass {
                    pass.set_bind_group(0, &group, &[]);
                    pass.dispatch_workgroups(4, 1, 1);
                }
            }
            let recorded = t.elapsed_s();
            let commands = encoder.finish();
            let finished = t.elapsed_s();
            queue.submit([commands]);
            let submitted = t.elapsed_s();
            let _ = device.poll(wgpu::PollType::wait_indefinitely());
            results[v].push([recorded, finished - recorded, submitted - finished, submitted]);
        }
    }
    for (v, per_pass) in [1, 2, DISPATCHES].into_iter().enumerate() {
        let median = |k: usize| {
            let mut x: Vec<f64> = results[v].iter().map(|r| r[k]).collect();
            x.sort_by(f64::total_cmp);
            1e6 * x[x.len() / 2]
        };
        println!(
            "| {} | {:.0} | {:.0} | {:.0} | {:.0} |",
            DISPATCHES / per_pass,
            median(0),
            median(1),
            median(2),
            median(3)
        );
    }
}
