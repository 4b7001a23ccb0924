//! The shader tier: every WGSL source the kernels compile, parsed and
//! validated by naga without a device, and each uniform struct's layout in
//! WGSL checked field by field against its `#[repr(C)]` mirror in Rust.

use bevy_windshield_diffraction::gpu::kernels::{
    CONVOLUTION_WGSL, FFT_GLOBAL_WGSL, FFT_MIXED_WGSL, FFT_WGSL, GLARE_BAKE_WGSL, GLARE_PASS_WGSL, MULTISCALE_SUB_WGSL,
    MULTISCALE_WGSL, PSF_WGSL, RESIDUE_WGSL,
};
use bevy_windshield_diffraction::gpu::params::{
    BakePass, ConvParams, FftParams, GlareBake, GlareInstance, GlareView, MaskParams, MixedStage, MsParams,
    MsSubParams, PsfParams, ResidueBlade, ResidueParams, ResidueWiper, SpectralWeight, StageParams,
};
use bevy_windshield_diffraction::gpu::residue;
use std::mem::{offset_of, size_of};

const SOURCES: [(&str, &str); 10] = [
    ("multiscale.wgsl", MULTISCALE_WGSL),
    ("multiscale_sub.wgsl", MULTISCALE_SUB_WGSL),
    ("fft.wgsl", FFT_WGSL),
    ("fft_global.wgsl", FFT_GLOBAL_WGSL),
    ("fft_mixed.wgsl", FFT_MIXED_WGSL),
    ("psf.wgsl", PSF_WGSL),
    ("convolution.wgsl", CONVOLUTION_WGSL),
    ("residue.wgsl", RESIDUE_WGSL),
    ("glare_pass.wgsl", GLARE_PASS_WGSL),
    ("glare_bake.wgsl", GLARE_BAKE_WGSL),
];

fn module(name: &str, source: &str) -> naga::Module {
    naga::front::wgsl::parse_str(source).unwrap_or_else(|e| panic!("{name} parses: {e}"))
}

#[test]
fn wgsl_validates_without_a_device() {
    for (name, source) in SOURCES {
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module(name, source))
            .unwrap_or_else(|e| panic!("{name} validates: {e:?}"));
    }
}

/// The complex helpers and the multi-scale passes' shared ones exist once,
/// in common.wgsl: no pass file defines its own (a copy could drift, e.g. a
/// sign in one shader's product, a blend in one file's levels).
#[test]
fn complex_arithmetic_is_defined_once() {
    for (name, source) in SOURCES {
        for f in ["fn cmul(", "fn conj(", "fn mul_i(", "fn ramp(", "fn sinc4(", "fn signed_index("] {
            assert_eq!(source.matches(f).count(), 1, "{name}: {f} defined once (in common.wgsl)");
        }
    }
}

/// (size, [(member, offset)]) of a WGSL struct, as naga lays it out.
fn wgsl_layout(module: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    let (_, ty) = module.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).expect(name);
    let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!("{name} is not a struct") };
    (*span, members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset)).collect())
}

#[test]
fn uniform_structs_match_their_rust_mirrors() {
    let m = module("fft.wgsl", FFT_WGSL);
    let check = |name: &str, size: usize, offsets: &[(&str, usize)]| {
        let (wgsl_size, members) = wgsl_layout(&m, name);
        assert_eq!(wgsl_size as usize, size, "{name}: size");
        assert_eq!(members.len(), offsets.len(), "{name}: member count");
        for ((wname, woff), (rname, roff)) in members.iter().zip(offsets) {
            assert_eq!((wname.as_str(), *woff as usize), (*rname, *roff), "{name}: member {rname}");
        }
    };
    macro_rules! fields {
        ($t:ty: $($f:ident),*) => { [$((stringify!($f), offset_of!($t, $f))),*] };
    }
    check(
        "FftParams",
        size_of::<FftParams>(),
        &fields!(FftParams: n, log2_n, line_stride, elem_stride, inverse, batch_stride, _pad0, _pad1),
    );
    check(
        "StageParams",
        size_of::<StageParams>(),
        &fields!(StageParams: n, p, line_stride, elem_stride, batch_stride, _pad0, _pad1, _pad2),
    );
    check(
        "MixedStage",
        size_of::<MixedStage>(),
        &fields!(MixedStage: n, radix, span, lines, line_stride, elem_stride, batches, batch_stride),
    );
    check(
        "MsParams",
        size_of::<MsParams>(),
        &fields!(
            MsParams: n0,
            out_n,
            m,
            k,
            dirs,
            remove_mean,
            airy_tail,
            core_half_width,
            g0,
            c0,
            e0,
            blend_start,
            rho,
            tau,
            c_rows,
            edge_column,
            pi_over_n0,
            pi_over_m,
            airy_at_one,
            omega,
            cos_az,
            sin_az,
            squash,
            wavelengths,
            eye_age,
            eye_pigment,
            view_pitch_deg,
            eye_min_r2,
            source_xyz,
            eye,
            lambda_base,
            patch_base,
            half_base,
            set_mean,
            row_e_lo,
            row_e_hi,
            row_last,
            level0_alone,
            dir
        ),
    );
    check(
        "MsSubParams",
        size_of::<MsSubParams>(),
        &fields!(
            MsSubParams: levels,
            m,
            count,
            out_n,
            patch_base,
            fft_base,
            von_mises,
            kappa,
            hann_sum,
            pi_over_m,
            blend_start,
            _pad0,
            edges,
            pitch,
            norm
        ),
    );
    check("PsfParams", size_of::<PsfParams>(), &fields!(PsfParams: n, scale, wavelengths, flags));
    check("SpectralWeight", size_of::<SpectralWeight>(), &fields!(SpectralWeight: ratio, gain, slot, _pad1, xyz));
    check(
        "ConvParams",
        size_of::<ConvParams>(),
        &fields!(
            ConvParams: n,
            downsample,
            width,
            height,
            origin_x,
            origin_y,
            view_w,
            view_h,
            threshold,
            max_value,
            inv_n2,
            _pad0
        ),
    );
    check(
        "ResidueBlade",
        size_of::<ResidueBlade>(),
        &fields!(ResidueBlade: blade_offset, blade_cells, chatter_offset, chatter_count),
    );
    check(
        "ResidueWiper",
        size_of::<ResidueWiper>(),
        &fields!(
            ResidueWiper: flags,
            center_cell,
            chatter_cell_lo,
            current_seed_lo,
            current_seed_hi,
            center_cell_frac,
            along_j_hi,
            along_j_lo,
            along_i_hi,
            along_i_lo,
            across_j,
            across_i,
            center_radius_cells,
            table_offset,
            table_per_fraction,
            inv_sweep,
            fraction_min,
            fraction_max,
            reached,
            chatter_frac_lo,
            chatter_step,
            current_deposit,
            current_removal,
            _pad0
        ),
    );
    // The residue pass's uniform block: the offsets its Rust side writes at.
    check(
        "ResidueBatch",
        residue::BATCH_BYTES,
        &[("blades", 0), ("patches", residue::BATCH_PATCHES_OFFSET), ("wipers", residue::BATCH_WIPERS_OFFSET)],
    );
    check(
        "MaskParams",
        size_of::<MaskParams>(),
        &fields!(MaskParams: n, offset, source_offset, _pad1, a_hi, a_lo, b_hi, b_lo, d_hi, d_lo, _pad2, _pad3),
    );
    check(
        "GlareInstance",
        size_of::<GlareInstance>(),
        &fields!(GlareInstance: direction, half_extent, color, luminance, axis, layer, side),
    );
    check(
        "GlareView",
        size_of::<GlareView>(),
        &fields!(GlareView: clip_from_view, max_value, quad_distance_m, _pad1, _pad2),
    );
    check(
        "GlareBake",
        size_of::<GlareBake>(),
        &fields!(
            GlareBake: n,
            offset,
            core_half_width,
            taper,
            layer,
            peak_index,
            scale_per_peak,
            channels
        ),
    );
    check(
        "BakePass",
        size_of::<BakePass>(),
        &fields!(BakePass: n, src, dst, first_job, scratch_stride, _pad0, _pad1, _pad2),
    );
    check(
        "ResidueParams",
        size_of::<ResidueParams>(),
        &fields!(
            ResidueParams: n_along,
            rows,
            wipers,
            film,
            half_width_cells,
            inv_h2,
            film_turns,
            out_offset
        ),
    );
}
