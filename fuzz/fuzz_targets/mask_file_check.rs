//! What the `mask_file` fuzz target checks for one input, shared with the
//! corpus replay test (`crates/windshield_optics/tests/fuzz_corpus.rs`), so
//! that every saved input is re-checked by `cargo test`. The first byte
//! picks the format. Any panic is a bug: bad input must come back as an
//! error value.

use windshield_optics::{Field, Grid, Method, Propagation, Propagator, io};

/// Runs one input; panics on a bug.
pub fn check(data: &[u8]) {
    let Some((&kind, bytes)) = data.split_first() else { return };
    match kind % 3 {
        0 | 1 => {
            let ext = if kind % 3 == 0 { "npy" } else { "png" };
            let Ok((n, samples)) = io::read_mask(bytes, ext, "fuzz") else { return };
            let Ok(grid) = Grid::try_new(n, 1e-5) else { return };
            let Ok(mask) = Field::try_transmittance(grid, samples) else { return };
            if n <= 64 {
                let prop = Propagation::try_new(550e-9, 1.0).expect("valid constants");
                let mut p = Propagator::<f64>::new(n).expect("n validated");
                for m in [Method::Auto, Method::Fraunhofer] {
                    let psf = p.psf(&mask, prop, m).expect("a validated mask propagates");
                    assert!(psf.intensity.iter().all(|v| v.is_finite() && *v >= 0.0));
                }
            }
        }
        _ => {
            let text = String::from_utf8_lossy(bytes);
            if let Ok(s) = io::parse_spectrum_csv(&text, "fuzz") {
                for nm in [200.0, 380.0, 555.0, 780.0, 2500.0] {
                    assert!(s.power(nm * 1e-9).is_finite());
                }
            }
        }
    }
}
