//! Helpers shared by the integration tests that compare runs (not a test binary itself).

use std::path::Path;

/// The lines of `DIR/history.csv`, its header first, each without the `wall_time_s` column: what
/// two runs of one path have in common bit for bit (the wall time is each run's own).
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
