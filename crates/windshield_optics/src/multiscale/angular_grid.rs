//! The output grid's arithmetic shared by every level: the weights that
//! join the levels, signed DFT indices, bilinear splats and the reach's
//! clearing.

/// Width of the blend between two levels, as the inner angle over the outer.
pub const BLEND_START: f64 = 0.7;

/// Smoothstep from 0 at `a` to 1 at `b`.
fn ramp(theta: f64, a: f64, b: f64) -> f64 {
    if theta <= a {
        0.0
    } else if theta >= b {
        1.0
    } else {
        let t = (theta - a) / (b - a);
        t * t * (3.0 - 2.0 * t)
    }
}

/// The weight of level `l` at |θ| = `theta`: the blend below its inner
/// edge less the blend below its outer one (the next level's rise), and
/// the last level's up to the reach. The weights of all levels telescope to
/// one at every angle inside the reach, also where a level's band is
/// narrower than its blends (edges less than 1/[`BLEND_START`] apart, which
/// `MultiScale::level_edges_rad` gives for some reaches): the product
/// rise × (1 − fall) it equals where the blends do not overlap summed to
/// more than one there.
pub(super) fn level_weight(edges: &[f64], l: usize, theta: f64) -> f64 {
    let rise = if l == 0 { 1.0 } else { ramp(theta, BLEND_START * edges[l - 1], edges[l - 1]) };
    if l + 1 == edges.len() {
        rise * f64::from(theta <= edges[l])
    } else {
        rise - ramp(theta, BLEND_START * edges[l], edges[l])
    }
}

/// Signed DFT frequency index of natural-order index `k`.
pub(super) fn signed(k: usize, n: usize) -> f64 {
    if k < n / 2 { k as f64 } else { k as f64 - n as f64 }
}

/// Zeroes every sample of the `n`² grid (pitch `pitch_rad`, centred at
/// ⌊n/2⌋) whose angle exceeds `reach_rad`. Along a row the test grows with
/// the distance from the centre column, so the samples it clears are the
/// row's two ends, found by bisection with the very test each sample would
/// get (a test per sample took a tenth of the interactive PSF).
pub(super) fn clear_beyond_reach(out: &mut [f64], n: usize, pitch_rad: f64, reach_rad: f64) {
    let (c, oc) = (n / 2, (n / 2) as f64);
    for (i, row) in out.chunks_exact_mut(n).enumerate() {
        let ty = i as f64 - oc;
        let beyond = |j: usize| {
            let tx = j as f64 - oc;
            (ty * ty + tx * tx).sqrt() * pitch_rad > reach_rad
        };
        row[first_where(c, n, beyond)..].fill(0.0);
        row[..c + 1 - first_where(1, c + 1, |d| beyond(c - d))].fill(0.0);
    }
}

/// The first index of `lo..hi` where `pred` holds, `hi` if none, for a
/// `pred` that holds from some index on.
fn first_where(mut lo: usize, mut hi: usize, pred: impl Fn(usize) -> bool) -> usize {
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if pred(mid) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    lo
}

/// Adds `value` at fractional index (row, col), split bilinearly.
pub(super) fn splat(out: &mut [f64], n: usize, (fy, fx): (f64, f64), value: f64) {
    let (y0, x0) = (fy.floor(), fx.floor());
    let (wy, wx) = (fy - y0, fx - x0);
    for (dy, wy) in [(0, 1.0 - wy), (1, wy)] {
        for (dx, wx) in [(0, 1.0 - wx), (1, wx)] {
            let (y, x) = (y0 as isize + dy, x0 as isize + dx);
            if y >= 0 && x >= 0 && (y as usize) < n && (x as usize) < n {
                out[y as usize * n + x as usize] += value * wy * wx;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The levels' weights are each in [0, 1] and sum to one at every angle
    /// inside the reach, for edges far apart, a level narrower than its
    /// blends (ratios 1.2 and 1.3 < 1/0.7), and level 0 alone.
    #[test]
    fn level_weights_sum_to_one_inside_the_reach() {
        for edges in [vec![1.0, 2.0, 4.0, 8.0], vec![1.0, 1.2, 1.44, 1.728], vec![1.0, 1.3, 5.0], vec![3.0]] {
            let reach = *edges.last().unwrap();
            for k in 1..=20_000 {
                let theta = reach * k as f64 / 20_000.0;
                let w: Vec<f64> = (0..edges.len()).map(|l| level_weight(&edges, l, theta)).collect();
                assert!(w.iter().all(|w| (0.0..=1.0).contains(w)), "edges {edges:?}, θ {theta}: {w:?}");
                let sum: f64 = w.iter().sum();
                assert!((sum - 1.0).abs() < 1e-12, "edges {edges:?}, θ {theta}: the weights sum to {sum}");
            }
            assert_eq!((0..edges.len()).map(|l| level_weight(&edges, l, 1.01 * reach)).sum::<f64>(), 0.0);
        }
    }

    /// The bisection clears exactly the samples the per-sample test would:
    /// odd and even sides, reaches on a sample's own angle (the boundary),
    /// inside one sample and beyond the corners.
    #[test]
    fn clearing_beyond_the_reach_matches_the_test_of_every_sample() {
        for n in [2usize, 3, 8, 33, 64, 256] {
            let pitch = 1.3e-3;
            let oc = (n / 2) as f64;
            let on_sample = (3.0f64 * 3.0 + 4.0 * 4.0).sqrt() * pitch;
            for reach in [0.0, 0.4 * pitch, on_sample, 0.37 * n as f64 * pitch, 10.0 * n as f64 * pitch] {
                let mut got = vec![1.0; n * n];
                clear_beyond_reach(&mut got, n, pitch, reach);
                for (k, v) in got.iter().enumerate() {
                    let (ty, tx) = ((k / n) as f64 - oc, (k % n) as f64 - oc);
                    let want = if (ty * ty + tx * tx).sqrt() * pitch > reach { 0.0 } else { 1.0 };
                    assert_eq!(*v, want, "n = {n}, reach = {reach:e}, sample {k}");
                }
            }
        }
    }
}
