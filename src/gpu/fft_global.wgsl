// One radix-2 Stockham stage over every line at once, in global memory:
// the path for N beyond the workgroup-memory kernel of fft.wgsl (N > 1024).
// Same butterfly (E. Bainville, "OpenCL Fast Fourier Transform", radix-2:
// k = j & (p − 1), y[2j − k] = x0 + w·x1, y[2j − k + p] = x0 − w·x1),
// ping-ponging between two buffers for log2(N) dispatches per direction;
// twiddles from the f64 table (fft.rs); StageParams in common.wgsl, never WGSL's sin/cos.

@group(0) @binding(0) var<storage, read> src: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read_write> dst: array<vec2<f32>>;
// exp(−2πi·m/N) for m in 0 … N/2 − 1.
@group(0) @binding(2) var<storage, read> twiddles: array<vec2<f32>>;
@group(0) @binding(3) var<uniform> stage: StageParams;

// x: butterfly j of the line (N/2 per line), y: the line, z: the transform.
@compute @workgroup_size(256)
fn stockham_stage(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = stage.n;
    let half = n / 2u;
    let j = id.x;
    if j >= half || id.y >= n {
        return;
    }
    let base = id.z * stage.batch_stride + id.y * stage.line_stride;
    let es = stage.elem_stride;
    let p = stage.p;
    let k = j & (p - 1u);
    let a0 = src[base + j * es];
    let b = cmul(src[base + (j + half) * es], twiddles[k * (n / (2u * p))]);
    let o = (j << 1u) - k;
    dst[base + o * es] = a0 + b;
    dst[base + (o + p) * es] = a0 - b;
}
