//! Reference: the recording layout documented in src/rerun_log.rs (DESIGN.md 6, "log (Rerun,
//! CSV)"): a run writes `<case>.rrd` with each ply's deformed mesh `plies/<k>/mesh`, each
//! interface's damage map `interfaces/<k>/damage`, the time series `curves/*` and the 2-D curve
//! `curves/stress_displacement`, all on the `increment` timeline.
//!
//! The cross-ply strip (coarse mesh, 2 increments) is run with the recording on; the `.rrd` is
//! then decoded in Rust (`re_log_encoding::DecoderApp`, `Chunk::from_arrow_msg`) and must contain
//! those entity paths, with the temporal ones on the `increment` timeline holding exactly the
//! increments 1 and 2; its blueprint must give each of the six 3-D views an eye straight above
//! the model's plane and set the time panel's play state. Exact (set membership); no numeric tolerance.
//! Also: the viewer release the program names (`afem::RERUN_SDK_VERSION`) is the `rerun`
//! crate's version pinned in Cargo.toml, the one CI installs and the README tells to install.
#![cfg(feature = "rerun")]

use std::collections::{BTreeMap, BTreeSet};
use std::io::BufReader;
use std::path::Path;

use afem::config::CaseConfig;
use afem::run::{run_case, RunOptions};
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

/// What the recording holds at one entity path.
#[derive(Default)]
struct Logged {
    is_static: bool,
    /// Timeline name → time values seen.
    timelines: BTreeMap<String, BTreeSet<i64>>,
    /// Component identifiers, e.g. `Mesh3D:vertex_colors`.
    components: BTreeSet<String>,
}

#[test]
fn recording_has_the_documented_entities_and_timeline() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("rerun_recording");
    let _ = std::fs::remove_dir_all(&dir);
    let mut case = CaseConfig::load(&afem::source_root().join("assets/cross_ply_strip.toml")).unwrap();
    case.mesh.element_size = 0.25;
    case.load.increments = 2;
    case.output.rerun = true;
    case.validate().unwrap();
    let opts = RunOptions {
        out_dir: Some(dir.clone()),
        threads: 1,
        rerun: true,
        checkpoint_interval_s: None,
    };
    let out = run_case(&case, &opts, |_| {}).expect("run");
    assert!(out.termination.is_success());
    assert_eq!(out.summary.increments, 2);
    drop(out); // closes the recording stream

    let rrd = dir.join(format!("{}.rrd", case.name));
    let file = std::fs::File::open(&rrd).unwrap_or_else(|e| panic!("{}: {e}", rrd.display()));
    let decoder = DecoderApp::decode_eager(BufReader::new(file)).expect("not a valid .rrd");

    // entity path → what was logged there
    let mut entities: BTreeMap<String, Logged> = BTreeMap::new();
    let (mut n_msgs, mut n_chunks) = (0, 0);
    for msg in decoder {
        let msg = msg.expect("decode error");
        n_msgs += 1;
        if let LogMsg::ArrowMsg(_, arrow) = &msg {
            let chunk = Chunk::from_arrow_msg(arrow).expect("bad chunk");
            n_chunks += 1;
            let entry = entities.entry(chunk.entity_path().to_string()).or_default();
            entry.is_static |= chunk.is_static();
            entry
                .components
                .extend(chunk.component_descriptors().map(|d| d.component.as_str().to_string()));
            for (name, col) in chunk.timelines() {
                entry
                    .timelines
                    .entry(name.as_str().to_string())
                    .or_default()
                    .extend(col.times_raw().iter().copied());
            }
        }
    }
    println!("{n_msgs} messages, {n_chunks} chunks; entities:");
    for (path, e) in &entities {
        println!(
            "  {path} static={} timelines={:?} components={:?}",
            e.is_static, e.timelines, e.components
        );
    }

    let increments: BTreeSet<i64> = [1, 2].into();
    for (path, component) in [
        ("/plies/0/mesh", "Mesh3D:vertex_colors"),
        ("/plies/1/mesh", "Mesh3D:vertex_colors"),
        ("/interfaces/0/damage", "Mesh3D:vertex_colors"),
        ("/curves/nominal_stress_mpa", "Scalars:scalars"),
        ("/curves/stress_displacement", "LineStrips2D:strips"),
    ] {
        let e = entities
            .get(path)
            .unwrap_or_else(|| panic!("the recording has no entity {path}"));
        let seen = e
            .timelines
            .get("increment")
            .unwrap_or_else(|| panic!("{path} is not on the `increment` timeline: {:?}", e.timelines));
        assert_eq!(seen, &increments, "{path}: increments logged");
        assert!(
            e.components.contains(component),
            "{path} has no {component}: {:?}",
            e.components
        );
    }
    // The blueprint (src/rerun_log.rs, `blueprint_messages`): six 3-D views of the maps, each
    // with its eye straight above the x–y plane (position and look target at the same x, y),
    // a root container for the viewport, and the time panel's play state (following).
    let eyes: Vec<&String> = entities.keys().filter(|p| p.ends_with("/EyeControls3D")).collect();
    assert_eq!(eyes.len(), 6, "3-D views with an eye: {eyes:?}");
    for p in &eyes {
        let c = &entities[*p].components;
        for field in [
            "EyeControls3D:position",
            "EyeControls3D:look_target",
            "EyeControls3D:eye_up",
        ] {
            assert!(c.contains(field), "{p} has no {field}: {c:?}");
        }
    }
    assert!(
        entities
            .get("/viewport")
            .is_some_and(|e| e.components.iter().any(|c| c.contains("root_container"))),
        "the blueprint has no viewport root container"
    );
    assert!(
        entities
            .get("/time_panel")
            .is_some_and(|e| e.components.iter().any(|c| c.contains("play_state"))),
        "the blueprint's time panel has no play state"
    );
    for (path, component) in [
        ("/curves/stress_displacement/axes", "LineStrips2D:strips"),
        ("/curves/stress_displacement/labels", "Points2D:labels"),
    ] {
        assert!(
            entities.get(path).is_some_and(|e| e.components.contains(component)),
            "the plot has no {path} ({component})"
        );
    }
    let (position, target) = afem::rerun_log::top_down_eye(0.0, 50.0, -12.0, 10.0, 1.5);
    assert_eq!(
        [position[0], position[1]],
        [target[0], target[1]],
        "the eye is straight above"
    );
    assert!(position[2] > 0.0 && target[2] == 0.0);
    assert!(
        !entities.contains_key("/plies/2/mesh"),
        "a two-ply case logged a third ply"
    );
    assert!(
        !entities.contains_key("/interfaces/1/damage"),
        "a two-ply case logged a second interface"
    );
}

#[test]
fn the_named_viewer_release_is_the_pinned_crate_version() {
    let root = afem::source_root();
    let read = |f: &str| std::fs::read_to_string(root.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    let v = afem::RERUN_SDK_VERSION;
    assert!(
        read("Cargo.toml").contains(&format!("rerun = {{ version = \"={v}\"")),
        "Cargo.toml pins rerun {v}"
    );
    assert!(
        read(".ci/run").contains(&format!("RERUN_SDK_VERSION={v}")),
        "CI installs rerun-sdk {v}"
    );
    assert!(
        read("README.md").contains(&format!("pip install rerun-sdk=={v}")),
        "the README installs rerun-sdk {v}"
    );
}
