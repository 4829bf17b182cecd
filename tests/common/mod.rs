//! Helpers shared by the integration tests that compare runs (not a test binary itself).

use std::path::Path;

use afem::config::CaseConfig;
use afem::resources::History;

/// The in-plane double cantilever of DESIGN.md 7.6 (`assets/verification/dcb_split.toml`) at
/// le = 0.1 mm, 120 × 19 elements: the case on which the Newton-loop options are shown to reach
/// the same equilibria.
#[allow(dead_code)] // not every test binary that includes this module uses it
pub fn dcb_case_le01() -> CaseConfig {
    let path = afem::source_root().join("assets/verification/dcb_split.toml");
    let mut case = CaseConfig::load(&path).unwrap();
    case.mesh.element_size = 0.1;
    case.mesh.nx = Some(120);
    case.mesh.ny = Some(19);
    case
}

/// Two runs through the same load levels that reach the same equilibria to a tolerance: the same
/// number of increments, the same applied displacement at each (bit for bit), and reactions
/// within `tol` relative. Returns the largest relative difference of the reaction.
#[allow(dead_code)] // not every test binary that includes this module uses it
pub fn assert_same_reactions(a: &History, b: &History, tol: f64) -> f64 {
    assert_eq!(a.rows.len(), b.rows.len(), "increments");
    let mut worst: f64 = 0.0;
    for (x, y) in a.rows.iter().zip(&b.rows) {
        assert_eq!(x.applied_displacement_mm.to_bits(), y.applied_displacement_mm.to_bits());
        let d = (x.reaction_force_n - y.reaction_force_n).abs() / x.reaction_force_n.abs().max(1e-12);
        worst = worst.max(d);
        assert!(
            d <= tol,
            "δ {:.4} mm: P {} against {} N",
            x.applied_displacement_mm,
            x.reaction_force_n,
            y.reaction_force_n
        );
    }
    worst
}

/// The lines of `DIR/history.csv`, its header first, each without the `wall_time_s` column: what
/// two runs of one path have in common bit for bit (the wall time is each run's own).
#[allow(dead_code)] // not every test binary that includes this module uses it
pub fn history_without_wall_time(dir: &Path) -> Vec<String> {
    let path = dir.join("history.csv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header: Vec<&str> = text.lines().next().expect("history.csv header").split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "wall_time_s")
        .expect("history.csv has a wall_time_s column");
    text.lines()
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| *i != col)
                .map(|(_, v)| v)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}
