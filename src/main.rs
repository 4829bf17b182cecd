//! `afem` command line: `afem run CASE.toml`, `afem check CASE.toml`, `afem validate OUT_DIR`,
//! `afem compare OUT_DIR...`, `afem study STUDY.toml`, `afem resume OUT_DIR`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Writes a line to stdout, ignoring a closed pipe (`afem run … | head` must not panic: the
/// results are already on disk when the report is printed).
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// As [`say!`] without the newline.
macro_rules! say_raw {
    ($($t:tt)*) => {{
        use std::io::Write;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}

use afem::config::CaseConfig;
use afem::model::build_world;
use afem::resources::Measures;
use afem::run::{run_case, RunError, RunOptions};

#[derive(Parser)]
#[command(name = "afem", version, about = "A-FEM fracture simulation of laminated composites")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case; writes case.toml (the case as run), history.csv, summary.json and <case>.rrd
    /// to the output folder.
    Run {
        /// Case file (TOML).
        case: PathBuf,
        /// Output folder (default out/<case name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        flags: RunFlags,
        /// Override load.increments (e.g. a shortened run).
        #[arg(long)]
        increments: Option<usize>,
        /// Override load.max_displacement (mm).
        #[arg(long)]
        max_displacement: Option<f64>,
        /// Override mesh.element_size (mm).
        #[arg(long)]
        element_size: Option<f64>,
        /// Override any field of the case, e.g. `--set materials.e_glass_913.cohesive.g_ic=0.275`
        /// or `--set plies[0].cracking=false` (repeatable; the key is a dotted path into the
        /// `case.toml` a run writes; `--set name=NAME` renames the run and its output folder).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Resume a stopped run (interrupted, killed) from the checkpoint.bin in its output folder:
    /// the files are cut back to the checkpoint and continued; the recording of the rest goes to
    /// <case>.resumed-<increment>.rrd (open it with <case>.rrd: one timeline).
    Resume {
        /// The run's output folder (holding checkpoint.bin).
        out: PathBuf,
        #[command(flatten)]
        flags: RunFlags,
        /// Change how the rest is solved: a field under `solver.` or `load.` (as `run --set`),
        /// e.g. `--set solver.max_iterations=40` for a run that stopped without convergence.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Compare a finished (or stopped) DNT run with the test: prints the table and writes
    /// validation.md and the SVG plots into the run's folder.
    Validate {
        /// The run's output folder (holding summary.json and history.csv).
        out: PathBuf,
        /// Targets file (default: the built-in copy of assets/reference/dnt_targets.toml).
        #[arg(long)]
        targets: Option<PathBuf>,
    },
    /// Compare finished (or stopped) runs side by side: the DNT measures of each run's
    /// summary.json and history.csv, and their change against the first run (a study's
    /// reference). Prints a markdown table; `--out FILE` also writes it.
    Compare {
        /// The runs' output folders; the first is the reference.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Also write the table to this file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run a study: the case of STUDY.toml as each of its variants (overrides, as `run --set`),
    /// `jobs` at a time, each into <out>/<variant>/; then writes study.csv and comparison.md
    /// (the `compare` table, the first variant the reference). The whole study is validated
    /// before any run starts.
    Study {
        /// Study file (TOML).
        study: PathBuf,
        /// Output folder (default out/<study name>/).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Validate a case and print mesh and dof counts, element size against cohesive-zone lengths.
    Check {
        /// Case file (TOML).
        case: PathBuf,
        /// Override a field of the case before checking it, as `run --set` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
}

/// The options `run` and `resume` share: threads, progress bar, recording, restart files.
#[derive(clap::Args)]
struct RunFlags {
    /// Threads for the element kernels (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Do not write the Rerun recording.
    #[arg(long)]
    no_rerun: bool,
    /// Write the restart file checkpoint.bin after a converged increment at most every this
    /// many seconds (0: after every increment), and on Ctrl-C or SIGTERM; `afem resume OUT` goes on from it.
    #[arg(long, value_name = "SECONDS", default_value_t = 60.0)]
    checkpoint_interval: f64,
    /// Write no restart file.
    #[arg(long)]
    no_checkpoint: bool,
}

impl RunFlags {
    /// The run options for output folder `out`.
    fn options(&self, out: &std::path::Path) -> RunOptions {
        RunOptions {
            out_dir: Some(out.to_path_buf()),
            threads: self
                .threads
                .unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)),
            rerun: !self.no_rerun,
            checkpoint_interval_s: (!self.no_checkpoint).then_some(self.checkpoint_interval.max(0.0)),
        }
    }
}

const EXIT_INPUT: u8 = 2;
const EXIT_STOPPED: u8 = 3;

/// The case at `path` with the overrides `sets` (`--set KEY=VALUE`) applied, validated once;
/// an error is printed and becomes the input exit code.
fn load(path: &PathBuf, sets: &[String]) -> Result<CaseConfig, ExitCode> {
    CaseConfig::load(path)
        .and_then(|c| c.with_overrides(sets))
        .map_err(|e| {
            eprintln!("afem: invalid input: {e}");
            ExitCode::from(EXIT_INPUT)
        })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Validate { out, targets } => {
            let report = match &targets {
                Some(t) => afem::validate::validate_dir(&out, t),
                None => afem::validate::validate_dir_builtin(&out),
            };
            match report {
                Ok(r) => {
                    say_raw!("{}", afem::validate::markdown(&r));
                    say!("wrote {}", out.join("validation.md").display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("afem: {e}");
                    ExitCode::from(EXIT_INPUT)
                }
            }
        }
        Command::Compare { runs, out } => {
            let mut rows = Vec::new();
            for dir in &runs {
                match afem::compare::read_run(dir) {
                    Ok(r) => rows.push(r),
                    Err(e) => {
                        eprintln!("afem: {e}");
                        return ExitCode::from(EXIT_INPUT);
                    }
                }
            }
            let text = afem::compare::markdown(&rows);
            say_raw!("{text}");
            if let Some(path) = out {
                if let Err(e) = std::fs::write(&path, &text) {
                    eprintln!("afem: cannot write {}: {e}", path.display());
                    return ExitCode::from(EXIT_INPUT);
                }
            }
            ExitCode::SUCCESS
        }
        Command::Study { study, out } => {
            let study = match afem::study::Study::load(&study) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("afem: invalid input: {e}");
                    return ExitCode::from(EXIT_INPUT);
                }
            };
            let exe = match std::env::current_exe() {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("afem: cannot find the afem executable for the runs: {e}");
                    return ExitCode::from(EXIT_INPUT);
                }
            };
            let out_dir = out.unwrap_or_else(|| PathBuf::from("out").join(&study.config.name));
            catch_ctrl_c();
            let n = study.config.variants.len();
            say!(
                "study {}: {n} variants of {}, {} at a time, threads per run: {}",
                study.config.name,
                study.case_file.display(),
                study.config.jobs,
                study.threads_per_run()
            );
            let result = study.run(
                &exe,
                &out_dir,
                |name, o| match o {
                    None => say!("started {name}"),
                    Some(o) => say!(
                        "ended {name}: exit code {}, {} ({:.0} s)",
                        o.exit_code.map(|c| c.to_string()).unwrap_or_else(|| "none".into()),
                        o.termination.as_deref().unwrap_or("no summary"),
                        o.wall_time_s
                    ),
                },
                || afem::pipeline::INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst),
            );
            match result {
                Ok((outcomes, table)) => {
                    if let Some(table) = table {
                        say_raw!("{table}");
                    }
                    say!("wrote {}", out_dir.display());
                    if outcomes.len() == n && outcomes.iter().all(|o| o.exit_code == Some(0)) {
                        ExitCode::SUCCESS
                    } else {
                        ExitCode::from(EXIT_STOPPED)
                    }
                }
                Err(e) => {
                    eprintln!("afem: cannot write the study's files in {}: {e}", out_dir.display());
                    ExitCode::from(EXIT_STOPPED)
                }
            }
        }
        Command::Check { case, sets } => {
            let case = match load(&case, &sets) {
                Ok(c) => c,
                Err(code) => return code,
            };
            match build_world(&case, 1) {
                Ok((_, r)) => {
                    say!(
                        "case {}: {} nodes, {} quads, {} plies",
                        case.name,
                        r.nodes,
                        r.quads,
                        case.plies.len()
                    );
                    say!(
                        "ply elements {}, interface elements {}",
                        r.ply_elements,
                        r.interface_elements
                    );
                    say!("dofs {} ({} free)", r.dofs, r.free_dofs);
                    for (i, k) in r.interface_stiffness.iter().enumerate() {
                        say!("interface {i}: K = ({:.4e}, {:.4e}) N/mm^3", k[0], k[1]);
                    }
                    say!(
                        "refined-zone element size: {:.4} .. {:.4} mm",
                        r.refined_size.1,
                        r.refined_size.0
                    );
                    for (i, z) in r.zone_lengths.iter().enumerate() {
                        say!(
                            "ply {i}: cohesive-zone length estimate mode I {:.3} mm, mode II {:.3} mm",
                            z[0],
                            z[1]
                        );
                    }
                    for w in &r.warnings {
                        say!("warning: {w}");
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("afem: invalid input: {e}");
                    ExitCode::from(EXIT_INPUT)
                }
            }
        }
        Command::Run {
            case,
            out,
            flags,
            increments,
            max_displacement,
            element_size,
            sets,
        } => {
            // The shortening flags are overrides like `--set`, applied after it, through the same
            // path (one validation, errors naming the override).
            let mut sets = sets;
            sets.extend(increments.map(|n| format!("load.increments={n}")));
            sets.extend(max_displacement.map(|u| format!("load.max_displacement={u:?}")));
            sets.extend(element_size.map(|h| format!("mesh.element_size={h:?}")));
            let case = match load(&case, &sets) {
                Ok(c) => c,
                Err(code) => return code,
            };
            let out_dir = out.unwrap_or_else(|| PathBuf::from("out").join(&case.name));
            catch_ctrl_c();
            let bar = progress_bar(flags.quiet);
            let umax = case.load.max_displacement;
            let opts = flags.options(&out_dir);
            let result = run_case(&case, &opts, |w| show_increment(&bar, w, umax));
            bar.finish_and_clear();
            report_run(result, &case, &out_dir)
        }
        Command::Resume { out, flags, sets } => {
            let fail = |e: &dyn std::fmt::Display| {
                eprintln!("afem: {e}");
                ExitCode::from(EXIT_INPUT)
            };
            let ck = match afem::checkpoint::read(&out) {
                Ok(c) => c,
                Err(e) => return fail(&e),
            };
            let case = match ck.case_with(&sets) {
                Ok(c) => c,
                Err(e) => return fail(&format!("invalid input: {e}")),
            };
            say!(
                "resuming {} from increment {} (U = {:.4} mm, {:.0} s into the run) in {}",
                case.name,
                ck.increments,
                ck.committed_displacement_mm(),
                ck.elapsed_s,
                out.display()
            );
            if ck.freed_entities() >= 128 {
                say!(
                    "note: {} entities were freed by rolled-back attempts before the checkpoint; the resumed run continues the same state, but may differ from an uninterrupted one in the last digits (see `afem::checkpoint`)",
                    ck.freed_entities()
                );
            }
            catch_ctrl_c();
            let bar = progress_bar(flags.quiet);
            let umax = case.load.max_displacement;
            let opts = flags.options(&out);
            let result =
                afem::run::resume_case_with(&out, &ck, &case, &opts, |_| {}, |w| show_increment(&bar, w, umax));
            bar.finish_and_clear();
            report_run(result, &case, &out)
        }
    }
}

/// Ctrl-C (SIGINT) and SIGTERM (what `kill PID` and a batch scheduler's time limit send) stop
/// the run (or study) within one Newton iteration: the attempt in progress is abandoned and
/// undone, and the run ends at its last converged increment, keeping what it computed and
/// writing the checkpoint there (`afem::pipeline::INTERRUPTED`). SIGHUP keeps its default, so
/// that a run started under `nohup` goes on when its terminal closes.
fn catch_ctrl_c() {
    let _ = ctrlc::set_handler(|| afem::pipeline::INTERRUPTED.store(true, std::sync::atomic::Ordering::SeqCst));
    #[cfg(unix)]
    catch_sigterm();
}

/// SIGTERM sets the interrupt flag, as Ctrl-C does.
#[cfg(unix)]
fn catch_sigterm() {
    use nix::sys::signal::{sigaction, SaFlags, SigAction, SigHandler, SigSet, Signal};
    extern "C" fn on_sigterm(_: nix::libc::c_int) {
        // An atomic store: async-signal-safe.
        afem::pipeline::INTERRUPTED.store(true, std::sync::atomic::Ordering::SeqCst);
    }
    let action = SigAction::new(SigHandler::Handler(on_sigterm), SaFlags::SA_RESTART, SigSet::empty());
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe, and replaces the
    // default action of SIGTERM (termination) for the whole process.
    if let Err(e) = unsafe { sigaction(Signal::SIGTERM, &action) } {
        eprintln!("afem: SIGTERM will end the run at once (its handler could not be set: {e})");
    }
}

/// The progress bar on stderr (hidden with `--quiet`).
fn progress_bar(quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::with_draw_target(Some(1000), indicatif::ProgressDrawTarget::stderr());
    b.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] U {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}

/// Shows a converged increment on the progress bar.
fn show_increment(bar: &indicatif::ProgressBar, w: &bevy_ecs::world::World, umax: f64) {
    let m = w.resource::<Measures>();
    bar.set_position((1000.0 * m.applied_displacement_mm / umax) as u64);
    bar.set_message(format!(
        "{:.4} mm  σ {:.1} MPa  inc {}  it {}",
        m.applied_displacement_mm, m.nominal_stress_mpa, m.increment, m.newton_iterations
    ));
}

/// Prints the outcome of a run (and, for a DNT run, the validation table) and maps it to the
/// exit code.
fn report_run(
    result: Result<afem::run::RunOutcome, RunError>,
    case: &CaseConfig,
    out_dir: &std::path::Path,
) -> ExitCode {
    match result {
        Ok(o) => {
            let s = &o.summary;
            say!(
                "{}: {} increments, peak nominal stress {:.2} MPa, initial modulus {:.1} MPa, {}; wrote {}",
                s.case,
                s.increments,
                s.peak_nominal_stress_mpa,
                s.initial_modulus_mpa,
                s.termination,
                out_dir.display()
            );
            // DNT runs: the validation table and plots, also for a stopped run.
            if matches!(case.geometry, afem::config::GeometryConfig::Dnt { .. }) {
                match afem::validate::validate_dir_builtin(out_dir) {
                    Ok(r) => say_raw!("{}", afem::validate::markdown(&r)),
                    Err(e) => eprintln!("afem: validation report: {e}"),
                }
            }
            let rrd = out_dir.join(format!("{}.rrd", case.name));
            if rrd.exists() {
                say!(
                    "Rerun recording: {} (open it with `rerun {}`, the viewer of rerun-sdk {})",
                    rrd.display(),
                    rrd.display(),
                    afem::RERUN_SDK_VERSION
                );
            }
            let checkpoint = out_dir.join(afem::checkpoint::FILE);
            if checkpoint.exists() {
                say!(
                    "Restart file: {} (`afem resume {}` goes on from increment {})",
                    checkpoint.display(),
                    out_dir.display(),
                    s.increments
                );
            }
            if o.termination.is_success() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(EXIT_STOPPED)
            }
        }
        Err(RunError::Config(e)) => {
            eprintln!("afem: invalid input: {e}");
            ExitCode::from(EXIT_INPUT)
        }
        Err(e) => {
            eprintln!("afem: {e}");
            ExitCode::from(EXIT_STOPPED)
        }
    }
}
