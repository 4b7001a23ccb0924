//! `windshield-optics bake` as a batch engine runs it: one process against
//! four shard processes (bit-identical outputs), a shard killed half-way
//! and re-run, `--verify`, and refusals of bad specs and shard indices.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_windshield-optics"));
    // A test sets the engine's index itself, never inherits one.
    c.env_remove("JOB_COMPLETION_INDEX").env_remove("SLURM_ARRAY_TASK_ID").env_remove("SLURM_ARRAY_TASK_MIN");
    c
}

/// A folder of this test's own.
fn tmp(name: &str) -> PathBuf {
    let test = std::thread::current().name().unwrap_or("main").replace("::", "-");
    let dir = std::env::temp_dir().join(format!("wo-bake-{}", std::process::id())).join(test).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.parent().unwrap()).unwrap();
    dir
}

fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

fn write_spec(path: &Path, text: &str) -> String {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// 2 glass points × 2 incidences × 2 wavelengths × 1 small preset = 8
/// PSFs, the oblique ones in a plane of incidence at 30°.
const SMALL_SPEC: &str = r#"{
  "seed": 24301,
  "glass_points_m": [[0.35, 0.45], [0.9, 0.3]],
  "incidences_deg": [0, 40],
  "planes_of_incidence_deg": [30],
  "wavelengths_nm": [450, 650],
  "presets": [{"name": "small", "n": 64, "reach_deg": 3.0, "pupil_mm": 6.0,
               "observer_distance_m": 0.0, "pupil_diffraction": false}]
}"#;

/// Every file of a folder (temporary files left out), by name.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| !e.file_name().to_string_lossy().contains(".tmp-"))
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
        .collect()
}

#[test]
fn four_shards_give_the_one_process_run_bit_for_bit() {
    let spec = write_spec(&tmp("spec").join("spec.json"), SMALL_SPEC);
    let whole = tmp("whole");
    let v = json(&bin().args(["bake", "--spec", &spec, "--out", whole.to_str().unwrap()]).output().unwrap());
    assert_eq!(v["items_total"], 8);
    assert_eq!(v["computed"], 8);
    assert!(whole.join("index.json").exists(), "one process finishes the run's index");

    let sharded = tmp("sharded");
    let mut computed = 0;
    for k in 0..4 {
        // As a Kubernetes Indexed Job's pod k: the index from the
        // environment, one thread (the files must not depend on it).
        let o = bin()
            .args(["bake", "--spec", &spec, "--out", sharded.to_str().unwrap(), "--shard-count", "4", "--threads", "1"])
            .env("JOB_COMPLETION_INDEX", k.to_string())
            .output()
            .unwrap();
        let v = json(&o);
        assert_eq!(v["shard"], format!("{k}/4"));
        computed += v["computed"].as_u64().unwrap();
        assert!(v["index"].is_null(), "a shard does not write the index");
    }
    assert_eq!(computed, 8, "every item baked once over the shards");
    assert!(!sharded.join("index.json").exists());
    let v = json(&bin().args(["bake", "--verify", sharded.to_str().unwrap()]).output().unwrap());
    assert_eq!(v["verified"], 8);

    let (a, b) = (files(&whole), files(&sharded));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    assert_eq!(a.len(), 8 * 2 + 2, "8 PSFs, 8 records, spec.json, index.json");
    for (name, bytes) in &a {
        assert!(bytes == &b[name], "{name} differs between the one-process and the sharded run");
    }

    // The records are what another engine reads: check one PSF against
    // its record (the checksum `sha256sum` would print, the units, a
    // positive glare fraction that matches the file's own sum).
    let index: serde_json::Value = serde_json::from_slice(&a["index.json"]).unwrap();
    let item = &index["items"][3];
    let file = item["files"][0]["file"].as_str().unwrap();
    assert_eq!(item["files"][0]["sha256"], windshield_optics::batch::sha256_hex(&a[file]));
    let arr = windshield_optics::npy::parse(&a[file], file).unwrap();
    assert_eq!(arr.shape, vec![64, 64]);
    let windshield_optics::npy::NpyData::F32(values) = arr.data else { panic!("float32 PSF") };
    let pitch = item["result"]["angular_pitch_rad"].as_f64().unwrap();
    let sum: f64 = values.iter().map(|v| *v as f64).sum::<f64>() * pitch * pitch;
    let glare = item["result"]["glare_fraction"].as_f64().unwrap();
    assert!(glare > 0.0 && (sum / glare - 1.0).abs() < 1e-5, "file sum {sum} vs record {glare}");
    assert!(index["psf"]["units"].as_str().unwrap().contains("sr^-1"));
    // Items run point × incidence × wavelength, the last fastest: item 2
    // is (point 0, 40°, 450 nm), oblique, so its pitch is item 0's (the
    // same point and wavelength at 0°) stretched by 1/cos 40°.
    let item2 = &index["items"][2];
    assert_eq!(item2["params"]["incidence_deg"], 40.0);
    let p0 = index["items"][0]["result"]["angular_pitch_rad"].as_f64().unwrap();
    let p2 = item2["result"]["angular_pitch_rad"].as_f64().unwrap();
    assert!((p2 * 40f64.to_radians().cos() / p0 - 1.0).abs() < 1e-12, "{p0} {p2}");

    // --verify names what went missing.
    std::fs::remove_file(sharded.join("psf-000005.npy")).unwrap();
    let o = bin().args(["bake", "--verify", sharded.to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("psf-000005.npy is missing") && err.contains("1 of 8"), "{err}");
    std::fs::remove_file(sharded.join("psf-000006.json")).unwrap();
    let err =
        String::from_utf8_lossy(&bin().args(["bake", "--verify", sharded.to_str().unwrap()]).output().unwrap().stderr)
            .into_owned();
    assert!(err.contains("psf-000006.json is missing") && err.contains("2 of 8"), "{err}");
}

#[test]
fn a_killed_shard_rerun_completes_without_redoing_finished_items() {
    // Twelve 512² items: slow enough (tens of ms each) to stop half-way.
    let spec = write_spec(
        &tmp("spec").join("spec.json"),
        r#"{"glass_points_m": [[0.35, 0.45], [0.4, 0.5], [0.5, 0.4]], "incidences_deg": [0, 20],
            "wavelengths_nm": [500, 600], "presets": ["reference"]}"#,
    );
    let out = tmp("out");
    let out_s = out.to_str().unwrap().to_string();
    let mut child =
        bin().args(["bake", "--spec", &spec, "--out", &out_s, "--shard", "0/1", "--threads", "1"]).spawn().unwrap();
    let records = |dir: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .map(|r| r.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect())
            .unwrap_or_default();
        v.retain(|n| n.starts_with("psf-") && n.ends_with(".json"));
        v.sort();
        v
    };
    let t0 = std::time::Instant::now();
    while records(&out).len() < 2 {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it could be stopped");
        assert!(t0.elapsed().as_secs() < 120, "no item finished in 120 s");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let done = records(&out);
    assert!(done.len() >= 2 && done.len() < 12, "stopped half-way: {} of 12 done", done.len());
    let stamp = |name: &str| std::fs::metadata(out.join(name)).unwrap().modified().unwrap();
    let before: Vec<_> = done.iter().map(|n| (n.clone(), stamp(n), stamp(&n.replace(".json", ".npy")))).collect();
    // An interrupted run has no index, and --verify says so.
    assert!(!out.join("index.json").exists());
    let o = bin().args(["bake", "--verify", &out_s]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));

    let v = json(&bin().args(["bake", "--spec", &spec, "--out", &out_s, "--shard", "0/1"]).output().unwrap());
    assert_eq!(v["skipped_done"].as_u64().unwrap() as usize, done.len(), "{v}");
    assert_eq!(v["computed"].as_u64().unwrap() as usize, 12 - done.len(), "{v}");
    for (name, rec, psf) in before {
        assert_eq!(stamp(&name), rec, "{name} rewritten");
        assert_eq!(stamp(&name.replace(".json", ".npy")), psf, "{name}'s PSF rewritten");
    }
    assert_eq!(json(&bin().args(["bake", "--verify", &out_s]).output().unwrap())["verified"], 12);
}

/// A refusal: exit 2, one line naming `needle`, and no PSF written.
fn refused(cmd: &mut Command, needle: &str, out: &Path) {
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "{err:?} should name {needle:?}");
    let psfs = std::fs::read_dir(out)
        .map(|r| r.flatten().filter(|e| e.file_name().to_string_lossy().starts_with("psf-")).count());
    assert_eq!(psfs.unwrap_or(0), 0, "no PSF may be written");
}

#[test]
fn bad_specs_and_shards_are_refused_by_name() {
    let dir = tmp("specs");
    let out = tmp("out");
    let o = out.to_str().unwrap();
    let good = r#"{"glass_points_m": [[0.35, 0.45]], "wavelengths_nm": [550], "presets": ["interactive"]}"#;
    for (text, needle) in [
        (
            r#"{"glass_points_m": [[0.35, 0.45]], "wavelengths_nm": [550], "presets": ["interactive"], "colour": 1}"#,
            "unknown field `colour`",
        ),
        (
            r#"{"glass_points_m": [[0.35, 0.45]], "wavelengths_nm": [900], "presets": ["interactive"]}"#,
            "wavelengths_nm[0]",
        ),
        (
            r#"{"glass_points_m": [[2.0, 0.45]], "wavelengths_nm": [550], "presets": ["interactive"]}"#,
            "glass_points_m[0][0]",
        ),
        (
            r#"{"glass_points_m": [[0.3, 0.4]], "incidences_deg": [95], "wavelengths_nm": [550], "presets": ["interactive"]}"#,
            "incidences_deg[0]",
        ),
        (r#"{"glass_points_m": [], "wavelengths_nm": [550], "presets": ["interactive"]}"#, "glass_points_m"),
        (r#"{"glass_points_m": [[0.3, 0.4]], "wavelengths_nm": [550], "presets": ["ultra"]}"#, "presets[0]"),
        (
            r#"{"glass_points_m": [[0.3, 0.4]], "wavelengths_nm": [550], "presets": [{"name": "x", "n": 100, "reach_deg": 3, "pupil_mm": 6, "observer_distance_m": 0, "pupil_diffraction": false}]}"#,
            "presets[0].n",
        ),
        (
            r#"{"glass_points_m": [[0.3, 0.4]], "wavelengths_nm": [550], "presets": ["interactive"], "format": "tiff"}"#,
            "format",
        ),
        (r#"{"glass_points_m": [[0.3, 0.4]], "wavelengths_nm": [550]"#, "EOF"),
    ] {
        let spec = write_spec(&dir.join("bad.json"), text);
        refused(bin().args(["bake", "--spec", &spec, "--out", o]), needle, &out);
        assert!(!out.exists(), "a refused spec creates no folder ({needle})");
    }
    let spec = write_spec(&dir.join("good.json"), good);
    refused(bin().args(["bake", "--spec", &spec, "--out", o, "--shard", "4/4"]), "--shard index", &out);
    refused(bin().args(["bake", "--spec", &spec, "--out", o, "--shard", "two"]), "INDEX/COUNT", &out);
    refused(
        bin().args(["bake", "--spec", &spec, "--out", o, "--shard-count", "4"]).env("JOB_COMPLETION_INDEX", "4"),
        "JOB_COMPLETION_INDEX",
        &out,
    );
    refused(
        bin().args(["bake", "--spec", &spec, "--out", o, "--shard-count", "4"]).env("SLURM_ARRAY_TASK_ID", "-1"),
        "SLURM_ARRAY_TASK_ID",
        &out,
    );
    refused(bin().args(["bake", "--spec", &spec, "--out", o, "--shard-count", "4"]), "JOB_COMPLETION_INDEX", &out);
    // A folder started from one spec refuses another.
    json(&bin().args(["bake", "--spec", &spec, "--out", o]).output().unwrap());
    let other = write_spec(&dir.join("other.json"), &good.replace("550", "551"));
    let before = files(&out);
    let e = bin().args(["bake", "--spec", &other, "--out", o]).output().unwrap();
    assert_eq!(e.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&e.stderr).contains("another spec"));
    assert_eq!(files(&out), before, "nothing already written is touched");
}
