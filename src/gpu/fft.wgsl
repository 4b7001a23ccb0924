// Radix-2 Stockham FFT of one line per workgroup, in workgroup memory
// (E. Bainville, "OpenCL Fast Fourier Transform", radix-2 kernel: thread i,
// k = i & (p − 1), y[2i − k] = x0 + w·x1, y[2i − k + p] = x0 − w·x1, output
// in natural order after log2(N) passes). Twiddles come from a table
// computed in f64 on the CPU: WGSL's sin/cos are only promised to an
// absolute 2^-11 (the WGSL specification's accuracy table), which would
// cost three decades of accuracy.
// FftParams (common.wgsl) picks rows or columns. N is a power of two, 2 … 1024.

@group(0) @binding(0) var<storage, read_write> data: array<vec2<f32>>;
// exp(−2πi·m/N) for m in 0 … N/2 − 1.
@group(0) @binding(1) var<storage, read> twiddles: array<vec2<f32>>;
@group(0) @binding(2) var<uniform> params: FftParams;

const WORKGROUP_SIZE: u32 = 256u;
const MAX_N: u32 = 1024u;

var<workgroup> ping: array<vec2<f32>, MAX_N>;
var<workgroup> pong: array<vec2<f32>, MAX_N>;

@compute @workgroup_size(256)
fn fft_lines(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    let n = params.n;
    let half = n / 2u;
    let base = wg.y * params.batch_stride + wg.x * params.line_stride;
    for (var i = li; i < n; i += WORKGROUP_SIZE) {
        ping[i] = data[base + i * params.elem_stride];
    }
    workgroupBarrier();
    var p = 1u;
    var from_ping = true;
    for (var s = 0u; s < params.log2_n; s += 1u) {
        for (var j = li; j < half; j += WORKGROUP_SIZE) {
            let k = j & (p - 1u);
            var a0: vec2<f32>;
            var a1: vec2<f32>;
            if from_ping {
                a0 = ping[j];
                a1 = ping[j + half];
            } else {
                a0 = pong[j];
                a1 = pong[j + half];
            }
            var w = twiddles[k * (n / (2u * p))];
            if params.inverse == 1u {
                w.y = -w.y;
            }
            let b = cmul(a1, w);
            let o = (j << 1u) - k;
            if from_ping {
                pong[o] = a0 + b;
                pong[o + p] = a0 - b;
            } else {
                ping[o] = a0 + b;
                ping[o + p] = a0 - b;
            }
        }
        workgroupBarrier();
        from_ping = !from_ping;
        p = p << 1u;
    }
    for (var i = li; i < n; i += WORKGROUP_SIZE) {
        var v: vec2<f32>;
        if from_ping {
            v = ping[i];
        } else {
            v = pong[i];
        }
        data[base + i * params.elem_stride] = v;
    }
}
