//! Headless run lists for batch engines: `--run-list FILE --out DIR`
//! renders each item of a JSON list (a seed, a preset, a wiper switch, a
//! start time, frames and size) as its own headless drive, split over
//! processes with `--shard INDEX/COUNT` or an engine's index variable and
//! `--shard-count` (`windshield_optics::batch`, the conventions there).
//! An item's frames depend on the item alone: a fresh app, the seed, the
//! fixed step. Each item writes `item-NNNNNN-frame_FFFF.png` and its
//! record `item-NNNNNN.json` (SHA-256 per frame); its timings go to
//! `item-NNNNNN-summary.json`, the one file that differs run to run, so it
//! is left out of the record. `--verify DIR` checks the set and writes
//! `index.json`.
//!
//! The list: `{"frames": 2, "size": "640x360", "quality": "interactive",
//! "wipers": "low", "start_s": 1.5, "items": [{"seed": 7}, {"seed": 8,
//! "wipers": "off"}]}`: every key but `items` a default that an item may
//! override; unknown keys are refused.

use crate::{Args, Quality, WiperArg};
use clap::ValueEnum;
use serde_json::{Map, Value, json};
use std::path::Path;
use windshield_optics::batch::{self, Shard};

/// One headless drive of the list.
#[derive(Debug, Clone, PartialEq)]
pub struct RunItem {
    pub seed: u64,
    pub quality: Quality,
    pub wipers: WiperArg,
    pub start_s: f32,
    pub frames: u32,
    pub size: [u32; 2],
}

impl RunItem {
    fn params(&self) -> Value {
        json!({
            "seed": self.seed,
            "quality": self.quality.to_possible_value().map(|v| v.get_name().to_string()),
            "wipers": self.wipers.to_possible_value().map(|v| v.get_name().to_string()),
            "start_s": self.start_s, "frames": self.frames, "size": self.size,
        })
    }

    /// The command-line arguments this item stands for.
    fn args(&self, base: &Args, out: &Path) -> Args {
        Args {
            headless: true,
            frames: self.frames,
            out: out.to_path_buf(),
            size: bevy::math::UVec2::new(self.size[0], self.size[1]),
            seed: self.seed,
            compare: false,
            quality: self.quality,
            wipers: self.wipers,
            start_s: self.start_s,
            run_list: None,
            ..base.clone()
        }
    }
}

const KEYS: [&str; 6] = ["seed", "quality", "wipers", "start_s", "frames", "size"];

/// Reads one field of an item (or the list's default), naming it on error.
fn field(obj: &Map<String, Value>, defaults: &RunItem, at: &str) -> Result<RunItem, String> {
    for k in obj.keys() {
        if !KEYS.contains(&k.as_str()) {
            return Err(format!("run list: {at}{k} is not a known key (known: {}, items)", KEYS.join(", ")));
        }
    }
    let mut item = defaults.clone();
    let name = |k: &str| format!("{at}{k}");
    if let Some(v) = obj.get("seed") {
        item.seed = v
            .as_u64()
            .ok_or_else(|| format!("run list: {} = {v} is invalid: must be an integer >= 0", name("seed")))?;
    }
    let choice = |v: &Value, k: &str, valid: &str| -> Result<String, String> {
        v.as_str()
            .map(str::to_string)
            .ok_or_else(|| format!("run list: {} = {v} is invalid: must be one of {valid}", name(k)))
    };
    if let Some(v) = obj.get("quality") {
        let s = choice(v, "quality", "interactive, balanced, reference")?;
        item.quality = Quality::from_str(&s, true).map_err(|_| {
            format!("run list: {} = {s:?} is invalid: must be interactive, balanced or reference", name("quality"))
        })?;
    }
    if let Some(v) = obj.get("wipers") {
        let s = choice(v, "wipers", "off, intermittent, low, high")?;
        item.wipers = WiperArg::from_str(&s, true).map_err(|_| {
            format!("run list: {} = {s:?} is invalid: must be off, intermittent, low or high", name("wipers"))
        })?;
    }
    if let Some(v) = obj.get("start_s") {
        item.start_s =
            v.as_f64().filter(|s| (0.0..=3600.0).contains(s)).ok_or_else(|| {
                format!("run list: {} = {v} is invalid: must be between 0 and 3600 s", name("start_s"))
            })? as f32;
    }
    if let Some(v) = obj.get("frames") {
        item.frames = v
            .as_u64()
            .filter(|f| (1..=10_000).contains(f))
            .ok_or_else(|| format!("run list: {} = {v} is invalid: must be between 1 and 10000", name("frames")))?
            as u32;
    }
    if let Some(v) = obj.get("size") {
        let s = v.as_str().unwrap_or_default();
        let size = crate::parse_size(s).map_err(|_| {
            format!("run list: {} = {v} is invalid: must be \"WxH\" with each between 16 and 8192 pixels", name("size"))
        })?;
        item.size = [size.x, size.y];
    }
    Ok(item)
}

/// The items of a run list, in its order.
pub fn load(path: &Path, base: &Args) -> Result<Vec<RunItem>, String> {
    let text =
        std::fs::read_to_string(path).map_err(|e| format!("--run-list {}: cannot read ({e})", path.display()))?;
    let value: Value = serde_json::from_str(&text).map_err(|e| format!("run list {}: {e}", path.display()))?;
    let mut top =
        value.as_object().cloned().ok_or_else(|| "run list: must be a JSON object with \"items\"".to_string())?;
    let items = top.remove("items").ok_or_else(|| "run list: items is missing: a list of runs".to_string())?;
    let defaults = RunItem {
        seed: base.seed,
        quality: Quality::Interactive,
        wipers: base.wipers,
        start_s: base.start_s,
        frames: 1,
        size: [base.size.x, base.size.y],
    };
    let defaults = field(&top, &defaults, "")?;
    let items = items
        .as_array()
        .filter(|a| !a.is_empty() && a.len() <= 100_000)
        .ok_or_else(|| "run list: items is invalid: must be a list of 1 to 100000 objects".to_string())?;
    items
        .iter()
        .enumerate()
        .map(|(k, v)| {
            let obj = v.as_object().ok_or_else(|| format!("run list: items[{k}] is invalid: must be an object"))?;
            field(obj, &defaults, &format!("items[{k}]."))
        })
        .collect()
}

fn stem(k: usize) -> String {
    format!("item-{k:06}")
}

/// The list as the folder keeps it (every item in full), so that a folder
/// never mixes two lists' items.
fn canonical(items: &[RunItem]) -> String {
    serde_json::to_string_pretty(&json!({ "items": items.iter().map(RunItem::params).collect::<Vec<_>>() }))
        .expect("a JSON value serialises")
}

/// Renders this shard's items of the list into `out`.
pub fn run(base: &Args, list: &Path, out: &Path, shard: Shard) -> Result<String, String> {
    let items = load(list, base)?;
    std::fs::create_dir_all(out).map_err(|e| format!("--out {}: cannot create ({e})", out.display()))?;
    batch::write_or_match(out, "run_list.json", &canonical(&items)).map_err(|e| e.to_string())?;
    let (mut computed, mut skipped) = (0, 0);
    for (k, item) in items.iter().enumerate().filter(|(k, _)| shard.owns(*k)) {
        let (name, params) = (stem(k), item.params());
        if batch::done_record(out, &name, &params).is_some() {
            skipped += 1;
            continue;
        }
        // The drive writes into a folder of its own, whose frames then
        // become the item's files (a process killed here leaves only it).
        let work = out.join(format!(".work-{name}"));
        let _ = std::fs::remove_dir_all(&work);
        crate::headless::run(&item.args(base, &work))?;
        let mut files = Vec::new();
        for f in 0..item.frames {
            let frame = work.join(format!("frame_{f:04}.png"));
            let bytes = std::fs::read(&frame).map_err(|e| format!("{}: {e}", frame.display()))?;
            files.push((format!("{name}-frame_{f:04}.png"), bytes));
        }
        let _ = std::fs::rename(work.join("summary.json"), out.join(format!("{name}-summary.json")));
        batch::write_item(out, &name, k, &params, &files, json!({ "frames": item.frames }))
            .map_err(|e| e.to_string())?;
        let _ = std::fs::remove_dir_all(&work);
        computed += 1;
    }
    let index = if shard.count == 1 {
        verify(out)?;
        Some(out.join("index.json").display().to_string())
    } else {
        None
    };
    Ok(json!({
        "items_total": items.len(), "shard": format!("{}/{}", shard.index, shard.count),
        "computed": computed, "skipped_done": skipped, "out": out.display().to_string(), "index": index,
    })
    .to_string())
}

/// Checks every item of the folder's list is there with its checksums;
/// writes `index.json`.
pub fn verify(dir: &Path) -> Result<String, String> {
    let list = dir.join("run_list.json");
    let text =
        std::fs::read_to_string(&list).map_err(|_| format!("--verify {}: run_list.json is missing", dir.display()))?;
    let value: Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", list.display()))?;
    let params: Vec<Value> = value["items"].as_array().cloned().unwrap_or_default();
    let expected: Vec<_> = params.iter().enumerate().map(|(k, p)| (stem(k), p.clone())).collect();
    let mut h = json!({
        "format": "night_drive headless run list, version 1",
        "items_total": params.len(),
        "frames": "item-NNNNNN-frame_FFFF.png: 8-bit sRGB after Bevy's default tonemapping, one per frame from start_s at 1/30 s steps",
        "run_list": value,
    });
    h = batch::verify(dir, &expected, h).map_err(|e| e.to_string())?;
    Ok(json!({ "items_total": params.len(), "verified": params.len(), "index": dir.join("index.json").display().to_string(), "format": h["format"] })
        .to_string())
}

#[cfg(test)]
mod tests {
    //! The run list as a batch engine runs it: the Kubernetes manifest's
    //! pods (deploy/kubernetes/drive-job.yaml, its ConfigMap's list, its
    //! command through deploy/run-shard.sh, each pod's index in
    //! JOB_COMPLETION_INDEX) against one process, bit for bit. The
    //! `night_drive` program the pods start is this test binary run again
    //! as the `main_child` test with the same arguments (a test build has
    //! no plain example binary).

    use super::*;
    use clap::Parser;
    use std::collections::BTreeMap;
    use std::path::PathBuf;
    use yaml_rust2::YamlLoader;

    const ARGS: &str = "NIGHT_DRIVE_ARGS";

    /// The stand-in's body: `night_drive` with the arguments in its
    /// environment (a batch mode, or a plain headless drive, which is how
    /// docs/make_pictures.sh renders without a second build of the
    /// example); does nothing in an ordinary test run.
    #[test]
    fn main_child() {
        let Ok(text) = std::env::var(ARGS) else { return };
        let args = Args::parse_from(std::iter::once("night_drive").chain(text.lines()));
        if args.headless && args.run_list.is_none() && args.verify.is_none() {
            println!("{}", crate::headless::run(&args).expect("a headless drive"));
            return;
        }
        match crate::batch_main(&args).expect("a batch mode") {
            Ok(summary) => println!("{summary}"),
            Err((code, e)) => panic!("exit {code}: {e}"),
        }
    }

    fn repo() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
    }

    /// A folder holding `night_drive`: a script that runs this binary's
    /// `main_child` with its arguments.
    fn stand_in(root: &Path) -> PathBuf {
        use std::os::unix::fs::PermissionsExt;
        let dir = root.join("bin");
        std::fs::create_dir_all(&dir).unwrap();
        let exe = std::env::current_exe().unwrap();
        let script = format!(
            "#!/bin/sh\n{ARGS}=\"$(printf '%s\\n' \"$@\")\" exec '{}' --exact run_list::tests::main_child --nocapture --test-threads 1\n",
            exe.display()
        );
        let path = dir.join("night_drive");
        std::fs::write(&path, script).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        dir
    }

    fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
        std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .filter(|e| e.file_type().unwrap().is_file())
            .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
            .filter(|(n, _)| !n.ends_with("-summary.json"))
            .collect()
    }

    fn clean(cmd: &mut std::process::Command) -> &mut std::process::Command {
        cmd.env_remove("JOB_COMPLETION_INDEX").env_remove("SLURM_ARRAY_TASK_ID").env_remove(ARGS)
    }

    #[test]
    fn the_manifests_pods_render_the_one_process_frames_bit_for_bit() {
        if !bevy_windshield_diffraction::test_utils::vulkan_adapter_or_skip() {
            return;
        }
        let text = std::fs::read_to_string(repo().join("deploy/kubernetes/drive-job.yaml")).unwrap();
        let docs = YamlLoader::load_from_str(&text).expect("valid YAML");
        let config = docs.iter().find(|d| d["kind"].as_str() == Some("ConfigMap")).unwrap();
        let job = docs.iter().find(|d| d["kind"].as_str() == Some("Job")).unwrap();
        assert_eq!(job["spec"]["completionMode"].as_str(), Some("Indexed"));
        let pods = job["spec"]["completions"].as_i64().unwrap() as usize;
        let container = &job["spec"]["template"]["spec"]["containers"][0];
        assert!(container["image"].as_str().is_some_and(|i| i.starts_with("windshield-optics:")));
        assert!(container["resources"]["requests"]["memory"].as_str().is_some());
        let command: Vec<String> =
            container["command"].as_vec().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
        assert_eq!((command[0].as_str(), command[1].as_str()), ("/usr/local/bin/run-shard.sh", "drive"));
        assert_eq!(command[4], pods.to_string());

        let root = std::env::temp_dir().join(format!("nd-pods-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let bin = stand_in(&root);
        // The ConfigMap's list, where the pod mounts it; the data volume.
        let list = root.join("run_list.json");
        std::fs::write(&list, config["data"]["run_list.json"].as_str().unwrap()).unwrap();
        let (sharded, whole) = (root.join("pods"), root.join("whole"));
        for k in 0..pods {
            let o = clean(&mut std::process::Command::new("bash"))
                .arg(repo().join("deploy/run-shard.sh"))
                .args(["drive".as_ref(), list.as_os_str(), sharded.as_os_str(), command[4].as_ref()])
                .env("WINDSHIELD_BIN_DIR", &bin)
                .env("JOB_COMPLETION_INDEX", k.to_string())
                .output()
                .unwrap();
            assert!(o.status.success(), "pod {k}: {}", String::from_utf8_lossy(&o.stdout));
        }
        assert!(!sharded.join("index.json").exists(), "shards leave the index to --verify");
        let o = clean(&mut std::process::Command::new(bin.join("night_drive")))
            .args(["--run-list".as_ref(), list.as_os_str(), "--out".as_ref(), whole.as_os_str()])
            .output()
            .unwrap();
        assert!(o.status.success(), "one process: {}", String::from_utf8_lossy(&o.stdout));
        verify(&sharded).unwrap();
        let (a, b) = (files(&whole), files(&sharded));
        let items = load(&list, &Args::parse_from(["night_drive"])).unwrap();
        let frames: u32 = items.iter().map(|i| i.frames).sum();
        assert_eq!(a.len(), frames as usize + items.len() + 2, "frames, records, run_list.json, index.json");
        assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
        for (name, bytes) in &a {
            assert!(bytes == &b[name], "{name} differs between one process and the pods");
        }
        assert_ne!(a["item-000000-frame_0000.png"], a["item-000001-frame_0000.png"], "items differ");
        std::fs::remove_file(sharded.join("item-000002-frame_0000.png")).unwrap();
        let e = verify(&sharded).unwrap_err();
        assert!(e.contains("item-000002-frame_0000.png is missing"), "{e}");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn bad_run_lists_name_the_field() {
        let dir = std::env::temp_dir().join(format!("nd-badlist-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let base = Args::parse_from(["night_drive"]);
        for (text, needle) in [
            (r#"{"items": [{"seed": 7, "colour": 1}]}"#, "items[0].colour"),
            (r#"{"items": [{"seed": -1}]}"#, "items[0].seed"),
            (r#"{"items": [{"quality": "ultra"}]}"#, "items[0].quality"),
            (r#"{"frames": 0, "items": [{}]}"#, "frames"),
            (r#"{"items": [{"size": "10x10"}]}"#, "items[0].size"),
            (r#"{"items": []}"#, "items"),
            (r#"{"seed": 7}"#, "items is missing"),
        ] {
            let p = dir.join("list.json");
            std::fs::write(&p, text).unwrap();
            let e = load(&p, &base).unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
