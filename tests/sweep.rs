//! `tempdata sweep` and `tempdata report` end to end, as a user runs them: a tiny sweep on a
//! local pool, run again (nothing to do), killed and resumed (the same bytes as uninterrupted),
//! through a real Slurm cluster (the same bytes as locally), and reported.

mod common;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_tempdata");

/// Two agents × two seeds on pointmaze-umaze with 32-wide networks: seconds per run. The
/// checkpoint interval is short so that a kill lands between checkpoints.
const SWEEP: &str = r#"
name = "tiny"
seeds = [5, 6]
budget = 1200
set = ["value_hidden=[32,32]", "actor_hidden=[32,32]", "batch_size=64", "checkpoint_interval=100", "log_interval=50", "eval_interval=400", "eval_episodes=4"]
eval = { episodes = 8, seed = 31337 }

[[task]]
env = "pointmaze-umaze"
dataset = { collect = { steps = 20000, seed = 9 } }

[[agent]]
agent = "gcbc"

[[agent]]
agent = "tempdata"
set = ["tempdata.repr_steps=300", "tempdata.model_steps=100", "tempdata.skill_dim=4"]
"#;

fn tempdata(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run tempdata")
}

fn text(o: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn write_sweep(dir: &Path) -> PathBuf {
    let file = dir.join("tiny.toml");
    std::fs::write(&file, SWEEP).unwrap();
    file
}

const RUNS: [&str; 4] = [
    "pointmaze-umaze/gcbc/quick/seed-5",
    "pointmaze-umaze/tempdata/quick/seed-5",
    "pointmaze-umaze/gcbc/quick/seed-6",
    "pointmaze-umaze/tempdata/quick/seed-6",
];

/// Every file of a run that must not depend on how it was run: weights, optimiser state,
/// evaluation, configuration, metrics without wall-clock times.
fn run_fingerprint(run: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for name in ["eval.json", "metrics.csv"] {
        out.push((
            name.to_string(),
            std::fs::read(run.join(name))
                .unwrap_or_else(|e| panic!("{}: {e}", run.join(name).display())),
        ));
    }
    // The configuration apart from the dataset's path, which names the sweep folder.
    let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
    out.push((
        "config.toml".into(),
        cfg.lines()
            .filter(|l| !l.starts_with("dataset = "))
            .collect::<Vec<_>>()
            .join("\n")
            .into_bytes(),
    ));
    let mut ckpt: Vec<PathBuf> = std::fs::read_dir(run.join("checkpoint"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    ckpt.sort();
    for p in ckpt {
        out.push((
            p.file_name().unwrap().to_string_lossy().into_owned(),
            std::fs::read(&p).unwrap(),
        ));
    }
    out
}

fn assert_same_runs(a: &Path, b: &Path, what: &str) {
    for r in RUNS {
        assert_same_run(a, b, r, what);
    }
}

fn assert_same_run(a: &Path, b: &Path, r: &str, what: &str) {
    let (fa, fb) = (run_fingerprint(&a.join(r)), run_fingerprint(&b.join(r)));
    assert_eq!(fa.len(), fb.len(), "{what}: {r} has other files");
    for ((na, ba), (nb, bb)) in fa.iter().zip(&fb) {
        assert_eq!(na, nb);
        assert!(ba == bb, "{what}: {r}/{na} differs");
    }
}

fn manifest(run: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(run.join("manifest.json")).unwrap()).unwrap()
}

/// The local pool runs every run with the sweep's own evaluation seed and a manifest; a second
/// call does nothing; the report reads the folder back with the seeds and budgets it holds.
#[test]
fn a_local_sweep_runs_every_run_once_and_reports_it() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path());
    let out = dir.path().join("out");
    let (f, o) = (file.to_str().unwrap(), out.to_str().unwrap());
    // `--only` runs the runs it names and leaves the others; a name no run has is refused.
    let r = tempdata(&["sweep", f, "--out", o, "--jobs", "2", "--only", "gcbc/"]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(text(&r).contains("2 of 4 finished"), "{}", text(&r));
    assert!(
        !out.join(RUNS[1]).exists(),
        "a run --only left out was started"
    );
    let r = tempdata(&["sweep", f, "--out", o, "--only", "gcbc/"]);
    assert!(
        text(&r).contains("every run --only names is finished"),
        "{}",
        text(&r)
    );
    let r = tempdata(&["sweep", f, "--out", o, "--only", "hiql/"]);
    assert_eq!(r.status.code(), Some(2), "{}", text(&r));
    assert!(text(&r).contains("--only hiql/: no run"), "{}", text(&r));
    let r = tempdata(&["sweep", f, "--out", o, "--jobs", "2"]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(
        text(&r).contains("2 runs done now, 4 of 4 finished"),
        "{}",
        text(&r)
    );
    for run in RUNS {
        let d = out.join(run);
        let m = manifest(&d);
        assert_eq!(m["finished"], true, "{run}");
        assert_eq!(m["updates"], 1200, "equal budgets: {run}");
        assert_eq!(m["threads"], 1);
        assert_eq!(
            m["builds"],
            serde_json::json!([m["git_commit"]]),
            "one binary trained it: {run}"
        );
        assert_eq!(m["mujoco_version"], "2.2.2");
        assert_eq!(m["dataset"]["sha256"].as_str().unwrap().len(), 64);
        assert_eq!(
            m["dataset"]["collect"],
            serde_json::json!([
                "--env",
                "pointmaze-umaze",
                "--seed",
                "9",
                "--steps",
                "20000"
            ]),
            "the manifest says how its dataset was made: {run}"
        );
        assert!(m["cpu_s"].as_f64().unwrap() > 0.0 && m["wall_s"].as_f64().unwrap() > 0.0);
        let e: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("eval.json")).unwrap()).unwrap();
        assert_eq!(
            (e["seed"].as_u64(), e["episodes"].as_u64()),
            (Some(31337), Some(8)),
            "held-out evaluation: {run}"
        );
    }
    let t = out.join(RUNS[1]);
    let cfg = std::fs::read_to_string(t.join("config.toml")).unwrap();
    assert!(
        cfg.contains("steps = 800")
            && cfg.contains("repr_steps = 300")
            && cfg.contains("model_steps = 100"),
        "TempDATA's phases share the budget:\n{cfg}"
    );

    let before = std::fs::read(out.join(RUNS[0]).join("eval.json")).unwrap();
    let r = tempdata(&["sweep", f, "--out", o]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(text(&r).contains("all 4 runs finished"), "{}", text(&r));
    assert_eq!(
        std::fs::read(out.join(RUNS[0]).join("eval.json")).unwrap(),
        before
    );
    // Evaluating a sweep run another way (here for videos) keeps its held-out result.
    let r = tempdata(&[
        "eval",
        "--run",
        out.join(RUNS[0]).to_str().unwrap(),
        "--episodes",
        "2",
        "--seed",
        "5",
    ]);
    assert!(
        r.status.success() && text(&r).contains("not saved"),
        "{}",
        text(&r)
    );
    assert_eq!(
        std::fs::read(out.join(RUNS[0]).join("eval.json")).unwrap(),
        before
    );

    let rep = dir.path().join("report");
    let r = tempdata(&[
        "report",
        o,
        "--out",
        rep.to_str().unwrap(),
        "--order",
        "tempdata,gcbc",
        "--resamples",
        "500",
    ]);
    assert!(r.status.success(), "{}", text(&r));
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(md.contains("| task | updates | tempdata | gcbc |"), "{md}");
    assert!(md.contains("| pointmaze-umaze | 1200 |"), "{md}");
    assert!(md.contains("evaluation seed 31337"), "{md}");
    assert!(
        md.contains("2 seeds — fewer than 3 training seeds"),
        "two seeds are called what they are:\n{md}"
    );
    let runs_csv = std::fs::read_to_string(rep.join("runs.csv")).unwrap();
    assert_eq!(runs_csv.lines().count(), 5, "{runs_csv}");
    for fig in [
        "profile.png",
        "profile.svg",
        "aggregate.png",
        "aggregate.svg",
        "curves-pointmaze-umaze.png",
    ] {
        assert!(
            std::fs::metadata(rep.join(fig))
                .map(|m| m.len() > 1000)
                .unwrap_or(false),
            "{fig} missing"
        );
    }
    // Scores in the CSV are the runs' held-out success rates × 100.
    let e: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join(RUNS[0]).join("eval.json")).unwrap(),
    )
    .unwrap();
    let score = 100.0 * e["success_rate"].as_f64().unwrap();
    assert!(
        runs_csv
            .lines()
            .any(|l| l.starts_with("pointmaze-umaze,gcbc,pointmaze-umaze,5,")
                && l.split(',').nth(4).unwrap().parse::<f64>().unwrap() == score),
        "{runs_csv}"
    );

    // A changed setting of a finished run is refused by name instead of mixing configurations
    // in one report; the dry run says which runs and keys.
    std::fs::write(
        &file,
        SWEEP.replace("\"batch_size=64\"", "\"batch_size=32\""),
    )
    .unwrap();
    let r = tempdata(&["sweep", f, "--out", o, "--dry-run"]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(
        text(&r).contains("finished with other settings than the file now gives (batch_size)"),
        "{}",
        text(&r)
    );
    let r = tempdata(&["sweep", f, "--out", o]);
    assert_eq!(r.status.code(), Some(2), "{}", text(&r));
    assert!(
        text(&r).contains("4 finished run(s) trained with other settings")
            && text(&r).contains("batch_size"),
        "{}",
        text(&r)
    );
    assert_eq!(
        std::fs::read(out.join(RUNS[0]).join("eval.json")).unwrap(),
        before,
        "the finished run is untouched"
    );
    // So is a changed setting of a started run.
    let m0 = out.join(RUNS[0]).join("manifest.json");
    std::fs::write(
        &m0,
        std::fs::read_to_string(&m0)
            .unwrap()
            .replace("\"finished\": true", "\"finished\": false"),
    )
    .unwrap();
    let r = tempdata(&["sweep", f, "--out", o, "--task", "0"]);
    assert!(!r.status.success());
    assert!(text(&r).contains("batch_size"), "{}", text(&r));
    // A run process started by the sweep before the edit carries the old plan's fingerprint and
    // refuses, whatever its index now names.
    let r = tempdata(&[
        "sweep",
        f,
        "--out",
        o,
        "--task",
        "1",
        "--plan",
        "0000000000000000",
    ]);
    assert_eq!(r.status.code(), Some(2), "{}", text(&r));
    assert!(
        text(&r).contains("changed since this sweep started"),
        "{}",
        text(&r)
    );

    // A dataset is reused by name, so a new collection seed must not pass as the old data:
    // finished runs say `dataset.collect` changed, and with the runs moved away the sweep
    // refuses to train on the file collected with the old flags, naming both.
    std::fs::write(&file, SWEEP.replace("seed = 9 }", "seed = 10 }")).unwrap();
    let r = tempdata(&["sweep", f, "--out", o, "--dry-run"]);
    assert!(
        text(&r).contains("finished with other settings than the file now gives (dataset.collect)"),
        "{}",
        text(&r)
    );
    std::fs::remove_dir_all(out.join("pointmaze-umaze")).unwrap();
    let r = tempdata(&["sweep", f, "--out", o]);
    assert_eq!(r.status.code(), Some(2), "{}", text(&r));
    assert!(
        text(&r).contains("was collected with `--env pointmaze-umaze --seed 9 --steps 20000`")
            && text(&r)
                .contains("now collects it with `--env pointmaze-umaze --seed 10 --steps 20000`"),
        "{}",
        text(&r)
    );
    assert!(
        !out.join(RUNS[0]).exists(),
        "no run started on the old data"
    );
}

/// `--records DIR` keeps each finished run without its checkpoint. With the sweep folder gone
/// (a new machine), the sweep restores those runs instead of training them or collecting their
/// dataset, and the report reads the records; records of runs the file now configures
/// otherwise are left alone and the runs train again.
#[test]
fn a_sweep_restores_its_finished_runs_from_the_records() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path());
    let (out, records) = (dir.path().join("out"), dir.path().join("records"));
    let (f, o, rec) = (
        file.to_str().unwrap(),
        out.to_str().unwrap(),
        records.to_str().unwrap(),
    );
    let r = tempdata(&["sweep", f, "--out", o, "--jobs", "2", "--records", rec]);
    assert!(r.status.success(), "{}", text(&r));
    let evals: Vec<Vec<u8>> = RUNS
        .iter()
        .map(|run| std::fs::read(out.join(run).join("eval.json")).unwrap())
        .collect();
    for run in RUNS {
        let d = records.join(run);
        for name in ["eval.json", "manifest.json", "config.toml", "metrics.csv"] {
            assert!(d.join(name).is_file(), "{run}: {name} not recorded");
        }
        assert!(
            !d.join("checkpoint").exists(),
            "{run}: the checkpoint was recorded"
        );
    }

    std::fs::remove_dir_all(&out).unwrap();
    // A run folder with an unfinished attempt's checkpoint: the record replaces it whole.
    let started = out.join(RUNS[0]);
    std::fs::create_dir_all(started.join("checkpoint")).unwrap();
    std::fs::copy(
        records.join(RUNS[0]).join("config.toml"),
        started.join("config.toml"),
    )
    .unwrap();
    let r = tempdata(&["sweep", f, "--out", o, "--jobs", "2", "--records", rec]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(text(&r).contains("4 restored, 0 saved"), "{}", text(&r));
    assert!(
        !started.join("checkpoint").exists(),
        "a checkpoint that is not the record's model was kept"
    );
    assert!(text(&r).contains("all 4 runs finished"), "{}", text(&r));
    assert!(
        !out.join("datasets").exists(),
        "a dataset was collected for finished runs"
    );
    for (run, before) in RUNS.iter().zip(&evals) {
        assert_eq!(
            &std::fs::read(out.join(run).join("eval.json")).unwrap(),
            before,
            "{run}"
        );
    }

    let rep = dir.path().join("report");
    let r = tempdata(&[
        "report",
        rec,
        "--out",
        rep.to_str().unwrap(),
        "--resamples",
        "200",
    ]);
    assert!(r.status.success(), "{}", text(&r));
    let runs_csv = std::fs::read_to_string(rep.join("runs.csv")).unwrap();
    assert_eq!(runs_csv.lines().count(), 5, "{runs_csv}");

    // The file now trains every run with another batch size: the records no longer stand for them.
    std::fs::write(
        &file,
        SWEEP.replace("\"batch_size=64\"", "\"batch_size=32\""),
    )
    .unwrap();
    std::fs::remove_dir_all(&out).unwrap();
    let r = tempdata(&["sweep", f, "--out", o, "--jobs", "2", "--records", rec]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(
        text(&r).contains("0 restored, 0 saved, 4 left alone"),
        "{}",
        text(&r)
    );
    let cfg = std::fs::read_to_string(records.join(RUNS[0]).join("config.toml")).unwrap();
    assert!(
        cfg.contains("batch_size = 32"),
        "the new run replaced its record:\n{cfg}"
    );
}

/// Collects the tiny sweep's dataset into `out`, starts the sweep there with `extra` flags,
/// and SIGKILLs the pool and its run processes together once the second run has checkpointed
/// (before it ends).
fn kill_sweep_at_second_checkpoint(sweep_file: &str, out: &Path, extra: &[&str]) {
    // The dataset first, so the kill lands in training.
    let r = tempdata(&[
        "collect",
        "--env",
        "pointmaze-umaze",
        "--steps",
        "20000",
        "--seed",
        "9",
        "--quiet",
        "--out",
        out.join("datasets/pointmaze-umaze.hdf5").to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", text(&r));
    let mut child = Command::new(BIN)
        .args([
            "sweep",
            sweep_file,
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            "1",
        ])
        .args(extra)
        .process_group(0)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let ckpt = out.join(RUNS[1]).join("checkpoint/state.json");
    let start = Instant::now();
    while !ckpt.exists() && start.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(ckpt.exists(), "the second run never checkpointed");
    let pgid = child.id() as libc::pid_t;
    assert!(pgid > 1);
    // SAFETY: killpg only sends a signal, to the process group the child leads.
    assert_eq!(unsafe { libc::killpg(pgid, libc::SIGKILL) }, 0);
    let _ = child.wait();
    assert!(
        !out.join(RUNS[1]).join("eval.json").exists(),
        "killed before the end"
    );
}

/// Killing the whole sweep mid-run and starting it again resumes each run from its checkpoint;
/// every run ends byte-identical to an uninterrupted sweep.
#[test]
fn a_killed_sweep_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path());
    let f = file.to_str().unwrap();
    let clean = dir.path().join("clean");
    let r = tempdata(&["sweep", f, "--out", clean.to_str().unwrap(), "--jobs", "1"]);
    assert!(r.status.success(), "{}", text(&r));

    let killed = dir.path().join("killed");
    let k = killed.to_str().unwrap();
    kill_sweep_at_second_checkpoint(f, &killed, &[]);

    let r = tempdata(&["sweep", f, "--out", k, "--jobs", "1"]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(text(&r).contains("resuming at"), "{}", text(&r));
    assert_same_runs(&clean, &killed, "resumed");
    assert!(
        manifest(&killed.join(RUNS[1]))["attempts"]
            .as_u64()
            .unwrap()
            >= 2
    );
}

/// A run stopped on one machine and parked (`sweep --park`) comes back from its record on a
/// fresh machine, in another sweep folder, resumes at its checkpoint and ends byte-identical to
/// an uninterrupted sweep; `--checkpoint-every` changes when work is saved, not what is trained.
/// The finished record then replaces the parked copy.
#[test]
fn a_parked_run_resumes_on_a_fresh_machine_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path());
    let f = file.to_str().unwrap();
    let clean = dir.path().join("clean");
    let r = tempdata(&["sweep", f, "--out", clean.to_str().unwrap(), "--jobs", "1"]);
    assert!(r.status.success(), "{}", text(&r));

    let (first, records) = (dir.path().join("first"), dir.path().join("records"));
    let rec = records.to_str().unwrap();
    kill_sweep_at_second_checkpoint(f, &first, &["--records", rec, "--checkpoint-every", "300"]);

    let park = [
        "sweep",
        f,
        "--out",
        first.to_str().unwrap(),
        "--records",
        rec,
        "--park",
    ];
    let r = tempdata(&park);
    assert!(r.status.success(), "{}", text(&r));
    assert!(
        text(&r).contains(&format!("parked {} at ", RUNS[1])),
        "{}",
        text(&r)
    );
    let parked = records.join(RUNS[1]);
    assert!(parked.join("checkpoint/state.json").is_file());
    assert!(!parked.join("eval.json").exists());
    assert!(
        records.join(RUNS[0]).join("eval.json").is_file(),
        "the finished run's record"
    );
    let r = tempdata(&park);
    assert!(r.status.success(), "{}", text(&r));
    assert!(text(&r).contains("already"), "{}", text(&r));
    // The report reads the records with the parked run left out, and says so.
    let rep = dir.path().join("report");
    let r = tempdata(&[
        "report",
        rec,
        "--out",
        rep.to_str().unwrap(),
        "--resamples",
        "100",
    ]);
    assert!(r.status.success(), "{}", text(&r));
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(
        md.contains("without a finished evaluation left out"),
        "{md}"
    );

    // A fresh machine: the first sweep folder is gone; the sweep runs in another folder.
    std::fs::remove_dir_all(&first).unwrap();
    let second = dir.path().join("second");
    let r = tempdata(&[
        "sweep",
        f,
        "--out",
        second.to_str().unwrap(),
        "--jobs",
        "1",
        "--records",
        rec,
    ]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(
        text(&r).contains("1 parked run(s) brought back to resume"),
        "{}",
        text(&r)
    );
    assert!(text(&r).contains("resuming at"), "{}", text(&r));
    // The first run came back from its finished record (no checkpoint); the others trained here.
    assert_eq!(
        std::fs::read(clean.join(RUNS[0]).join("eval.json")).unwrap(),
        std::fs::read(second.join(RUNS[0]).join("eval.json")).unwrap()
    );
    for r in &RUNS[1..] {
        assert_same_run(&clean, &second, r, "parked and resumed elsewhere");
    }
    assert!(
        manifest(&second.join(RUNS[1]))["attempts"]
            .as_u64()
            .unwrap()
            >= 2
    );
    assert!(
        !parked.join("checkpoint").exists(),
        "the finished record kept the parked checkpoint"
    );
    assert!(parked.join("eval.json").is_file());
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let dest = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &dest);
        } else {
            std::fs::copy(entry.path(), dest).unwrap();
        }
    }
}

/// Every file below `dir` with its bytes, links named as links.
fn tree_fingerprint(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            if m.is_dir() {
                stack.push(p);
            } else if m.file_type().is_symlink() {
                out.push((
                    p.clone(),
                    std::fs::read_link(&p)
                        .unwrap()
                        .into_os_string()
                        .into_encoded_bytes(),
                ));
            } else {
                out.push((p.clone(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

/// Records come from other people's repositories. A folder among them linked to elsewhere, a
/// record file linked out of its folder and a file too large for a record are each refused by
/// name, before anything is read through them, and nothing outside the records changes. A parked
/// checkpoint that lies about its step is not brought back: the run trains anew and ends with
/// the bytes of a clean sweep.
#[test]
fn hostile_records_are_refused_and_change_nothing_outside_them() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path());
    let f = file.to_str().unwrap();
    let at = |name: &str| dir.path().join(name);
    let sweep = |out: &str, records: &Path| {
        tempdata(&[
            "sweep",
            f,
            "--out",
            at(out).to_str().unwrap(),
            "--records",
            records.to_str().unwrap(),
            "--jobs",
            "2",
            "--only",
            "gcbc/",
        ])
    };
    let clean = at("clean");
    let r = sweep("clean", &at("records"));
    assert!(r.status.success(), "{}", text(&r));
    let (finished, other) = (RUNS[0], RUNS[2]);

    // A folder of the records linked to a copy of them elsewhere.
    let outside = at("outside");
    copy_dir(&at("records"), &outside);
    let linked = at("linked");
    std::fs::create_dir(&linked).unwrap();
    std::os::unix::fs::symlink(
        outside.join("pointmaze-umaze"),
        linked.join("pointmaze-umaze"),
    )
    .unwrap();
    let before = tree_fingerprint(&outside);
    let r = sweep("o1", &linked);
    assert!(!r.status.success(), "{}", text(&r));
    assert!(
        text(&r).contains("pointmaze-umaze is a symbolic link where the records need a folder"),
        "{}",
        text(&r)
    );
    assert!(!at("o1").join(finished).join("eval.json").exists());
    assert!(
        tree_fingerprint(&outside) == before,
        "the folder the link names changed"
    );

    // A record file linked out of its folder; a file too large for a record.
    let link_out = at("link-out");
    copy_dir(&at("records"), &link_out);
    let manifest = link_out.join(finished).join("manifest.json");
    std::fs::remove_file(&manifest).unwrap();
    std::os::unix::fs::symlink(outside.join(finished).join("manifest.json"), &manifest).unwrap();
    let r = sweep("o2", &link_out);
    assert!(!r.status.success(), "{}", text(&r));
    assert!(
        text(&r).contains("manifest.json is a symbolic link: records are plain files and folders"),
        "{}",
        text(&r)
    );
    let huge = at("huge");
    copy_dir(&at("records"), &huge);
    let metrics = std::fs::OpenOptions::new()
        .write(true)
        .open(huge.join(other).join("metrics.csv"))
        .unwrap();
    metrics.set_len(300 << 20).unwrap(); // sparse: no disk is spent on it
    let r = sweep("o3", &huge);
    assert!(!r.status.success(), "{}", text(&r));
    assert!(
        text(&r).contains("metrics.csv is 314572800 bytes, more than a record's file may hold"),
        "{}",
        text(&r)
    );
    assert!(
        tree_fingerprint(&outside) == before,
        "the folder the link names changed"
    );

    // A parked record made from the finished run's last checkpoint, saying it is past the end.
    let lying = at("lying");
    copy_dir(&at("records"), &lying);
    let parked = lying.join(other);
    std::fs::remove_file(parked.join("manifest.json")).unwrap();
    std::fs::remove_file(parked.join("eval.json")).unwrap();
    copy_dir(
        &clean.join(other).join("checkpoint"),
        &parked.join("checkpoint"),
    );
    let state_path = parked.join("checkpoint/state.json");
    let mut state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state_path).unwrap()).unwrap();
    state["step"] = serde_json::json!(u64::MAX);
    std::fs::write(&state_path, state.to_string()).unwrap();
    let r = sweep("o4", &lying);
    assert!(r.status.success(), "{}", text(&r));
    assert!(
        text(&r).contains("is not brought back: the checkpoint says 18446744073709551615 updates are done, past the run's 1200"),
        "{}",
        text(&r)
    );
    assert_same_run(&clean, &at("o4"), other, "a lying parked record");
}

/// Parking a sweep while it runs, with a checkpoint every 100 updates so that copies race the
/// writer's renames, disturbs nothing (the sweep ends well), and the copy taken mid-run resumes
/// on a fresh machine to the bytes of an uninterrupted sweep.
#[test]
fn parking_a_running_sweep_disturbs_nothing_and_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path());
    let f = file.to_str().unwrap();
    let clean = dir.path().join("clean");
    let r = tempdata(&["sweep", f, "--out", clean.to_str().unwrap(), "--jobs", "1"]);
    assert!(r.status.success(), "{}", text(&r));

    let (first, records, snapshot) = (
        dir.path().join("first"),
        dir.path().join("records"),
        dir.path().join("snapshot"),
    );
    let (o, rec) = (first.to_str().unwrap(), records.to_str().unwrap());
    let mut child = Command::new(BIN)
        .args(["sweep", f, "--out", o, "--jobs", "1", "--records", rec])
        .args(["--checkpoint-every", "100"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut parked = None;
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() && start.elapsed() < Duration::from_secs(300) {
        let r = tempdata(&["sweep", f, "--out", o, "--records", rec, "--park"]);
        assert!(r.status.success(), "{}", text(&r));
        if parked.is_none() {
            parked = RUNS
                .iter()
                .find(|run| text(&r).contains(&format!("parked {run} at ")))
                .copied();
            if parked.is_some() {
                copy_dir(&records, &snapshot);
            }
        }
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "the parked sweep failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let parked = parked.expect("no run was parked while the sweep ran");
    assert!(snapshot
        .join(parked)
        .join("checkpoint/state.json")
        .is_file());
    assert!(
        !records.join(parked).join("checkpoint").exists(),
        "the finished record kept the parked checkpoint"
    );

    let second = dir.path().join("second");
    let r = tempdata(&[
        "sweep",
        f,
        "--out",
        second.to_str().unwrap(),
        "--jobs",
        "1",
        "--records",
        snapshot.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(
        text(&r).contains("1 parked run(s) brought back"),
        "{}",
        text(&r)
    );
    for run in RUNS {
        assert_eq!(
            std::fs::read(clean.join(run).join("eval.json")).unwrap(),
            std::fs::read(second.join(run).join("eval.json")).unwrap(),
            "{run}"
        );
        // Runs trained here (the parked one among them) match to every byte.
        if second.join(run).join("checkpoint").exists() {
            assert_same_run(&clean, &second, run, "parked mid-run and resumed");
        } else {
            assert_ne!(run, parked, "the parked run was not trained here");
        }
    }
}

/// `sweep --slurm` submits a job array to a real cluster (scripts/slurm-local.sh starts one;
/// `.ci/run` does so in CI) and follows it to the end; the runs are byte-identical to the
/// local pool's. Without a cluster the test says so and passes, except in CI, where it fails.
#[test]
fn a_slurm_sweep_gives_the_local_results() {
    let has_cluster = std::env::var_os("SLURM_CONF").is_some()
        && Command::new("sinfo")
            .arg("-h")
            .output()
            .is_ok_and(|o| o.status.success());
    if !has_cluster {
        assert!(std::env::var_os("CI").is_none(), "CI must run this against a real Slurm (set SLURM_CONF; scripts/slurm-local.sh start DIR)");
        common::skipped(
            "a_slurm_sweep_gives_the_local_results",
            "no Slurm cluster (SLURM_CONF unset or sinfo failing)",
            "scripts/slurm-local.sh start DIR, then export SLURM_CONF=DIR/slurm.conf",
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path());
    let f = file.to_str().unwrap();
    let (local, cluster) = (dir.path().join("local"), dir.path().join("slurm"));
    let r = tempdata(&["sweep", f, "--out", local.to_str().unwrap(), "--jobs", "2"]);
    assert!(r.status.success(), "{}", text(&r));

    let r = tempdata(&[
        "sweep",
        f,
        "--out",
        cluster.to_str().unwrap(),
        "--slurm",
        "--dry-run",
    ]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(
        String::from_utf8_lossy(&r.stdout).contains("#SBATCH --array=0-3\n"),
        "{}",
        text(&r)
    );

    let r = tempdata(&["sweep", f, "--out", cluster.to_str().unwrap(), "--slurm"]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(text(&r).contains("submitted job array"), "{}", text(&r));
    assert!(text(&r).contains("4 of 4 finished"), "{}", text(&r));
    let logs: Vec<PathBuf> = std::fs::read_dir(cluster.join("slurm"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "log"))
        .collect();
    assert_eq!(logs.len(), 4, "one log per array task: {logs:?}");
    assert_same_runs(&local, &cluster, "Slurm");
    let r = tempdata(&["sweep", f, "--out", cluster.to_str().unwrap(), "--slurm"]);
    assert!(
        r.status.success() && text(&r).contains("all 4 runs finished"),
        "nothing left to submit: {}",
        text(&r)
    );
}

/// `tempdata sweep` run in `cwd` (for the default `--out`, `runs/<name>`).
fn tempdata_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .output()
        .expect("run tempdata")
}

/// A sweep file from a stranger with a line break in its name: the name is refused (exit 2)
/// before any script is written, and no folder is made from it, nor from one that climbs out.
#[test]
fn a_hostile_sweep_name_never_reaches_the_slurm_script() {
    let dir = tempfile::tempdir().unwrap();
    for (name, shown) in [
        (r#"exp1\ntouch pwned #"#, r#"name = "exp1\ntouch pwned #""#),
        ("../../escaped", r#"name = "../../escaped""#),
        ("/tmp/absolute", r#"name = "/tmp/absolute""#),
    ] {
        let file = dir.path().join("hostile.toml");
        std::fs::write(
            &file,
            SWEEP.replace(r#"name = "tiny""#, &format!("name = \"{name}\"")),
        )
        .unwrap();
        for extra in [&["--slurm", "--dry-run"][..], &["--slurm"], &["--dry-run"]] {
            let mut args = vec!["sweep", file.to_str().unwrap()];
            args.extend(extra);
            let r = tempdata_in(dir.path(), &args);
            assert_eq!(r.status.code(), Some(2), "{name}: {}", text(&r));
            assert!(text(&r).contains(shown), "{name}: {}", text(&r));
            assert!(r.stdout.is_empty(), "{name}: {}", text(&r));
        }
    }
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        ["hostile.toml"],
        "a folder was made from a hostile name"
    );
}

/// An `--out` that sbatch would misread on its `#SBATCH --output=` line (a line break would
/// start a shell command there) is refused (exit 2) before any script or dataset is written.
#[test]
fn an_out_folder_sbatch_would_misread_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path());
    for out in ["out\ntouch pwned", "out dir", "out#x", "out%j"] {
        let o = dir.path().join(out);
        for extra in [&["--slurm", "--dry-run"][..], &["--slurm"]] {
            let mut args = vec![
                "sweep",
                file.to_str().unwrap(),
                "--out",
                o.to_str().unwrap(),
            ];
            args.extend(extra);
            let r = tempdata_in(dir.path(), &args);
            assert_eq!(r.status.code(), Some(2), "{out:?}: {}", text(&r));
            assert!(text(&r).contains("#SBATCH line"), "{out:?}: {}", text(&r));
            assert!(r.stdout.is_empty(), "{out:?}: {}", text(&r));
            assert!(!o.exists(), "{out:?}: the sweep folder was made");
        }
    }
    assert!(!dir.path().join("pwned").exists());
}

/// `--records` that is the sweep folder, lies inside it or holds it would lose run folders'
/// checkpoints when a record is saved: refused (exit 2) before anything is written.
#[test]
fn records_overlapping_the_sweep_folder_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path());
    let out = dir.path().join("out");
    for (records, how) in [
        (out.clone(), "is"),
        (dir.path().join("./x/../out"), "is"),
        (out.join("records"), "lies inside"),
        (dir.path().to_path_buf(), "holds"),
    ] {
        let r = tempdata(&[
            "sweep",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--records",
            records.to_str().unwrap(),
        ]);
        assert_eq!(r.status.code(), Some(2), "{}", text(&r));
        assert!(
            text(&r).contains(&format!("{how} the sweep folder")),
            "{}",
            text(&r)
        );
        assert!(!out.exists(), "the sweep started");
    }
}

/// A `dataset.path` that is no HDF5 file (`/etc/passwd`) is refused with the task and the path
/// (exit 3) before any run folder or manifest is made.
#[test]
fn a_dataset_path_that_is_not_hdf5_is_refused_before_any_run_folder() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("passwd.toml");
    std::fs::write(
        &file,
        SWEEP.replace(
            "dataset = { collect = { steps = 20000, seed = 9 } }",
            r#"dataset = { path = "/etc/passwd" }"#,
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let r = tempdata(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(3), "{}", text(&r));
    assert!(
        text(&r).contains("task pointmaze-umaze: dataset.path /etc/passwd: not an HDF5 file"),
        "{}",
        text(&r)
    );
    assert!(!out.exists(), "a run folder was made");
}

/// Runs that fail on bad input (a file with the HDF5 signature and nothing after it) make the
/// sweep exit 3, as each run does, not 1.
#[test]
fn a_sweep_whose_runs_fail_on_bad_input_exits_3() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = b"\x89HDF\r\n\x1a\n".to_vec();
    bytes.resize(4096, 0);
    std::fs::write(dir.path().join("broken.hdf5"), bytes).unwrap();
    let file = dir.path().join("broken.toml");
    std::fs::write(
        &file,
        SWEEP.replace(
            "dataset = { collect = { steps = 20000, seed = 9 } }",
            r#"dataset = { path = "broken.hdf5" }"#,
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let (f, o) = (file.to_str().unwrap(), out.to_str().unwrap());
    let r = tempdata(&["sweep", f, "--out", o, "--jobs", "2", "--only", "gcbc/"]);
    assert_eq!(r.status.code(), Some(3), "{}", text(&r));
    assert!(text(&r).contains("2 run(s) failed"), "{}", text(&r));
}

/// `set = ["steps=50\nlr=5"]` would train with `steps=50` and drop `lr` without a word.
#[test]
fn an_override_with_a_line_break_is_refused_by_key() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("set.toml");
    std::fs::write(
        &file,
        SWEEP.replace(
            r#"set = ["value_hidden"#,
            r#"set = ["steps=50\nlr=5", "value_hidden"#,
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let r = tempdata(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--dry-run",
    ]);
    assert_eq!(r.status.code(), Some(2), "{}", text(&r));
    assert!(
        text(&r).contains(r#"override "steps" holds the control character '\n'"#),
        "{}",
        text(&r)
    );
}
