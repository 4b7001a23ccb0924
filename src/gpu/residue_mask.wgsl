// The windshield-wide mask from the wiper state: every texel of the
// changed rectangles evaluated in closed form, as the optics crate's
// wiper/texture_layout.rs states it (TextureLayout::amplitude_at is the
// f64 reference). Per wiper, the texel centre's radius and sweep fraction
// about the pivot; the blade profile filtered at the texel footprint, read
// from its table; the stroke accumulation A(s) from two numbers a chatter
// cell (completed strokes, or with the stroke in progress where it has
// passed); the amplitude the product of (1 − ρ) over the wipers. Texel
// sizes (millimetres) need none of the micro patch's splits: a radius in
// f32 is exact to 0.1 µm, a thousandth of the table's step.

struct MaskWiper {
    pivot_m: vec2<f32>,
    park_angle_rad: f32,
    sweep_rad: f32,
    profile_start_m: f32,
    profile_end_m: f32,
    profile_per_m: f32,
    profile_offset: u32,
    profile_len: u32,
    cells_per_fraction: f32,
    cells: u32,
    coef_offset: u32,
    has_pass: u32,
    outward: u32,
    reached: f32,
    _pad0: u32,
}

// A rectangle of texels: its first texel, and its size.
struct MaskRect {
    origin: vec2<u32>,
    size: vec2<u32>,
}

struct ResidueMaskParams {
    pitch_m: vec2<f32>,
    glass_height_m: f32,
    wipers: u32,
    rects: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
    wiper: array<MaskWiper, 4>,
}

@group(0) @binding(0) var<uniform> mp: ResidueMaskParams;
@group(0) @binding(1) var<storage, read> profiles: array<f32>;
@group(0) @binding(2) var<storage, read> coefs: array<vec2<f32>>;
@group(0) @binding(3) var mask_out: texture_storage_2d<r32float, write>;
// The frame's rectangles, workgroup z one each.
@group(0) @binding(4) var<storage, read> rects: array<MaskRect>;

const PI: f32 = 3.14159265358979;
const TAU: f32 = 6.28318530717959;

// The filtered profile at radius r (0 off the blade).
fn profile_at(w: MaskWiper, r: f32) -> f32 {
    if !(r > w.profile_start_m && r < w.profile_end_m) {
        return 0.0;
    }
    let x = (r - w.profile_start_m) * w.profile_per_m;
    if x >= f32(w.profile_len - 1u) {
        return 0.0;
    }
    let i = u32(x);
    let f = x - f32(i);
    let a = profiles[w.profile_offset + i];
    let b = profiles[w.profile_offset + i + 1u];
    return a + f * (b - a);
}

// A(s): zero outside the sweep; in cell k at fraction f, c0 + c1·σ(f).
fn accumulation(w: MaskWiper, s: f32) -> f32 {
    if !(s >= 0.0 && s <= 1.0) {
        return 0.0;
    }
    let x = s * w.cells_per_fraction;
    let k = min(u32(floor(x)), w.cells - 1u);
    let f = clamp(x - f32(k), 0.0, 1.0);
    var passed = false;
    if w.has_pass != 0u {
        passed = select(s >= w.reached, s <= w.reached, w.outward != 0u);
    }
    let c = coefs[w.coef_offset + k + select(0u, w.cells, passed)];
    return c.x + c.y * (f * f * (3.0 - 2.0 * f));
}

@compute @workgroup_size(8, 8)
fn residue_mask(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.z >= mp.rects {
        return;
    }
    let rect = rects[id.z];
    if id.x >= rect.size.x || id.y >= rect.size.y {
        return;
    }
    let texel = rect.origin + id.xy;
    let p = vec2<f32>((f32(texel.x) + 0.5) * mp.pitch_m.x, mp.glass_height_m - (f32(texel.y) + 0.5) * mp.pitch_m.y);
    var amplitude = 1.0;
    for (var i = 0u; i < mp.wipers; i++) {
        let w = mp.wiper[i];
        let d = p - w.pivot_m;
        // The angle from the parked blade, wrapped into the half-turn
        // window centred on the sweep (WiperArm::polar).
        let mid = 0.5 * w.sweep_rad;
        let a = atan2(d.y, d.x) - w.park_angle_rad - mid + PI;
        let wrapped = a - TAU * floor(a / TAU) - PI + mid;
        let s = wrapped / w.sweep_rad;
        amplitude *= 1.0 - profile_at(w, length(d)) * accumulation(w, s);
    }
    textureStore(mask_out, vec2<i32>(texel), vec4<f32>(amplitude, 0.0, 0.0, 1.0));
}
