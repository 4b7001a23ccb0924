//! How a wiper moves: modes, the stroke profile, the stroke history.
//!
//! Speeds follow FMVSS No. 104 S4.1.1 (US federal standard for windshield
//! wiping): at least two speeds, the high one ≥ 45 cycles/min, the low one
//! 20–55 cycles/min and ≥ 15 cycles/min below the high one. Here low = 40,
//! high = 65 cycles/min. A cycle is an outward and a return stroke.
//!
//! The crank-and-linkage drive of a wiper moves the blade close to simple
//! harmonic motion, so a stroke follows `u(τ) = (1 − cos πτ)/2` (`τ`: the
//! stroke's phase in [0, 1], `u`: the fraction of the sweep angle): the
//! angular velocity is zero at both reversals and largest mid-sweep, not the
//! constant speed of a sawtooth.

/// Cycles per minute on the low setting.
pub const LOW_CYCLES_PER_MIN: f64 = 40.0;
/// Cycles per minute on the high setting.
pub const HIGH_CYCLES_PER_MIN: f64 = 65.0;

/// The wiper switch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WiperMode {
    /// Parked (a running cycle is finished first, as a real motor does).
    Off,
    /// One low-speed cycle, then a pause of `pause_s` seconds (1–30 s).
    Intermittent {
        /// Pause between cycles, seconds.
        pause_s: f64,
    },
    /// Continuous at [`LOW_CYCLES_PER_MIN`].
    Low,
    /// Continuous at [`HIGH_CYCLES_PER_MIN`].
    High,
}

impl WiperMode {
    /// Duration of one stroke (half a cycle), seconds; `None` when off.
    pub fn stroke_s(self) -> Option<f64> {
        match self {
            Self::Off => None,
            Self::Intermittent { .. } | Self::Low => Some(30.0 / LOW_CYCLES_PER_MIN),
            Self::High => Some(30.0 / HIGH_CYCLES_PER_MIN),
        }
    }

    /// Checks the pause of the intermittent mode (1–30 s).
    pub fn validate(self) -> Result<Self, crate::OpticsError> {
        if let Self::Intermittent { pause_s } = self {
            crate::error::in_range("pause_s", pause_s, 1.0, 30.0, "between 1 and 30 seconds")?;
        }
        Ok(self)
    }
}

/// Fraction of the sweep `u ∈ [0, 1]` (0 = parked) at stroke phase `tau`.
#[inline]
pub fn sweep_fraction(tau: f64, outward: bool) -> f64 {
    let tau = tau.clamp(0.0, 1.0);
    let out = 0.5 * (1.0 - (std::f64::consts::PI * tau).cos());
    if outward { out } else { 1.0 - out }
}

/// One stroke of the blades across the glass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stroke {
    /// Running number since the system was built.
    pub index: u64,
    /// Start time, seconds.
    pub start_s: f64,
    /// Duration, seconds.
    pub duration_s: f64,
    /// Away from the parked position (true) or back to it.
    pub outward: bool,
    /// Residue deposited per pass, `g` in [0, 1] (from the wetness).
    pub deposit: f64,
    /// Fraction of the residue a pass wipes away, `e` in [g, 1].
    pub removal: f64,
}

impl Stroke {
    /// Sweep fraction reached at time `t_s` (clamped to the stroke).
    pub fn fraction_at(&self, t_s: f64) -> f64 {
        sweep_fraction((t_s - self.start_s) / self.duration_s, self.outward)
    }

    /// End time, seconds.
    pub fn end_s(&self) -> f64 {
        self.start_s + self.duration_s
    }

    /// Whether the blade has passed sweep fraction `u` by fraction `reached`.
    #[inline]
    pub fn has_passed(&self, u: f64, reached: f64) -> bool {
        if self.outward { u <= reached } else { u >= reached }
    }
}

/// Deposit and removal per pass for a wetness in [0, 1]: a wet blade lifts
/// more of the old film and lays a heavier new one. `g ≤ e` keeps the
/// residue in [0, 1] (see [`super`]).
pub fn pass_coefficients(wetness: f64) -> (f64, f64) {
    let w = wetness.clamp(0.0, 1.0);
    (0.10 + 0.30 * w, 0.20 + 0.30 * w)
}
