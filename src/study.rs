//! Studies (`afem study STUDY.toml`): one case run as a list of named variants, each a set of
//! `--set KEY=VALUE` overrides of the case, a few runs at a time, and the runs compared side by
//! side (`afem compare`, the first variant the reference).
//!
//! ```toml
//! name = "cohesive_sensitivity"      # the study's output folder, out/<name>/ by default
//! case = "../dnt_baseline.toml"      # relative to the study file
//! jobs = 2                           # runs at a time (default 1)
//! threads = 1                        # threads per run (default: the cores over `jobs`)
//! rerun = false                      # write each run's .rrd recording (default false)
//! set = []                           # overrides for every variant, before its own
//!
//! [[variants]]
//! name = "baseline"                  # no overrides: the reference
//!
//! [[variants]]
//! name = "gic_lo"
//! set = ["materials.e_glass_913.cohesive.g_ic=0.225"]
//! ```
//!
//! The whole study is validated when it is loaded, before any run starts: the study file
//! itself, the case, and every variant's case with its overrides ([`CaseConfig::with_overrides`],
//! the validation of `afem run --set`). Each variant then runs as its own `afem run` process
//! (`out/<study>/<variant>/`, its console output in `out/<study>/<variant>.log`), so a run that
//! stops or fails leaves the others and its own files as `afem run` leaves them. When all have
//! ended the study writes `study.csv` (each variant's exit code, termination and wall time) and
//! `comparison.md` (the [`crate::compare`] table of every variant that wrote a summary).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::config::{is_plain_name, CaseConfig, ConfigError, PLAIN_NAME};

/// One variant of a study: a name (its run's folder and case name) and its overrides.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct VariantConfig {
    /// Name of the variant: the run's `name`, its folder under the study's folder.
    pub name: String,
    /// Overrides `KEY=VALUE` of the case (as `afem run --set`), after the study's own.
    #[serde(default)]
    pub set: Vec<String>,
}

/// A study file as written.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct StudyConfig {
    /// Name of the study (its output folder).
    pub name: String,
    /// The case file, relative to the study file.
    pub case: PathBuf,
    /// Runs at a time, 1–64. Default 1.
    #[serde(default = "default_jobs")]
    pub jobs: usize,
    /// Threads per run, 1–256. Default: the machine's cores over `jobs`, at least 1.
    #[serde(default)]
    pub threads: Option<usize>,
    /// Write each run's Rerun recording. Default false.
    #[serde(default)]
    pub rerun: bool,
    /// Overrides for every variant, applied before the variant's own.
    #[serde(default)]
    pub set: Vec<String>,
    /// The variants, the first the reference of the comparison.
    pub variants: Vec<VariantConfig>,
}

fn default_jobs() -> usize {
    1
}

/// Why a study cannot run.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The study file itself: unreadable, not the schema, or a value out of range.
    #[error("{0}")]
    Study(ConfigError),
    /// The study's case file does not load.
    #[error("{study}: field `case`: {source}")]
    Case {
        /// The study file.
        study: PathBuf,
        /// The case's error (names the case file).
        source: ConfigError,
    },
    /// A variant's overrides do not make a valid case.
    #[error("{study}: variants[{index}] `{variant}`: {source}")]
    Variant {
        /// The study file.
        study: PathBuf,
        /// Index of the variant in `variants`.
        index: usize,
        /// The variant's name.
        variant: String,
        /// The override's or the case's error.
        source: ConfigError,
    },
}

/// A loaded, validated study: the file, its settings, the case file and every variant's case.
#[derive(Clone, Debug)]
pub struct Study {
    /// The study file.
    pub file: PathBuf,
    /// The study as written.
    pub config: StudyConfig,
    /// The case file (resolved against the study file's folder).
    pub case_file: PathBuf,
    /// Each variant's case, overrides applied and validated, named after the variant.
    pub cases: Vec<CaseConfig>,
}

/// How one variant's run ended.
#[derive(Clone, Debug, PartialEq)]
pub struct VariantOutcome {
    /// The variant's name.
    pub name: String,
    /// The run's folder.
    pub dir: PathBuf,
    /// The `afem run` exit code (0 done, 2 bad input, 3 stopped; None if it could not start or
    /// was killed by a signal).
    pub exit_code: Option<i32>,
    /// `termination` of its `summary.json`, if written.
    pub termination: Option<String>,
    /// Wall time of the run process (s).
    pub wall_time_s: f64,
}

impl Study {
    /// Reads and validates the study in `path`: its fields, its case and every variant's case.
    pub fn load(path: &Path) -> Result<Study, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            StudyError::Study(ConfigError::Io {
                file: path.to_path_buf(),
                message: e.to_string(),
            })
        })?;
        let config: StudyConfig = toml::from_str(&text).map_err(|e| {
            StudyError::Study(ConfigError::Parse {
                file: path.to_path_buf(),
                message: e.to_string().trim().replace('\n', " "),
            })
        })?;
        let invalid = |field: String, value: String, allowed: &str| {
            StudyError::Study(ConfigError::Invalid {
                file: path.to_path_buf(),
                field,
                value,
                allowed: allowed.to_string(),
            })
        };
        if !is_plain_name(&config.name) {
            return Err(invalid("name".into(), format!("{:?}", config.name), PLAIN_NAME));
        }
        if !(1..=64).contains(&config.jobs) {
            return Err(invalid("jobs".into(), config.jobs.to_string(), "1 to 64"));
        }
        if let Some(t) = config.threads {
            if !(1..=256).contains(&t) {
                return Err(invalid("threads".into(), t.to_string(), "1 to 256"));
            }
        }
        if config.variants.is_empty() {
            return Err(invalid(
                "variants".into(),
                "[]".into(),
                "at least one [[variants]] table",
            ));
        }
        for (i, v) in config.variants.iter().enumerate() {
            if !is_plain_name(&v.name) {
                return Err(invalid(
                    format!("variants[{i}].name"),
                    format!("{:?}", v.name),
                    PLAIN_NAME,
                ));
            }
            if config.variants[..i].iter().any(|w| w.name == v.name) {
                return Err(invalid(
                    format!("variants[{i}].name"),
                    format!("{:?}", v.name),
                    "a name no earlier variant has",
                ));
            }
        }
        let case_file = path.parent().unwrap_or(Path::new(".")).join(&config.case);
        let case = CaseConfig::load(&case_file).map_err(|source| StudyError::Case {
            study: path.to_path_buf(),
            source,
        })?;
        let mut cases = Vec::with_capacity(config.variants.len());
        for (index, v) in config.variants.iter().enumerate() {
            let sets = variant_sets(&config, v);
            let c = case.with_overrides(&sets).map_err(|source| StudyError::Variant {
                study: path.to_path_buf(),
                index,
                variant: v.name.clone(),
                source,
            })?;
            cases.push(c);
        }
        Ok(Study {
            file: path.to_path_buf(),
            config,
            case_file,
            cases,
        })
    }

    /// Threads per run: `threads`, else the cores over `jobs` (at least 1).
    pub fn threads_per_run(&self) -> usize {
        self.config.threads.unwrap_or_else(|| {
            let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
            (cores / self.config.jobs).max(1)
        })
    }

    /// Runs every variant with the `afem` executable `exe` into `out_dir/<variant>/`, `jobs` at
    /// a time in the order of the file, then writes `study.csv` and `comparison.md` into
    /// `out_dir`, and returns the outcomes with the comparison table (None if no variant wrote
    /// a summary). `report` sees each variant as it starts (None) and ends (Some). Once `stop`
    /// returns true (a Ctrl-C or SIGTERM of the study) no variant starts, and the running ones
    /// are sent SIGTERM (on Unix), which stops each as Ctrl-C stops `afem run`.
    pub fn run(
        &self,
        exe: &Path,
        out_dir: &Path,
        report: impl Fn(&str, Option<&VariantOutcome>) + Sync,
        stop: impl Fn() -> bool + Sync,
    ) -> std::io::Result<(Vec<VariantOutcome>, Option<String>)> {
        std::fs::create_dir_all(out_dir)?;
        let n = self.config.variants.len();
        let next = AtomicUsize::new(0);
        let outcomes: Mutex<Vec<Option<VariantOutcome>>> = Mutex::new(vec![None; n]);
        let threads = self.threads_per_run();
        std::thread::scope(|scope| {
            for _ in 0..self.config.jobs.min(n) {
                scope.spawn(|| loop {
                    if stop() {
                        return;
                    }
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    if i >= n {
                        return;
                    }
                    let v = &self.config.variants[i];
                    report(&v.name, None);
                    let o = self.run_variant(exe, out_dir, v, threads, &stop);
                    report(&v.name, Some(&o));
                    if let Ok(mut all) = outcomes.lock() {
                        all[i] = Some(o);
                    }
                });
            }
        });
        let outcomes: Vec<VariantOutcome> = outcomes
            .into_inner()
            .unwrap_or_default()
            .into_iter()
            .flatten()
            .collect();
        std::fs::write(out_dir.join("study.csv"), study_csv(&outcomes))?;
        let runs: Vec<_> = outcomes
            .iter()
            .filter_map(|o| crate::compare::read_run(&o.dir).ok())
            .collect();
        let table = (!runs.is_empty()).then(|| crate::compare::markdown(&runs));
        if let Some(t) = &table {
            std::fs::write(out_dir.join("comparison.md"), t)?;
        }
        Ok((outcomes, table))
    }

    /// One variant as an `afem run` process; its console output goes to `<variant>.log`.
    fn run_variant(
        &self,
        exe: &Path,
        out_dir: &Path,
        v: &VariantConfig,
        threads: usize,
        stop: &(impl Fn() -> bool + Sync),
    ) -> VariantOutcome {
        let dir = out_dir.join(&v.name);
        let start = std::time::Instant::now();
        let mut cmd = Command::new(exe);
        cmd.arg("run")
            .arg(&self.case_file)
            .arg("--out")
            .arg(&dir)
            .arg("--threads")
            .arg(threads.to_string())
            .arg("--quiet");
        if !self.config.rerun {
            cmd.arg("--no-rerun");
        }
        for s in variant_sets(&self.config, v) {
            cmd.arg("--set").arg(s);
        }
        let exit_code = std::fs::File::create(out_dir.join(format!("{}.log", v.name)))
            .and_then(|log| {
                let err = log.try_clone()?;
                let child = cmd.stdin(Stdio::null()).stdout(log).stderr(err).spawn()?;
                wait_or_stop(child, stop)
            })
            .ok()
            .and_then(|s| s.code());
        let termination = crate::validate::read_summary(&dir)
            .ok()
            .and_then(|(_, s)| s.get("termination").and_then(|t| t.as_str()).map(str::to_string));
        VariantOutcome {
            name: v.name.clone(),
            dir,
            exit_code,
            termination,
            wall_time_s: start.elapsed().as_secs_f64(),
        }
    }
}

/// Waits for a variant's process, polling every 50 ms; once `stop` returns true, sends it SIGTERM
/// (once; on Unix), so that a study stopped by a signal to itself alone (`kill PID`) stops its
/// variants too, each at its last converged increment.
fn wait_or_stop(mut child: std::process::Child, stop: &impl Fn() -> bool) -> std::io::Result<std::process::ExitStatus> {
    let mut sent = false;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(status);
        }
        if !sent && stop() {
            sent = true;
            #[cfg(unix)]
            {
                let pid = nix::unistd::Pid::from_raw(child.id() as i32);
                let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// The overrides of variant `v`: `name=<variant>`, the study's, then the variant's own.
fn variant_sets(config: &StudyConfig, v: &VariantConfig) -> Vec<String> {
    let mut sets = vec![format!("name={:?}", v.name)];
    sets.extend(config.set.iter().cloned());
    sets.extend(v.set.iter().cloned());
    sets
}

/// `study.csv`: one row per variant that ran (variant, exit code, termination, wall time, folder).
pub fn study_csv(outcomes: &[VariantOutcome]) -> String {
    let mut s = String::from("variant,exit_code,termination,wall_time_s,folder\n");
    for o in outcomes {
        let code = o.exit_code.map(|c| c.to_string()).unwrap_or_default();
        let term = o.termination.as_deref().unwrap_or("").replace('"', "'");
        let _ = writeln!(
            s,
            "{},{code},\"{term}\",{:.1},{}",
            o.name,
            o.wall_time_s,
            o.dir.display()
        );
    }
    s
}
