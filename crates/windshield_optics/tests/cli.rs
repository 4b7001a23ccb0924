//! The command line end to end: outputs, JSON reports, and every bad input
//! (exit status 2, one line on stderr naming the parameter, no output file).

use std::path::{Path, PathBuf};
use std::process::Command;
use windshield_optics::npy;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_windshield-optics"))
}

/// `name` in a folder of this test's own (the test harness names each
/// test's thread after it): a test that checks for leftover temporary files
/// never sees another test's work in progress.
fn tmp(name: &str) -> PathBuf {
    let test = std::thread::current().name().unwrap_or("main").replace("::", "-");
    let dir = std::env::temp_dir().join(format!("wo-cli-{}", std::process::id())).join(test);
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

/// Runs and expects a refusal: exit 2, one non-empty stderr line that
/// contains `needle`, and no file at `out`.
fn refused(args: &[&str], needle: &str, out: &Path) {
    let o = bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "args {args:?}: stderr {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line on stderr, got: {err}");
    assert!(err.contains(needle), "stderr {err:?} should name {needle:?}");
    assert!(!out.exists(), "no output file may be left at {}", out.display());
    let dir = out.parent().unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn psf_on_defaults_writes_each_format_and_reports() {
    for ext in ["npy", "png", "exr"] {
        let out = tmp(&format!("default.{ext}"));
        let v = json(&bin().args(["psf", "--n", "128", "--out", out.to_str().unwrap()]).output().unwrap());
        assert!(out.exists());
        for key in [
            "n",
            "method",
            "precision",
            "pitch_in_m",
            "pitch_out_m",
            "wavelength_m",
            "distance_m",
            "energy_in",
            "energy_out",
            "seconds",
        ] {
            assert!(v.get(key).is_some(), "report lacks {key}: {v}");
        }
        let (ei, eo) = (v["energy_in"].as_f64().unwrap(), v["energy_out"].as_f64().unwrap());
        assert!((eo / ei - 1.0).abs() < 1e-5, "energy {ei} -> {eo}");
        assert_eq!(v["n"], 128);
    }
    let a = npy::parse(&std::fs::read(tmp("default.npy")).unwrap(), "psf").unwrap();
    assert_eq!(a.shape, vec![128, 128]);
    assert!(matches!(a.data, npy::NpyData::F32(_)), "f32 precision writes float32");
}

#[test]
fn psf_of_a_mask_file_matches_the_library() {
    // A 32² square mask as float64 .npy, PSF in f64 through the CLI and the library.
    let n = 32;
    let amp = windshield_optics::masks::rect(n, 9, 9);
    let mask = tmp("square.npy");
    std::fs::write(&mask, npy::to_bytes(&[n, n], &amp)).unwrap();
    let out = tmp("square_psf.npy");
    let v = json(
        &bin()
            .args([
                "psf",
                "--mask",
                mask.to_str().unwrap(),
                "--pitch-um",
                "10",
                "--wavelength-nm",
                "550",
                "--distance-m",
                "0.5",
            ])
            .args(["--precision", "f64", "--out", out.to_str().unwrap()])
            .output()
            .unwrap(),
    );
    assert_eq!(v["method"], "fresnel");
    let got = match npy::parse(&std::fs::read(&out).unwrap(), "o").unwrap().data {
        npy::NpyData::F64(v) => v,
        other => panic!("expected float64, got {other:?}"),
    };
    let field =
        windshield_optics::Field::try_from_amplitude(windshield_optics::Grid::try_new(n, 10.0 * 1e-6).unwrap(), &amp)
            .unwrap();
    // The CLI converts nm with ·1e-9; so does the reference, bit for bit.
    let prop = windshield_optics::Propagation::try_new(550.0 * 1e-9, 0.5).unwrap();
    let want = windshield_optics::Propagator::<f64>::new(n)
        .unwrap()
        .psf(&field, prop, windshield_optics::Method::Fresnel)
        .unwrap();
    let worst = got.iter().zip(&want.intensity).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(got == want.intensity, "the CLI must write exactly the library's PSF: max diff {worst:e}");
    // Huygens runs on the same grid.
    let v = json(
        &bin()
            .args(["psf", "--mask", mask.to_str().unwrap(), "--pitch-um", "10", "--method", "huygens"])
            .output()
            .unwrap(),
    );
    let want_pitch = 587.5618e-9 * 0.7 / (n as f64 * 10e-6);
    assert!((v["pitch_out_m"].as_f64().unwrap() / want_pitch - 1.0).abs() < 1e-12, "{v}");
    assert_eq!(v["method"], "huygens");
}

#[test]
fn bench_reports_timings() {
    let v = json(&bin().args(["bench", "--n", "64", "--repeat", "3", "--precision", "f64"]).output().unwrap());
    for key in ["n", "method", "precision", "threads", "median_seconds", "min_seconds"] {
        assert!(v.get(key).is_some(), "bench report lacks {key}: {v}");
    }
    assert!(v["min_seconds"].as_f64().unwrap() <= v["median_seconds"].as_f64().unwrap());
}

/// The patch stage names the precision it stored in: `f32` unless asked,
/// as the PSF stage's transform.
#[test]
fn bench_times_the_patch_in_either_precision() {
    for (args, want) in [(vec![], "f32"), (vec!["--precision", "f64"], "f64")] {
        let mut cmd = bin();
        cmd.args(["bench", "--what", "patch", "--n", "32", "--repeat", "2"]).args(&args);
        let v = json(&cmd.output().unwrap());
        assert_eq!(
            (v["what"].as_str(), v["precision"].as_str(), v["n"].as_u64()),
            (Some("patch"), Some(want), Some(32))
        );
        assert!(v["min_seconds"].as_f64().unwrap() <= v["median_seconds"].as_f64().unwrap(), "{v}");
    }
}

#[test]
fn mask_texture_and_patch_feed_the_psf() {
    let tex = tmp("mask.png");
    let v = json(
        &bin().args(["mask", "--size", "256x128", "--seconds", "5", "--out", tex.to_str().unwrap()]).output().unwrap(),
    );
    assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(256), Some(128)));
    let patch = tmp("patch.npy");
    let v = json(
        &bin()
            .args(["mask", "--patch", "450,400,2", "--samples", "64", "--out", patch.to_str().unwrap()])
            .output()
            .unwrap(),
    );
    let pitch_um = v["pitch_m"].as_f64().unwrap() * 1e6;
    let v = json(
        &bin().args(["psf", "--mask", patch.to_str().unwrap(), "--pitch-um", &pitch_um.to_string()]).output().unwrap(),
    );
    assert_eq!(v["n"], 64);
}

#[test]
fn bad_inputs_are_refused_cleanly() {
    let out = tmp("never.npy");
    let o = out.to_str().unwrap();
    let good = tmp("good.npy");
    std::fs::write(&good, npy::to_bytes(&[4, 4], &[0.5f32; 16])).unwrap();
    let g = good.to_str().unwrap();
    let mut nan = vec![0.5f64; 16];
    nan[5] = f64::NAN;
    let nan_path = tmp("nan.npy");
    std::fs::write(&nan_path, npy::to_bytes(&[4, 4], &nan)).unwrap();
    let mut over = vec![0.5f32; 16];
    over[2] = 1.5;
    let over_path = tmp("over.npy");
    std::fs::write(&over_path, npy::to_bytes(&[4, 4], &over)).unwrap();
    let rect_path = tmp("rect.npy");
    std::fs::write(&rect_path, npy::to_bytes(&[4, 8], &[0.5f32; 32])).unwrap();
    let (txt, png) = (tmp("never.txt"), tmp("never.png"));
    let (txt, png) = (txt.to_str().unwrap(), png.to_str().unwrap());
    let junk = tmp("junk.npy");
    std::fs::write(&junk, b"not an array").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["psf", "--mask", "/nonexistent/m.npy", "--pitch-um", "10", "--out", o], "cannot read"),
        (vec!["psf", "--mask", rect_path.to_str().unwrap(), "--pitch-um", "10", "--out", o], "square"),
        (vec!["psf", "--mask", nan_path.to_str().unwrap(), "--pitch-um", "10", "--out", o], "row 1, column 1"),
        (vec!["psf", "--mask", over_path.to_str().unwrap(), "--pitch-um", "10", "--out", o], "modulus in [0, 1]"),
        (vec!["psf", "--mask", junk.to_str().unwrap(), "--pitch-um", "10", "--out", o], "not a .npy"),
        (vec!["psf", "--mask", g, "--out", o], "--pitch-um is required"),
        (vec!["psf", "--mask", g, "--pitch-um", "0", "--out", o], "--pitch-um"),
        (vec!["psf", "--mask", g, "--pitch-um", "-3", "--out", o], "--pitch-um"),
        (vec!["psf", "--wavelength-nm", "0", "--out", o], "--wavelength-nm"),
        (vec!["psf", "--wavelength-nm", "-550", "--out", o], "--wavelength-nm"),
        (vec!["psf", "--distance-m", "0", "--out", o], "--distance-m"),
        (vec!["psf", "--distance-m", "nan", "--out", o], "--distance-m"),
        (vec!["psf", "--distance-m", "0.001", "--out", o], "sampling limit"),
        (vec!["psf", "--n", "1", "--out", o], "between 2 and 16384"),
        (vec!["psf", "--frobnicate", "--out", o], "--frobnicate"),
        (vec!["psf", "--out", txt], "extension"),
        (vec!["mask", "--size", "10x1", "--out", png], "between 2 and 8192"),
        (vec!["mask", "--wetness", "2", "--out", png], "wetness"),
        (vec!["mask", "--patch", "450,400", "--out", o], "--patch"),
        (vec!["mask", "--patch", "4500,400,6", "--out", o], "patch_u_m"),
        (vec!["bench", "--repeat", "0"], "--repeat"),
    ];
    for (args, needle) in cases {
        refused(&args, needle, &out);
    }
}

#[test]
fn a_failed_run_keeps_an_existing_output() {
    let out = tmp("keep.npy");
    std::fs::write(&out, b"previous result").unwrap();
    let o = bin().args(["psf", "--distance-m", "-1", "--out", out.to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(std::fs::read(&out).unwrap(), b"previous result", "nothing already written is lost");
}

#[test]
fn spectral_tilted_and_trace_commands() {
    let out = tmp("rgb.npy");
    let v = json(
        &bin()
            .args(["psf", "--n", "64", "--method", "fraunhofer", "--spectrum", "400:700:7", "--illuminant", "led"])
            .args(["--out", out.to_str().unwrap()])
            .output()
            .unwrap(),
    );
    assert!(v["total_xyz"][1].as_f64().unwrap() > 0.0);
    // The report says where each sample points: the far field's angular
    // pitch is the shortest wavelength's λ/(N·Δx) (Goodman §4.2).
    let pitch = v["angular_pitch_rad"].as_f64().expect("angular_pitch_rad in the spectral report");
    let expected = 400e-9 / (64.0 * v["pitch_in_m"].as_f64().unwrap());
    assert!((pitch / expected - 1.0).abs() < 1e-9, "{pitch} vs {expected}");
    assert!(v["units"].as_str().unwrap().contains("Rec.709"));
    assert_eq!(npy::parse(&std::fs::read(&out).unwrap(), "rgb").unwrap().shape, vec![64, 64, 3]);
    let table = tmp("lamp.csv");
    std::fs::write(&table, "nm,power\n400,0.5\n550,1.0\n700,0.8\n").unwrap();
    json(
        &bin()
            .args([
                "psf",
                "--n",
                "32",
                "--method",
                "fraunhofer",
                "--spectrum",
                "400:700:4",
                "--illuminant",
                table.to_str().unwrap(),
            ])
            .output()
            .unwrap(),
    );
    let v = json(
        &bin()
            .args(["psf", "--n", "64", "--distance-m", "3", "--incidence-deg", "60", "--tilt-axis-deg", "30"])
            .output()
            .unwrap(),
    );
    assert_eq!(v["incidence_deg"], 60.0);
    let v = json(&bin().args(["trace", "--shape", "flat", "--glass-index", "1.52"]).output().unwrap());
    assert_eq!(v["status"], "Transmitted");
    assert!((v["inner_incidence_deg"].as_f64().unwrap() - 60.0).abs() < 1e-9);
    let v = json(&bin().args(["trace", "--direction", "0,0,-1"]).output().unwrap());
    assert_eq!(v["status"], "Missed");
    let bad_table = tmp("bad.csv");
    std::fs::write(&bad_table, "400,1\n300,1\n").unwrap();
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["psf", "--spectrum", "700:400:5", "--out", o], "band_end_m"),
        (vec!["psf", "--spectrum", "a:b:c", "--out", o], "--spectrum"),
        (vec!["psf", "--spectrum", "400:700:5", "--illuminant", "/nope.csv", "--out", o], "--illuminant"),
        (vec!["psf", "--spectrum", "400:700:5", "--illuminant", bad_table.to_str().unwrap(), "--out", o], "ascending"),
        (vec!["psf", "--incidence-deg", "90", "--out", o], "--incidence-deg"),
        (vec!["trace", "--direction", "0,0,0"], "direction"),
        (vec!["trace", "--thickness-mm", "100"], "thickness_m"),
        (vec!["trace", "--temperature-c", "-100"], "temperature_c"),
    ] {
        std::fs::remove_file(&out).ok();
        refused(&args, needle, &out);
    }
}

/// The quick accuracy sweep runs, writes its table, plots and JSON, and
/// every knob's error falls as the knob is raised.
#[test]
fn accuracy_quick_sweep_shows_error_falling_with_each_knob() {
    let out = tmp("accuracy");
    json(&bin().args(["accuracy", "--quick", "--out", out.to_str().unwrap()]).output().unwrap());
    for f in ["accuracy.md", "accuracy.json", "knob0.svg", "knob5.svg"] {
        assert!(out.join(f).exists(), "{f} written");
    }
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("accuracy.json")).unwrap()).unwrap();
    let errors = |knob: &str| -> Vec<f64> {
        report["knobs"][knob].as_array().unwrap().iter().map(|p| p["rel_l2"].as_f64().unwrap()).collect()
    };
    for knob in ["patch resolution (far field, f32)", "wavelength count (Y, far field)"] {
        let e = errors(knob);
        assert!(e.windows(2).all(|w| w[1] < w[0]), "{knob}: errors {e:?} must fall");
    }
    // Every single-window knob's row says what a source costs the plugin
    // at that setting, measured (the patch, the transform, the texture).
    for (knob, rows) in report["knobs"].as_object().unwrap() {
        if knob == "the glare as drawn" || knob == "reuse tolerances" {
            continue;
        }
        for row in rows.as_array().unwrap() {
            let source = row["source_seconds"].as_f64().unwrap_or(0.0);
            assert!(source > 0.0 && source.is_finite(), "{knob} / {}: per-source cost {source}", row["label"]);
        }
    }
    assert!(errors("precision (Fresnel)")[0] < 1e-5, "f32 against f64");
    assert!(errors("spectral strategy (16 wavelengths)")[1] < 1e-6, "far-field rescale is exact");
    assert!(errors("method (against Huygens)")[2] < 1e-3, "Fresnel approaches Huygens");
    // The perceptual metric falls with resolution like the others.
    let delta_e = |knob: &str| -> Vec<f64> {
        report["knobs"][knob].as_array().unwrap().iter().map(|p| p["delta_e"].as_f64().unwrap()).collect()
    };
    // f32 against f64: the metric sees the difference, and it is far below
    // the just-noticeable ΔE* of 2.3.
    let p = delta_e("precision (Fresnel)");
    assert!(p[0] > 0.0 && p[0] < 0.01, "ΔE* of f32 against f64: {}", p[0]);
    let e = delta_e("patch resolution (far field, f32)");
    assert!(e.windows(2).all(|w| w[1] < w[0]), "ΔE* {e:?} must fall with resolution");
}

/// The straylight report of the multi-scale far field (`--reach-deg`)
/// agrees with one window fine enough to hold the angle (2048², ±5.7°) at
/// 1° and 2° within 15 % (the window speckles; the rows see the same glass),
/// and reaches 5°, which 256² alone does not.
#[test]
fn straylight_reaches_wide_angles_multi_scale() {
    let wide = json(
        &bin()
            .args(["straylight", "--reach-deg", "6", "--n", "256", "--observer", "none", "--angles-deg", "1,2,5"])
            .output()
            .unwrap(),
    );
    let fine = json(
        &bin().args(["straylight", "--n", "2048", "--observer", "none", "--angles-deg", "1,2,5"]).output().unwrap(),
    );
    let at = |r: &serde_json::Value, i: usize| r["angles"][i]["glass_psf_sr"].as_f64();
    for i in 0..2 {
        let (w, f) = (at(&wide, i).unwrap(), at(&fine, i).unwrap());
        assert!((w / f - 1.0).abs() < 0.15, "angle {i}: multi-scale {w:.4} vs 2048² {f:.4} sr⁻¹");
    }
    assert!(at(&wide, 2).is_some_and(|v| v > 0.0), "5° is inside the reach");
    let refused =
        bin().args(["straylight", "--reach-deg", "6", "--mask", "x.npy", "--pitch-um", "1"]).output().unwrap();
    assert!(!refused.status.success() && String::from_utf8_lossy(&refused.stderr).contains("--reach-deg"));
}

/// The straylight report: the eye term is CIE 146's (log s 0.887 at 5°,
/// 0.869 at 10° for a 25-year-old with blue-green eyes), the total is the
/// glass's plus the eye's where the glass PSF reaches, and the glass's
/// scattered fraction is a fraction; bad angles and eyes are refused by name.
#[test]
fn straylight_reports_the_glass_the_eye_and_both() {
    let out = bin().args(["straylight", "--n", "256", "--angles-deg", "0.3,0.5,5,10"]).output().unwrap();
    let r = json(&out);
    let rows = r["angles"].as_array().unwrap();
    let log_s = |i: usize| rows[i]["observer_s"].as_f64().unwrap().log10();
    assert!((log_s(2) - 0.887).abs() < 2e-3 && (log_s(3) - 0.869).abs() < 2e-3, "{} {}", log_s(2), log_s(3));
    // 256² over 6 mm reaches ±0.72°: 0.3° and 0.5° are inside, 5° is not.
    for row in &rows[..2] {
        let (g, o, t) = (
            row["glass_psf_sr"].as_f64().unwrap(),
            row["observer_psf_sr"].as_f64().unwrap(),
            row["total_psf_sr"].as_f64().unwrap(),
        );
        assert!(g > 0.0 && (t - g - o).abs() <= 1e-9 * t, "{row}");
    }
    assert!(rows[2]["glass_psf_sr"].is_null() && rows[2]["total_psf_sr"].is_null(), "beyond the reach: unknown");
    let scattered = r["glass_scattered_fraction"].as_f64().unwrap();
    assert!(scattered > 0.0 && scattered < r["glass_passed_fraction"].as_f64().unwrap(), "{scattered}");
    let glass_only = json(&bin().args(["straylight", "--n", "64", "--observer", "none"]).output().unwrap());
    assert!(glass_only["angles"][0]["observer_psf_sr"].is_null());
    let never = tmp("never.json");
    refused(&["straylight", "--angles-deg", "0.01"], "--angles-deg", &never);
    refused(&["straylight", "--age", "0"], "age_years", &never);
    refused(&["straylight", "--pigmentation", "3"], "pigmentation", &never);
}
