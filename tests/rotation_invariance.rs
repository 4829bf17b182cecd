//! Reference: frame invariance (DESIGN.md 2.1: one rotation of the ply law, θ from the global x
//! axis; DESIGN.md 7.2 strip). The same physical strip described in a frame turned by +90° —
//! geometry length ↔ width (x ∈ [0, 2], y ∈ [0, 20]), `load_axis = "y"`, every fibre angle + 90°
//! (`assets/verification/cross_ply_strip_rotated.toml`: 90° → 180°, 0° → 90°) — must give the same
//! initial modulus and nominal stress within 1e-6 relative. Both runs use a coarse 0.1 mm mesh.
//!
//! Element by element: the rotation maps a point (x, y) of the unrotated strip to (2 − y, x) and
//! the structured meshes map element onto element, so the ply-frame stresses [σ11, σ22, τ12] of
//! corresponding elements must agree within 1e-6 of the largest |σ| (round-off: the two systems
//! are numbered and factorised differently). This needs boundary conditions that are the same
//! physical constraint in both frames: with `fix_uy_everywhere` (transverse displacement
//! suppressed at every node) they are, and the check is made for the cross-ply and for an
//! off-axis laminate ([30/−60] → [120/30], which exercises the shear-coupling terms).
//!
//! The free strip's transverse rigid-body fix is not frame invariant at present: it pins the
//! transverse displacement at the node (0, 0) of the current frame in every ply, i.e. at a
//! different physical corner in the two frames, and since it is applied to every ply it also pins
//! the interface sliding there (a real deformation, not a rigid mode). The cross-ply modulus is
//! unaffected by mirror symmetry, but the stresses differ by up to 2.4 % of max |σ| at the pinned
//! corners (7e-6 far from them) and the [30/−60] modulus by 1.4e-5. That check is the ignored test
//! `free_off_axis_strip_rotated_by_90_degrees` (library defect, see the report).

use std::collections::HashMap;
use std::path::PathBuf;

use afem::components::{ElementAverage, PlyElement};
use afem::config::{CaseConfig, GeometryConfig, LoadAxis};
use afem::resources::{History, MeshGeometry};
use afem::run::{run_case, RunOptions, RunOutcome};

const TOL: f64 = 1e-6;

fn asset(rel: &str) -> PathBuf {
    afem::source_root().join("assets").join(rel)
}

fn run(case: &CaseConfig) -> RunOutcome {
    let opts = RunOptions::in_memory(1);
    let out = run_case(case, &opts, |_| {}).expect("run");
    assert!(out.termination.is_success(), "{:?}", out.termination);
    out
}

/// Per-element (ply, rounded centroid) → ply-frame stress, centroids mapped by `map`.
fn stresses(out: &mut RunOutcome, map: impl Fn([f64; 2]) -> [f64; 2]) -> HashMap<(usize, i64, i64), [f64; 3]> {
    let mesh = out.world.resource::<MeshGeometry>().mesh.clone();
    let mut q = out.world.query::<(&PlyElement, &ElementAverage)>();
    q.iter(&out.world)
        .map(|(el, avg)| {
            let c = map(mesh.centroid(el.quad));
            let key = (el.ply_index, (c[0] * 1e6).round() as i64, (c[1] * 1e6).round() as i64);
            (key, avg.stress_local)
        })
        .collect()
}

/// Runs both frames; returns (relative modulus difference, relative nominal-stress difference,
/// worst element ply-frame stress difference / max |σ|).
fn compare(unrotated: &CaseConfig, rotated: &CaseConfig) -> (f64, f64, f64) {
    let (l, w) = match unrotated.geometry {
        GeometryConfig::Strip { length, width } => (length, width),
        _ => panic!("strip expected"),
    };
    assert_eq!(rotated.geometry, GeometryConfig::Strip { length: w, width: l });
    assert_eq!(rotated.boundary.load_axis, LoadAxis::Y);
    assert_eq!(unrotated.boundary.load_axis, LoadAxis::X);
    for (pa, pb) in unrotated.plies.iter().zip(&rotated.plies) {
        assert!(((pb.angle_deg - pa.angle_deg) - 90.0).abs() < 1e-12);
        assert_eq!(pa.thickness, pb.thickness);
    }
    assert_eq!(unrotated.load, rotated.load);

    let mut a = run(unrotated);
    let mut b = run(rotated);
    let (ea, eb) = (a.summary.initial_modulus_mpa, b.summary.initial_modulus_mpa);
    assert!(ea > 1000.0, "implausible modulus {ea}");
    let last = |o: &RunOutcome| o.world.resource::<History>().rows.last().unwrap().nominal_stress_mpa;
    let (sa, sb) = (last(&a), last(&b));

    // Unrotated centroid (x, y) sits at (w − y, x) in the rotated frame.
    let ma = stresses(&mut a, |c| [w - c[1], c[0]]);
    let mb = stresses(&mut b, |c| c);
    assert_eq!(ma.len(), mb.len());
    let smax = ma.values().flat_map(|s| s.iter()).fold(0.0f64, |m, v| m.max(v.abs()));
    let mut worst: f64 = 0.0;
    for (key, s) in &ma {
        let t = mb.get(key).unwrap_or_else(|| panic!("no rotated element at {key:?}"));
        for i in 0..3 {
            worst = worst.max((s[i] - t[i]).abs() / smax);
        }
    }
    let de = (ea - eb).abs() / ea;
    let ds = (sa - sb).abs() / sa;
    println!(
        "{}: E = {ea:.6} vs rotated {eb:.6} MPa (rel. diff {de:.2e}); σ rel. diff {ds:.2e}; \
         ply-frame stresses: worst difference {worst:.2e} of max |σ| = {smax:.3} MPa over {} elements",
        unrotated.name,
        ma.len()
    );
    (de, ds, worst)
}

fn coarse(mut case: CaseConfig) -> CaseConfig {
    case.mesh.element_size = 0.1;
    case.mesh.nx = None;
    case.mesh.ny = None;
    case.validate().unwrap();
    case
}

fn pair() -> (CaseConfig, CaseConfig) {
    (
        coarse(CaseConfig::load(&asset("cross_ply_strip.toml")).unwrap()),
        coarse(CaseConfig::load(&asset("verification/cross_ply_strip_rotated.toml")).unwrap()),
    )
}

fn off_axis(a: &mut CaseConfig, b: &mut CaseConfig) {
    a.name = "off_axis_strip".into();
    b.name = "off_axis_strip_rotated".into();
    for (i, angle) in [30.0, -60.0].into_iter().enumerate() {
        a.plies[i].angle_deg = angle;
        b.plies[i].angle_deg = angle + 90.0;
    }
}

fn suppress_transverse(a: &mut CaseConfig, b: &mut CaseConfig) {
    a.boundary.fix_uy_everywhere = true;
    b.boundary.fix_uy_everywhere = true;
    a.name.push_str("_1d");
    b.name.push_str("_1d");
}

#[test]
fn cross_ply_strip_rotated_by_90_degrees() {
    let (a, b) = pair();
    let (de, ds, _) = compare(&a, &b);
    assert!(de < TOL, "moduli differ by {de:e}");
    assert!(ds < TOL, "nominal stresses differ by {ds:e}");
}

#[test]
fn cross_ply_stresses_rotated_by_90_degrees_transverse_suppressed() {
    let (mut a, mut b) = pair();
    suppress_transverse(&mut a, &mut b);
    let (de, ds, worst) = compare(&a, &b);
    assert!(de < TOL, "moduli differ by {de:e}");
    assert!(ds < TOL, "nominal stresses differ by {ds:e}");
    assert!(worst < TOL, "ply-frame stresses differ by {worst:e} of max |σ|");
}

#[test]
fn off_axis_strip_rotated_by_90_degrees_transverse_suppressed() {
    let (mut a, mut b) = pair();
    off_axis(&mut a, &mut b);
    suppress_transverse(&mut a, &mut b);
    let (de, ds, worst) = compare(&a, &b);
    assert!(de < TOL, "moduli differ by {de:e}");
    assert!(ds < TOL, "nominal stresses differ by {ds:e}");
    assert!(worst < TOL, "ply-frame stresses differ by {worst:e} of max |σ|");
}

/// The free (transversely unconstrained) off-axis strip. Fails at present: see the header — the
/// strip's corner u_y (u_x when loaded along y) fix is applied in every ply at the node (0, 0) of
/// the current frame (src/model.rs, strip boundary conditions), so the two frames pin different
/// physical corners and the pin is not a pure rigid-body constraint.
#[test]
fn free_off_axis_strip_rotated_by_90_degrees() {
    let (mut a, mut b) = pair();
    off_axis(&mut a, &mut b);
    let (de, ds, worst) = compare(&a, &b);
    assert!(de < TOL, "moduli differ by {de:e}");
    assert!(ds < TOL, "nominal stresses differ by {ds:e}");
    assert!(worst < TOL, "ply-frame stresses differ by {worst:e} of max |σ|");
}
