//! Running a case end to end: build the world, open the sinks, step the load, write the summary.

use std::path::{Path, PathBuf};

use crate::config::{CaseConfig, ConfigError};
use crate::model::{build_world, ModelReport};
use crate::pipeline::Termination;
use crate::resources::*;

/// Errors of a run (input errors map to exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Invalid input.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Output could not be written.
    #[error("cannot write {path}: {message}")]
    Output {
        /// Path.
        path: PathBuf,
        /// OS message.
        message: String,
    },
}

/// Options of a run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output folder (created).
    pub out_dir: Option<PathBuf>,
    /// Threads for the element kernels.
    pub threads: usize,
    /// Write the Rerun recording (if the feature is built and the case asks for it).
    pub rerun: bool,
    /// Restart files (`checkpoint.bin`, [`crate::checkpoint`]) in the output folder: `None`
    /// writes none; `Some(s)` writes one after a converged increment when s seconds have passed
    /// since the last (0: after every increment), and always on interruption.
    pub checkpoint_interval_s: Option<f64>,
}

/// Peak resident memory of this process so far (MiB), from `/proc/self/status` (NaN elsewhere).
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse::<f64>().ok()))
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

impl RunOptions {
    /// A run in memory: no output folder, no recording, `threads` kernel threads (tests, studies).
    pub fn in_memory(threads: usize) -> Self {
        Self {
            out_dir: None,
            threads,
            rerun: false,
            checkpoint_interval_s: None,
        }
    }

    /// A run writing its files to `dir`, without the recording or restart files, on `threads`
    /// kernel threads (tests that read the output files).
    pub fn in_folder(dir: std::path::PathBuf, threads: usize) -> Self {
        Self {
            out_dir: Some(dir),
            ..Self::in_memory(threads)
        }
    }
}

/// `summary.json`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    /// Case name.
    pub case: String,
    /// Element size le of the refined zone, as configured (`mesh.element_size`, mm).
    pub element_size_mm: f64,
    /// Total dofs at the start.
    pub dofs: usize,
    /// Ply elements.
    pub ply_elements: usize,
    /// Interface elements.
    pub interface_elements: usize,
    /// Converged increments.
    pub increments: usize,
    /// Nominal stress over nominal strain U / modelled length, first increment (MPa).
    pub initial_modulus_mpa: f64,
    /// Peak nominal stress (MPa).
    pub peak_nominal_stress_mpa: f64,
    /// Why the run ended.
    pub termination: String,
    /// True when the run ended as planned (U_max or ultimate failure).
    pub completed: bool,
    /// Wall time (s).
    pub wall_time_s: f64,
    /// Threads used.
    pub threads: usize,
    /// Largest |W − U − D − R| / W over the run (R: `dynamic_release_mj`).
    pub max_energy_balance_error: f64,
    /// Dynamic release R at the end (mJ): the energy that relaxation and rupture steps (held U
    /// after an unstable failure) release beyond what the laws book, the kinetic energy of the
    /// drop in a test; and its share of the external work (-).
    pub dynamic_release_mj: f64,
    /// See `dynamic_release_mj`.
    pub dynamic_release_share_of_work: f64,
    /// Energy dissipated by the viscous regularisation over the run (mJ; 0 when off), and its
    /// share of all dissipated energy (-).
    pub viscous_energy_mj: f64,
    /// See `viscous_energy_mj`.
    pub viscous_share_of_dissipation: f64,
    /// Total Newton iterations.
    pub newton_iterations: usize,
    /// Symbolic analyses performed.
    pub symbolic_analyses: usize,
    /// Numeric factorizations performed.
    pub numeric_factorizations: usize,
    /// Factorizations that fell back to the pivoted LBLᵀ (zero pivot or inaccurate LDLᵀ).
    pub lblt_fallbacks: usize,
    /// LU fallbacks.
    pub lu_fallbacks: usize,
    /// Numeric factorizations done as two domains and a separator (`solver.two_domains`;
    /// counted since the run's start or its last restart).
    #[serde(default)]
    pub two_domain_factorizations: usize,
    /// Two-domain factorizations or solves redone on the whole matrix (a zero pivot in a half or
    /// an inaccurate solution; since the start or the last restart).
    #[serde(default)]
    pub two_domain_fallbacks: usize,
    /// Assemblies: evaluations of every element at a trial state, with the scatter of the
    /// residual (Newton iterates, line-search and backtracking trials, re-evaluations).
    pub assemblies: usize,
    /// Wall time per stage (s).
    pub stage_times_s: StageTimers,
    /// Peak resident memory of the process (MiB).
    pub peak_memory_mib: f64,
    /// Restart files written by this process (`checkpoint.bin`, [`crate::checkpoint`]) and the
    /// wall time their capture and writing took (s).
    pub checkpoints_written: usize,
    /// See `checkpoints_written`.
    pub checkpoint_time_s: f64,
    /// Newton attempts accepted by the stall rule (`solver.stall_tolerance`).
    pub stalled_attempts: usize,
    /// Newton phases ended at a cycle (an iterate came back to within 1e-9 of max |u| of an
    /// earlier one of the phase), and the iterations they would still have taken to their limit.
    pub cycles_ended: usize,
    /// See `cycles_ended`.
    pub cycle_iterations_saved: usize,
    /// Secant-phase Newton steps extrapolated past the full step (`solver.secant_extrapolation`).
    pub secant_extrapolations: usize,
    /// Newton phases ended because an iterate moved some dof farther than the model's largest
    /// extent (a runaway iterate: no equilibrium of a small-strain model is there).
    pub runaway_iterates: usize,
    /// Newton sequences retried with the drag on failed cohesive points after a runaway iterate
    /// (`systems::solve::newton_with_fallback`).
    pub drag_retries: usize,
    /// Secant-phase Newton steps solved with a reused factorization (`solver.secant_factor_reuse`).
    pub chord_steps: usize,
    /// Iterates whose energy criterion was judged by the look-ahead solve
    /// (`solver.energy_lookahead`; counted from the process's start, so after `afem resume`
    /// from the restart).
    #[serde(default)]
    pub energy_lookaheads: usize,
    /// Secant phases started from an iterate of the failed consistent phase before them
    /// (`solver.secant_start`; counted from the process's start, as the look-aheads).
    #[serde(default)]
    pub secant_restarts: usize,
    /// Relaxation steps at fixed U taken (`solver.relaxation_steps`).
    pub relaxation_steps: usize,
    /// Rupture steps taken (viscous ΔU_min steps through a fibre-rupture cascade).
    pub rupture_steps: usize,
    /// Dissipation control (`solver.path_following = "dissipation"`): steps, switch point, τ.
    pub path_following: crate::pipeline::PathFollowingStats,
    /// Dofs at the end (ghost dofs added by augmentation included).
    pub dofs_end: usize,
    /// Crack instances at the end.
    pub cracks: usize,
    /// Ultimate strength: the peak nominal stress of the run (MPa); the true ultimate strength only
    /// when `termination` is the load drop.
    pub ultimate_strength_mpa: f64,
    /// Nominal stress at which the split length first exceeds 0.5 mm (MPa; 0 if it never does).
    pub split_initiation_stress_mpa: f64,
    /// Nominal stress at the first increment with a split element (MPa; 0 if none).
    pub first_split_element_stress_mpa: f64,
    /// Split length at the peak (mm).
    pub split_length_at_peak_mm: f64,
    /// Transverse crack density along the split at the peak (per mm).
    pub transverse_crack_density_per_mm: f64,
    /// The same for open transverse cracks only (a failed cohesive point) (per mm).
    pub open_transverse_crack_density_per_mm: f64,
    /// Delamination wedge angle at the peak (degrees).
    pub delamination_wedge_angle_deg: f64,
    /// Largest fibre strain ε11 of a ply element over delaminated interface, on the increments up
    /// to and including the peak (-).
    pub max_fibre_strain_in_delaminated_zone: f64,
    /// Model facts.
    pub model: ModelReport,
}

/// Result of [`run_case`].
pub struct RunOutcome {
    /// The summary (also written to `summary.json`).
    pub summary: Summary,
    /// How it ended.
    pub termination: Termination,
    /// The world at the end, for inspection.
    pub world: bevy_ecs::world::World,
}

fn out_err(path: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Builds the summary of a world's history.
pub fn summarize(world: &bevy_ecs::world::World, report: &ModelReport, termination: &Termination) -> Summary {
    let case = &world.resource::<Case>().0;
    let h = world.resource::<History>();
    let mesh = world.resource::<MeshGeometry>();
    let sys = world.resource::<GlobalSystem>();
    let info = world.resource::<RunInfo>();
    let first = h.rows.first();
    let peak_row = h.rows.iter().max_by(|a, b| {
        a.nominal_stress_mpa
            .partial_cmp(&b.nominal_stress_mpa)
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let initial_modulus = first
        .map(|r| r.nominal_stress_mpa / (r.applied_displacement_mm / mesh.modelled_length))
        .unwrap_or(0.0);
    Summary {
        case: case.name.clone(),
        element_size_mm: case.mesh.element_size,
        dofs: report.dofs,
        ply_elements: report.ply_elements,
        interface_elements: report.interface_elements,
        increments: h.rows.len(),
        initial_modulus_mpa: initial_modulus,
        peak_nominal_stress_mpa: h.peak_stress,
        termination: termination.describe(case),
        completed: termination.is_success(),
        wall_time_s: info.start.elapsed().as_secs_f64(),
        threads: info.threads,
        max_energy_balance_error: h.rows.iter().map(|r| r.energy_balance_error).fold(0.0, f64::max),
        dynamic_release_mj: h.rows.last().map_or(0.0, |r| r.dynamic_release_mj),
        dynamic_release_share_of_work: h
            .rows
            .last()
            .map_or(0.0, |r| share(r.dynamic_release_mj, r.external_work_mj)),
        viscous_energy_mj: h.rows.last().map_or(0.0, |r| r.viscous_energy_mj),
        viscous_share_of_dissipation: h
            .rows
            .last()
            .map_or(0.0, |r| share(r.viscous_energy_mj, r.dissipated_energy_mj)),
        newton_iterations: h.rows.iter().map(|r| r.newton_iterations).sum(),
        symbolic_analyses: sys.counters.symbolic_analyses,
        numeric_factorizations: sys.counters.numeric_factorizations,
        lblt_fallbacks: sys.counters.lblt_fallbacks,
        lu_fallbacks: sys.counters.lu_fallbacks,
        two_domain_factorizations: sys.counters.two_domain_factorizations,
        two_domain_fallbacks: sys.counters.two_domain_fallbacks,
        assemblies: sys.assemblies,
        stage_times_s: *world.resource::<StageTimers>(),
        peak_memory_mib: peak_rss_mib(),
        checkpoints_written: 0,
        checkpoint_time_s: 0.0,
        ultimate_strength_mpa: h.peak_stress,
        split_initiation_stress_mpa: h
            .rows
            .iter()
            .find(|r| r.split_length_mm > 0.5)
            .map(|r| r.nominal_stress_mpa)
            .unwrap_or(0.0),
        first_split_element_stress_mpa: h
            .rows
            .iter()
            .find(|r| r.split_length_mm > 0.0)
            .map(|r| r.nominal_stress_mpa)
            .unwrap_or(0.0),
        split_length_at_peak_mm: peak_row.map(|r| r.split_length_mm).unwrap_or(0.0),
        transverse_crack_density_per_mm: peak_row.map(|r| r.transverse_crack_density_per_mm).unwrap_or(0.0),
        open_transverse_crack_density_per_mm: peak_row.map(|r| r.open_transverse_crack_density_per_mm).unwrap_or(0.0),
        delamination_wedge_angle_deg: peak_row.map(|r| r.delamination_angle_deg).unwrap_or(0.0),
        max_fibre_strain_in_delaminated_zone: {
            let upto = h
                .rows
                .iter()
                .position(|r| r.nominal_stress_mpa >= h.peak_stress)
                .map_or(h.rows.len(), |i| i + 1);
            h.rows[..upto]
                .iter()
                .map(|r| r.max_fibre_strain_delaminated)
                .fold(0.0, f64::max)
        },
        stalled_attempts: world.resource::<crate::systems::solve::StalledIncrements>().0,
        cycles_ended: world.resource::<crate::systems::solve::CycleSavings>().phases,
        cycle_iterations_saved: world.resource::<crate::systems::solve::CycleSavings>().iterations,
        secant_extrapolations: world.resource::<crate::systems::solve::SecantExtrapolations>().0,
        chord_steps: world.resource::<crate::systems::solve::ChordSteps>().0,
        energy_lookaheads: world.resource::<crate::systems::solve::EnergyLookaheads>().0,
        secant_restarts: world.resource::<crate::systems::solve::SecantRestarts>().0,
        runaway_iterates: world.resource::<crate::systems::solve::RunawayIterates>().0,
        drag_retries: world.resource::<crate::systems::solve::DragRetries>().0,
        relaxation_steps: world.resource::<crate::pipeline::RelaxationSteps>().0,
        rupture_steps: world.resource::<crate::pipeline::RuptureSteps>().0,
        path_following: *world.resource::<crate::pipeline::PathFollowingStats>(),
        dofs_end: world.resource::<Dofs>().map.n_dofs,
        cracks: h.rows.last().map(|r| r.cracks).unwrap_or(0),
        model: report.clone(),
    }
}

/// Runs a case. Results are written incrementally to `opts.out_dir`; the summary at the end
/// (also when the run stops early). `on_increment` sees every committed increment.
pub fn run_case(
    case: &CaseConfig,
    opts: &RunOptions,
    on_increment: impl FnMut(&bevy_ecs::world::World),
) -> Result<RunOutcome, RunError> {
    run_case_with(case, opts, |_| {}, on_increment)
}

/// Like [`run_case`], with `customize` called on the built world before the first increment:
/// the hook through which a user adds systems (a new damage mechanism, a probe) to the
/// schedules of [`crate::pipeline`] without editing the library.
pub fn run_case_with(
    case: &CaseConfig,
    opts: &RunOptions,
    customize: impl FnOnce(&mut bevy_ecs::world::World),
    on_increment: impl FnMut(&bevy_ecs::world::World),
) -> Result<RunOutcome, RunError> {
    let (mut world, report) = build_world(case, opts.threads)?;
    customize(&mut world);
    if let Some(dir) = &opts.out_dir {
        std::fs::create_dir_all(dir).map_err(|e| out_err(dir, e))?;
        let case_path = dir.join("case.toml");
        let text = case.effective_toml().map_err(|e| out_err(&case_path, e))?;
        let header = format!(
            "# The case as run by afem {}, read from {}.\n# Materials inline, defaults and overrides written out: `afem run` on this file runs it again.\n",
            env!("CARGO_PKG_VERSION"),
            case.source.display()
        );
        std::fs::write(&case_path, header + &text).map_err(|e| out_err(&case_path, e))?;
        // A checkpoint of an earlier run into this folder is not this run's.
        let _ = std::fs::remove_file(dir.join(crate::checkpoint::FILE));
        open_sinks(&mut world, dir, None)?;
        #[cfg(feature = "rerun")]
        if opts.rerun && case.output.rerun {
            let path = dir.join(format!("{}.rrd", case.name));
            let sink = crate::rerun_log::RerunSink::create(&path, &world).map_err(|e| out_err(&path, e))?;
            world.insert_resource(sink);
        }
    }
    execute(world, report, opts, None, on_increment)
}

/// Resumes the run whose output folder is `dir` from its `checkpoint.bin` ([`crate::checkpoint`]):
/// rebuilds the model from the case saved in the checkpoint, restores the committed state, cuts
/// `history.csv`, `attempts.csv`, `patterns.jsonl` and `ruptures.csv` back to the checkpoint and
/// appends to them, and writes the recording of the rest to `<case>.resumed-<increment>.rrd`
/// (the same recording id as `<case>.rrd`: opened together, the viewer shows one timeline).
/// `opts.out_dir` is ignored (the run goes on in `dir`).
pub fn resume_case(
    dir: &Path,
    opts: &RunOptions,
    on_increment: impl FnMut(&bevy_ecs::world::World),
) -> Result<RunOutcome, RunError> {
    let ck = crate::checkpoint::read(dir).map_err(|e| out_err(&dir.join(crate::checkpoint::FILE), e))?;
    let case = ck.case()?;
    resume_case_with(dir, &ck, &case, opts, |_| {}, on_increment)
}

/// Like [`resume_case`], from the checkpoint `ck` already read from `dir`, for the rest of the
/// run under `case` (the checkpoint's, or with overrides of [`crate::checkpoint::Checkpoint::case_with`];
/// then written to `case.resumed-<increment>.toml`), with `customize` called on the rebuilt
/// world before the state is restored (the hook of [`run_case_with`]).
pub fn resume_case_with(
    dir: &Path,
    ck: &crate::checkpoint::Checkpoint,
    case: &CaseConfig,
    opts: &RunOptions,
    customize: impl FnOnce(&mut bevy_ecs::world::World),
    on_increment: impl FnMut(&bevy_ecs::world::World),
) -> Result<RunOutcome, RunError> {
    let text = case.effective_toml().map_err(|e| out_err(&dir.join("case.toml"), e))?;
    if text != ck.case_toml {
        let path = dir.join(format!("case.resumed-{}.toml", ck.increments));
        let header = format!(
            "# The case of the increments after {} (resumed by afem {} with overrides).\n",
            ck.increments,
            env!("CARGO_PKG_VERSION")
        );
        std::fs::write(&path, header + &text).map_err(|e| out_err(&path, e))?;
    }
    let (mut world, report) = build_world(case, opts.threads)?;
    customize(&mut world);
    crate::checkpoint::restore(&mut world, ck).map_err(|e| out_err(&dir.join(crate::checkpoint::FILE), e))?;
    {
        // The wall-time column goes on from the interrupted run's clock.
        let mut info = world.resource_mut::<RunInfo>();
        let elapsed = std::time::Duration::from_secs_f64(ck.elapsed_s.max(0.0));
        info.start = std::time::Instant::now().checked_sub(elapsed).unwrap_or(info.start);
    }
    open_sinks(&mut world, dir, Some(&ck.files))?;
    #[cfg(feature = "rerun")]
    if opts.rerun && case.output.rerun {
        let path = dir.join(format!("{}.resumed-{}.rrd", case.name, ck.increments));
        let mut sink = crate::rerun_log::RerunSink::create(&path, &world).map_err(|e| out_err(&path, e))?;
        sink.curve = world
            .resource::<History>()
            .rows
            .iter()
            .map(|m| [m.gauge_displacement_mm as f32, m.nominal_stress_mpa as f32])
            .collect();
        world.insert_resource(sink);
    }
    let opts = RunOptions {
        out_dir: Some(dir.to_path_buf()),
        ..opts.clone()
    };
    execute(world, report, &opts, Some(ck.stepper), on_increment)
}

/// The line-oriented output files and their sinks.
const LINE_FILES: [&str; 4] = ["history.csv", "attempts.csv", "patterns.jsonl", "ruptures.csv"];

/// Opens the line sinks in `dir`: new files (`resume` None), or the existing ones cut back to the
/// checkpoint's lengths and appended to.
fn open_sinks(
    world: &mut bevy_ecs::world::World,
    dir: &Path,
    resume: Option<&[(String, u64)]>,
) -> Result<(), RunError> {
    use crate::output::{AttemptSink, LineFile, LineSink, PatternSink, RuptureSink};
    fn open<K: LineFile>(dir: &Path, resume: Option<&[(String, u64)]>) -> Result<LineSink<K>, RunError> {
        let path = dir.join(K::NAME);
        match resume {
            None => LineSink::<K>::create(dir).map_err(|e| out_err(&path, e)),
            Some(files) => {
                let len = files
                    .iter()
                    .find(|f| f.0 == K::NAME)
                    .map(|f| f.1)
                    .ok_or_else(|| out_err(&path, "the checkpoint has no length for this file"))?;
                LineSink::<K>::reopen(dir, len).map_err(|e| out_err(&path, e))
            }
        }
    }
    world.insert_resource(open::<crate::output::HistoryFile>(dir, resume)?);
    world.insert_resource::<PatternSink>(open(dir, resume)?);
    world.insert_resource::<AttemptSink>(open(dir, resume)?);
    world.insert_resource::<RuptureSink>(open(dir, resume)?);
    Ok(())
}

/// Byte lengths of the line files in `dir` (0 for a missing one).
fn line_file_lengths(dir: &Path) -> Vec<(String, u64)> {
    LINE_FILES
        .iter()
        .map(|n| {
            (
                n.to_string(),
                std::fs::metadata(dir.join(n)).map(|m| m.len()).unwrap_or(0),
            )
        })
        .collect()
}

/// Steps the load (from `start`, or from the beginning) with the checkpoint policy of `opts`,
/// then writes the summary.
fn execute(
    mut world: bevy_ecs::world::World,
    report: ModelReport,
    opts: &RunOptions,
    start: Option<crate::pipeline::Stepper>,
    on_increment: impl FnMut(&bevy_ecs::world::World),
) -> Result<RunOutcome, RunError> {
    let ck_dir = opts.out_dir.clone().filter(|_| opts.checkpoint_interval_s.is_some());
    let interval = opts.checkpoint_interval_s.unwrap_or(f64::INFINITY);
    let mut last_written: Option<std::time::Instant> = None;
    let mut written_rows = usize::MAX;
    let (mut ck_count, mut ck_time) = (0usize, 0.0f64);
    let on_checkpoint = |w: &bevy_ecs::world::World, st: &crate::pipeline::Stepper, last: bool| {
        let Some(dir) = &ck_dir else {
            return;
        };
        let rows = w.resource::<History>().rows.len();
        let due = last_written.is_none_or(|t| t.elapsed().as_secs_f64() >= interval);
        if rows == 0 || rows == written_rows || !(due || last) {
            return;
        }
        let t0 = std::time::Instant::now();
        let elapsed = w.resource::<RunInfo>().start.elapsed().as_secs_f64();
        match crate::checkpoint::capture_ref(w, st, line_file_lengths(dir), elapsed)
            .map_err(|e| out_err(&dir.join(crate::checkpoint::FILE), e))
            .and_then(|ck| {
                crate::checkpoint::write(dir, &ck).map_err(|e| out_err(&dir.join(crate::checkpoint::FILE), e))
            }) {
            Ok(()) => {
                last_written = Some(std::time::Instant::now());
                written_rows = rows;
                ck_count += 1;
            }
            Err(e) => eprintln!("afem: {e} (the run goes on; the previous checkpoint, if any, stays)"),
        }
        ck_time += t0.elapsed().as_secs_f64();
    };
    let termination = crate::pipeline::run_load_steps_from(&mut world, start, on_increment, on_checkpoint);
    #[cfg(feature = "rerun")]
    crate::rerun_log::finish(&mut world, &termination);
    let mut summary = summarize(&world, &report, &termination);
    summary.checkpoints_written = ck_count;
    summary.checkpoint_time_s = ck_time;
    if let Some(dir) = &opts.out_dir {
        if matches!(termination, Termination::LoadDrop | Termination::UnstableRupture { .. }) {
            // Ultimate failure: nothing is left to resume.
            let _ = std::fs::remove_file(dir.join(crate::checkpoint::FILE));
        }
        let path = dir.join("summary.json");
        let text = serde_json::to_string_pretty(&summary).map_err(|e| out_err(&path, e))?;
        std::fs::write(&path, text + "\n").map_err(|e| out_err(&path, e))?;
    }
    Ok(RunOutcome {
        summary,
        termination,
        world,
    })
}

/// `part / whole`, or 0 when `whole` is not positive.
fn share(part: f64, whole: f64) -> f64 {
    if whole > 0.0 {
        part / whole
    } else {
        0.0
    }
}
