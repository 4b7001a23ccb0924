// The multi-scale far-field PSF on the GPU, as the optics crate's
// multiscale::multiscale_psf computes it on the CPU (its module docs state
// the model; this file follows the monochrome far field from the pupil's
// footprint): level 0, the whole pupil, for the core and the light near it,
// and the streak rows along each direction the residue is streaked across
// for every angle beyond (on unstreaked glass the sub-patches of
// multiscale_sub.wgsl). The CPU splats each spectral sample into the
// drawn grid bilinearly; here each drawn sample gathers the spectral
// samples whose splat reaches it, with the same weights, so that no two
// threads add into one sample and the sums need no atomics. Angles are in
// drawn samples (MsParams, common.wgsl).
//
// Passes, in order: ms_pupil_stats (the pupil's area, the light it passes
// and the mean field), ms_pupil_subtract (the mean field removed), the
// level-0 FFT (fft.wgsl), ms_level0_energy; ms_rows_load (after
// ms_rows_mean where each set removes its own mean) after every set's
// residue rows (residue.wgsl), the row and column FFTs (fft_mixed.wgsl),
// ms_rows_energy; then ms_gather; for each further row group (the focused
// observer's bands) its mean, load, FFTs and energies, then
// ms_gather_rows; on unstreaked glass with residue the sub-patch levels
// (multiscale_sub.wgsl); in colour ms_rescale, then ms_foreshorten and
// ms_sums.
//
// Every pass runs a batch of PSFs of one shape (the same n0, out_n, k and
// row groups, each group's m and sets) at once: workgroup z names the PSF
// (times the sets where a pass also spans them), each PSF reads its own
// MsParams (a row group's passes its group's), and each buffer holds the
// batch's PSFs one after another (PSF b's level 0 at sample b·n0², its
// statistics at b·16, its drawn grids at b·out_n², a group's rows at
// b·sets·k·m from the group's patch_base, its row chords at b·k from the
// group's half_base; its wavelengths from its lambda_base).
// A batch of one is the single PSF.

@group(0) @binding(0) var<storage, read> msps: array<MsParams>;
// The PSF of the batch this invocation works on (set first by each entry point).
var<private> pb: u32;
// Level 0: the pupil's patch × disc, transformed in place.
@group(0) @binding(1) var<storage, read_write> level0: array<vec2<f32>>;
// 0, 1: the mean field; 2: Σ|t·p|²; 3: Σp²; 4: the glare's share of the
// light; 5: the core's; 6: the edge's brightest over the brightest; 7: the
// share the pupil passes; 8: the brightest glare, sr⁻¹; 9: the brightest
// glare seen along the ray (the centre sample, the core's, left out; in
// colour the brightest of R, G and B).
@group(0) @binding(2) var<storage, read_write> stats: array<f32>;
@group(0) @binding(3) var<storage, read> patch_rows: array<vec2<f32>>;
@group(0) @binding(4) var<storage, read_write> rows: array<vec2<f32>>;
// Per row: the pupil's half chord in samples along it, whole and fraction.
@group(0) @binding(5) var<storage, read> row_half: array<vec2<f32>>;
@group(0) @binding(6) var<storage, read_write> energy0: array<f32>;
@group(0) @binding(7) var<storage, read_write> energy_rows: array<f32>;
@group(0) @binding(8) var<storage, read_write> glass: array<f32>;
@group(0) @binding(9) var<storage, read_write> view: array<f32>;
@group(0) @binding(11) var<storage, read> rows_spectrum: array<vec2<f32>>;
// In colour, per wavelength: the shrink base/λ (split, see
// rescaled_position), then its X, Y, Z weights.
@group(0) @binding(12) var<storage, read> lambdas: array<vec4<f32>>;
// In colour: X, Y, Z on the glass's grid, and linear Rec.709 R, G, B seen
// along the ray (three values a sample, the bake's colour input).
@group(0) @binding(13) var<storage, read_write> xyz_glass: array<vec4<f32>>;
@group(0) @binding(14) var<storage, read_write> rgb_view: array<f32>;
// Per PSF and set of rows, the set's own mean field (the focused observer's
// rows, off the pupil's footprint, each remove their own).
@group(0) @binding(15) var<storage, read_write> set_means: array<vec2<f32>>;

var<workgroup> red: array<vec4<f32>, 256>;

// Slots of a PSF's statistics (STATS in multiscale.rs).
const STATS: u32 = 16u;

// First statistics slot of this invocation's PSF.
fn st() -> u32 {
    return pb * STATS;
}

@compute @workgroup_size(256)
fn ms_pupil_stats(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    pb = wid.z;
    let n = msps[pb].n0;
    let base = pb * n * n;
    var acc = vec4<f32>(0.0);
    for (var i = li; i < n * n; i += 256u) {
        let z = level0[base + i];
        let p = disc_quarters(i32(i % n), i32(i / n), n);
        acc += vec4<f32>(z * p, dot(z, z), p * p);
    }
    red[li] = acc;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if li < s {
            red[li] += red[li + s];
        }
        workgroupBarrier();
    }
    if li == 0u {
        let a = red[0];
        let s = st();
        stats[s] = a.x / a.w;
        stats[s + 1u] = a.y / a.w;
        stats[s + 2u] = a.z;
        stats[s + 3u] = a.w;
    }
}

@compute @workgroup_size(256)
fn ms_pupil_subtract(@builtin(global_invocation_id) id: vec3<u32>) {
    pb = id.z;
    let n = msps[pb].n0;
    let i = id.x;
    // A batch subtracts where any of its PSFs does.
    if i >= n * n || msps[pb].remove_mean == 0u {
        return;
    }
    let p = disc_quarters(i32(i % n), i32(i / n), n);
    level0[pb * n * n + i] -= vec2<f32>(stats[st()], stats[st() + 1u]) * p;
}

@compute @workgroup_size(256)
fn ms_level0_energy(@builtin(global_invocation_id) id: vec3<u32>) {
    pb = id.z;
    let n = msps[pb].n0;
    let i = id.x;
    if i >= n * n {
        return;
    }
    let my = signed_index(i / n, n);
    let mx = signed_index(i % n, n);
    let core = i32(msps[pb].core_half_width);
    var e = 0.0;
    if abs(my) > core || abs(mx) > core {
        let r = sqrt(f32(my * my + mx * mx));
        let theta = msps[pb].g0 * r;
        // Level 0 alone: everything to its edge, the reach.
        var w = select(1.0 - ramp(theta, msps[pb].blend_start * msps[pb].e0, msps[pb].e0), select(0.0, 1.0, theta <= msps[pb].e0), msps[pb].level0_alone != 0u);
        if w > 0.0 {
            let z = level0[pb * n * n + i];
            e = w * dot(z, z) * msps[pb].c0 / (stats[st() + 3u] * sinc4(msps[pb].pi_over_n0 * r));
        }
    }
    energy0[pb * n * n + i] = e;
}

// The weight of sample j of a row whose half chord is h: the part of the
// sample inside the pupil, h − |J| + ½ with h's whole part and |J|
// subtracted exactly.
fn chord_weight(i: u32, j: u32) -> f32 {
    let h = row_half[msps[pb].half_base + pb * msps[pb].k + i];
    let jj = abs(i32(j) - i32(msps[pb].m / 2u));
    return clamp(h.y + (h.x - f32(jj)) + 0.5, 0.0, 1.0);
}

// Each set's own mean field over its chords (the CPU's line_level without
// the pupil's mean): workgroup z the PSF × its sets.
@compute @workgroup_size(256)
fn ms_rows_mean(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let sets = max(msps[0].dirs, 1u);
    pb = wid.z / sets;
    let m = msps[pb].m;
    let k = msps[pb].k;
    let base = msps[pb].patch_base + wid.z * k * m;
    var acc = vec4<f32>(0.0);
    for (var s = li; s < k * m; s += 256u) {
        let w = chord_weight(s / m, s % m);
        acc += vec4<f32>(patch_rows[base + s] * w, w, 0.0);
    }
    red[li] = acc;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if li < s {
            red[li] += red[li + s];
        }
        workgroupBarrier();
    }
    if li == 0u {
        set_means[wid.z] = red[0].xy / max(red[0].z, 1e-30);
    }
}

// z: the PSF × its sets (every PSF of a batch has as many); the residue
// rows of PSF b's set d are block b·sets + d of its group's patch rows.
@compute @workgroup_size(256)
fn ms_rows_load(@builtin(global_invocation_id) id: vec3<u32>) {
    let dirs = max(msps[0].dirs, 1u);
    pb = id.z / dirs;
    let j = id.x;
    let i = id.y;
    if j >= msps[pb].m || i >= msps[pb].k {
        return;
    }
    let w = chord_weight(i, j);
    var mean = vec2<f32>(stats[st()], stats[st() + 1u]);
    if msps[pb].set_mean != 0u {
        mean = set_means[id.z];
    }
    let idx = (id.z * msps[pb].k + i) * msps[pb].m + j;
    rows[idx] = (patch_rows[msps[pb].patch_base + idx] - mean) * w;
}

// z: the PSF × its directions, as ms_rows_load's.
@compute @workgroup_size(256)
fn ms_rows_energy(@builtin(global_invocation_id) id: vec3<u32>) {
    let dirs = max(msps[0].dirs, 1u);
    pb = id.z / dirs;
    let j = id.x;
    let i = id.y;
    let d = id.z % dirs;
    if j >= msps[pb].m || i >= msps[pb].k || d >= msps[pb].dirs {
        return;
    }
    let idx = (id.z * msps[pb].k + i) * msps[pb].m + j;
    let sj = f32(signed_index(j, msps[pb].m));
    var e = 0.0;
    if abs(sj) <= msps[pb].edge_column {
        let a = msps[pb].dir[d].x;
        let b = msps[pb].dir[d].y;
        let tr = sj * msps[pb].rho;
        let tt = f32(signed_index(i, msps[pb].k)) * msps[pb].tau;
        // Rows run towards −a⊥: a frequency along them points that way.
        let u = tr * a + tt * b;
        let v = tr * b - tt * a;
        let theta = sqrt(u * u + v * v);
        // The level's weight (the CPU's level_weight): the blend below the
        // band's inner edge, up to the reach or less the blend below the
        // outer edge (the next band's rise); a set off the footprint holds
        // the angles on its own side only.
        let lo = msps[pb].row_e_lo;
        let hi = msps[pb].row_e_hi;
        let rise = ramp(theta, msps[pb].blend_start * lo, lo);
        let band = select(rise - ramp(theta, msps[pb].blend_start * hi, hi), rise * select(0.0, 1.0, theta <= hi), msps[pb].row_last != 0u);
        let side = msps[pb].dir[d].z;
        let w = select(band, 0.0, side != 0.0 && side * sj <= 0.0);
        if w > 0.0 {
            let z = rows_spectrum[idx];
            e = w * dot(z, z) * msps[pb].c_rows / sinc4(msps[pb].pi_over_m * sj);
        }
    }
    energy_rows[idx] = e;
}

// What level 0 adds at drawn offset (x, y).
fn gather_level0(x: f32, y: f32) -> f32 {
    let n0 = i32(msps[pb].n0);
    let h0 = f32(n0 / 2);
    let g = msps[pb].g0;
    let y_lo = i32(ceil(max((y - 1.0) / g, -h0)));
    let y_hi = i32(floor(min((y + 1.0) / g, h0 - 1.0)));
    let x_lo = i32(ceil(max((x - 1.0) / g, -h0)));
    let x_hi = i32(floor(min((x + 1.0) / g, h0 - 1.0)));
    var sum = 0.0;
    for (var my = y_lo; my <= y_hi; my++) {
        let wy = 1.0 - abs(f32(my) * g - y);
        if wy <= 0.0 {
            continue;
        }
        let row = u32((my + n0) % n0) * msps[pb].n0;
        for (var mx = x_lo; mx <= x_hi; mx++) {
            let wx = 1.0 - abs(f32(mx) * g - x);
            if wx > 0.0 {
                sum += energy0[pb * msps[pb].n0 * msps[pb].n0 + row + u32((mx + n0) % n0)] * wy * wx;
            }
        }
    }
    return sum;
}

// What direction d's rows add at drawn offset (x, y): for each row
// frequency, the column frequencies whose splat lands within one sample
// in x and in y.
fn gather_rows(d: u32, x: f32, y: f32) -> f32 {
    let a = msps[pb].dir[d].x;
    let b = msps[pb].dir[d].y;
    let k = i32(msps[pb].k);
    let m = i32(msps[pb].m);
    let half_k = k / 2;
    if abs(x * b + y * a) > f32(k - half_k) * msps[pb].tau + 2.0 {
        return 0.0;
    }
    let edge = min(msps[pb].edge_column, f32(m / 2 - 1));
    var sum = 0.0;
    for (var si = half_k - k; si < half_k; si++) {
        let tt = f32(si) * msps[pb].tau;
        var lo = -edge;
        var hi = edge;
        if abs(a) > 1e-6 {
            let p = (x - tt * b - 1.0) / (msps[pb].rho * a);
            let q = (x - tt * b + 1.0) / (msps[pb].rho * a);
            lo = max(lo, min(p, q));
            hi = min(hi, max(p, q));
        }
        if abs(b) > 1e-6 {
            let p = (tt * a - y - 1.0) / (msps[pb].rho * b);
            let q = (tt * a - y + 1.0) / (msps[pb].rho * b);
            lo = max(lo, min(p, q));
            hi = min(hi, max(p, q));
        }
        if lo > hi {
            continue;
        }
        let base = ((pb * msps[pb].dirs + d) * msps[pb].k + u32((si + k) % k)) * msps[pb].m;
        for (var sj = i32(ceil(lo)); sj <= i32(floor(hi)); sj++) {
            let tr = f32(sj) * msps[pb].rho;
            let px = tr * a + tt * b;
            let py = tt * a - tr * b;
            let w = max(0.0, 1.0 - abs(px - x)) * max(0.0, 1.0 - abs(py - y));
            if w > 0.0 {
                sum += energy_rows[base + u32((sj + m) % m)] * w;
            }
        }
    }
    return sum;
}

// `start` plus what every set of rows of this invocation's group adds at
// drawn offset (x, y), added in the sets' order.
fn gather_all_rows(start: f32, x: f32, y: f32) -> f32 {
    var sum = start;
    for (var d = 0u; d < msps[pb].dirs; d++) {
        sum += gather_rows(d, x, y);
    }
    return sum;
}

// The drawn sample's offset from the centre and whether it takes glare:
// nothing beyond the reach, and the centre sample is the core's.
fn drawn_offset(id: vec3<u32>) -> vec3<i32> {
    let c = i32(msps[pb].out_n / 2u);
    let ix = i32(id.x) - c;
    let iy = i32(id.y) - c;
    let r2 = ix * ix + iy * iy;
    return vec3<i32>(ix, iy, select(0, 1, r2 > 0 && r2 <= c * c));
}

@compute @workgroup_size(16, 16)
fn ms_gather(@builtin(global_invocation_id) id: vec3<u32>) {
    pb = id.z;
    let n = msps[pb].out_n;
    if id.x >= n || id.y >= n {
        return;
    }
    let o = drawn_offset(id);
    var sum = 0.0;
    if o.z != 0 {
        let x = f32(o.x);
        let y = f32(o.y);
        if max(abs(x), abs(y)) <= msps[pb].e0 + 1.0 {
            sum += gather_level0(x, y);
        }
        sum = gather_all_rows(sum, x, y);
        if msps[pb].airy_tail != 0u {
            let theta = sqrt(f32(o.x * o.x + o.y * o.y));
            let mean = vec2<f32>(stats[st()], stats[st() + 1u]);
            let w = ramp(theta, msps[pb].blend_start * msps[pb].e0, msps[pb].e0);
            sum += w * dot(mean, mean) * msps[pb].airy_at_one / (theta * theta * theta);
        }
    }
    glass[pb * n * n + id.y * n + id.x] = sum;
}

// A further row group's share added to the drawn grid (the first group's
// is gathered with level 0 by ms_gather).
@compute @workgroup_size(16, 16)
fn ms_gather_rows(@builtin(global_invocation_id) id: vec3<u32>) {
    pb = id.z;
    let n = msps[pb].out_n;
    if id.x >= n || id.y >= n {
        return;
    }
    let o = drawn_offset(id);
    if o.z != 0 {
        glass[pb * n * n + id.y * n + id.x] += gather_all_rows(0.0, f32(o.x), f32(o.y));
    }
}

@compute @workgroup_size(256)
fn ms_sums(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    pb = wid.z;
    let n = msps[pb].out_n;
    let c = f32(n / 2u);
    let centre = (n / 2u) * n + n / 2u;
    let base = pb * n * n;
    var acc = vec4<f32>(0.0);
    for (var i = li; i < n * n; i += 256u) {
        let v = glass[base + i];
        acc.x += v;
        acc.y = max(acc.y, v);
        let r = length(vec2<f32>(f32(i % n) - c, f32(i / n) - c)) / c;
        if r >= 0.9 && r <= 1.0 {
            acc.z = max(acc.z, v);
        }
        if i != centre {
            if msps[pb].wavelengths == 0u {
                acc.w = max(acc.w, view[base + i]);
            } else {
                let r = 3u * (base + i);
                acc.w = max(acc.w, max(rgb_view[r], max(rgb_view[r + 1u], rgb_view[r + 2u])));
            }
        }
    }
    red[li] = acc;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if li < s {
            let o = red[li + s];
            red[li] = vec4<f32>(red[li].x + o.x, max(red[li].yzw, o.yzw));
        }
        workgroupBarrier();
    }
    if li == 0u {
        let a = red[0];
        let glare = a.x * msps[pb].omega;
        let s = st();
        let transmitted = stats[s + 2u] / stats[s + 3u];
        stats[s + 4u] = glare;
        stats[s + 5u] = max(transmitted - glare, 0.0);
        stats[s + 6u] = select(0.0, a.z / a.y, a.y > 0.0);
        stats[s + 7u] = transmitted;
        stats[s + 8u] = a.y;
        stats[s + 9u] = a.w;
    }
}

// In colour: the far field at each wavelength is the base one shrunk by
// s = base/λ about the centre, its density × s² (the optics crate's
// spectral::rescale: output sample k reads the base grid bilinearly at
// c + (k − c)·s on each axis, 0 outside), weighted into X, Y, Z.
fn glass_at(x: f32, y: f32) -> f32 {
    let n = f32(msps[pb].out_n);
    if x < 0.0 || y < 0.0 || x >= n || y >= n {
        return 0.0;
    }
    return glass[(pb * msps[pb].out_n + u32(y)) * msps[pb].out_n + u32(x)];
}

// One axis's read position c + (k − c)·s as a whole sample and a fraction:
// s goes as a part whose products with every index are exact in f32 and a
// small remainder, so that the fraction keeps f32's precision at the grid's
// edge (a plain f32 s would move the read by up to 1e-5 of a sample there,
// 1e-5 of the peak where the glare is steep).
fn rescaled_position(k: u32, s_hi: f32, s_lo: f32) -> vec2<f32> {
    let d = f32(k) - f32(msps[pb].out_n / 2u);
    let exact = d * s_hi;
    let whole = floor(exact);
    var f = (exact - whole) + d * s_lo;
    let carry = floor(f);
    f -= carry;
    return vec2<f32>(f32(msps[pb].out_n / 2u) + whole + carry, f);
}

@compute @workgroup_size(16, 16)
fn ms_rescale(@builtin(global_invocation_id) id: vec3<u32>) {
    pb = id.z;
    let n = msps[pb].out_n;
    if id.x >= n || id.y >= n {
        return;
    }
    var acc = vec3<f32>(0.0);
    for (var w = 0u; w < msps[pb].wavelengths; w++) {
        // Per wavelength: (s_hi, s_lo, s, 0), then its X, Y, Z weights.
        let at = msps[pb].lambda_base + 2u * w;
        let l = lambdas[at];
        let weights = lambdas[at + 1u].xyz;
        let py = rescaled_position(id.y, l.x, l.y);
        let px = rescaled_position(id.x, l.x, l.y);
        let y0 = py.x;
        let fy = py.y;
        let x0 = px.x;
        let fx = px.y;
        let s = l.z;
        let v = ((glass_at(x0, y0) * (1.0 - fx) + glass_at(x0 + 1.0, y0) * fx) * (1.0 - fy)
            + (glass_at(x0, y0 + 1.0) * (1.0 - fx) + glass_at(x0 + 1.0, y0 + 1.0) * fx) * fy) * s * s;
        acc += weights * v;
    }
    xyz_glass[pb * n * n + id.y * n + id.x] = vec4<f32>(acc, 0.0);
}

// The glass sample's glare: its density, or its X, Y, Z in colour (i
// counts from this PSF's first sample).
fn glass_value(i: u32) -> vec3<f32> {
    let at = pb * msps[pb].out_n * msps[pb].out_n + i;
    if msps[pb].wavelengths == 0u {
        return vec3<f32>(glass[at]);
    }
    return xyz_glass[at].xyz;
}

// The glare seen through the raked glass (the optics crate's
// glass::oblique::foreshorten_glare): each glass sample's light splatted
// where the stretch along the plane of incidence takes it, gathered here
// from the glass samples within the inverse map of a ±1-sample box.
// Straight through the glass (cos θᵢ = 1, azimuth 0) each sample maps onto
// itself with weight exactly 1. In colour the result is turned into linear
// Rec.709 (the optics crate's spectral::cie::xyz_to_linear_rec709).
@compute @workgroup_size(16, 16)
fn ms_foreshorten(@builtin(global_invocation_id) id: vec3<u32>) {
    pb = id.z;
    let n = i32(msps[pb].out_n);
    if i32(id.x) >= n || i32(id.y) >= n {
        return;
    }
    let c = f32(n / 2);
    let ca = msps[pb].cos_az;
    let sa = msps[pb].sin_az;
    let s = msps[pb].squash;
    let ox = f32(id.x) - c;
    let oy = f32(id.y) - c;
    let a1 = ox * ca + oy * sa;
    let b1 = (-ox * sa + oy * ca) / s;
    let gx = a1 * ca - b1 * sa + c;
    let gy = a1 * sa + b1 * ca + c;
    // The inverse map R·diag(1, 1/s)·Rᵀ's row sums bound the box.
    let off = abs(ca * sa * (1.0 - 1.0 / s));
    let hx = ca * ca + sa * sa / s + off;
    let hy = sa * sa + ca * ca / s + off;
    let x_lo = max(i32(floor(gx - hx)), 0);
    let x_hi = min(i32(ceil(gx + hx)), n - 1);
    let y_lo = max(i32(floor(gy - hy)), 0);
    let y_hi = min(i32(ceil(gy + hy)), n - 1);
    var sum = vec3<f32>(0.0);
    for (var y = y_lo; y <= y_hi; y++) {
        for (var x = x_lo; x <= x_hi; x++) {
            let d = glass_value(u32(y * n + x));
            if all(d == vec3<f32>(0.0)) {
                continue;
            }
            let px = f32(x) - c;
            let py = f32(y) - c;
            let a = px * ca + py * sa;
            let b = (-px * sa + py * ca) * s;
            let vx = a * ca - b * sa;
            let vy = a * sa + b * ca;
            sum += d * (max(0.0, 1.0 - abs(vx - ox)) * max(0.0, 1.0 - abs(vy - oy)));
        }
    }
    let i = pb * u32(n * n) + u32(id.y) * u32(n) + u32(id.x);
    var v = sum * (s * s);
    // The eye's own glare (CIE 146) from 0.1° to the reach, of the light
    // the pupil passes, in the source's colour (the plugin's multi-scale
    // job on the CPU adds the same term here, on the view's grid).
    let r2 = u32((i32(id.x) - n / 2) * (i32(id.x) - n / 2) + (i32(id.y) - n / 2) * (i32(id.y) - n / 2));
    if msps[pb].eye != 0u && r2 >= msps[pb].eye_min_r2 && r2 <= u32((n / 2) * (n / 2)) {
        let t = sqrt(f32(r2)) * msps[pb].view_pitch_deg;
        let p = msps[pb].eye_pigment;
        let psf = 10.0 / (t * t * t) + (5.0 / (t * t) + 0.1 * p / t) * msps[pb].eye_age + 0.0025 * p;
        v += psf * (stats[st() + 2u] / stats[st() + 3u]) * msps[pb].source_xyz;
    }
    if msps[pb].wavelengths == 0u {
        view[i] = v.x;
        return;
    }
    view[i] = v.y;
    rgb_view[3u * i] = 3.2404542 * v.x - 1.5371385 * v.y - 0.4985314 * v.z;
    rgb_view[3u * i + 1u] = -0.969266 * v.x + 1.8760108 * v.y + 0.041556 * v.z;
    rgb_view[3u * i + 2u] = 0.0556434 * v.x - 0.2040259 * v.y + 1.0572252 * v.z;
}
