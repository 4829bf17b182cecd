//! The shipped DNT cases are the reference's mesh study: one calibration, three element sizes.
//!
//! Reference: `../shared/reference/dnt_e_glass_913.toml`, `[mesh] element_sizes_studied = [0.1, 0.2,
//! 0.4]` (mm, in the refined zone), and DESIGN.md 4 (one model, one calibration). Checks (exact):
//! `assets/dnt_fine.toml`, `assets/dnt_baseline.toml` and `assets/dnt_coarse.toml` load and
//! validate; their `mesh.element_size` values are 0.1, 0.2 and 0.4 mm; with the name and the element
//! size set equal, the three configurations are identical (geometry, plies, materials, mechanisms,
//! load, solver, output); and each builds a model whose refined zone has that element size (the
//! most frequent quad edge length of the mesh, to 1 nm; the notch flank's cut elements have shorter
//! edges).

use afem::config::CaseConfig;
use afem::resources::MeshGeometry;

const CASES: [(&str, f64); 3] = [
    ("assets/dnt_fine.toml", 0.1),
    ("assets/dnt_baseline.toml", 0.2),
    ("assets/dnt_coarse.toml", 0.4),
];

fn load(path: &str) -> CaseConfig {
    CaseConfig::load(&afem::source_root().join(path)).unwrap_or_else(|e| panic!("{path} does not load: {e}"))
}

#[test]
fn the_three_cases_differ_in_the_element_size_only() {
    let base = load("assets/dnt_baseline.toml");
    for (path, le) in CASES {
        let mut c = load(path);
        assert_eq!(c.mesh.element_size, le, "{path}: mesh.element_size");
        c.name = base.name.clone();
        c.mesh.element_size = base.mesh.element_size;
        c.source = base.source.clone();
        assert_eq!(
            c, base,
            "{path} differs from assets/dnt_baseline.toml in more than the element size"
        );
    }
}

#[test]
fn each_mesh_has_its_element_size_in_the_refined_zone() {
    for (path, le) in CASES {
        let c = load(path);
        let (world, _) = afem::model::build_world(&c, 1).expect("model builds");
        let mesh = &world.resource::<MeshGeometry>().mesh;
        // Edge lengths in nm, counted: the refined zone's size is the most frequent one.
        let mut count = std::collections::BTreeMap::<i64, usize>::new();
        for q in &mesh.quads {
            for i in 0..4 {
                let (a, b) = (mesh.nodes[q[i]], mesh.nodes[q[(i + 1) % 4]]);
                *count
                    .entry((1e6 * (a[0] - b[0]).hypot(a[1] - b[1])).round() as i64)
                    .or_default() += 1;
            }
        }
        let (mode, n) = count
            .iter()
            .max_by_key(|(_, n)| **n)
            .map(|(l, n)| (*l as f64 * 1e-6, *n))
            .unwrap();
        assert!(
            (mode - le).abs() < 1e-9,
            "{path}: most frequent quad edge {mode} mm ({n} edges), le {le} mm"
        );
    }
}
