//! Smoke tests of every command, called as a user would, with tiny budgets.

mod common;

use std::process::{Command, Output};

use common::bin::{hdf5_in_process, output, stderr, stdout, tempdata};

/// `tempdata envs` with no D4RL assets to be found (an empty cache, no folder named).
fn envs_without_assets(args: &[&str]) -> Output {
    let cache = tempfile::tempdir().unwrap();
    output(
        Command::new(env!("CARGO_BIN_EXE_tempdata"))
            .args(args)
            .env("TEMPDATA_CACHE", cache.path())
            .env_remove("TEMPDATA_D4RL_ASSETS")
            .env_remove("TEMPDATA_OGBENCH_ASSETS"),
    )
}

#[test]
fn envs_lists_every_environment() {
    let o = envs_without_assets(&["envs"]);
    assert!(
        stdout(&o).contains("tempdata assets fetch d4rl") && !stdout(&o).contains("@d4rl "),
        "{}",
        stdout(&o)
    );
    assert!(
        stdout(&o).contains("tempdata assets fetch ogbench")
            && !stdout(&o).contains("ogbench-antmaze-large "),
        "{}",
        stdout(&o)
    );
    assert!(o.status.success(), "{}", stderr(&o));
    for name in [
        "pointmaze-umaze",
        "pointmaze-large",
        "antmaze-umaze",
        "antmaze-ultra",
        "kitchen-partial",
        "kitchen-mixed",
        "visual-kitchen-mixed",
    ] {
        assert!(stdout(&o).contains(name), "{name} missing:\n{}", stdout(&o));
    }
    let o = envs_without_assets(&["envs", "--json"]);
    let rows: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 11);
    assert!(rows
        .as_array()
        .unwrap()
        .iter()
        .all(|r| r["model"] == "builtin"));
    assert_eq!(rows[3]["name"], "antmaze-umaze");
    assert_eq!(rows[3]["obs_dim"], 29);
    assert_eq!(rows[8]["name"], "kitchen-mixed");
    assert_eq!(
        (rows[8]["obs_dim"].as_u64(), rows[8]["maze_cells"].as_str()),
        (Some(30), Some("-"))
    );
    assert!(rows[8]["pixels"].is_null());
    assert_eq!(
        (rows[10]["name"].as_str(), rows[10]["pixels"].as_u64()),
        (Some("visual-kitchen-mixed"), Some(64))
    );
    // Where OGBench's and D4RL's files are found (CI fetches both), their environments follow:
    // OGBench's eight mazes after tempdata's own, then the @d4rl variants.
    let o = tempdata(&["envs", "--json"]);
    let rows: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let rows = rows.as_array().unwrap();
    let og = match tempdata::assets::OgbenchAssets::locate(None) {
        Ok(Some(_)) => 8,
        _ => 0,
    };
    assert!(rows[11..11 + og].iter().all(|r| r["model"] == "ogbench"));
    if og > 0 {
        assert_eq!(rows[16]["name"], "ogbench-antmaze-large");
        assert_eq!(
            (
                rows[16]["obs_dim"].as_u64(),
                rows[16]["max_episode_steps"].as_u64()
            ),
            (Some(29), Some(1000))
        );
    }
    if let Ok(Some(_)) = tempdata::assets::D4rlAssets::locate(None) {
        assert_eq!(rows.len(), 19 + og);
        assert_eq!(rows[16 + og]["name"], "kitchen-mixed@d4rl");
        assert_eq!(rows[16 + og]["model"], "d4rl");
        assert!(rows[11 + og..].iter().all(|r| r["model"] == "d4rl"));
    }
}

/// `train --list-presets` prints every preset file with its sources, and a run written from a
/// preset carries the file's values (TempDATA on the Kitchen: the paper's appendix skill_dim 10).
#[test]
fn list_presets_prints_the_files_that_runs_are_built_from() {
    let o = tempdata(&["train", "--list-presets"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    for header in [
        "## configs/sizes.toml",
        "## configs/domains/visual-kitchen.toml",
        "## configs/tempdata/kitchen.toml",
        "## configs/hiql/antmaze-ultra.toml",
        "## configs/hilp/pointmaze.toml",
        "## configs/gcbc/antmaze.toml",
    ] {
        assert!(text.contains(header), "{header} missing");
    }
    assert!(text.contains("skill_dim = 10") && text.contains("way_steps = 50"));
    let o = tempdata(&["train", "--list-presets", "--resume", "/nonexistent"]);
    assert!(!o.status.success(), "--list-presets and --resume conflict");
}

#[test]
fn collect_then_info_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("pm.hdf5");
    let f = file.to_str().unwrap();
    let o = tempdata(&[
        "collect",
        "--env",
        "pointmaze-umaze",
        "--steps",
        "5000",
        "--seed",
        "2",
        "--out",
        f,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("wrote 5000 rows"), "{}", stderr(&o));
    assert!(stdout(&o).is_empty(), "collect keeps stdout clean");

    let o = tempdata(&["dataset", "info", f, "--env", "pointmaze-umaze", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(s["rows"], 5000);
    assert_eq!(s["obs_dim"], 4);
    assert!(s["trajectories"].as_u64().unwrap() > 10);
    assert_eq!(s["env"]["cells_visited"], 7);
    assert_eq!(s["env"]["positions_in_walls"], 0);
    assert!(s["env"]["mismatch"].is_null());

    // The crash guard's child opens the datasets the parent reads; a flag it did not understand
    // would fail it silently and leave training unguarded.
    let o = tempdata(&["dataset", "read-check", "--skip-pixels", "--skip-extras", f]);
    assert!(o.status.success(), "{}", stderr(&o));

    // The same file checked against the ant is bad input: exit code 3, reason on stderr.
    let o = tempdata(&["dataset", "info", f, "--env", "antmaze-umaze"]);
    assert_eq!(o.status.code(), Some(3));
    assert!(
        stderr(&o).contains("observations have 4 columns"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_input_gets_a_clear_error_and_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.hdf5");
    std::fs::write(&junk, "not hdf5").unwrap();
    let o = tempdata(&["dataset", "info", junk.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(3));
    assert!(
        stderr(&o).contains("junk.hdf5") && stderr(&o).contains("not an HDF5 file"),
        "{}",
        stderr(&o)
    );

    let o = tempdata(&[
        "collect",
        "--env",
        "pointmaze-huge",
        "--steps",
        "10",
        "--out",
        "x.hdf5",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("pointmaze-huge") && stderr(&o).contains("pointmaze-umaze"),
        "{}",
        stderr(&o)
    );

    let out = dir.path().join("ant.hdf5");
    let o = tempdata(&[
        "collect",
        "--env",
        "antmaze-umaze",
        "--controller",
        "no/such/actor.safetensors",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("no/such/actor.safetensors") && stderr(&o).contains("expert train"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());

    // With the committed controller, one AntMaze episode: 1001 rows and a coverage image.
    let o = tempdata(&[
        "collect",
        "--env",
        "antmaze-umaze",
        "--trajectories",
        "1",
        "--seed",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("wrote 1001 rows (1 episodes)"),
        "{}",
        stderr(&o)
    );
    assert!(std::fs::read(out.with_extension("coverage.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));

    let o = tempdata(&["collect", "--env", "pointmaze-umaze"]);
    assert_eq!(o.status.code(), Some(2), "missing --out is a usage error");
}

/// `eval --along-path K` aims at K goals along the maze's shortest path from the start cell to
/// the benchmark goal (the last one), saves them as path-eval.json beside an untouched
/// eval.json, and refuses mazes without a fixed start.
#[test]
fn eval_along_the_shortest_path_reports_success_against_path_length() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("ant.hdf5");
    let run = dir.path().join("run");
    let (d, rs) = (data.to_str().unwrap(), run.to_str().unwrap());
    let o = tempdata(&[
        "collect",
        "--env",
        "antmaze-umaze",
        "--trajectories",
        "1",
        "--seed",
        "3",
        "--out",
        d,
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = tempdata(&[
        "train",
        "--env",
        "antmaze-umaze",
        "--dataset",
        d,
        "--agent",
        "gcbc",
        "--preset",
        "quick",
        "--set",
        "steps=20",
        "--set",
        "eval_episodes=2",
        "--seed",
        "1",
        "--out",
        rs,
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let eval_before = std::fs::read(run.join("eval.json")).unwrap();
    let o = tempdata(&[
        "eval",
        "--run",
        rs,
        "--along-path",
        "3",
        "--episodes",
        "2",
        "--seed",
        "5",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let path: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // The U: (1,1) → (1,3) → (3,3) → (3,1), six cells; three goals at 2, 4 and 6 of them.
    assert_eq!(path["start"], serde_json::json!([1, 1]));
    assert_eq!(path["goal"], serde_json::json!([3, 1]));
    let points = path["points"].as_array().unwrap();
    let at: Vec<u64> = points
        .iter()
        .map(|p| p["cells_from_start"].as_u64().unwrap())
        .collect();
    assert_eq!(at, [2, 4, 6]);
    assert_eq!(points[0]["cell"], serde_json::json!([1, 3]));
    assert_eq!(points[1]["cell"], serde_json::json!([3, 3]));
    assert_eq!(
        points[0]["goal"],
        serde_json::json!([8.0, 0.0]),
        "the cell's centre"
    );
    assert!(points[2]["goal"].is_null(), "the benchmark's own goal");
    for p in points {
        let rate = p["success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate), "{p}");
    }
    let saved: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("path-eval.json")).unwrap()).unwrap();
    assert_eq!(saved, path);
    assert_eq!(std::fs::read(run.join("eval.json")).unwrap(), eval_before);
    // On a sweep's run (a committed record's manifest, its evaluation 6 goals of 50 episodes
    // of seed 4242) the held-out path evaluation stays; only the sweep's own settings replace it.
    let record = "docs/results/antmaze/runs/antmaze-umaze-diverse/gcbc/quick/seed-61/manifest.json";
    let mut manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(record).unwrap()).unwrap();
    manifest["eval"]["seed"] = serde_json::json!(4242);
    std::fs::write(run.join("manifest.json"), manifest.to_string()).unwrap();
    let path_before = std::fs::read(run.join("path-eval.json")).unwrap();
    let o = tempdata(&[
        "eval",
        "--run",
        rs,
        "--along-path",
        "2",
        "--episodes",
        "2",
        "--seed",
        "6",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not saved: path-eval.json keeps the sweep's held-out evaluation (6 goals, 50 episodes, seed 4242)"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read(run.join("path-eval.json")).unwrap(),
        path_before
    );

    let pm = dir.path().join("pm.hdf5");
    let pr = dir.path().join("pm-run");
    assert!(tempdata(&[
        "collect",
        "--env",
        "pointmaze-umaze",
        "--steps",
        "2000",
        "--out",
        pm.to_str().unwrap(),
        "--quiet",
    ])
    .status
    .success());
    assert!(tempdata(&[
        "train",
        "--env",
        "pointmaze-umaze",
        "--dataset",
        pm.to_str().unwrap(),
        "--agent",
        "gcbc",
        "--set",
        "steps=5",
        "--set",
        "eval_episodes=1",
        "--out",
        pr.to_str().unwrap(),
        "--quiet",
    ])
    .status
    .success());
    let o = tempdata(&["eval", "--run", pr.to_str().unwrap(), "--along-path", "2"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("starts its episodes anywhere"),
        "{}",
        stderr(&o)
    );
    let o = tempdata(&["eval", "--run", rs, "--along-path", "2", "--goal", "1,1"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "--goal and --along-path exclude each other"
    );
}

/// `eval --plan` steers a skill policy by test-time planning, leaves the run's results alone,
/// and is refused by name for an agent without a skill policy.
#[test]
fn eval_plan_steers_a_skill_policy_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let pm = dir.path().join("pm.hdf5");
    let pm = pm.to_str().unwrap();
    let o = tempdata(&[
        "collect",
        "--env",
        "pointmaze-umaze",
        "--steps",
        "2000",
        "--out",
        pm,
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let train = |agent: &str| {
        let run = dir.path().join(agent);
        let o = tempdata(&[
            "train",
            "--env",
            "pointmaze-umaze",
            "--dataset",
            pm,
            "--agent",
            agent,
            "--preset",
            "quick",
            "--set",
            "steps=20",
            "--set",
            "eval_episodes=2",
            "--set",
            "tempdata.repr_steps=10",
            "--set",
            "tempdata.model_steps=5",
            "--out",
            run.to_str().unwrap(),
            "--quiet",
        ]);
        assert!(o.status.success(), "{agent}: {}", stderr(&o));
        run
    };
    for agent in ["hilp", "tempdata"] {
        let run = train(agent);
        let rs = run.to_str().unwrap();
        let before = std::fs::read(run.join("eval.json")).unwrap();
        let eval = |extra: &[&str]| {
            let mut args = vec![
                "eval",
                "--run",
                rs,
                "--episodes",
                "3",
                "--seed",
                "4",
                "--json",
            ];
            args.extend_from_slice(extra);
            let o = tempdata(&args);
            assert!(o.status.success(), "{agent} {extra:?}: {}", stderr(&o));
            serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
        };
        let planned = eval(&[
            "--plan",
            "2",
            "--plan-states",
            "300",
            "--plan-neighbours",
            "5",
        ]);
        assert_eq!(planned["episodes"], 3);
        let rate = planned["success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate), "{planned}");
        assert_eq!(
            eval(&[
                "--plan",
                "2",
                "--plan-states",
                "300",
                "--plan-neighbours",
                "5"
            ]),
            planned
        );
        assert_eq!(
            std::fs::read(run.join("eval.json")).unwrap(),
            before,
            "{agent}"
        );
        // The plain policy on the same episodes (this one may replace eval.json).
        assert_ne!(
            planned["final_distances"],
            eval(&[])["final_distances"],
            "{agent}: the plan changed no episode"
        );
    }
    let gcbc = train("gcbc");
    let o = tempdata(&["eval", "--run", gcbc.to_str().unwrap(), "--plan", "3"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("gcbc agent has none"), "{}", stderr(&o));
    let o = tempdata(&[
        "eval",
        "--run",
        gcbc.to_str().unwrap(),
        "--plan-states",
        "10",
    ]);
    assert_eq!(o.status.code(), Some(2), "--plan-states needs --plan");
    let hilp = dir.path().join("hilp");
    let o = tempdata(&[
        "eval",
        "--run",
        hilp.to_str().unwrap(),
        "--plan",
        "3",
        "--plan-neighbours",
        "400",
        "--plan-states",
        "300",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("neighbours"), "{}", stderr(&o));
}

/// `eval --untrained` evaluates the run's agent as its training started: the same episodes
/// end elsewhere than under the checkpoint, and eval.json keeps the trained result.
#[test]
fn eval_untrained_is_the_run_before_its_first_update() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("pm.hdf5");
    let run = dir.path().join("run");
    let (d, rs) = (data.to_str().unwrap(), run.to_str().unwrap());
    assert!(tempdata(&[
        "collect",
        "--env",
        "pointmaze-umaze",
        "--steps",
        "3000",
        "--out",
        d
    ])
    .status
    .success());
    let o = tempdata(&[
        "train",
        "--env",
        "pointmaze-umaze",
        "--dataset",
        d,
        "--agent",
        "gcbc",
        "--preset",
        "quick",
        "--set",
        "steps=200",
        "--set",
        "eval_episodes=2",
        "--out",
        rs,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The same --out again would delete the run: refused unless --force, nothing touched.
    let ckpt = std::fs::read(run.join("checkpoint/params.safetensors")).unwrap();
    let o = tempdata(&[
        "train",
        "--env",
        "pointmaze-umaze",
        "--dataset",
        d,
        "--agent",
        "gcbc",
        "--set",
        "steps=20",
        "--out",
        rs,
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("already holds a run") && stderr(&o).contains("--force"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read(run.join("checkpoint/params.safetensors")).unwrap(),
        ckpt
    );
    // Resuming the finished run does nothing and says so.
    let o = tempdata(&["train", "--resume", rs]);
    assert!(
        o.status.success() && stderr(&o).contains("nothing to do"),
        "{}",
        stderr(&o)
    );
    // Settings that a resume or a --set cannot apply are refused by name, not ignored.
    let o = tempdata(&["train", "--resume", rs, "--set", "steps=400"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--set cannot apply"), "{}", stderr(&o));
    let o = tempdata(&[
        "train",
        "--env",
        "pointmaze-umaze",
        "--dataset",
        d,
        "--set",
        "env=antmaze-umaze",
        "--out",
        dir.path().join("r3").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("env is set by --env"), "{}", stderr(&o));
    // Killed between a checkpoint write's two renames, with a dead writer's temporaries left:
    // resume brings the checkpoint back and cleans up.
    std::fs::rename(run.join("checkpoint"), run.join(".checkpoint.aside")).unwrap();
    std::fs::create_dir_all(run.join(".checkpoint.tmp-999999999")).unwrap();
    std::fs::write(run.join("eval.tmp-999999999"), b"{").unwrap();
    let o = tempdata(&["train", "--resume", rs]);
    assert!(
        o.status.success() && stderr(&o).contains("nothing to do"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read(run.join("checkpoint/params.safetensors")).unwrap(),
        ckpt
    );
    assert!(
        !run.join(".checkpoint.aside").exists()
            && !run.join(".checkpoint.tmp-999999999").exists()
            && !run.join("eval.tmp-999999999").exists()
    );
    let o = tempdata(&[
        "eval",
        "--run",
        rs,
        "--episodes",
        "2",
        "--seed",
        "3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let trained = std::fs::read_to_string(run.join("eval.json")).unwrap();
    let t: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let o = tempdata(&[
        "eval",
        "--run",
        rs,
        "--episodes",
        "2",
        "--seed",
        "3",
        "--untrained",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let u: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!((&u["episodes"], &u["seed"]), (&t["episodes"], &t["seed"]));
    assert_ne!(
        u["final_distances"], t["final_distances"],
        "200 updates must change where the episodes end"
    );
    assert_eq!(
        std::fs::read_to_string(run.join("eval.json")).unwrap(),
        trained,
        "an untrained evaluation is not the run's result"
    );
    let again = tempdata(&[
        "eval",
        "--run",
        rs,
        "--episodes",
        "2",
        "--seed",
        "3",
        "--untrained",
        "--json",
    ]);
    assert_eq!(
        stdout(&again),
        stdout(&o),
        "the untrained agent is the run's seed, every time"
    );
    // A smaller evaluation does not replace a bigger one unless asked; zero episodes is refused.
    let o = tempdata(&["eval", "--run", rs, "--episodes", "1", "--seed", "3"]);
    assert!(
        o.status.success() && stderr(&o).contains("not saved"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_to_string(run.join("eval.json")).unwrap(),
        trained
    );
    assert!(tempdata(&[
        "eval",
        "--run",
        rs,
        "--episodes",
        "1",
        "--seed",
        "3",
        "--replace"
    ])
    .status
    .success());
    assert!(std::fs::read_to_string(run.join("eval.json"))
        .unwrap()
        .contains("\"episodes\": 1"));
    assert_eq!(
        tempdata(&["eval", "--run", rs, "--episodes", "0"])
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn bench_encoder_reports_every_encoder_and_the_candle_reference() {
    let o = tempdata(&[
        "bench",
        "encoder",
        "--batch",
        "2",
        "--batches",
        "1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let names: Vec<&str> = rows
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["encoder"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["Conv", "ImpalaSmall", "Conv (candle conv2d)"]);
    for r in rows.as_array().unwrap() {
        assert!(
            r["train_images_per_s"].as_f64().unwrap() > 0.0
                && r["forward_images_per_s"].as_f64().unwrap()
                    >= r["train_images_per_s"].as_f64().unwrap() * 0.5,
            "{r}"
        );
    }
}

/// `bench train --pixels` times the visual kitchen's settings (conv encoder, batch 256) on
/// 64×64 images; without it the rows say no encoder.
#[test]
fn bench_train_measures_pixel_updates_with_the_visual_settings() {
    let rows = |extra: &[&str]| -> Vec<serde_json::Value> {
        let mut args = vec![
            "bench",
            "train",
            "--updates",
            "1",
            "--sizes",
            "quick",
            "--agents",
            "gcbc",
            "--json",
        ];
        args.extend_from_slice(extra);
        let o = tempdata(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_str::<serde_json::Value>(&stdout(&o))
            .unwrap()
            .as_array()
            .unwrap()
            .clone()
    };
    let pixels = rows(&["--pixels"]);
    assert_eq!(pixels.len(), 1, "{pixels:?}");
    let r = &pixels[0];
    assert_eq!(
        (
            r["agent"].as_str(),
            r["encoder"].as_str(),
            r["batch"].as_u64()
        ),
        (Some("gcbc"), Some("conv"), Some(256)),
        "{r}"
    );
    assert!(r["updates_per_s"].as_f64().unwrap() > 0.0, "{r}");
    let state = rows(&[]);
    assert!(state[0]["encoder"].is_null(), "{:?}", state[0]);
    assert!(
        state[0]["updates_per_s"].as_f64().unwrap() > r["updates_per_s"].as_f64().unwrap(),
        "a state update must be cheaper than a pixel one"
    );
}
/// `bench loop` times each cost of a run besides its updates once and projects it over the
/// preset's run: every phase's updates, the scheduled rollout additions, the evaluations and
/// the checkpoints, with shares that add up to the whole.
#[test]
fn bench_loop_projects_every_part_of_a_run() {
    let o = tempdata(&[
        "bench",
        "loop",
        "--env",
        "pointmaze-umaze",
        "--preset",
        "quick",
        "--rows",
        "5000",
        "--updates",
        "2",
        "--threads",
        "1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let parts: Vec<serde_json::Value> = serde_json::from_str(&stdout(&o)).unwrap();
    let names: Vec<&str> = parts.iter().map(|p| p["part"].as_str().unwrap()).collect();
    assert_eq!(
        names[..3],
        ["updates: repr", "updates: model", "updates: policy"]
    );
    assert!(names[3].starts_with("rollout addition ("), "{names:?}");
    assert!(names[4].starts_with("evaluation ("), "{names:?}");
    assert_eq!(names[5], "checkpoint");
    let mut share = 0.0;
    for p in &parts {
        assert!(p["seconds_each"].as_f64().unwrap() > 0.0, "{p}");
        assert!(p["count"].as_u64().unwrap() >= 1, "{p}");
        share += p["percent_of_run"].as_f64().unwrap();
    }
    assert!((share - 100.0).abs() < 1e-6, "shares add to {share}");
}

#[test]
fn bench_reports_both_loops() {
    let o = tempdata(&[
        "bench",
        "env",
        "--env",
        "pointmaze-umaze",
        "--seconds",
        "0.05",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let r = &rows[0];
    assert!(r["bare_mj_steps_per_s"].as_f64().unwrap() > 1000.0);
    assert!(r["env_steps_per_s"].as_f64().unwrap() > 1000.0);
}

#[test]
fn kitchen_collection_writes_a_demonstration_file() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("kitchen-partial.hdf5");
    let f = file.to_str().unwrap();
    let o = tempdata(&[
        "collect",
        "--env",
        "kitchen-partial-v0",
        "--demos",
        "0",
        "--out",
        f,
    ]);
    assert_eq!(o.status.code(), Some(2), "--demos 0 is bad usage");
    assert!(stderr(&o).contains("--demos"), "{}", stderr(&o));
    let o = tempdata(&[
        "collect",
        "--env",
        "kitchen-partial",
        "--demos",
        "1",
        "--seed",
        "1",
        "--action-noise",
        "0",
        "--out",
        f,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("(1 demonstrations)"), "{}", stderr(&o));
    // "... : N of M scripted subtasks completed": each stays done to the demonstration's end.
    let completed: usize = stderr(&o)
        .split(": ")
        .last()
        .and_then(|t| t.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no subtask count in {}", stderr(&o)));
    let o = tempdata(&["dataset", "info", f, "--env", "kitchen-partial", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let k = &serde_json::from_str::<serde_json::Value>(&stdout(&o)).unwrap()["env"]["kitchen"];
    assert_eq!(k["trajectories"], 1, "{k}");
    let per = k["ended_done"].as_array().unwrap();
    assert_eq!(per.len(), 7, "{k}");
    let ended: u64 = per.iter().map(|p| p[1].as_u64().unwrap()).sum();
    assert!(
        completed > 0 && ended == completed as u64,
        "{ended} done at the end, {completed} completed: {k}"
    );
    let o = tempdata(&["dataset", "info", f, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(s["obs_dim"], 60);
    assert_eq!(s["trajectories"], 1);
    assert!(s["pixels"].is_null());

    // The pixel dataset: the same rows, each rendered from its observation.
    let rendered = dir.path().join("visual.hdf5");
    let r = rendered.to_str().unwrap();
    let o = tempdata(&[
        "dataset",
        "render",
        f,
        "--env",
        "kitchen-partial",
        "--camera",
        "sideways",
        "--out",
        r,
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "a bad camera is bad usage: {}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("sideways"), "{}", stderr(&o));
    assert!(!rendered.exists(), "a refused render must not leave a file");
    let o = tempdata(&[
        "dataset",
        "render",
        f,
        "--env",
        "kitchen-partial",
        "--side",
        "16",
        "--out",
        r,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = tempdata(&["dataset", "info", r, "--json"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["pixels"], serde_json::json!([16, 16, 3]));
    assert_eq!(v["rows"], s["rows"]);
    // The states keep where they were collected; the images say where they were rendered.
    assert_eq!(v["collected_in"], s["collected_in"]);
    assert_eq!(v["rendered_in"]["env"], "kitchen-partial");
    assert_eq!(v["rendered_in"]["sim_model"], "builtin");
    assert_eq!(
        v["rendered_in"]["sim_model_sha256"],
        s["collected_in"]["sim_model_sha256"]
    );
    let px = tempdata::data::D4rlFile::read(&rendered)
        .unwrap()
        .pixels
        .unwrap();
    let (first, last) = (px.image(0), px.image(px.rows - 1));
    let changed = first.iter().zip(last).filter(|(a, b)| a != b).count();
    assert!(
        changed > 10,
        "the first and last frames of a demonstration differ in only {changed} bytes"
    );

    // A tiny run, evaluated toward one element's goal (not written to eval.json).
    let run = dir.path().join("run");
    let rs = run.to_str().unwrap();
    let o = tempdata(&[
        "train",
        "--env",
        "kitchen-partial",
        "--dataset",
        f,
        "--agent",
        "gcbc",
        "--preset",
        "quick",
        "--set",
        "steps=3",
        "--set",
        "eval_episodes=1",
        "--out",
        rs,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::remove_file(run.join("eval.json")).unwrap();
    let o = tempdata(&[
        "eval",
        "--run",
        rs,
        "--episodes",
        "1",
        "--element",
        "light-switch",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(e["subtasks"].as_array().map(|a| a.len()), Some(1));
    assert!(
        !run.join("eval.json").exists(),
        "a single-element evaluation is not the run's result"
    );
    let o = tempdata(&[
        "eval",
        "--run",
        rs,
        "--episodes",
        "1",
        "--element",
        "light-switch",
        "--untrained",
    ]);
    assert!(
        o.status.success() && stdout(&o).contains("(gcbc untrained)"),
        "{}",
        stdout(&o)
    );
    assert!(!run.join("eval.json").exists());
    let o = tempdata(&["eval", "--run", rs, "--element", "oven"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("light-switch"), "{}", stderr(&o));
}

/// The pixel Kitchen end to end with TempDATA: collect (every row rendered), train its three
/// phases with image rollouts, evaluate on renders and write a video of the episode.
#[test]
fn visual_kitchen_pipeline_runs_tempdata_on_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("visual-kitchen-partial.hdf5");
    let f = file.to_str().unwrap();
    let o = tempdata(&[
        "collect",
        "--env",
        "visual-kitchen-partial",
        "--demos",
        "1",
        "--seed",
        "2",
        "--out",
        f,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let run = dir.path().join("run");
    let rs = run.to_str().unwrap();
    let tiny = [
        "--set",
        "steps=10",
        "--set",
        "tempdata.repr_steps=2",
        "--set",
        "tempdata.model_steps=2",
        "--set",
        "batch_size=4",
        "--set",
        "value_hidden=[16,16]",
        "--set",
        "actor_hidden=[16,16]",
        "--set",
        "tempdata.rollout_fraction=0.01",
        "--set",
        "eval_episodes=1",
    ];
    let args = [
        &[
            "train",
            "--env",
            "visual-kitchen-partial",
            "--dataset",
            f,
            "--agent",
            "tempdata",
            "--preset",
            "quick",
            "--out",
            rs,
        ][..],
        &tiny[..],
    ]
    .concat();
    let o = tempdata(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(config.contains("encoder = \"conv\""), "{config}");
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let buffer = metrics
        .lines()
        .rfind(|l| l.contains("rollout/buffer_size"))
        .unwrap();
    assert!(
        buffer.rsplit(',').next().unwrap().parse::<f64>().unwrap() > 0.0,
        "no image rollouts were added: {buffer}"
    );
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("eval.json")).unwrap()).unwrap();
    assert_eq!(
        (e["env"].as_str(), e["mean_length"].as_f64()),
        (Some("visual-kitchen-partial"), Some(280.0))
    );
    let videos = dir.path().join("videos");
    let o = tempdata(&[
        "eval",
        "--run",
        rs,
        "--episodes",
        "1",
        "--video",
        videos.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mp4: Vec<_> = std::fs::read_dir(&videos)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "mp4"))
        .collect();
    assert_eq!(mp4.len(), 1, "one video per episode");
    assert!(mp4[0].metadata().unwrap().len() > 1000);
}

/// `runs` tells finished, partial and unreadable run folders apart, with steps and success.
#[test]
fn runs_lists_each_run_folder_with_its_state() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("pm.hdf5");
    let runs = dir.path().join("runs");
    let d = data.to_str().unwrap();
    assert!(tempdata(&[
        "--threads",
        "1",
        "collect",
        "--env",
        "pointmaze-umaze",
        "--steps",
        "3000",
        "--out",
        d
    ])
    .status
    .success());
    let done = runs.join("done");
    let o = tempdata(&[
        "train",
        "--env",
        "pointmaze-umaze",
        "--dataset",
        d,
        "--agent",
        "gcbc",
        "--preset",
        "quick",
        "--set",
        "steps=200",
        "--set",
        "eval_episodes=2",
        "--set",
        "eval_interval=100",
        "--out",
        done.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The same run with a longer schedule: its checkpoint is short of the end.
    let partial = runs.join("nested/partial");
    std::fs::create_dir_all(&partial).unwrap();
    for f in ["config.toml", "metrics.jsonl"] {
        std::fs::copy(done.join(f), partial.join(f)).unwrap();
    }
    let cfg = std::fs::read_to_string(partial.join("config.toml"))
        .unwrap()
        .replace("steps = 200", "steps = 900");
    std::fs::write(partial.join("config.toml"), cfg).unwrap();
    copy_dir(&done.join("checkpoint"), &partial.join("checkpoint"));
    std::fs::create_dir_all(runs.join("broken")).unwrap();
    std::fs::write(runs.join("broken/config.toml"), "agent = [").unwrap();

    let o = tempdata(&["runs", runs.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: Vec<serde_json::Value> = serde_json::from_str(&stdout(&o)).unwrap();
    let by_name = |n: &str| {
        rows.iter()
            .find(|r| r["path"].as_str().unwrap().ends_with(n))
            .unwrap_or_else(|| panic!("{n} missing: {rows:?}"))
    };
    assert_eq!(rows.len(), 3);
    let r = by_name("done");
    assert_eq!(
        (
            r["state"].as_str(),
            r["agent"].as_str(),
            r["step"].as_u64(),
            r["total"].as_u64()
        ),
        (Some("finished"), Some("gcbc"), Some(200), Some(200))
    );
    assert!(
        r["success"]
            .as_f64()
            .is_some_and(|s| (0.0..=1.0).contains(&s)),
        "{r}"
    );
    let r = by_name("partial");
    assert_eq!(
        (
            r["state"].as_str(),
            r["saved"].as_u64(),
            r["total"].as_u64()
        ),
        (Some("partial"), Some(200), Some(900))
    );
    let r = by_name("broken");
    assert_eq!(r["state"].as_str(), Some("broken"));
    assert!(r["error"].as_str().unwrap().contains("config.toml"), "{r}");
    let table = stdout(&tempdata(&["runs", runs.to_str().unwrap()]));
    assert!(
        table.contains("3 runs: 1 finished, 1 running or stopped, 1 unreadable"),
        "{table}"
    );
    assert!(
        table
            .lines()
            .any(|l| l.starts_with("nested/partial") && l.contains("200 / 900")),
        "{table}"
    );
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

/// `doctor` checks every part on this (fully installed) machine and says where it looked.
#[test]
fn doctor_checks_the_machine() {
    let o = tempdata(&["doctor", "--json", "--threads", "1"]);
    assert!(o.status.success(), "{}{}", stdout(&o), stderr(&o));
    let checks: Vec<serde_json::Value> = serde_json::from_str(&stdout(&o)).unwrap();
    let names: Vec<&str> = checks.iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "mujoco",
            "rendering",
            "hdf5",
            "cpu",
            "threads",
            "disk",
            "font",
            "gpu",
            "slurm"
        ]
    );
    let level = |n: &str| {
        checks.iter().find(|c| c["name"] == n).unwrap()["level"]
            .as_str()
            .unwrap()
            .to_string()
    };
    for n in ["mujoco", "rendering", "hdf5", "font"] {
        assert_eq!(level(n), "ok", "{checks:?}");
    }
    let detail = |n: &str| {
        checks.iter().find(|c| c["name"] == n).unwrap()["detail"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert!(
        detail("mujoco").starts_with("2.2.2 (") && detail("mujoco").contains("libmujoco"),
        "{}",
        detail("mujoco")
    );
    assert!(
        detail("threads").contains("1 worker threads"),
        "--threads reaches the pool: {}",
        detail("threads")
    );
    // A folder that does not exist: the disk check warns and says what to pass.
    let o = tempdata(&["doctor", "--dir", "/nonexistent/runs"]);
    assert!(o.status.success());
    assert!(
        stdout(&o).lines().any(|l| l.starts_with("warn  disk")),
        "{}",
        stdout(&o)
    );
    let o = tempdata(&["--threads", "0", "doctor"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// Shell completions and man pages come from the same command definitions as `--help`.
#[test]
fn completions_and_man_pages_cover_every_command() {
    let bash = stdout(&tempdata(&["completions", "bash"]));
    let zsh = stdout(&tempdata(&["completions", "zsh"]));
    assert!(
        zsh.starts_with("#compdef tempdata"),
        "{}",
        &zsh[..zsh.len().min(80)]
    );
    let dir = tempfile::tempdir().unwrap();
    let o = tempdata(&["man", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for cmd in ["collect", "train", "sweep", "report", "runs", "doctor"] {
        assert!(
            bash.contains(cmd) && zsh.contains(cmd),
            "{cmd} missing from the completions"
        );
        let page = std::fs::read_to_string(dir.path().join(format!("tempdata-{cmd}.1"))).unwrap();
        assert!(
            page.starts_with(".ie") || page.starts_with(".TH"),
            "{cmd}: {}",
            &page[..page.len().min(60)]
        );
        assert!(page.contains(&format!("tempdata\\-{cmd}")), "{cmd}");
    }
    assert!(std::fs::read_to_string(dir.path().join("tempdata.1"))
        .unwrap()
        .contains("sweep"));
    assert!(
        std::fs::read_dir(dir.path()).unwrap().all(|e| e
            .unwrap()
            .path()
            .extension()
            .is_some_and(|x| x == "1")),
        "no temp files left"
    );
}

/// `report --html` is a page a real browser loads without console errors, with the report's
/// numbers in its tables and each run's video playable (headless Chromium; CI installs it).
#[test]
fn html_report_loads_in_a_browser_with_playable_videos() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("pm.hdf5");
    let runs = dir.path().join("runs");
    let d = data.to_str().unwrap();
    assert!(tempdata(&[
        "collect",
        "--env",
        "pointmaze-umaze",
        "--steps",
        "3000",
        "--out",
        d
    ])
    .status
    .success());
    for (agent, seed) in [("gcbc", "1"), ("gcbc", "2"), ("gciql", "1")] {
        let out = runs.join(format!("{agent}-{seed}"));
        let o = tempdata(&[
            "train",
            "--env",
            "pointmaze-umaze",
            "--dataset",
            d,
            "--agent",
            agent,
            "--preset",
            "quick",
            "--seed",
            seed,
            "--set",
            "steps=200",
            "--set",
            "eval_episodes=2",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let a = runs.join("gcbc-1");
    let o = tempdata(&[
        "eval",
        "--run",
        a.to_str().unwrap(),
        "--episodes",
        "2",
        "--seed",
        "4",
        "--video",
        a.join("videos").to_str().unwrap(),
        "--video-episodes",
        "1",
        "--size",
        "96x96",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(tempdata(&[
        "heatmap",
        "--run",
        runs.join("gciql-1").to_str().unwrap(),
        "--per-cell",
        "1"
    ])
    .status
    .success());
    let rep = dir.path().join("report");
    let o = tempdata(&[
        "report",
        runs.to_str().unwrap(),
        "--out",
        rep.to_str().unwrap(),
        "--html",
        "--resamples",
        "200",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let page = std::fs::read_to_string(rep.join("index.html")).unwrap();
    // Every linked file was copied beside the page.
    for href in page
        .split("href=\"")
        .skip(1)
        .chain(page.split("src=\"").skip(1))
        .map(|s| &s[..s.find('"').unwrap()])
    {
        assert!(rep.join(href).is_file(), "{href} is linked but missing");
    }
    assert!(
        page.contains("<video") && page.contains("heatmap.png") && page.contains("config.toml"),
        "video, heatmap and config linked"
    );
    let cells = std::fs::read_to_string(rep.join("cells.csv")).unwrap();
    let gcbc_mean: f64 = cells
        .lines()
        .find(|l| l.contains(",gcbc,"))
        .and_then(|l| l.split(',').nth(3))
        .unwrap()
        .parse()
        .unwrap();

    let Some(chromium) = ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|c| {
            Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
    else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must check the page in a real browser (apt-get install chromium)"
        );
        common::skipped(
            "html_report_loads_in_a_browser_with_playable_videos (its browser half)",
            "no chromium",
            "apt-get install chromium",
        );
        return;
    };
    let url = format!("file://{}", rep.join("index.html").display());
    let flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--virtual-time-budget=10000",
        "--autoplay-policy=no-user-gesture-required",
    ];
    let o = output(Command::new(chromium).args(flags).args([
        "--enable-logging=stderr",
        "--v=0",
        "--dump-dom",
        &url,
    ]));
    assert!(o.status.success(), "{}", stderr(&o));
    let console: Vec<String> = stderr(&o)
        .lines()
        .filter(|l| l.contains("CONSOLE"))
        .map(String::from)
        .collect();
    assert!(console.is_empty(), "console messages: {console:?}");
    let dom = stdout(&o);
    let video = &dom[dom.find("<video").expect("video element")..];
    assert!(
        video[..video.find('>').unwrap()].contains("data-ready=\"1\""),
        "the video never reached HAVE_ENOUGH_DATA: {}",
        &video[..video.find('>').unwrap()]
    );
    assert!(
        dom.contains(&format!("{gcbc_mean:.1} ±")),
        "the table holds the report's gcbc mean {gcbc_mean:.1}"
    );
    let shot = dir.path().join("page.png");
    let o = output(Command::new(chromium).args(flags).args([
        "--window-size=1200,1600",
        &format!("--screenshot={}", shot.display()),
        &url,
    ]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read(&shot).unwrap().starts_with(b"\x89PNG"),
        "a screenshot was taken"
    );
}

/// `--config FILE` sits between the preset and `--set`; a misspelt key in it is refused by name.
#[test]
fn config_file_is_applied_between_preset_and_set() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("pm.hdf5");
    let d = data.to_str().unwrap();
    assert!(tempdata(&[
        "collect",
        "--env",
        "pointmaze-umaze",
        "--steps",
        "2000",
        "--out",
        d
    ])
    .status
    .success());
    let file = dir.path().join("c.toml");
    std::fs::write(
        &file,
        "steps = 150\neval_episodes = 1\n[gciql]\ngoal_dims = 2\n",
    )
    .unwrap();
    let run = dir.path().join("run");
    let o = tempdata(&[
        "train",
        "--env",
        "pointmaze-umaze",
        "--dataset",
        d,
        "--agent",
        "gcbc",
        "--preset",
        "quick",
        "--config",
        file.to_str().unwrap(),
        "--set",
        "steps=120",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        cfg.contains("steps = 120")
            && cfg.contains("goal_dims = 2")
            && cfg.contains("eval_episodes = 1")
            && cfg.contains("value_hidden = [128, 128]"),
        "{cfg}"
    );
    std::fs::write(&file, "[gciql]\ngoal_dimz = 2\n").unwrap();
    let o = tempdata(&[
        "train",
        "--env",
        "pointmaze-umaze",
        "--dataset",
        d,
        "--agent",
        "gcbc",
        "--config",
        file.to_str().unwrap(),
        "--out",
        dir.path().join("r2").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("c.toml") && stderr(&o).contains("goal_dimz"),
        "{}",
        stderr(&o)
    );
}

/// Output that cannot be written is not a crash: a full disk is an error (exit 1) that says so,
/// and a reader that stops early ends the command quietly with success.
#[test]
fn output_errors_are_reported_not_panics() {
    for args in [&["envs", "--json"][..], &["completions", "zsh"][..]] {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_tempdata"))
            .args(args)
            .stdout(full)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("No space left on device") && !stderr(&o).contains("panicked"),
            "{args:?}: {}",
            stderr(&o)
        );
        // A pipe whose reader has gone: the first write fails with EPIPE.
        let mut child = Command::new(env!("CARGO_BIN_EXE_tempdata"))
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{args:?}: {}", stderr(&o));
    }
}

/// Every file of the damaged-file corpus (tests/corpus) is a clear error with exit 3, never a
/// crash, however libhdf5 takes it.
#[test]
fn damaged_files_in_the_corpus_are_errors_not_crashes() {
    use std::os::unix::process::ExitStatusExt;
    let corpus = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus");
    let mut files: Vec<_> = std::fs::read_dir(&corpus)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "hdf5"))
        .collect();
    files.sort();
    assert!(files.len() >= 4);
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    for f in files {
        for args in [
            vec![
                "dataset",
                "info",
                f.to_str().unwrap(),
                "--env",
                "pointmaze-umaze",
            ],
            vec![
                "train",
                "--env",
                "pointmaze-umaze",
                "--dataset",
                f.to_str().unwrap(),
                "--force",
                "--out",
                run.to_str().unwrap(),
            ],
        ] {
            let o = tempdata(&args);
            assert_eq!(
                o.status.signal(),
                None,
                "{}: killed by a signal",
                f.display()
            );
            assert_eq!(o.status.code(), Some(3), "{}: {}", f.display(), stderr(&o));
            assert!(
                stderr(&o).contains(f.file_name().unwrap().to_str().unwrap())
                    && !stderr(&o).contains("panicked"),
                "{}",
                stderr(&o)
            );
        }
    }
}

/// A bounded fuzz of the loader: seeded single-byte flips anywhere in a small valid file, and
/// truncations. Each damaged copy goes through `dataset info` under a 2 GiB address-space limit:
/// no signal, no panic, no hang, only success or exit 3.
#[test]
fn damaged_copies_of_a_valid_file_never_crash_the_loader() {
    use rand::{Rng, SeedableRng};
    use std::os::unix::process::{CommandExt, ExitStatusExt};
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("base.hdf5");
    assert!(tempdata(&[
        "collect",
        "--env",
        "pointmaze-umaze",
        "--steps",
        "600",
        "--seed",
        "3",
        "--quiet",
        "--out",
        base.to_str().unwrap()
    ])
    .status
    .success());
    let bytes = std::fs::read(&base).unwrap();
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let mut outcomes = std::collections::BTreeMap::new();
    for i in 0..160 {
        let mut b = bytes.clone();
        if i % 16 == 15 {
            b.truncate(r.random_range(0..bytes.len()));
        } else {
            let at = r.random_range(0..bytes.len());
            b[at] ^= r.random_range(1..=255u8);
        }
        let path = dir.path().join("damaged.hdf5");
        std::fs::write(&path, &b).unwrap();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_tempdata"));
        cmd.args([
            "dataset",
            "info",
            path.to_str().unwrap(),
            "--env",
            "pointmaze-umaze",
        ]);
        // SAFETY: setrlimit is async-signal-safe; it limits only the child about to exec.
        unsafe {
            cmd.pre_exec(|| {
                let limit = libc::rlimit {
                    rlim_cur: 2 << 30,
                    rlim_max: 2 << 30,
                };
                libc::setrlimit(libc::RLIMIT_AS, &limit);
                Ok(())
            });
        }
        let o = output(&mut cmd);
        assert_eq!(
            o.status.signal(),
            None,
            "copy {i} killed by a signal: {}",
            stderr(&o)
        );
        assert!(
            matches!(o.status.code(), Some(0) | Some(3)),
            "copy {i}: exit {:?}: {}",
            o.status.code(),
            stderr(&o)
        );
        *outcomes.entry(o.status.code().unwrap()).or_insert(0) += 1;
    }
    assert!(
        outcomes.get(&3).copied().unwrap_or(0) >= 10,
        "the damage is found, not read past: {outcomes:?}"
    );
}

/// Exit codes follow the kind of failure: a folder that is not a run is bad input (3), a
/// made-up D4RL id bad usage (2), an unwritable output and a diverged training failures (1).
#[test]
fn exit_codes_follow_the_kind_of_failure() {
    let dir = tempfile::tempdir().unwrap();
    let o = tempdata(&["eval", "--run", dir.path().to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a run folder"), "{}", stderr(&o));
    for made_up in [
        "maze2d-umaze-v9",
        "antmaze-ultra-play-v2",
        "pointmaze-umaze-v1",
    ] {
        let o = tempdata(&["envs", "--json"]);
        assert!(o.status.success());
        let o = tempdata(&[
            "collect",
            "--env",
            made_up,
            "--steps",
            "10",
            "--out",
            dir.path().join("x.hdf5").to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{made_up}: {}", stderr(&o));
    }
    let data = dir.path().join("pm.hdf5");
    let d = data.to_str().unwrap();
    assert!(
        tempdata(&[
            "collect",
            "--env",
            "maze2d-umaze-v1",
            "--steps",
            "2000",
            "--out",
            d
        ])
        .status
        .success(),
        "a real D4RL id is an alias"
    );
    // Writing into a folder that cannot exist: an output failure, not a bad input.
    let o = tempdata(&[
        "collect",
        "--env",
        "pointmaze-umaze",
        "--steps",
        "100",
        "--out",
        data.join("below-a-file.hdf5").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("cannot write"), "{}", stderr(&o));
    // Values near f32::MAX make the losses overflow: the run says where it diverged.
    let huge = dir.path().join("huge.hdf5");
    {
        let _g = hdf5_in_process();
        let mut f = tempdata::data::D4rlFile::read(&data).unwrap();
        f.observations
            .data
            .iter_mut()
            .step_by(7)
            .for_each(|v| *v = 3e38);
        f.write(&huge).unwrap();
    }
    let o = tempdata(&[
        "train",
        "--env",
        "pointmaze-umaze",
        "--dataset",
        huge.to_str().unwrap(),
        "--agent",
        "gcbc",
        "--set",
        "steps=300",
        "--set",
        "log_interval=50",
        "--out",
        dir.path().join("run").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("training diverged at update"),
        "{}",
        stderr(&o)
    );
}

// ---------------------------------------------------------------------------------------------
// `report` on run folders from a stranger's repository: nothing in them may run script in the
// reader's browser, escape a folder, or have files from outside them copied. The run folders
// are written by hand (config.toml, eval.json, a sweep's manifest.json), as `train` leaves them.

mod untrusted_report {
    use super::*;
    use std::io::{BufRead, Read, Write};
    use std::path::Path;

    const XSS: &str = "<script>alert(1)</script>";
    const JS_LINK: &str = "[x](javascript:alert(1))";

    /// A finished run at `dir`: `env`, `agent` and `seed` in its config, success rate `score`,
    /// and with `sweep` = (task, method) a manifest whose every free-text field is `text`.
    fn fake_run(dir: &Path, env: &str, agent: &str, seed: u64, sweep: Option<(&str, &str, &str)>) {
        std::fs::create_dir_all(dir).unwrap();
        let env_toml = env.replace('\\', "\\\\").replace('"', "\\\"");
        std::fs::write(
            dir.join("config.toml"),
            format!("agent = \"{agent}\"\nenv = \"{env_toml}\"\nseed = {seed}\nsteps = 100\n"),
        )
        .unwrap();
        std::fs::write(dir.join("metrics.jsonl"), "").unwrap();
        let eval = serde_json::json!({
            "env": env, "episodes": 2, "seed": 1000 + seed, "success_rate": 0.5,
            "stderr": 0.35, "mean_final_distance": 1.0, "mean_length": 10.0,
            "successes": [true, false], "final_distances": [0.1, 1.9],
        });
        std::fs::write(dir.join("eval.json"), eval.to_string()).unwrap();
        if let Some((task, method, text)) = sweep {
            let m = serde_json::json!({
                "tempdata_version": text, "git_commit": text, "mujoco_version": text,
                "host": text, "cpu": {"model": text, "cores": 2, "features": [text]},
                "threads": 1,
                "sweep": {"name": text, "file": text, "task": task, "method": method,
                          "agent": agent, "variant": text, "seed": seed},
                "dataset": {"path": text, "bytes": 1, "sha256": text},
                "config": {"env": text}, "updates": 100,
                "eval": {"episodes": 2, "seed": 1000 + seed},
                "attempts": 1, "wall_s": 1.0, "cpu_s": 1.0, "finished": true,
            });
            std::fs::write(dir.join("manifest.json"), m.to_string()).unwrap();
        }
    }

    /// Three seeds of one method on one task, as plain `train` runs.
    fn three_runs(runs: &Path) {
        for seed in 1..=3 {
            fake_run(
                &runs.join(format!("gcbc-{seed}")),
                "pointmaze-umaze",
                "gcbc",
                seed,
                None,
            );
        }
    }

    fn report(runs: &Path, out: &Path, extra: &[&str]) -> Output {
        let mut args = vec![
            "report",
            runs.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--resamples",
            "100",
        ];
        args.extend_from_slice(extra);
        tempdata(&args)
    }

    /// Every `href`/`src` value in `page` (the page quotes them all with `"`), lower-cased.
    fn targets(page: &str) -> Vec<String> {
        ["href=\"", "src=\""]
            .iter()
            .flat_map(|attr| page.split(attr).skip(1))
            .map(|rest| rest[..rest.find('"').unwrap_or(rest.len())].to_ascii_lowercase())
            .collect()
    }

    #[test]
    fn report_html_escapes_every_name_from_the_run_folders() {
        let dir = tempfile::tempdir().unwrap();
        let runs = dir.path().join("runs");
        for seed in 1..=3 {
            fake_run(
                &runs.join(format!("a{seed}")),
                XSS,
                "gcbc",
                seed,
                Some((XSS, &format!("gcbc/{XSS}"), XSS)),
            );
            fake_run(
                &runs.join(format!("b{seed}")),
                "<img src=x onerror=alert(1)>",
                "gciql",
                seed,
                Some(("<img src=x onerror=alert(1)>", JS_LINK, JS_LINK)),
            );
        }
        // An unfinished run in a folder named like a script tag (a `/` makes it two folders).
        let unfinished = runs.join(XSS);
        fake_run(&unfinished, XSS, "gcbc", 9, None);
        std::fs::remove_file(unfinished.join("eval.json")).unwrap();

        for title in [XSS, JS_LINK] {
            let rep = dir.path().join("report");
            let o = report(&runs, &rep, &["--html", "--title", title, "--grid"]);
            assert!(o.status.success(), "{}", stderr(&o));
            let page = std::fs::read_to_string(rep.join("index.html")).unwrap();
            let lower = page.to_ascii_lowercase();
            // Our own script (marking playable videos) is the page's only one.
            assert_eq!(lower.matches("<script").count(), 1, "{page}");
            assert!(lower.contains("<script>document.queryselectorall('video')"));
            assert!(!lower.contains("<img src=x"), "{page}");
            for t in targets(&page) {
                assert!(
                    !t.contains("javascript:") && !t.starts_with("data:"),
                    "a link to {t}"
                );
            }
            assert!(
                page.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
                "the names are shown, as text: {page}"
            );
            let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
            // Escaped (`\<script\>`, `\[x\](`) or in code spans: literal text in any
            // Markdown viewer too.
            let outside_code: String = md.split('`').step_by(2).collect();
            assert!(
                !outside_code.contains("<script>") && !outside_code.contains("[x](javascript"),
                "{md}"
            );
        }
    }

    /// A run resumed by another binary is named in the provenance, with every build that
    /// trained it; the commits line lists each build once.
    #[test]
    fn report_names_runs_that_span_builds() {
        let dir = tempfile::tempdir().unwrap();
        let runs = dir.path().join("runs");
        for seed in 1..=3 {
            fake_run(
                &runs.join(format!("g{seed}")),
                "pointmaze-umaze",
                "gcbc",
                seed,
                Some(("pointmaze-umaze", "gcbc", "c1")),
            );
        }
        let m = runs.join("g2/manifest.json");
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&m).unwrap()).unwrap();
        v["builds"] = serde_json::json!(["c0", "c1"]);
        std::fs::write(&m, v.to_string()).unwrap();
        let rep = dir.path().join("report");
        let o = report(&runs, &rep, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
        assert!(md.contains("- commits: c0; c1\n"), "{md}");
        assert!(
            md.contains("1 run(s) trained by more than one build, resumed on another binary (e.g. pointmaze-umaze/gcbc seed 2: c0, c1)"),
            "{md}"
        );
    }

    #[test]
    fn report_copies_no_symbolic_link_out_of_a_run_folder() {
        let dir = tempfile::tempdir().unwrap();
        let runs = dir.path().join("runs");
        three_runs(&runs);
        let outside = dir.path().join("outside");
        std::fs::create_dir_all(outside.join("videos")).unwrap();
        std::fs::write(outside.join("secret"), "SECRET-BYTES").unwrap();
        std::fs::write(outside.join("videos/a.mp4"), "SECRET-BYTES").unwrap();
        let run = runs.join("gcbc-1");
        let link = |to: &Path, at: &Path| std::os::unix::fs::symlink(to, at).unwrap();
        link(&outside.join("secret"), &run.join("metrics.csv"));
        link(&outside.join("secret"), &run.join("heatmap.png"));
        link(&outside.join("videos"), &run.join("videos"));
        std::fs::create_dir(run.join("video")).unwrap();
        link(&outside.join("videos/a.mp4"), &run.join("video/b.mp4"));
        // A run folder outside RUNS, linked in, is not one of its runs.
        fake_run(&outside.join("run"), "pointmaze-umaze", "gcbc", 7, None);
        link(&outside.join("run"), &runs.join("linked"));

        let rep = dir.path().join("report");
        let o = report(&runs, &rep, &["--html"]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stderr(&o).contains("symbolic link"), "{}", stderr(&o));
        let csv = std::fs::read_to_string(rep.join("runs.csv")).unwrap();
        assert_eq!(
            csv.lines().count(),
            4,
            "three runs, not the linked one: {csv}"
        );
        let mut stack = vec![rep.clone()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                let m = std::fs::symlink_metadata(&p).unwrap();
                assert!(!m.file_type().is_symlink(), "{}", p.display());
                if m.is_dir() {
                    stack.push(p);
                } else {
                    let bytes = std::fs::read(&p).unwrap();
                    assert!(
                        !String::from_utf8_lossy(&bytes).contains("SECRET-BYTES"),
                        "{} holds a file from outside the runs",
                        p.display()
                    );
                }
            }
        }

        // A record the report reads, linked from elsewhere, is refused by name.
        link(&outside.join("secret"), &run.join("probe.json"));
        let o = report(&runs, &rep, &[]);
        assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
        assert!(stderr(&o).contains("probe.json"), "{}", stderr(&o));
    }

    #[test]
    fn report_written_inside_its_runs_folder_can_be_written_again() {
        let dir = tempfile::tempdir().unwrap();
        let runs = dir.path().join("runs");
        three_runs(&runs);
        let rep = runs.join("report");
        let other = dir.path().join("other");
        let mut tables = Vec::new();
        for out in [&rep, &rep, &other] {
            let o = report(&runs, out, &["--html"]);
            assert!(o.status.success(), "{}", stderr(&o));
            let md = std::fs::read_to_string(out.join("report.md")).unwrap();
            assert!(md.contains("3 runs: 1 tasks × 1 methods"), "{md}");
            tables.push(std::fs::read_to_string(out.join("cells.csv")).unwrap());
        }
        assert!(tables.iter().all(|t| t == &tables[0]), "{tables:?}");
    }

    /// The docs' layout: the report's folder holds the runs (`--out DIR` for `DIR/runs`). The
    /// page links each run where it is: nothing is copied, so nothing is counted twice, and no
    /// run is written over or emptied.
    #[test]
    fn report_above_its_runs_neither_counts_its_copies_nor_empties_the_runs() {
        let dir = tempfile::tempdir().unwrap();
        let runs = dir.path().join("runs");
        three_runs(&runs);
        for seed in 1..=3 {
            let d = runs.join(format!("pointmaze-umaze/gciql/seed-{seed}"));
            fake_run(&d, "pointmaze-umaze", "gciql", seed, None);
        }
        let before = std::fs::read(runs.join("pointmaze-umaze/gciql/seed-1/eval.json")).unwrap();
        for _ in 0..2 {
            let o = report(&runs, dir.path(), &["--html"]);
            assert!(o.status.success(), "{}", stderr(&o));
            let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
            assert!(md.contains("6 runs: 1 tasks × 2 methods"), "{md}");
        }
        assert_eq!(
            std::fs::read(runs.join("pointmaze-umaze/gciql/seed-1/eval.json")).unwrap(),
            before
        );
        assert!(
            !runs.join("pointmaze-umaze/gcbc").exists(),
            "the runs under --out are linked, not copied"
        );
        let page = std::fs::read_to_string(dir.path().join("index.html")).unwrap();
        assert!(
            page.contains("href=\"runs/gcbc-1/eval.json\"")
                && page.contains("href=\"runs/pointmaze-umaze/gciql/seed-2/config.toml\""),
            "{page}"
        );
    }

    /// docs/comparators.md's report: a suite's records in `DIR/runs`, plus a cell read from another
    /// suite's records. The other cell's copies go beside the records, never among them, and every
    /// link of the page opens a file.
    #[test]
    fn report_over_its_records_copies_other_runs_beside_them_not_among_them() {
        let dir = tempfile::tempdir().unwrap();
        let rep = dir.path().join("report");
        let records = rep.join("runs");
        three_runs(&records);
        let elsewhere = dir.path().join("elsewhere");
        for seed in 1..=3 {
            let d = elsewhere.join(format!("gciql/seed-{seed}"));
            fake_run(&d, "pointmaze-umaze", "gciql", seed, None);
        }
        let listing = |d: &Path| {
            let mut v: Vec<_> = std::fs::read_dir(d)
                .unwrap()
                .map(|e| e.unwrap().file_name())
                .collect();
            v.sort();
            v
        };
        let before = listing(&records);
        let o = tempdata(&[
            "report",
            records.to_str().unwrap(),
            elsewhere.to_str().unwrap(),
            "--out",
            rep.to_str().unwrap(),
            "--resamples",
            "100",
            "--html",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(
            listing(&records),
            before,
            "nothing is written among the records"
        );
        assert!(rep
            .join("copies/pointmaze-umaze/gciql/seed-2/eval.json")
            .is_file());
        let page = std::fs::read_to_string(rep.join("index.html")).unwrap();
        let files: Vec<String> = targets(&page)
            .into_iter()
            .filter(|t| t.starts_with("runs/") || t.starts_with("copies/"))
            .collect();
        assert!(files.len() >= 12, "{files:?}");
        for f in &files {
            assert!(
                rep.join(f).is_file(),
                "the page links {f}, which is not there"
            );
        }
        assert!(
            files.iter().any(|f| f == "runs/gcbc-1/eval.json"),
            "{files:?}"
        );
    }

    #[test]
    fn two_runs_of_one_task_method_and_seed_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let runs = dir.path().join("runs");
        three_runs(&runs);
        fake_run(&runs.join("copy-of-2"), "pointmaze-umaze", "gcbc", 2, None);
        let o = report(&runs, &dir.path().join("report"), &["--html"]);
        assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains("copy-of-2") && e.contains("gcbc-2"), "{e}");
    }

    #[test]
    fn report_resamples_out_of_range_is_a_usage_error() {
        let dir = tempfile::tempdir().unwrap();
        three_runs(dir.path());
        let (runs, out) = (dir.path().to_str().unwrap(), dir.path().join("r"));
        for n in ["300000000", "1000000000000", "0"] {
            let o = tempdata(&[
                "report",
                runs,
                "--out",
                out.to_str().unwrap(),
                "--resamples",
                n,
            ]);
            assert_eq!(o.status.code(), Some(2), "{n}: {}", stderr(&o));
            let e = stderr(&o);
            assert!(e.contains("--resamples") && e.contains("1000000"), "{e}");
        }
    }

    #[test]
    fn report_on_a_missing_folder_is_a_usage_error_and_a_bad_eval_json_is_bad_input() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("no-such-runs");
        let o = report(&missing, &dir.path().join("r"), &[]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("no-such-runs"), "{}", stderr(&o));

        let runs = dir.path().join("runs");
        three_runs(&runs);
        std::fs::write(runs.join("gcbc-2/eval.json"), "{ not json").unwrap();
        let o = report(&runs, &dir.path().join("r"), &[]);
        assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
        assert!(stderr(&o).contains("gcbc-2/eval.json"), "{}", stderr(&o));
    }

    /// An eval.json or config.toml that holds more than any of ours ever does is refused by name
    /// before it is read into memory (both files are sparse here: 17 MiB on paper, nothing on disk).
    #[test]
    fn report_refuses_an_oversized_record_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let runs = dir.path().join("runs");
        for (file, run) in [("eval.json", "gcbc-2"), ("config.toml", "gcbc-3")] {
            let _ = std::fs::remove_dir_all(&runs);
            three_runs(&runs);
            let path = runs.join(run).join(file);
            let f = std::fs::OpenOptions::new()
                .append(true)
                .open(&path)
                .unwrap();
            f.set_len(17 << 20).unwrap();
            let o = report(&runs, &dir.path().join("r"), &[]);
            assert!(!o.status.success(), "{file}: {}", stderr(&o));
            let named = format!("{run}/{file} holds more than the 16777216 bytes it may");
            assert!(stderr(&o).contains(&named), "{file}: {}", stderr(&o));
            assert!(
                !dir.path().join("r/report.md").exists(),
                "{file}: a report was written"
            );
        }
    }

    /// `--serve 0` listens on a port the system picks and says which; the page is there.
    #[test]
    fn report_serve_0_prints_the_port_it_listens_on() {
        let dir = tempfile::tempdir().unwrap();
        let runs = dir.path().join("runs");
        three_runs(&runs);
        let rep = dir.path().join("report");
        let mut child = {
            let _g = hdf5_in_process();
            Command::new(env!("CARGO_BIN_EXE_tempdata"))
                .args(["report", runs.to_str().unwrap(), "--out"])
                .arg(&rep)
                .args(["--resamples", "100", "--serve", "0"])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        };
        let err = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let mut port = None;
        while let Ok(line) = rx.recv_timeout(std::time::Duration::from_secs(120)) {
            if let Some(rest) = line.split("http://127.0.0.1:").nth(1) {
                port = rest.split('/').next().and_then(|p| p.parse::<u16>().ok());
                break;
            }
        }
        let answer = port.map(|port| {
            let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
            s.write_all(b"GET / HTTP/1.0\r\n\r\n").unwrap();
            let mut a = String::new();
            let _ = s.read_to_string(&mut a);
            a
        });
        let _ = child.kill();
        let _ = child.wait();
        let port = port.expect("a line naming the port");
        assert_ne!(port, 0);
        let answer = answer.unwrap();
        assert!(
            answer.starts_with("HTTP/1.0 200") && answer.contains("<!doctype html>"),
            "{answer}"
        );
    }
}

/// A dataset path that is not UTF-8 is refused by name before a run folder is made: the run's
/// config.toml records the path as text, and a lossy copy would name another file.
#[test]
fn a_dataset_path_that_is_not_utf8_is_refused_by_name() {
    use std::os::unix::ffi::OsStrExt;
    let dir = tempfile::tempdir().unwrap();
    let name = std::ffi::OsStr::from_bytes(b"data-\xff.hdf5");
    let data = dir.path().join(name);
    std::fs::write(&data, b"not read").unwrap();
    let out = dir.path().join("run");
    let o = output(
        Command::new(env!("CARGO_BIN_EXE_tempdata"))
            .args(["train", "--env", "pointmaze-umaze", "--dataset"])
            .arg(&data)
            .arg("--out")
            .arg(&out),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not UTF-8") && stderr(&o).contains("data-"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists(), "no run folder is made");
}
