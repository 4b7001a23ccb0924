//! The batch recipes in `deploy/`, checked without a container engine or a
//! cluster: the image builds and runs with the project's own scripts, the
//! manifests are valid YAML with the image, the index variable and the
//! resource requests filled in, and the command each Kubernetes pod or
//! Slurm task would run is run here as a local process with that pod's or
//! task's environment, giving the one-process bake bit for bit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use yaml_rust2::{Yaml, YamlLoader};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(repo().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The folder the tests' `windshield-optics` lives in (the pods' image has
/// it in /usr/local/bin).
fn bin_dir() -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_windshield-optics")).parent().unwrap().to_path_buf()
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wo-deploy-{}", std::process::id())).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
        .collect()
}

/// A clean environment for a local "pod": no inherited engine variables.
fn pod_command(program: &Path) -> Command {
    let mut c = Command::new(program);
    for v in ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_MIN", "SPEC", "OUT"] {
        c.env_remove(v);
    }
    c
}

/// The one-process bake of `spec`, the reference every engine must match.
fn one_process(spec: &Path, name: &str) -> BTreeMap<String, Vec<u8>> {
    let out = tmp(name);
    let o = pod_command(Path::new(env!("CARGO_BIN_EXE_windshield-optics")))
        .args(["bake", "--spec", spec.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    files(&out)
}

fn verify(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let o = pod_command(Path::new(env!("CARGO_BIN_EXE_windshield-optics")))
        .args(["bake", "--verify", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "verify: {}", String::from_utf8_lossy(&o.stderr));
    files(dir)
}

#[test]
fn the_image_builds_and_runs_with_the_projects_own_scripts() {
    let file = read("deploy/Containerfile");
    let runs: Vec<&str> = file.lines().filter_map(|l| l.strip_prefix("RUN ")).collect();
    assert_eq!(runs[0], "bash deploy/build.sh /out", "the build step is the project's build script");
    // The runtime's packages are the ones CI installs for headless
    // rendering (Mesa's lavapipe), no more.
    let ci = read(".ci/run");
    let ci_packages: Vec<&str> = ci
        .lines()
        .filter_map(|l| l.split("apt-get install -y -qq ").nth(1))
        .flat_map(|p| p.split_whitespace())
        .collect();
    let image_packages: Vec<&str> = runs[1]
        .split("apt-get install -y -qq ")
        .nth(1)
        .and_then(|p| p.split("&&").next())
        .unwrap()
        .split_whitespace()
        .collect();
    assert_eq!(image_packages, ci_packages);
    assert!(file.contains("COPY --from=build /out/ /usr/local/bin/"));
    assert!(file.contains(r#"ENTRYPOINT ["/usr/local/bin/run-shard.sh"]"#));
    // build.sh builds the two programs run-shard.sh starts, and copies
    // run-shard.sh itself into the image's bin folder.
    let build = read("deploy/build.sh");
    assert!(build.contains("--bin windshield-optics") && build.contains("--example night_drive"));
    assert!(build.contains("deploy/run-shard.sh \"$dest/\""));
    let run = read("deploy/run-shard.sh");
    assert!(run.contains("\"$bin/windshield-optics\" bake") && run.contains("\"$bin/night_drive\" --run-list"));
}

fn yaml_docs(rel: &str) -> Vec<Yaml> {
    YamlLoader::load_from_str(&read(rel)).unwrap_or_else(|e| panic!("{rel} is not valid YAML: {e}"))
}

/// A Job manifest's pods run here: checks the manifest, runs each pod's
/// command as a local process with its index and its volumes as local
/// folders (`programs`: what the image's /usr/local/bin holds). Returns
/// the spec file (from the ConfigMap) and the output folder.
fn run_job_locally(manifest: &str, name: &str, programs: &Path) -> (PathBuf, PathBuf) {
    let docs = yaml_docs(manifest);
    let config = docs.iter().find(|d| d["kind"].as_str() == Some("ConfigMap")).expect("a ConfigMap with the spec");
    let job = docs.iter().find(|d| d["kind"].as_str() == Some("Job")).expect("a Job");
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let completions = spec["completions"].as_i64().expect("completions") as usize;
    assert!(completions >= 2 && spec["parallelism"].as_i64().unwrap() as usize <= completions);
    let pod = &spec["template"]["spec"];
    assert_eq!(pod["restartPolicy"].as_str(), Some("Never"));
    let container = &pod["containers"][0];
    assert!(container["image"].as_str().is_some_and(|i| i.starts_with("windshield-optics:")), "image filled in");
    let requests = &container["resources"]["requests"];
    assert!(requests["cpu"].as_str().is_some() && requests["memory"].as_str().is_some(), "resource requests");
    let env = container["env"].as_vec().unwrap();
    assert!(
        env.iter().any(|e| e["name"].as_str() == Some("JOB_COMPLETION_INDEX")
            && e["valueFrom"]["fieldRef"]["fieldPath"].as_str().unwrap().contains("job-completion-index")),
        "the index variable"
    );
    let command: Vec<String> =
        container["command"].as_vec().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    assert_eq!(command[0], "/usr/local/bin/run-shard.sh");
    assert_eq!(command[4], completions.to_string(), "the shard count is the Job's completions");

    // The pod's volumes as local folders: the ConfigMap and the data volume.
    let mounts = container["volumeMounts"].as_vec().unwrap();
    let mount = |name: &str| {
        mounts.iter().find(|m| m["name"].as_str() == Some(name)).unwrap()["mountPath"].as_str().unwrap().to_string()
    };
    let (spec_mount, data_mount) = (mount("spec"), mount("data"));
    let spec_dir = tmp(&format!("{name}-spec"));
    for (k, v) in config["data"].as_hash().unwrap() {
        std::fs::write(spec_dir.join(k.as_str().unwrap()), v.as_str().unwrap()).unwrap();
    }
    let data_dir = tmp(&format!("{name}-data"));
    let local = |p: &str| -> PathBuf {
        if let Some(rest) = p.strip_prefix(&format!("{spec_mount}/")) {
            spec_dir.join(rest)
        } else if let Some(rest) = p.strip_prefix(&format!("{data_mount}/")) {
            data_dir.join(rest)
        } else {
            PathBuf::from(p)
        }
    };
    let script = repo().join("deploy/run-shard.sh");
    for k in 0..completions {
        let o = pod_command(Path::new("bash"))
            .arg(&script)
            .args(command[1..].iter().map(|a| local(a)))
            .env("WINDSHIELD_BIN_DIR", programs)
            .env("JOB_COMPLETION_INDEX", k.to_string())
            .output()
            .unwrap();
        assert!(o.status.success(), "pod {k}: {}", String::from_utf8_lossy(&o.stderr));
    }
    (local(&command[2]), local(&command[3]))
}

#[test]
fn each_kubernetes_pod_bakes_its_shard_and_the_set_matches_one_process() {
    let (spec, library) = run_job_locally("deploy/kubernetes/bake-job.yaml", "k8s-bake", &bin_dir());
    let sharded = verify(&library);
    let whole = one_process(&spec, "k8s-whole");
    assert_eq!(sharded, whole, "the pods' library differs from one process's");
}

#[test]
fn each_slurm_task_runs_its_shard_and_the_set_matches_one_process() {
    let script = read("deploy/slurm/bake.sbatch");
    let array = script.lines().find_map(|l| l.strip_prefix("#SBATCH --array=")).expect("#SBATCH --array");
    let (lo, hi) = array.split_once('-').unwrap();
    let (lo, hi): (usize, usize) = (lo.parse().unwrap(), hi.parse().unwrap());
    let shards = script.lines().find_map(|l| l.strip_prefix("SHARDS=")).unwrap().parse::<usize>().unwrap();
    assert_eq!(hi - lo + 1, shards, "SHARDS must equal the array's size");
    for key in ["--cpus-per-task=", "--mem=", "--time="] {
        assert!(script.contains(&format!("#SBATCH {key}")), "{key} filled in");
    }
    let out = tmp("slurm-out");
    for task in lo..=hi {
        let o = pod_command(Path::new("bash"))
            .arg(repo().join("deploy/slurm/bake.sbatch"))
            .env("SLURM_SUBMIT_DIR", repo())
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("SLURM_ARRAY_TASK_MIN", lo.to_string())
            .env("WINDSHIELD_BIN_DIR", bin_dir())
            .env("OUT", &out)
            .output()
            .unwrap();
        assert!(o.status.success(), "task {task}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let whole = one_process(&repo().join("deploy/slurm/spec.json"), "slurm-whole");
    assert_eq!(verify(&out), whole, "the array's library differs from one process's");
}
