// The glare bake: a PSF's intensity (any scale: the |·|² of a transform,
// in a buffer on the GPU) into its atlas slot, as the CPU's
// maths::psf_texture and the optics crate's storage::rgba16f_mip_chain
// make it on the CPU:
//   1. glare_peak: the brightest sample outside the core (the direct
//      image, the central (2k + 1)² samples), untapered: one atomicMax of
//      each workgroup's maximum (non-negative floats order as their bits).
//   2. glare_level0: each sample with the core removed and, for a single
//      window, the radial cos² taper over the outer 40 % of the inscribed
//      circle, over the peak, as level 0 (f32 in a scratch buffer and f16
//      in the atlas layer); the slot's scale = peak × scale_per_peak.
//   3. The mip chain, each level the 2×2 mean of the level above in f32,
//      summed in the CPU's order, stored as f16: glare_mip4 makes four
//      levels at once, each workgroup from a 16² tile of the level above in
//      its own memory, while four or more lie above the 16² level, and the
//      last four (8² to 1²) from the 16² level (one workgroup: one dispatch
//      where four would each start a pass for at most 64 texels); glare_mip
//      makes one level, for those left above 16² and below a side of 16.
//      Every mean is the same sum in the same order in either pass.
//   A colour PSF (channels = 3) holds linear RGB per sample, one value
//   after another; its peak is the largest of any channel (the CPU's too).
// Each pass runs a group of PSFs of one side, channel count, intensity
// buffer and atlas page at once: workgroup z is the PSF within the group
// (bake_pass.first_job + z in bake_jobs), each with its own scratch.

// Every pass: its level and group, and the bake's PSFs.
@group(0) @binding(0) var<uniform> bake_pass: BakePass;
@group(0) @binding(18) var<storage, read> bake_jobs: array<GlareBake>;

// The PSF this invocation works on, and its scratch's first value (set
// first by each entry point).
var<private> job: u32;
var<private> scratch_base: u32;

fn begin(z: u32) {
    job = bake_pass.first_job + z;
    scratch_base = z * bake_pass.scratch_stride;
}

// 1 and 2: the sample's intensity and the peak.
@group(0) @binding(1) var<storage, read> bake_intensity: array<f32>;
@group(0) @binding(2) var<storage, read_write> bake_peak: array<atomic<u32>>;

var<workgroup> wg_max: array<f32, 256>;
var<workgroup> wg_bad: atomic<u32>;

fn in_core(x: u32, y: u32) -> bool {
    let c = bake_jobs[job].n / 2u;
    let k = bake_jobs[job].core_half_width;
    return max(x, c) - min(x, c) <= k && max(y, c) - min(y, c) <= k;
}

@compute @workgroup_size(256)
fn glare_peak(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    begin(wid.z);
    let bake = bake_jobs[job];
    let total = bake.n * bake.n;
    var m = 0.0;
    // Each thread strides over the grid (64 workgroups of 256 threads).
    for (var i = gid.x; i < total; i += 256u * 64u) {
        let x = i % bake.n;
        let y = i / bake.n;
        for (var ch = 0u; ch < bake.channels; ch++) {
            let v = bake_intensity[bake.offset + i * bake.channels + ch];
            // A non-finite sample anywhere (a transform gone wrong) marks the
            // whole PSF: its peak becomes +Inf and the slot draws nothing. The
            // test is on the bits: max(NaN, 0) may well be 0.
            if (bitcast<u32>(v) & 0x7f800000u) == 0x7f800000u {
                atomicOr(&wg_bad, 1u);
            } else if !in_core(x, y) {
                m = max(m, max(v, 0.0));
            }
        }
    }
    wg_max[li] = m;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if li < s {
            wg_max[li] = max(wg_max[li], wg_max[li + s]);
        }
        workgroupBarrier();
    }
    if li == 0u {
        // Floats are kept finite (WGSL lets compilers assume so): the mark
        // is +Inf's bits, written as an integer.
        let bits = select(bitcast<u32>(wg_max[0]), 0x7f800000u, atomicLoad(&wg_bad) != 0u);
        atomicMax(&bake_peak[bake.peak_index], bits);
    }
}

@group(0) @binding(3) var<storage, read> level0_peak: array<u32>;
@group(0) @binding(4) var<storage, read_write> level0_scratch: array<f32>;
@group(0) @binding(5) var<storage, read_write> level0_scales: array<f32>;
@group(0) @binding(6) var level0_out: texture_storage_2d_array<rgba16float, write>;
@group(0) @binding(7) var<storage, read> level0_intensity: array<f32>;

fn taper(x: u32, y: u32) -> f32 {
    let p = bake_jobs[job];
    if p.taper == 0u {
        return 1.0;
    }
    let c = f32(p.n / 2u);
    let dx = f32(x) - c;
    let dy = f32(y) - c;
    let r = sqrt(dx * dx + dy * dy) / c;
    if r <= 0.6 {
        return 1.0;
    }
    if r >= 1.0 {
        return 0.0;
    }
    let t = cos(1.5707963267948966 * (r - 0.6) / 0.4);
    return t * t;
}

@compute @workgroup_size(16, 16)
fn glare_level0(@builtin(global_invocation_id) id: vec3<u32>) {
    begin(id.z);
    let p = bake_jobs[job];
    if id.x >= p.n || id.y >= p.n {
        return;
    }
    let bits = level0_peak[p.peak_index];
    let finite = (bits & 0x7f800000u) != 0x7f800000u;
    // The mark's bits never become a float: 0 stands in for them.
    let peak = bitcast<f32>(select(0u, bits, finite));
    let inv = select(0.0, 1.0 / max(peak, 1e-38), peak > 0.0);
    let c = p.n / 2u;
    let k = p.core_half_width;
    let core = max(id.x, c) - min(id.x, c) <= k && max(id.y, c) - min(id.y, c) <= k;
    let i = id.y * p.n + id.x;
    var v: vec3<f32>;
    if p.channels == 3u {
        let b = p.offset + 3u * i;
        v = vec3<f32>(level0_intensity[b], level0_intensity[b + 1u], level0_intensity[b + 2u]);
    } else {
        v = vec3<f32>(level0_intensity[p.offset + i]);
    }
    let w = select(max(v, vec3<f32>(0.0)) * taper(id.x, id.y), vec3<f32>(0.0), core);
    // inv is 0 for a PSF marked non-finite: every texel 0, none NaN.
    let texel = select(vec3<f32>(0.0), max(w * inv, vec3<f32>(0.0)), inv > 0.0);
    if p.channels == 3u {
        level0_scratch[scratch_base + 3u * i] = texel.x;
        level0_scratch[scratch_base + 3u * i + 1u] = texel.y;
        level0_scratch[scratch_base + 3u * i + 2u] = texel.z;
    } else {
        level0_scratch[scratch_base + i] = texel.x;
    }
    textureStore(level0_out, vec2<u32>(id.x, id.y), p.layer, vec4<f32>(texel, 1.0));
    if id.x == 0u && id.y == 0u {
        level0_scales[p.layer] = peak * p.scale_per_peak;
    }
}

@group(0) @binding(10) var<storage, read_write> mip_scratch: array<f32>;
@group(0) @binding(11) var mip_out: texture_storage_2d_array<rgba16float, write>;

// Texel i of the PSF's scratch levels (one value a texel, or three for colour).
fn mip_read(i: u32) -> vec3<f32> {
    let b = scratch_base;
    if bake_jobs[job].channels == 3u {
        return vec3<f32>(mip_scratch[b + 3u * i], mip_scratch[b + 3u * i + 1u], mip_scratch[b + 3u * i + 2u]);
    }
    return vec3<f32>(mip_scratch[b + i]);
}

// Texel i of the PSF's scratch levels set to `texel`.
fn mip_write(i: u32, texel: vec3<f32>) {
    let b = scratch_base;
    if bake_jobs[job].channels == 3u {
        mip_scratch[b + 3u * i] = texel.x;
        mip_scratch[b + 3u * i + 1u] = texel.y;
        mip_scratch[b + 3u * i + 2u] = texel.z;
    } else {
        mip_scratch[b + i] = texel.x;
    }
}

@compute @workgroup_size(16, 16)
fn glare_mip(@builtin(global_invocation_id) id: vec3<u32>) {
    begin(id.z);
    let p = bake_pass;
    // p.n is this level's side; the level above starts at p.src, this one at p.dst.
    if id.x >= p.n || id.y >= p.n {
        return;
    }
    let above = 2u * p.n;
    let at = p.src + 2u * id.y * above + 2u * id.x;
    let texel = 0.25 * (mip_read(at) + mip_read(at + 1u) + mip_read(at + above) + mip_read(at + above + 1u));
    mip_write(p.dst + id.y * p.n + id.x, texel);
    textureStore(mip_out, vec2<u32>(id.x, id.y), bake_jobs[job].layer, vec4<f32>(texel, 1.0));
}

@group(0) @binding(13) var four_out1: texture_storage_2d_array<rgba16float, write>;
@group(0) @binding(14) var four_out2: texture_storage_2d_array<rgba16float, write>;
@group(0) @binding(15) var four_out3: texture_storage_2d_array<rgba16float, write>;
@group(0) @binding(16) var four_out4: texture_storage_2d_array<rgba16float, write>;

// A workgroup's 8², 4² and 2² blocks one after another.
var<workgroup> four_levels: array<vec3<f32>, 84>;

// Four levels from the one above at p.src in scratch, the first of side
// p.n (a multiple of 8): each workgroup makes its tile's 8², 4², 2² and 1²
// texels, and the fourth level goes to scratch at p.dst for the passes
// after. Each mean is glare_mip's sum.
@compute @workgroup_size(8, 8)
fn glare_mip4(@builtin(local_invocation_id) id: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    begin(wid.z);
    let p = bake_pass;
    let layer = bake_jobs[job].layer;
    let above = 2u * p.n;
    let x = wid.x * 8u + id.x;
    let y = wid.y * 8u + id.y;
    let at = p.src + 2u * y * above + 2u * x;
    let t1 = 0.25 * (mip_read(at) + mip_read(at + 1u) + mip_read(at + above) + mip_read(at + above + 1u));
    four_levels[id.y * 8u + id.x] = t1;
    textureStore(four_out1, vec2<u32>(x, y), layer, vec4<f32>(t1, 1.0));
    workgroupBarrier();
    if id.x < 4u && id.y < 4u {
        let a = 2u * id.y * 8u + 2u * id.x;
        let t2 = 0.25 * (four_levels[a] + four_levels[a + 1u] + four_levels[a + 8u] + four_levels[a + 9u]);
        four_levels[64u + id.y * 4u + id.x] = t2;
        textureStore(four_out2, wid.xy * 4u + id.xy, layer, vec4<f32>(t2, 1.0));
    }
    workgroupBarrier();
    if id.x < 2u && id.y < 2u {
        let a = 64u + 2u * id.y * 4u + 2u * id.x;
        let t3 = 0.25 * (four_levels[a] + four_levels[a + 1u] + four_levels[a + 4u] + four_levels[a + 5u]);
        four_levels[80u + id.y * 2u + id.x] = t3;
        textureStore(four_out3, wid.xy * 2u + id.xy, layer, vec4<f32>(t3, 1.0));
    }
    workgroupBarrier();
    if id.x == 0u && id.y == 0u {
        let t4 = 0.25 * (four_levels[80u] + four_levels[81u] + four_levels[82u] + four_levels[83u]);
        textureStore(four_out4, wid.xy, layer, vec4<f32>(t4, 1.0));
        mip_write(p.dst + wid.y * (p.n / 8u) + wid.x, t4);
    }
}
