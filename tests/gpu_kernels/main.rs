//! The Bevy-free GPU kernels (`src/gpu/`) on a real adapter, with no Bevy
//! app: Mesa's lavapipe in CI. When no adapter exists the tests say so and
//! pass, except under CI (`CI` set), where they fail: CI installs lavapipe,
//! so a missing adapter is a broken setup.

#[path = "../support/mod.rs"]
mod support;

mod convolution;
mod fft;
mod fft_mixed;
mod glare_bake;
mod glare_pass;
mod multiscale;
mod multiscale_focused;
mod multiscale_unstreaked;
mod pipelines;
mod residue;
mod residue_batch;
mod residue_mask;
