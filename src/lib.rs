//! # afem
//!
//! The augmented finite element method (A-FEM) for progressive, multi-mechanism fracture of
//! laminated fibre composites, organised as a data-oriented ECS (bevy_ecs): plies, ply elements
//! and interface elements are entities with plain-data components; the work is systems run in a
//! fixed order per increment ([`pipeline`]); numerical kernels ([`element`], [`material`],
//! [`cohesive`], [`plasticity`]) are pure functions over caller-owned buffers; the global system
//! uses a fixed CSC pattern ([`assembly`]) and a cached symbolic factorization ([`solver`]).
//!
//! Units: mm, N, MPa, N/mm (fracture energy), mJ (energy). Angles in degrees in configuration,
//! radians inside.
#![warn(missing_docs)]

/// The rerun-sdk (PyPI) release whose viewer and CLI match afem's recordings: the version of
/// the `rerun` crate in Cargo.toml (README "Viewing the results"; newer viewers migrate the
/// files as they read them).
pub const RERUN_SDK_VERSION: &str = "0.36.3";

/// The root of afem's source tree, where its `assets/` are: the `CARGO_MANIFEST_DIR` of the
/// running process when cargo started it from afem's package (`cargo run`, `cargo test`, `cargo
/// run --example`), else the directory the build was compiled in. The tests and examples read
/// their case files through it, so a build shared between two checkouts (one cargo target
/// directory, artefacts newer than the second checkout's sources) reads the checkout it runs
/// in, not the one it was compiled in.
pub fn source_root() -> std::path::PathBuf {
    let is_afem = |p: &std::path::Path| {
        std::fs::read_to_string(p.join("Cargo.toml")).is_ok_and(|t| t.lines().any(|l| l.trim() == "name = \"afem\""))
    };
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(std::path::PathBuf::from)
        .filter(|p| is_afem(p))
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}

pub mod assembly;
pub mod checkpoint;
pub mod cohesive;
pub mod compare;
pub mod components;
pub mod config;
pub mod cut;
pub mod domains;
pub mod element;
pub mod material;
pub mod mesh;
pub mod model;
pub mod output;
pub mod pipeline;
pub mod plasticity;
pub mod plot;
pub mod raster;
#[cfg(feature = "rerun")]
pub mod rerun_log;
pub mod resources;
pub mod run;
pub mod solver;
pub mod study;
pub mod validate;

#[path = "../systems/mod.rs"]
pub mod systems;
