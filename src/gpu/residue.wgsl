// The residue patch: the transmittance of a square of glass from the wiper
// state, as the optics crate's WiperSystem::micro_patch computes it (its
// wiper/patch_layout.rs states the model this file follows). Two passes,
// each over a batch of patches (workgroup z the patch, each with its own
// entries in one uniform block): residue_tables tabulates each wiper's
// stroke accumulation A(s) at 257 points over the patch (completed
// strokes, then with the stroke in progress), and residue_samples
// evaluates every sample: the blade profile tent-filtered from its 1 µm
// cell means, times A from the table, over the wipers. Every f32 holds a
// number near 1 (residue.rs explains the split).

// A dispatch's patches (residue.rs's UNIFORM_BATCH of them).
@group(0) @binding(0) var<uniform> batch: ResidueBatch;
@group(0) @binding(1) var<storage, read> blade_cells: array<f32>;
// Per term: seed low and high words, the weight's bits, unused.
@group(0) @binding(2) var<storage, read> chatter_terms: array<vec4<u32>>;
// Per patch, per wiper: 257 values over completed strokes, then 257 with
// the current one.
@group(0) @binding(3) var<storage, read_write> accumulation: array<f32>;
@group(0) @binding(4) var<storage, read_write> patch_out: array<vec2<f32>>;

// The patch of the batch this invocation works on (its workgroup's z).
var<private> pi: u32;

const TABLE_POINTS: u32 = 257u;
// The wipers a patch's uniform and tables have room for (residue.rs's MAX_WIPERS).
const MAX_WIPERS: u32 = 4u;
// Samples a workgroup of residue_samples evaluates.
const SAMPLES_PER_GROUP: u32 = 256u;
// ResidueWiper.flags' bits.
const SWEPT: u32 = 1u;
const HAS_CURRENT: u32 = 2u;
const OUTWARD: u32 = 4u;

// Wiper w's part of this invocation's patch.
fn patch_wiper(w: u32) -> ResidueWiper {
    return batch.wipers[pi * batch.patches[pi].wipers + w];
}

// 64-bit words as vec2<u32>(low, high): WGSL has no u64.
fn mul_hi32(a: u32, b: u32) -> u32 {
    let a0 = a & 0xffffu;
    let a1 = a >> 16u;
    let b0 = b & 0xffffu;
    let b1 = b >> 16u;
    let p00 = a0 * b0;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let mid = (p00 >> 16u) + (p01 & 0xffffu) + (p10 & 0xffffu);
    return a1 * b1 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
}

fn mul64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    return vec2<u32>(a.x * b.x, mul_hi32(a.x, b.x) + a.x * b.y + a.y * b.x);
}

fn add64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    return vec2<u32>(lo, a.y + b.y + select(0u, 1u, lo < a.x));
}

// a >> k for 0 < k < 32.
fn shr64(a: vec2<u32>, k: u32) -> vec2<u32> {
    return vec2<u32>((a.x >> k) | (a.y << (32u - k)), a.y >> k);
}

// The optics crate's hash_unit(seed, index) (rng.rs: SplitMix64's first
// output from seed ^ index·0xD1B54A32D192ED03), to 24 of its 53 bits.
fn hash_unit(seed: vec2<u32>, index: i32) -> f32 {
    let i = vec2<u32>(bitcast<u32>(index), select(0u, 0xffffffffu, index < 0));
    var z = add64(seed ^ mul64(i, vec2<u32>(0xd192ed03u, 0xd1b54a32u)), vec2<u32>(0x7f4a7c15u, 0x9e3779b9u));
    z = mul64(z ^ shr64(z, 30u), vec2<u32>(0x1ce4e5b9u, 0xbf58476du));
    z = mul64(z ^ shr64(z, 27u), vec2<u32>(0x133111ebu, 0x94d049bbu));
    z = z ^ shr64(z, 31u);
    return f32(z.y >> 8u) * (1.0 / 16777216.0);
}

// The chatter 0.7 + 0.3·value_noise at chatter coordinate cell + f (blade.rs).
fn chatter(seed: vec2<u32>, cell: i32, f: f32) -> f32 {
    let s = f * f * (3.0 - 2.0 * f);
    let a = hash_unit(seed, cell);
    let b = hash_unit(seed, cell + 1);
    return 0.7 + 0.3 * (a + s * (b - a));
}

fn table_base(w: u32) -> u32 {
    return (pi * MAX_WIPERS + w) * 2u * TABLE_POINTS;
}

@compute @workgroup_size(64, 1)
fn residue_tables(@builtin(global_invocation_id) id: vec3<u32>) {
    pi = id.z;
    let k = id.x;
    let w = id.y;
    if k >= TABLE_POINTS || w >= batch.patches[pi].wipers {
        return;
    }
    let wp = patch_wiper(w);
    let blade = batch.blades[w];
    // Every point, those beyond the sweep's ends too: A's formula holds
    // there, so that a sample inside the sweep next to its end interpolates
    // between two values of A (a zero beyond the end put it off by up to
    // 0.07 in the transmittance); samples beyond the ends take no residue
    // (residue_samples' in_sweep).
    var completed = 0.0;
    let local = wp.chatter_frac_lo + f32(k) * wp.chatter_step;
    let whole = floor(local);
    let cell = wp.chatter_cell_lo + i32(whole);
    let f = local - whole;
    for (var t = 0u; t < blade.chatter_count; t++) {
        let term = chatter_terms[blade.chatter_offset + t];
        completed += bitcast<f32>(term.z) * chatter(term.xy, cell, f);
    }
    var with_current = completed;
    if (wp.flags & HAS_CURRENT) != 0u {
        let seed = vec2<u32>(wp.current_seed_lo, wp.current_seed_hi);
        with_current = wp.current_deposit * chatter(seed, cell, f) + (1.0 - wp.current_removal) * completed;
    }
    let base = table_base(w);
    accumulation[base + k] = completed;
    accumulation[base + TABLE_POINTS + k] = with_current;
}

fn cell_mean(blade: ResidueBlade, q: i32) -> f32 {
    if q < 0 || q >= i32(blade.blade_cells) {
        return 0.0;
    }
    return blade_cells[blade.blade_offset + u32(q)];
}

// The profile at cell coordinate cell + f (0 ≤ f < 1) through the tent of
// half-width H: (Ĩ₂(x + H) − 2Ĩ₂(x) + Ĩ₂(x − H))/H², with I₁, I₂ summed
// from this cell (J1 = J2 = 0 here) forwards and backwards, so that both
// differences hold about H²/2 and no large number is cancelled.
fn filtered_profile(blade: ResidueBlade, cell: i32, f: f32) -> f32 {
    let h = batch.patches[pi].half_width_cells;
    let x = f32(cell) + f;
    if !(x > -h && x < f32(blade.blade_cells) + h) {
        return 0.0;
    }
    let up_pos = f + h;
    let up = i32(floor(up_pos));
    let phi_up = up_pos - f32(up);
    var j1 = 0.0;
    var j2 = 0.0;
    var j2_next = 0.0;
    var j2_up = 0.0;
    for (var q = 0; q <= up; q++) {
        if q == up {
            j2_up = j2;
        }
        let j1_next = j1 + cell_mean(blade, cell + q);
        j2 += 0.5 * (j1 + j1_next);
        j1 = j1_next;
        if q == 0 {
            j2_next = j2;
        }
    }
    let at_plus = j2_up + phi_up * (j2 - j2_up);
    let at_x = f * j2_next;
    let dn_pos = f - h;
    let dn = i32(floor(dn_pos));
    let phi_dn = dn_pos - f32(dn);
    j1 = 0.0;
    j2 = 0.0;
    var j2_dn_next = 0.0;
    for (var q = 0; q > dn; q--) {
        if q == dn + 1 {
            j2_dn_next = j2;
        }
        let j1_prev = j1 - cell_mean(blade, cell + q - 1);
        j2 -= 0.5 * (j1_prev + j1);
        j1 = j1_prev;
    }
    let at_minus = j2 + phi_dn * (j2_dn_next - j2);
    return clamp(((at_plus - at_x) - (at_x - at_minus)) * batch.patches[pi].inv_h2, 0.0, 1.0);
}

// A workgroup evaluates 256 consecutive samples of its patch, row-major,
// so that patches of different grids share one dispatch with no idle
// workgroup beyond the largest patch's last.
@compute @workgroup_size(256)
fn residue_samples(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    pi = group.z;
    let n_along = batch.patches[pi].n_along;
    let rows = batch.patches[pi].rows;
    let index = group.x * SAMPLES_PER_GROUP + local;
    if index >= n_along * rows {
        return;
    }
    let col = index % n_along;
    let row = index / n_along;
    // Sample indices from the centre: along the row, and up the rows.
    let jp = f32(i32(col) - i32(n_along / 2u));
    let ip = f32(i32(rows / 2u) - i32(row));
    var total = 0.0;
    var amp = 1.0;
    for (var w = 0u; w < batch.patches[pi].wipers; w++) {
        let wp = patch_wiper(w);
        if (wp.flags & SWEPT) == 0u {
            continue;
        }
        // The radius in cells: the centre's, the offset along its direction
        // (an exact part and a small one), and the arc's bow across it,
        // across²/(along·(1 + √(1 + t²))) with t = across/along.
        let lin = jp * wp.along_j_hi + ip * wp.along_i_hi;
        let lin_lo = jp * wp.along_j_lo + ip * wp.along_i_lo;
        let across = jp * wp.across_j + ip * wp.across_i;
        let along = wp.center_radius_cells + lin + lin_lo;
        let t = across / along;
        let bow = across * t / (1.0 + sqrt(1.0 + t * t));
        let whole = floor(lin);
        var f = (lin - whole) + wp.center_cell_frac + lin_lo + bow;
        let carry = floor(f);
        f -= carry;
        let delta = filtered_profile(batch.blades[w], wp.center_cell + i32(whole) + i32(carry), f);
        // The sweep fraction relative to the centre's.
        let s = atan(t) * wp.inv_sweep;
        let in_sweep = s >= wp.fraction_min && s <= wp.fraction_max;
        var passed = false;
        if (wp.flags & HAS_CURRENT) != 0u {
            passed = select(s >= wp.reached, s <= wp.reached, (wp.flags & OUTWARD) != 0u);
        }
        let ta = clamp(wp.table_offset + s * wp.table_per_fraction, 0.0, f32(TABLE_POINTS - 1u));
        let k = min(u32(ta), TABLE_POINTS - 2u);
        let fr = ta - f32(k);
        let at = table_base(w) + select(0u, TABLE_POINTS, passed) + k;
        let a = accumulation[at] + fr * (accumulation[at + 1u] - accumulation[at]);
        let rho = select(0.0, delta * a, in_sweep);
        total += rho;
        amp *= 1.0 - rho;
    }
    var out = vec2<f32>(amp, 0.0);
    if batch.patches[pi].film != 0u {
        let phase = 6.283185307179586 * fract(batch.patches[pi].film_turns * total);
        out = amp * vec2<f32>(cos(phase), sin(phase));
    }
    patch_out[batch.patches[pi].out_offset + index] = out;
}

@group(0) @binding(5) var<storage, read_write> masks: array<vec2<f32>>;
// A dispatch's masks' uniforms (workgroup z the mask; UNIFORM_BATCH of them).
@group(0) @binding(6) var<uniform> mps: array<MaskParams, 64>;

// The mask of the batch this invocation works on.
var<private> mi: u32;

// Patch × pupil at sample (x, y), zero off the grid.
fn pupil_patch(x: i32, y: i32) -> vec2<f32> {
    let n = mps[mi].n;
    if x < 0 || y < 0 || x >= i32(n) || y >= i32(n) {
        return vec2<f32>(0.0);
    }
    return patch_out[mps[mi].source_offset + u32(y) * n + u32(x)] * disc_quarters(x, y, n);
}

// One coordinate of the source: hi·index sums exactly, so its whole part
// and fraction are exact before the small remainder is added.
fn source_coordinate(exact: f32, rest: f32) -> vec2<f32> {
    let whole = floor(exact);
    var f = (exact - whole) + rest;
    let carry = floor(f);
    return vec2<f32>(whole + carry, f - carry);
}

@compute @workgroup_size(16, 16)
fn pupil_foreshorten(@builtin(global_invocation_id) id: vec3<u32>) {
    mi = id.z;
    let mp = mps[mi];
    if id.x >= mp.n || id.y >= mp.n {
        return;
    }
    let c = i32(mp.n / 2u);
    let x = f32(i32(id.x) - c);
    let y = f32(i32(id.y) - c);
    let gx = source_coordinate(x * mp.a_hi + y * mp.b_hi, x * mp.a_lo + y * mp.b_lo);
    let gy = source_coordinate(x * mp.b_hi + y * mp.d_hi, x * mp.b_lo + y * mp.d_lo);
    let x0 = c + i32(gx.x);
    let y0 = c + i32(gy.x);
    let fx = gx.y;
    let fy = gy.y;
    let v = (pupil_patch(x0, y0) * (1.0 - fx) + pupil_patch(x0 + 1, y0) * fx) * (1.0 - fy)
        + (pupil_patch(x0, y0 + 1) * (1.0 - fx) + pupil_patch(x0 + 1, y0 + 1) * fx) * fy;
    masks[mp.offset + id.y * mp.n + id.x] = v;
}
