//! How much residue each wiper has left at a glass point, as a sweep
//! changes it: what lets a source's latest measured edge judge its reach
//! after a sweep without a new measurement.
//!
//! The wiper model's residue is `ρ_w = δ_w(r)·A_w(s)`: the blade's radial
//! profile `δ_w` (fixed while the blade is) times the deposit accumulated
//! along the arc, `A_w` (`WiperSystem::accumulation`), the only factor a
//! sweep changes. Under one blade the transmittance is `1 − ρ_w` (the
//! glare's patches have no phase film), so with the mean field removed the
//! glare is `A_w²·|F{δ_w − mean}|²`: at a glass point the streaks'
//! brightness scales as `A_w²` while their shape stays, exactly where
//! `A_w` is constant over the patch (it varies along the arc with the
//! blade's chatter only), and to second order where two blades' residue
//! overlaps (`Π(1 − ρ_w)`). On the built-in glass, the multi-scale PSF's
//! brightest sample in the outer tenth of its reach after each of 13 sweeps
//! at five points followed `(A_new / A_old)²` within 1.5 %, for factors
//! from 0.84 to 2.5 (the optics crate's `tests/multiscale.rs` checks it).
//! Where a wiper's residue appears (clean glass streaked) or the wipers'
//! shares change, the streaks' directions weigh differently and the edge
//! is measured again.

use bevy::math::Vec2;
use windshield_optics::wiper::WiperSystem;

/// Wipers whose accumulations a [`SweepResidue`] holds; a system with more
/// is measured again after every sweep.
const MAX_WIPERS: usize = 4;

/// Two wipers' deposits count as changed alike when their factors agree
/// this closely (relative).
const SAME_FACTOR: f32 = 0.05;

/// Each wiper's accumulated deposit `A_w` at a glass point (0 where its
/// blade does not reach), or unknown for a system of more than
/// [`MAX_WIPERS`] wipers.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct SweepResidue {
    deposit: [f32; MAX_WIPERS],
    known: bool,
}

impl SweepResidue {
    /// The accumulations of `wipers` at glass point `glass_uv_m` (metres).
    pub fn at(wipers: &WiperSystem, glass_uv_m: Vec2) -> Self {
        let all = wipers.wipers();
        if all.len() > MAX_WIPERS {
            return Self::default();
        }
        let p = [glass_uv_m.x as f64, glass_uv_m.y as f64];
        let mut deposit = [0.0f32; MAX_WIPERS];
        for (w, (d, wiper)) in deposit.iter_mut().zip(all).enumerate() {
            let (r, frac) = wiper.arm.polar(p);
            let inner = wiper.arm.blade_inner_m;
            // Accumulation is zero outside the sweep (fractions 0 to 1).
            if (inner..=inner + wiper.arm.blade_length_m).contains(&r) {
                *d = wipers.accumulation(w, frac) as f32;
            }
        }
        Self { deposit, known: deposit.iter().all(|d| d.is_finite()) }
    }

    /// The factor by which glare measured with `self` scales to `now`:
    /// `(A_now / A_then)²` when every wiper that has residue at either time
    /// had it at both and their factors agree within 5 %; 1 where neither
    /// has any; `None` otherwise (measure again).
    pub fn glare_factor(&self, now: &SweepResidue) -> Option<f32> {
        if !(self.known && now.known) {
            return None;
        }
        let mut factor: Option<f32> = None;
        for (&then, &now) in self.deposit.iter().zip(&now.deposit) {
            match (then > 0.0, now > 0.0) {
                (false, false) => continue,
                (true, true) => {}
                // A residue that appeared, or went with another's staying.
                _ => return None,
            }
            let f = (now / then).powi(2);
            match factor {
                Some(g) if (f - g).abs() > SAME_FACTOR * g.max(f) => return None,
                Some(_) => {}
                None => factor = Some(f),
            }
        }
        Some(factor.unwrap_or(1.0))
    }
}

#[cfg(test)]
impl SweepResidue {
    /// Every wiper's deposit times `factor`, as a sweep that scaled them.
    pub fn scale_for_test(&mut self, factor: f32) {
        for d in &mut self.deposit {
            *d *= factor;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deposits(d: [f32; MAX_WIPERS]) -> SweepResidue {
        SweepResidue { deposit: d, known: true }
    }

    #[test]
    fn a_sweep_scales_the_glare_as_the_deposit_squared() {
        let then = deposits([0.2, 0.0, 0.0, 0.0]);
        let f = then.glare_factor(&deposits([0.3, 0.0, 0.0, 0.0])).unwrap();
        assert!((f - 2.25).abs() < 1e-6, "{f}");
        // Two wipers changed alike: one factor.
        let f = deposits([0.2, 0.1, 0.0, 0.0]).glare_factor(&deposits([0.1, 0.0502, 0.0, 0.0])).unwrap();
        assert!((f - 0.25).abs() < 0.01, "{f}");
        // Clean glass stays clean.
        assert_eq!(deposits([0.0; 4]).glare_factor(&deposits([0.0; 4])), Some(1.0));
    }

    #[test]
    fn new_residue_or_a_changed_mix_is_measured_again() {
        // Clean glass streaked by a first sweep.
        assert_eq!(deposits([0.0; 4]).glare_factor(&deposits([0.1, 0.0, 0.0, 0.0])), None);
        // A second wiper's residue appeared.
        assert_eq!(deposits([0.1, 0.0, 0.0, 0.0]).glare_factor(&deposits([0.1, 0.1, 0.0, 0.0])), None);
        // One wiper's residue went while the other's stayed.
        assert_eq!(deposits([0.1, 0.1, 0.0, 0.0]).glare_factor(&deposits([0.1, 0.0, 0.0, 0.0])), None);
        // Both stayed, in other shares.
        assert_eq!(deposits([0.1, 0.1, 0.0, 0.0]).glare_factor(&deposits([0.2, 0.1, 0.0, 0.0])), None);
        // A system of more wipers than are held.
        assert_eq!(SweepResidue::default().glare_factor(&deposits([0.1, 0.0, 0.0, 0.0])), None);
    }

    /// The built-in glass: inside the driver's blade, its accumulation;
    /// outside every blade, none.
    #[test]
    fn deposits_are_read_where_a_blade_reaches() {
        let glass = WiperSystem::night_after_rain(24301);
        let c = glass.default_patch_center_m();
        let at = SweepResidue::at(&glass, Vec2::new(c[0] as f32, c[1] as f32));
        assert!(at.known && at.deposit.iter().any(|d| *d > 0.0), "{at:?}");
        let far = SweepResidue::at(&glass, Vec2::new(-5.0, -5.0));
        assert!(far.known && far.deposit.iter().all(|d| *d == 0.0), "{far:?}");
    }
}
