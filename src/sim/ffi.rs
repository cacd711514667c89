//! Raw bindgen output for MuJoCo 2.2.2. Nothing outside `sim/` uses these items.
#![allow(
    non_upper_case_globals,
    non_camel_case_types,
    non_snake_case,
    dead_code,
    unused_imports,
    clippy::all
)]

include!(concat!(env!("OUT_DIR"), "/mujoco_bindings.rs"));
