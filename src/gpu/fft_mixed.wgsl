// One mixed-radix Stockham stage over every line at once, in global
// memory: the FFT of lines whose length has no prime factor but 2, 3 and 5
// (the multi-scale PSF's streak rows, 4608 or 7200 samples long, which no
// power-of-two plan holds). The stage is N. K. Govindaraju et al., "High
// performance discrete Fourier transforms on graphics processors", SC 2008,
// §3 (their FftIteration): butterfly j reads x[j + t·N/R] for t < R, turns
// each by exp(−2πi·t·(j mod S)/(S·R)) (S the product of the earlier
// radices), takes their R-point DFT and writes it to
// y[(j div S)·S·R + (j mod S) + t·S]. Output in natural order after the
// last stage. Forward transform, unnormalised, as rustfft's; twiddles from
// the f64 table of fft_mixed.rs, never WGSL's sin/cos (only promised to an
// absolute 2^-11).

@group(0) @binding(0) var<storage, read> src: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read_write> dst: array<vec2<f32>>;
// exp(−2πi·m/N) for m in 0 … N − 1.
@group(0) @binding(2) var<storage, read> twiddles: array<vec2<f32>>;
@group(0) @binding(3) var<uniform> stage: MixedStage;

// cos and sin of 2π/3, 2π/5 and 4π/5, to f32's precision.
const C3: f32 = -0.5;
const S3: f32 = 0.8660254037844386;
const C5A: f32 = 0.30901699437494745;
const S5A: f32 = 0.9510565162951535;
const C5B: f32 = -0.8090169943749475;
const S5B: f32 = 0.5877852522924731;

// x: butterfly j of the line (N/R per line), y: the line, z: the batch.
@compute @workgroup_size(64)
fn mixed_stage(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = stage.n;
    let r = stage.radix;
    let q = n / r;
    let j = id.x;
    if j >= q || id.y >= stage.lines || id.z >= stage.batches {
        return;
    }
    let base = id.z * stage.batch_stride + id.y * stage.line_stride;
    let es = stage.elem_stride;
    let s = stage.span;
    let k = j % s;
    // exp(−2πi·t·k/(S·R)) is table entry t·k·N/(S·R) < N.
    let step = k * (n / (s * r));
    var v: array<vec2<f32>, 5>;
    for (var t = 0u; t < r; t++) {
        let x = src[base + (j + t * q) * es];
        v[t] = select(cmul(x, twiddles[t * step]), x, t == 0u);
    }
    var y: array<vec2<f32>, 5>;
    switch r {
        case 2u: {
            y[0] = v[0] + v[1];
            y[1] = v[0] - v[1];
        }
        case 3u: {
            // y1,2 = v0 + C3·(v1 + v2) ∓ i·S3·(v1 − v2).
            let sum = v[1] + v[2];
            let dif = mul_i(v[1] - v[2]) * S3;
            let mid = v[0] + C3 * sum;
            y[0] = v[0] + sum;
            y[1] = mid - dif;
            y[2] = mid + dif;
        }
        case 4u: {
            let a = v[0] + v[2];
            let b = v[0] - v[2];
            let c = v[1] + v[3];
            let d = mul_i(v[1] - v[3]);
            y[0] = a + c;
            y[1] = b - d;
            y[2] = a - c;
            y[3] = b + d;
        }
        default: {
            // Radix 5 (A. Winograd's grouping of the conjugate pairs).
            let s14 = v[1] + v[4];
            let d14 = mul_i(v[1] - v[4]);
            let s23 = v[2] + v[3];
            let d23 = mul_i(v[2] - v[3]);
            let m1 = v[0] + C5A * s14 + C5B * s23;
            let m2 = v[0] + C5B * s14 + C5A * s23;
            let n1 = S5A * d14 + S5B * d23;
            let n2 = S5B * d14 - S5A * d23;
            y[0] = v[0] + s14 + s23;
            y[1] = m1 - n1;
            y[4] = m1 + n1;
            y[2] = m2 - n2;
            y[3] = m2 + n2;
        }
    }
    let d = (j / s) * s * r + k;
    for (var t = 0u; t < r; t++) {
        dst[base + (d + t * s) * es] = y[t];
    }
}
