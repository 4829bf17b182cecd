//! Fibre-line averaging of the rupture check (`fibre_rupture.averaging_length` ℓ, a study option;
//! the default ℓ = 0 is DESIGN.md 3.5's element average).
//!
//! References:
//! * the line average of a piecewise-constant field: on a grid of unit squares with fibres along
//!   x, the window of length ℓ centred on an element weighs each element of its row by its
//!   overlap with the window, over ℓ (ℓ = 3: 1/3 each for the element and its two neighbours;
//!   ℓ = 2: 1/4, 1/2, 1/4); a mirror plane at x = 0 folds the window's part at x < 0 back (first
//!   element, ℓ = 3: itself 2/3, its neighbour 1/3); an element at least ℓ long keeps its own
//!   value; no element of another row takes part. Exact to 1e-15.
//! * a uniform field: the exact uniaxial 0° strip of `assets/verification/fibre_rupture_strip.toml`
//!   (ε11 = U/L in every element, see tests/fibre_rupture.rs) ruptures in the same increment with
//!   any ℓ, and every history column but the wall time is the same (the average of a uniform
//!   field is the field, to rounding far below the increment of 0.1 % strain).
//! * the shipped DNT meshes: with ℓ = 0.2 mm every element of the baseline (le = 0.2 mm) is at
//!   least ℓ long, so its check is its own average as without the option, but for the 0°
//!   elements mapped to the notch flank (beside the notch), shorter, where the 0° ply carries
//!   little load; on the fine mesh (le = 0.1 mm) the element under the notch tip
//!   averages over [0, 0.15] mm (3/4 itself, 1/4 its neighbour) and one of the refined zone over 3
//!   elements of its fibre line.

use afem::config::CaseConfig;
use afem::run::{run_case, RunOptions};
use afem::systems::damage::{fibre_windows, FibreWindows};

fn grid(nx: usize, ny: usize) -> (Vec<[f64; 2]>, Vec<[usize; 4]>) {
    let mut nodes = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            nodes.push([i as f64, j as f64]);
        }
    }
    let id = |i: usize, j: usize| j * (nx + 1) + i;
    let mut quads = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            quads.push([id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (nodes, quads)
}

fn assert_window(w: &[(u32, f64)], expected: &[(u32, f64)]) {
    assert_eq!(w.len(), expected.len(), "{w:?} against {expected:?}");
    for (a, b) in w.iter().zip(expected) {
        assert_eq!(a.0, b.0, "{w:?} against {expected:?}");
        assert!((a.1 - b.1).abs() < 1e-15, "{w:?} against {expected:?}");
    }
}

#[test]
fn windows_on_a_grid_are_the_line_average_of_the_row() {
    let (nx, ny) = (6, 3);
    let (nodes, quads) = grid(nx, ny);
    let q = |i: usize, j: usize| (j * nx + i) as u32;
    let along_x = [1.0, 0.0];
    // ℓ = 3, no mirror: interior elements average themselves and their two row neighbours.
    let w = fibre_windows(&nodes, &quads, along_x, 3.0, false);
    for j in 0..ny {
        for i in 1..nx - 1 {
            let third = 1.0 / 3.0;
            assert_window(
                &w[q(i, j) as usize],
                &[(q(i - 1, j), third), (q(i, j), third), (q(i + 1, j), third)],
            );
        }
        // The ends: the window is cut by the mesh's end, the weights renormalised.
        assert_window(&w[q(0, j) as usize], &[(q(0, j), 0.5), (q(1, j), 0.5)]);
    }
    // ℓ = 2: half of each neighbour.
    let w = fibre_windows(&nodes, &quads, along_x, 2.0, false);
    assert_window(
        &w[q(2, 1) as usize],
        &[(q(1, 1), 0.25), (q(2, 1), 0.5), (q(3, 1), 0.25)],
    );
    // ℓ = 1 (the element's length) and less: the element's own value.
    for len in [1.0, 0.5] {
        let w = fibre_windows(&nodes, &quads, along_x, len, true);
        assert!(w.iter().all(Vec::is_empty), "ℓ = {len}");
    }
    // Mirror at x = 0: the part of the window at x < 0 counts the first elements again.
    let w = fibre_windows(&nodes, &quads, along_x, 3.0, true);
    assert_window(&w[q(0, 2) as usize], &[(q(0, 2), 2.0 / 3.0), (q(1, 2), 1.0 / 3.0)]);
    assert_window(
        &w[q(1, 2) as usize],
        &[(q(0, 2), 1.0 / 3.0), (q(1, 2), 1.0 / 3.0), (q(2, 2), 1.0 / 3.0)],
    );
    // Fibres along y (a 90° ply): the windows run along the columns.
    let w = fibre_windows(&nodes, &quads, [0.0, 1.0], 3.0, true);
    let third = 1.0 / 3.0;
    assert_window(
        &w[q(4, 1) as usize],
        &[(q(4, 0), third), (q(4, 1), third), (q(4, 2), third)],
    );
}

fn strip(len: f64) -> CaseConfig {
    let path = afem::source_root().join("assets/verification/fibre_rupture_strip.toml");
    let base = CaseConfig::load(&path).expect("case loads");
    let set = format!(
        "materials.{}.fibre_rupture.averaging_length={len}",
        base.plies[0].material
    );
    base.with_overrides(&[set]).expect("the override applies")
}

#[test]
fn a_uniform_field_ruptures_in_the_same_increment_with_any_window() {
    let rows = |case: &CaseConfig| {
        let out = run_case(case, &RunOptions::in_memory(1), |_| {}).expect("runs");
        let h = out.world.resource::<afem::resources::History>();
        h.rows
            .iter()
            .map(|r| {
                let mut r = r.clone();
                r.wall_time_s = 0.0;
                format!("{r:?}")
            })
            .collect::<Vec<_>>()
    };
    let own = rows(&strip(0.0));
    assert!(own.len() > 3);
    for len in [0.3, 0.75, 5.0] {
        assert_eq!(rows(&strip(len)), own, "ℓ = {len} mm");
    }
}

fn windows_of(case: &str, len: f64) -> (FibreWindows, afem::mesh::Mesh) {
    let path = afem::source_root().join("assets").join(case);
    let c = CaseConfig::load(&path)
        .unwrap()
        .with_overrides(&[format!("materials.e_glass_913.fibre_rupture.averaging_length={len}")])
        .unwrap();
    let (world, _) = afem::model::build_world(&c, 1).unwrap();
    let mesh = world.resource::<afem::resources::MeshGeometry>().mesh.clone();
    (world.resource::<FibreWindows>().clone(), mesh)
}

#[test]
fn on_the_dnt_meshes_a_window_of_0_2_mm_changes_the_fine_mesh_only() {
    let (w, mesh) = windows_of("dnt_baseline.toml", 0.2);
    assert_eq!(w.per_ply.len(), 2);
    let centre = |mesh: &afem::mesh::Mesh, q: usize| {
        mesh.quads[q].iter().fold([0.0, 0.0], |a, &n| {
            [a[0] + 0.25 * mesh.nodes[n][0], a[1] + 0.25 * mesh.nodes[n][1]]
        })
    };
    let ninety = w.per_ply[0].as_ref().expect("windows built for both plies");
    assert!(
        ninety.iter().all(Vec::is_empty),
        "le = 0.2 mm: every 90° element checks its own average"
    );
    // 0° ply: only the elements mapped to the notch flank (beside the notch, above the split line)
    // are shorter than 0.2 mm along x, where the 0° ply carries little load.
    let zero = w.per_ply[1].as_ref().unwrap();
    let mut shorter = 0;
    for (q, win) in zero.iter().enumerate().filter(|(_, w)| !w.is_empty()) {
        shorter += 1;
        assert!(centre(&mesh, q)[1] > 5.0, "element {q} at {:?}", centre(&mesh, q));
        assert!(win.iter().any(|m| m.0 as usize == q), "element {q}: {win:?}");
    }
    assert!(shorter < zero.len() / 10, "{shorter} of {}", zero.len());
    let (w, mesh) = windows_of("dnt_fine.toml", 0.2);
    let zero_deg = w.per_ply[1].as_ref().unwrap();
    // The element under the notch tip, on the symmetry plane: x ∈ [0, 0.1], y ∈ [4.9, 5.0].
    let centre = |q: usize| centre(&mesh, q);
    let tip = (0..mesh.quads.len())
        .find(|&q| {
            let c = centre(q);
            (c[0] - 0.05).abs() < 1e-6 && (c[1] - 4.95).abs() < 1e-6
        })
        .expect("the element under the notch tip");
    let win = &zero_deg[tip];
    // Window [−0.05, 0.15] mm: itself 0.1 + its mirror 0.05, its neighbour along x 0.05; of 0.2.
    assert_eq!(win.len(), 2, "{win:?}");
    assert!(
        (win[0].1 - 0.75).abs() < 1e-9 && (win[1].1 - 0.25).abs() < 1e-9,
        "{win:?}"
    );
    let next = centre(win[1].0 as usize);
    assert!(
        (next[0] - 0.15).abs() < 1e-6 && (next[1] - 4.95).abs() < 1e-6,
        "{next:?}"
    );
    // A refined-zone element away from the plane: three members on its fibre line.
    let inner = (0..mesh.quads.len())
        .find(|&q| {
            let c = centre(q);
            (c[0] - 5.05).abs() < 1e-6 && (c[1] - 4.95).abs() < 1e-6
        })
        .unwrap();
    let win = &zero_deg[inner];
    assert_eq!(win.len(), 3, "{win:?}");
    for &(j, _) in win {
        assert!((centre(j as usize)[1] - 4.95).abs() < 1e-6, "same fibre line");
    }
}
