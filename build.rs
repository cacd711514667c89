//! Generates Rust bindings for Debian's MuJoCo 2.2.2 (`libmujoco-dev`) and links `libmujoco`.
//!
//! The bindings cover every `mj*` function, type and variable; `src/sim/ffi.rs` includes them and
//! is the only module that touches them directly.

use std::env;
use std::path::{Path, PathBuf};

const HEADER_HINT: &str =
    "MuJoCo headers not found (looked for mujoco/mujoco.h in /usr/include and \
$MUJOCO_INCLUDE_DIR). On Debian/Ubuntu install them with:\n    \
sudo apt-get install libmujoco-dev libclang-dev\n\
(or run `make deps`, which installs every system package tempdata needs)";

fn main() {
    git_commit();
    println!("cargo:rerun-if-changed=wrapper.h");
    println!("cargo:rerun-if-env-changed=MUJOCO_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=MUJOCO_LIB_DIR");

    let include_dir = env::var_os("MUJOCO_INCLUDE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/include"));
    if !include_dir.join("mujoco/mujoco.h").exists() {
        // A panic in build.rs is how cargo reports a build-script failure; the message is the point.
        panic!("{HEADER_HINT}");
    }
    if let Some(lib_dir) = env::var_os("MUJOCO_LIB_DIR") {
        println!(
            "cargo:rustc-link-search=native={}",
            Path::new(&lib_dir).display()
        );
    }
    println!("cargo:rustc-link-lib=dylib=mujoco");

    let out =
        PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("mujoco_bindings.rs");
    // build.rs also reruns for the commit stamp; the bindings only change with the headers.
    let header = include_dir.join("mujoco/mujoco.h");
    let newer = |a: &Path, b: &Path| match (
        std::fs::metadata(a).and_then(|m| m.modified()),
        std::fs::metadata(b).and_then(|m| m.modified()),
    ) {
        (Ok(a), Ok(b)) => a >= b,
        _ => false,
    };
    if newer(&out, Path::new("wrapper.h")) && newer(&out, &header) {
        return;
    }
    let bindings = bindgen::Builder::default()
        .header("wrapper.h")
        .clang_arg(format!("-I{}", include_dir.display()))
        .allowlist_function("mj.*")
        .allowlist_type("mj.*")
        .allowlist_var("mj.*")
        .default_enum_style(bindgen::EnumVariation::ModuleConsts)
        .derive_default(true)
        .layout_tests(false)
        .generate()
        .unwrap_or_else(|e| panic!("bindgen failed on the MuJoCo headers ({e}). bindgen needs libclang: sudo apt-get install libclang-dev"));
    bindings
        .write_to_file(&out)
        .expect("write MuJoCo bindings to OUT_DIR");
}

/// Records the commit being built as `TEMPDATA_GIT_COMMIT` (run manifests carry it), rerunning
/// when HEAD or the branch it names moves; `unknown` outside a git checkout.
fn git_commit() {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let mut commit = run(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    // A build of edited sources is not the commit: say so (the sources are watched below).
    if run(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty()) {
        commit.push_str("-dirty");
    }
    println!("cargo:rustc-env=TEMPDATA_GIT_COMMIT={commit}");
    for watched in ["src", "Cargo.toml", "build.rs"] {
        println!("cargo:rerun-if-changed={watched}");
    }
    if let Some(git_dir) = run(&["rev-parse", "--git-dir"]) {
        let git_dir = PathBuf::from(git_dir);
        println!("cargo:rerun-if-changed={}", git_dir.join("HEAD").display());
        if let Some(r) = run(&["symbolic-ref", "-q", "HEAD"]) {
            let reference = git_dir.join(r);
            if reference.exists() {
                println!("cargo:rerun-if-changed={}", reference.display());
            }
        }
    }
}
