//! The simulation pipeline: schedules, their stages (system sets, ordered once, here), and the
//! load stepper: displacement control with cut-back, and, with `solver.path_following =
//! "dissipation"`, dissipation control from the first failed attempt on
//! ([`crate::systems::solve::DissipationConstraint`]: U is solved for, so that limit points and
//! snap-backs are followed to the load drop).
//!
//! ```text
//! Increment schedule (one per load level)          NewtonIteration schedule (one per iterate)
//!   Stage::ApplyLoad     apply_load                  NewtonStage::Prepare   rebuild_pattern
//!   Stage::Equilibrium   solve_equilibrium ──runs──▶ NewtonStage::Evaluate  assemble_plies, assemble_segments, assemble_interfaces
//!   Stage::Measure       measure_response (if conv.)  NewtonStage::Scatter   scatter_residual
//!   Stage::Commit        commit_state    (if converged)
//!   Stage::Log           log_history, log_crack_pattern, log_ruptures, log_rerun (if converged)
//!                                                  TangentAssembly schedule (before a factorization)
//!                                                    scatter_tangent
//!                                                  DamageRound schedule (after each equilibrium)
//!                                                    DamageStage::EvaluateStress  evaluate_stress
//!                                                    DamageStage::FibreRupture    check_fibre_rupture
//!                                                    DamageStage::Initiation      check_initiation
//!                                                    DamageStage::Augment         augment_elements
//! ```
//!
//! Every schedule uses the single-threaded executor, so the order is fixed and the results are
//! deterministic; the element kernels inside `assemble_*` run in parallel over entities and are
//! reduced in a fixed order.

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{ScheduleLabel, SingleThreadedExecutor};
use std::sync::atomic::{AtomicBool, Ordering};

use crate::config::CaseConfig;
use crate::resources::*;
use crate::systems;

/// One load level: apply, equilibrate (with damage rounds), measure, commit, log.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct Increment;

/// One Newton iterate: evaluate every element at the trial displacements and assemble.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct NewtonIteration;

/// The global tangent of the last [`NewtonIteration`]: its element matrices scattered into the
/// fixed pattern. Run on demand, before a factorization, so that evaluations whose tangent is
/// never factorized (line-search and backtracking trials, final residual checks) cost no matrix
/// scatter.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct TangentAssembly;

/// One damage round after an equilibrium: stresses, damage checks, augmentation.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct DamageRound;

/// Stages of the [`Increment`] schedule, in execution order.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Prescribe the end displacement of this load level.
    ApplyLoad,
    /// Newton–Raphson to equilibrium, re-equilibrating after every damage change.
    Equilibrium,
    /// Measures of the equilibrated state.
    Measure,
    /// Trial state becomes committed (converged increments only).
    Commit,
    /// CSV and Rerun logging (converged increments only).
    Log,
}

/// Stages of the [`NewtonIteration`] schedule.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub enum NewtonStage {
    /// Rebuild pattern, slots and symbolic factorization if the dof topology changed.
    Prepare,
    /// Element kernels (parallel over entities).
    Evaluate,
    /// Serial scatter of the element forces into the global residual.
    Scatter,
}

/// Stages of the [`DamageRound`] schedule.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub enum DamageStage {
    /// Element-averaged stresses of the equilibrated state.
    EvaluateStress,
    /// Fibre rupture and other point-wise mechanisms.
    FibreRupture,
    /// Quadratic initiation check.
    Initiation,
    /// Augmentation (crack insertion).
    Augment,
}

fn converged(eq: Res<Equilibrium>) -> bool {
    eq.converged
}

/// Builds the four schedules and adds them to the world.
pub fn add_schedules(world: &mut World) {
    let mut inc = Schedule::new(Increment);
    inc.set_executor(SingleThreadedExecutor::new());
    inc.configure_sets(
        (
            Stage::ApplyLoad,
            Stage::Equilibrium,
            Stage::Measure.run_if(converged),
            Stage::Commit.run_if(converged),
            Stage::Log.run_if(converged),
        )
            .chain(),
    );
    inc.add_systems((
        systems::load::apply_load.in_set(Stage::ApplyLoad),
        systems::solve::solve_equilibrium.in_set(Stage::Equilibrium),
        (systems::measure::measure_response, systems::measure::measure_cracks)
            .chain()
            .in_set(Stage::Measure),
        systems::commit::commit_state.in_set(Stage::Commit),
        (
            systems::output::log_history,
            systems::output::log_crack_pattern,
            systems::output::log_ruptures,
            systems::output::log_rerun,
        )
            .chain()
            .in_set(Stage::Log),
    ));
    world.add_schedule(inc);

    let mut newton = Schedule::new(NewtonIteration);
    newton.set_executor(SingleThreadedExecutor::new());
    newton.configure_sets((NewtonStage::Prepare, NewtonStage::Evaluate, NewtonStage::Scatter).chain());
    newton.add_systems((
        systems::assemble::rebuild_pattern.in_set(NewtonStage::Prepare),
        (
            systems::assemble::assemble_plies,
            systems::assemble::assemble_segments,
            systems::assemble::assemble_interfaces,
        )
            .chain()
            .in_set(NewtonStage::Evaluate),
        systems::assemble::scatter_residual.in_set(NewtonStage::Scatter),
    ));
    world.add_schedule(newton);

    let mut tangent = Schedule::new(TangentAssembly);
    tangent.set_executor(SingleThreadedExecutor::new());
    tangent.add_systems(systems::assemble::scatter_tangent);
    world.add_schedule(tangent);

    let mut damage = Schedule::new(DamageRound);
    damage.set_executor(SingleThreadedExecutor::new());
    damage.configure_sets(
        (
            DamageStage::EvaluateStress,
            DamageStage::FibreRupture,
            DamageStage::Initiation,
            DamageStage::Augment,
        )
            .chain(),
    );
    damage.add_systems((
        systems::stress::evaluate_stress.in_set(DamageStage::EvaluateStress),
        systems::damage::check_fibre_rupture.in_set(DamageStage::FibreRupture),
        systems::damage::check_initiation.in_set(DamageStage::Initiation),
        systems::crack::augment_elements.in_set(DamageStage::Augment),
    ));
    world.add_schedule(damage);
}

/// Why a run ended.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub enum Termination {
    /// U reached U_max.
    ReachedMaxDisplacement,
    /// The load fell below the configured fraction of the peak (ultimate failure).
    LoadDrop,
    /// Newton could not converge even at the smallest increment.
    NoConvergence(String),
    /// Interrupted by the user (Ctrl-C).
    Interrupted,
    /// Ultimate failure by an unstable fibre-rupture cascade: at the smallest step, the attempt
    /// that reaches the rupture strain cannot be re-equilibrated at fixed U once fibres rupture
    /// (DESIGN.md 3.5: the cascade across the ligament is the ultimate failure), and, with
    /// `solver.relaxation_steps`, neither can the viscous rupture step at its smallest pseudo-time
    /// step. The last converged increment is the peak; the load drop after it is not computed.
    UnstableRupture {
        /// U of the last converged increment (mm).
        at_mm: f64,
        /// Fibre ruptures of the failed attempt.
        ruptures: usize,
        /// The failure message of that attempt.
        detail: String,
    },
}

impl Termination {
    /// Human-readable reason.
    pub fn describe(&self, case: &CaseConfig) -> String {
        match self {
            Self::ReachedMaxDisplacement => {
                format!("reached U_max = {} mm", case.load.max_displacement)
            }
            Self::LoadDrop => format!(
                "ultimate failure: load fell below {} of the peak",
                case.load.stop_load_fraction
            ),
            Self::NoConvergence(m) => {
                format!("stopped early: no convergence at the smallest increment ({m})")
            }
            Self::Interrupted => "stopped early: interrupted".to_string(),
            Self::UnstableRupture {
                at_mm,
                ruptures,
                detail,
            } => format!(
                "ultimate failure (unstable fibre rupture): from U = {at_mm} mm, the smallest step that \
                 reaches the rupture strain ruptures {ruptures} elements and finds no equilibrium at \
                 fixed U (the damage keeps spreading; with solver.relaxation_steps, not even with the \
                 viscous rupture step at the smallest pseudo-time step); the load drop after the peak \
                 is not computed ({detail})"
            ),
        }
    }

    /// True when the run ended as planned (U_max, the load drop, or an unstable rupture).
    pub fn is_success(&self) -> bool {
        matches!(
            self,
            Self::ReachedMaxDisplacement | Self::LoadDrop | Self::UnstableRupture { .. }
        )
    }
}

/// A dissipation-controlled step counts as easy at up to this many times
/// `solver.easy_iterations` Newton iterations per damage round. Each of its rounds starts off
/// the constraint (the round's insertions changed the dissipation), and its rounds take a median
/// of 6–12 iterations against 4.5–6 for the displacement steps of the same runs (main job and
/// the parameter study's variants, `attempts.csv`): at the displacement steps' threshold almost no
/// dissipation step grew τ, and a run that switched early crept at τ₀/10 or less for hundreds of steps.
pub const DISSIPATION_EASY_FACTOR: usize = 2;

/// Smallest pseudo-time step of relaxation, as a fraction of ΔU_min/U_max (ten halvings).
pub const MIN_RELAXATION_DT: f64 = 1.0 / 1024.0;

/// Largest pseudo-time step of relaxation, as a fraction of ΔU_min/U_max (ten doublings). A
/// relaxation comes to rest only in a quiet step of this length, whose viscous coefficient
/// ζ = η/Δt is 1/1024 of the smallest loading step's: ~2 N/mm³ on the DNT (η = 0.6 N/mm³,
/// ΔU_min = 3.1e-4 mm), against an interface stiffness of 5.9e4 N/mm³.
pub const MAX_RELAXATION_DT: f64 = 1024.0;

/// Relaxation steps taken (pseudo-time steps at fixed U, `solver.relaxation_steps`).
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct RelaxationSteps(pub usize);

/// Rupture steps taken: viscous displacement steps of ΔU_min after the smallest step failed with
/// fibres rupturing (the first step of a relaxation; `solver.relaxation_steps`).
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct RuptureSteps(pub usize);

/// Work of the dissipation-controlled stepper (`solver.path_following = "dissipation"`).
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct PathFollowingStats {
    /// Converged increments under dissipation control.
    pub dissipation_steps: usize,
    /// Of those, increments whose first equilibrium was a displacement step, because the
    /// dissipation predictor found an elastic response.
    pub displacement_steps_after_switch: usize,
    /// U at the (first) switch to dissipation control (mm; `None` if it never switched; a run
    /// switches again after a relaxation at fixed U has come to rest).
    pub switched_at_mm: Option<f64>,
    /// The first dissipation step τ₀ of the first switch (mJ).
    pub first_step_mj: f64,
    /// Smallest and largest τ of a converged step (mJ).
    pub step_range_mj: [f64; 2],
}

/// The first dissipation step τ₀ (mJ): `solver.dissipation_step`, else the secant dissipation
/// ½(P₀ΔU − U₀ΔP) of the last converged increment, at least 1e-3 of the external work so far;
/// either at most `solver.max_dissipation_step`.
fn first_dissipation_step(world: &World, case: &CaseConfig) -> f64 {
    let cap = case.solver.max_dissipation_step.unwrap_or(f64::INFINITY);
    if let Some(t) = case.solver.dissipation_step {
        return t.min(cap);
    }
    let rows = &world.resource::<History>().rows;
    let n = rows.len();
    let w = rows.last().map(|r| r.external_work_mj).unwrap_or(0.0);
    let secant = if n >= 2 {
        let (a, b) = (&rows[n - 2], &rows[n - 1]);
        let (u0, u1) = (a.applied_displacement_mm, b.applied_displacement_mm);
        let (p0, p1) = (a.conjugate_load_n, b.conjugate_load_n);
        0.5 * (p0 * (u1 - u0) - u0 * (p1 - p0))
    } else {
        0.0
    };
    secant.max(1e-3 * w).max(1e-12).min(cap)
}

/// Set by a Ctrl-C handler. The attempt in progress is abandoned at its next Newton iteration
/// and rolled back as if it had not been started ([`AttemptLedgers`]), and the stepper stops at
/// the last converged increment, writing the checkpoint there: a resumed run redoes the
/// abandoned attempt and goes on as the uninterrupted run would have. The flag stays set: a
/// program that runs again in the same process after an interruption clears it first.
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// The run-level ledgers an attempt changes besides the model state that
/// [`rollback_attempt`] restores: its work counters (Newton iterations in the stepper's
/// rules, assemblies, factorizations, chord steps, cycles, runaways, retries), the solver's
/// residual scale, the crack log's rounds and freed entities, the load state and the trial
/// displacements. An attempt abandoned on interruption restores them, so that the checkpoint
/// written after it is the one the uninterrupted run would have written before the attempt;
/// only the clocks keep the time it ran.
struct AttemptLedgers {
    load: LoadState,
    equilibrium: Equilibrium,
    solve: systems::solve::SolveLedgers,
    damage_changed: systems::solve::DamageChanged,
    tangent_mode: TangentMode,
    system: crate::resources::SystemCounters,
    crack_rounds: Option<(usize, usize)>,
    u: Vec<f64>,
}

impl AttemptLedgers {
    fn save(world: &World) -> Self {
        Self {
            load: *world.resource::<LoadState>(),
            equilibrium: world.resource::<Equilibrium>().clone(),
            solve: systems::solve::SolveLedgers::capture(world),
            damage_changed: *world.resource::<systems::solve::DamageChanged>(),
            tangent_mode: *world.resource::<TangentMode>(),
            system: crate::resources::SystemCounters::capture(world.resource::<GlobalSystem>()),
            crack_rounds: world
                .get_resource::<systems::crack::CrackLog>()
                .map(|l| (l.rounds, l.freed_entities)),
            u: world.resource::<Dofs>().u.clone(),
        }
    }

    /// Puts the ledgers back (after [`rollback_attempt`], which restores the dof map when the
    /// attempt augmented: the trial displacements are put back when their length matches).
    fn restore(self, world: &mut World) {
        world.insert_resource(self.load);
        world.insert_resource(self.equilibrium);
        self.solve.restore(world);
        world.insert_resource(self.damage_changed);
        world.insert_resource(self.tangent_mode);
        self.system.restore(&mut world.resource_mut::<GlobalSystem>());
        if let (Some((rounds, freed)), Some(mut log)) =
            (self.crack_rounds, world.get_resource_mut::<systems::crack::CrackLog>())
        {
            log.rounds = rounds;
            log.freed_entities = freed;
        }
        let mut dofs = world.resource_mut::<Dofs>();
        if dofs.u.len() == self.u.len() {
            dofs.u = self.u;
        }
    }
}

/// Runs one increment at the load already set in [`LoadState`]. Converged: accepts it (clears the
/// augmentation undo, shows it to `on_increment`) and returns Ok(whether the load has dropped
/// below the stop fraction of the peak). Not converged: rolls the attempt back and returns Err.
fn attempt_increment(
    world: &mut World,
    control: &str,
    case: &crate::config::CaseConfig,
    on_increment: &mut impl FnMut(&World),
) -> Result<bool, Equilibrium> {
    let before = (
        world.resource::<History>().rows.len() + 1,
        world.resource::<LoadState>().committed,
    );
    let ledgers = AttemptLedgers::save(world);
    world.run_schedule(Increment);
    let eq = world.resource::<Equilibrium>().clone();
    if eq.interrupted() {
        // Abandoned on Ctrl-C: undone without a trace (not logged, not counted).
        rollback_attempt(world);
        ledgers.restore(world);
        return Err(eq);
    }
    log_attempt(world, control, before, &eq);
    if !eq.converged {
        rollback_attempt(world);
        return Err(eq);
    }
    systems::crack::clear_augmentation_undo(world);
    on_increment(world);
    let h = world.resource::<History>();
    let last = h.rows.last().map(|r| r.nominal_stress_mpa).unwrap_or(0.0);
    Ok(h.peak_stress > 0.0 && last < case.load.stop_load_fraction * h.peak_stress)
}

/// Load stepping with cut-back: advances U from the committed state by the current step, halves
/// the step when equilibrium fails (the attempt leaves no trace: trial states are rebuilt from the
/// committed ones), grows it by 1.5 after easy increments, and stops at U_max, at the load drop,
/// at the smallest step, or on interruption. `on_increment` sees every committed increment.
///
/// Under `path_following = "dissipation"` the first failed attempt switches the stepper to
/// dissipation control for the rest of the run: each increment dissipates τ (first τ₀ from
/// [`first_dissipation_step`]), τ is halved on failure and grown by 1.5 after easy increments
/// ([`DISSIPATION_EASY_FACTOR`]; not on the step right after a halving; keeping the next |ΔU|
/// under five largest displacement steps), and the run stops when τ falls
/// below τ₀/64 (then relaxation at fixed U, if configured, is the last resort). From an elastic
/// state the increment starts with a displacement step instead (see `solve_equilibrium`). A
/// dissipation step that converges past U_max is refused, and a displacement step to U_max ends
/// the run there (every run that reaches U_max ends at it exactly).
pub fn run_load_steps(world: &mut World, on_increment: impl FnMut(&World)) -> Termination {
    run_load_steps_from(world, None, on_increment, |_, _, _| {})
}

/// The load stepper's own state between two attempts: with the world, what a restart needs
/// ([`crate::checkpoint`]). Plain data.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stepper {
    /// The next displacement step ΔU (mm).
    pub du: f64,
    /// Relaxation (`solver.relaxation_steps` > 0 with viscosity): pseudo-time steps at fixed U.
    relax: Option<Relaxation>,
    /// Relaxation steps since loading last resumed.
    relax_steps: usize,
    /// Dissipation control (`solver.path_following = "dissipation"`): τ once switched.
    pub tau: Option<DissipationStepSize>,
    /// Loading resumed under dissipation control from a relaxation at rest, and no loading
    /// increment or rupture step has converged since: the next resumption from rest is under
    /// displacement control. (Saved at the end of the checkpoint, [`crate::checkpoint`], so that
    /// files of the earlier formats stay readable.)
    #[serde(skip)]
    pub resumed_under_dissipation: bool,
}

impl Stepper {
    /// The state at the start of a run: the first step ΔU₀ = U_max / increments.
    pub fn start(case: &CaseConfig) -> Self {
        Self {
            du: case.load.max_displacement / case.load.increments as f64,
            relax: None,
            relax_steps: 0,
            tau: None,
            resumed_under_dissipation: false,
        }
    }

    /// After a converged loading increment (displacement or dissipation control): the
    /// relaxation count and the failed-resumption flag start again.
    fn loading_converged(&mut self) {
        self.relax_steps = 0;
        self.resumed_under_dissipation = false;
    }

    /// The relaxation at fixed U has come to rest: loading resumes at the smallest step. Under
    /// dissipation control it resumes at τ₀/16, unless a resumption from rest failed that way
    /// already with no loading increment or rupture step converged since: then under
    /// displacement control, as at the start of the run (the next failed attempt switches again,
    /// with a τ₀ from the state at rest). A state at rest after a partial cascade may reload
    /// nearly elastically, and its dissipation steps then find only far roots: the DNT without
    /// transverse cracks cycled between such refused attempts (predictor |δU| 0.20 mm above the
    /// cap, or ΔU = −0.49 mm) and quiet relaxation steps, ~300 Newton iterations a cycle, for 40
    /// minutes. Where the state at rest still dissipates as it reloads (ruptures one by one, the
    /// DNT without delamination), dissipation control brackets them with fewer iterations than
    /// displacement steps do (measured: 2 631 against 3 785 to U_max).
    fn resume_from_rest(&mut self, du_min: f64) {
        self.relax = None;
        self.du = du_min;
        match self.tau.as_mut() {
            Some(t) if !self.resumed_under_dissipation => {
                t.restart();
                self.resumed_under_dissipation = true;
            }
            _ => self.tau = None,
        }
    }
}

/// [`run_load_steps`] from a given stepper state (`None`: the start of the run), with
/// `on_checkpoint(world, stepper, last)` called at every point where the world holds a
/// committed state and the stepper is about to take its next attempt: after each converged
/// increment (`last` false), and once more (true) before returning on interruption or at U_max,
/// where a later run may go on (`afem resume`, with a larger U_max).
pub fn run_load_steps_from(
    world: &mut World,
    start: Option<Stepper>,
    mut on_increment: impl FnMut(&World),
    mut on_checkpoint: impl FnMut(&World, &Stepper, bool),
) -> Termination {
    let case = world.resource::<Case>().0.clone();
    let du0 = case.load.max_displacement / case.load.increments as f64;
    let du_min = du0 * case.load.min_increment_fraction;
    let du_max = du0 * case.load.max_increment_factor;
    let mut st = start.unwrap_or_else(|| Stepper::start(&case));
    let mut seen = world.resource::<History>().rows.len();
    // Why the last loading attempt at the smallest step failed (for the relaxation's end).
    let mut smallest_step_failure: Option<String> = None;
    // The last dissipation step converged past U_max and was refused: the next attempt is a
    // displacement step to U_max. (Not in the stepper's saved state: a resumed run takes the
    // refused step again and refuses it again.)
    let mut finish_at_max = false;
    loop {
        let rows = world.resource::<History>().rows.len();
        if rows != seen {
            seen = rows;
            on_checkpoint(world, &st, false);
        }
        if INTERRUPTED.load(Ordering::SeqCst) {
            on_checkpoint(world, &st, true);
            return Termination::Interrupted;
        }
        if let Some(Relaxation { dt: relax_dt, push }) = st.relax {
            // Hold U (after a push of `push`, the rupture step) and advance pseudo-time by
            // dt·ΔU_min/U_max: the viscous regularisation lets an unstable crack or rupture cascade
            // advance gradually, and the load drops at fixed displacement. A failed step halves
            // dt (a stiffer viscous term, ζ = η/Δt) down to 1/1024; a converged one doubles it
            // back towards 1, and a quiet one (no insertion round, load steady to 0.1 %) doubles
            // it on up to MAX_RELAXATION_DT, where a quiet step is the rest: at the loading
            // steps' ζ a quiet step is a slow creep, not yet the rate-independent state (the DNT
            // without transverse cracks, declared at rest at dt = 1, lost another 19 MPa over
            // its next 20 displacement steps of ΔU_min as its delamination crept on).
            let committed = world.resource::<LoadState>().committed;
            let f_before = last_reaction_force(world);
            {
                let mut l = world.resource_mut::<LoadState>();
                l.applied = committed + push;
                l.pseudo_dt = relax_dt * du_min / case.load.max_displacement;
                // At held U (no push) the step does no work: what it releases beyond the laws is
                // the dynamic release. A rupture step loads, and its balance is checked.
                l.unstable_step = push == 0.0;
            }
            let control = if push > 0.0 { "rupture" } else { "relaxation" };
            let result = attempt_increment(world, control, &case, &mut on_increment);
            {
                let mut l = world.resource_mut::<LoadState>();
                l.pseudo_dt = 0.0;
                l.unstable_step = false;
            }
            match result {
                // Abandoned on Ctrl-C: the loop top stops at the last converged increment.
                Err(eq) if eq.interrupted() => continue,
                Err(eq) => {
                    if push == 0.0 && relax_dt > 1.0 {
                        // A step longer than the loading steps' (taken only after quiet ones)
                        // that fails: no rate-independent rest within one long step from here.
                        // The committed state, quiet at dt/2, is the rest.
                        st.resume_from_rest(du_min);
                        continue;
                    }
                    let relax_dt = relax_dt * 0.5;
                    st.relax = Some(Relaxation { dt: relax_dt, push });
                    if relax_dt < MIN_RELAXATION_DT * (1.0 - 1e-12) {
                        if eq.ruptures_at_failure > 0 {
                            return unstable_rupture(world, &eq);
                        }
                        return Termination::NoConvergence(format!(
                            "{control} step at fixed U failed at the smallest pseudo-time step: {}",
                            eq.failure.unwrap_or_default()
                        ));
                    }
                    continue;
                }
                Ok(drop) => {
                    if push > 0.0 {
                        world.resource_mut::<RuptureSteps>().0 += 1;
                        // The rupture step loads, and it converged: a resumption from rest that
                        // led to it did not fail.
                        st.resumed_under_dissipation = false;
                    } else {
                        world.resource_mut::<RelaxationSteps>().0 += 1;
                    }
                    if drop {
                        return Termination::LoadDrop;
                    }
                }
            }
            let pushed = push > 0.0;
            let eq = world.resource::<Equilibrium>().clone();
            let f_after = last_reaction_force(world);
            let quiet = !pushed && eq.rounds <= 1 && (f_after - f_before).abs() <= 1e-3 * f_before.abs().max(1e-12);
            // Quiet: on to longer steps (past 1, the loading steps' pseudo-time step); not
            // quiet: back towards 1, or held where a longer step went on creeping.
            let dt = if quiet {
                2.0 * relax_dt
            } else if relax_dt > 1.0 {
                relax_dt
            } else {
                (2.0 * relax_dt).min(1.0)
            };
            st.relax = Some(Relaxation {
                dt: dt.min(MAX_RELAXATION_DT),
                push: 0.0,
            });
            st.relax_steps += 1;
            // A quiet step at the longest pseudo-time step: the relaxation has come to rest.
            if quiet && relax_dt >= MAX_RELAXATION_DT * (1.0 - 1e-12) {
                st.resume_from_rest(du_min);
            }
            if st.relax_steps > case.solver.relaxation_steps {
                // A quiet last step: the relaxation came to rest, and it is the loading attempts
                // between the steps that keep failing.
                return Termination::NoConvergence(match (&st.relax, &smallest_step_failure) {
                    (None, Some(f)) => format!(
                        "loading does not go on: {} relaxation steps at fixed U (solver.relaxation_steps = {}), \
                         the last at rest, and the loading attempt at the smallest step after each failed (the \
                         last: {f})",
                        st.relax_steps, case.solver.relaxation_steps
                    ),
                    _ => format!(
                        "still not at rest after {} relaxation steps at fixed U (solver.relaxation_steps = {})",
                        st.relax_steps, case.solver.relaxation_steps
                    ),
                });
            }
            continue;
        }
        let committed = world.resource::<LoadState>().committed;
        if committed >= case.load.max_displacement * (1.0 - 1e-12) {
            on_checkpoint(world, &st, true);
            return Termination::ReachedMaxDisplacement;
        }
        if let Some(mut step) = st.tau {
            let t = step.tau;
            let result = if finish_at_max {
                // The last dissipation step converged past U_max and was refused: a displacement
                // step to U_max ends the run there. If it fails, it counts as a failed
                // dissipation step (τ halved), and the stepper goes on from the committed state.
                finish_at_max = false;
                world.resource_mut::<LoadState>().applied = case.load.max_displacement;
                match attempt_increment(world, "displacement", &case, &mut on_increment) {
                    Ok(true) => return Termination::LoadDrop,
                    Ok(false) => {
                        st.loading_converged();
                        continue;
                    }
                    Err(eq) => Err(eq),
                }
            } else {
                // One dissipation-controlled increment: Newton finds U with it (or, from an
                // elastic state, a displacement step of du whose damage rounds keep the
                // constraint).
                {
                    let mut l = world.resource_mut::<LoadState>();
                    l.applied = committed;
                    l.dissipation_step = Some(t);
                    l.displacement_target = (committed + st.du).min(case.load.max_displacement);
                    l.pseudo_dt = st.du / case.load.max_displacement;
                }
                let result = attempt_increment(world, "dissipation", &case, &mut on_increment);
                let mut l = world.resource_mut::<LoadState>();
                l.dissipation_step = None;
                l.pseudo_dt = 0.0;
                result
            };
            let fell_back = world.resource::<Equilibrium>().fell_back_to_displacement;
            match result {
                Ok(drop) => {
                    note_dissipation_step(world, t, fell_back);
                    if drop {
                        return Termination::LoadDrop;
                    }
                    // Keep the next |ΔU| near half the cap (ten largest displacement steps),
                    // where the predictor is trusted.
                    let easy = easy_increment(world, DISSIPATION_EASY_FACTOR * case.solver.easy_iterations);
                    let moved = (world.resource::<LoadState>().committed - committed).abs();
                    let limit = if moved > 0.0 {
                        5.0 * du_max / moved
                    } else {
                        f64::INFINITY
                    };
                    let largest = case.solver.max_dissipation_step.unwrap_or(f64::INFINITY);
                    if step.converged(easy, limit, largest) {
                        st.du = (st.du * 1.5).min(du_max);
                    }
                    st.tau = Some(step);
                    st.loading_converged();
                }
                Err(eq) if eq.interrupted() => continue,
                Err(eq) if eq.past_max_displacement => finish_at_max = true,
                Err(eq) => {
                    let smallest = step.failed();
                    st.tau = Some(step);
                    st.du = (st.du * 0.5).max(du_min);
                    if smallest {
                        let message = format!(
                            "dissipation control at the smallest step τ = {:.3e} mJ: {}",
                            step.smallest(),
                            eq.failure.as_deref().unwrap_or_default()
                        );
                        smallest_step_failure = Some(message.clone());
                        match after_smallest_step(world, &case, &eq, message, du_min) {
                            Ok(r) => st.relax = Some(r),
                            Err(end) => return end,
                        }
                    }
                }
            }
            continue;
        }
        if st.tau.is_none()
            && case.solver.path_following == crate::config::PathFollowing::Dissipation
            && case
                .solver
                .dissipation_from
                .is_some_and(|u| committed >= u * (1.0 - 1e-12))
            && world.resource::<PathFollowingStats>().switched_at_mm.is_none()
        {
            // solver.dissipation_from reached: dissipation control from here on. (Only the
            // first switch: a resumption from rest under displacement control, after the stepper
            // has switched once, switches again at its first failed attempt.)
            st.tau = Some(DissipationStepSize::new(switch_to_dissipation(world, &case, committed)));
            continue;
        }
        let target = (committed + st.du).min(case.load.max_displacement);
        world.resource_mut::<LoadState>().applied = target;
        match attempt_increment(world, "displacement", &case, &mut on_increment) {
            Ok(true) => return Termination::LoadDrop,
            Ok(false) => {
                if easy_increment(world, case.solver.easy_iterations) {
                    st.du = (st.du * 1.5).min(du_max);
                }
                st.loading_converged();
            }
            Err(eq) if eq.interrupted() => continue,
            Err(eq) => {
                if st.tau.is_none() && case.solver.path_following == crate::config::PathFollowing::Dissipation {
                    // Switch to dissipation control for the rest of the run.
                    st.tau = Some(DissipationStepSize::new(switch_to_dissipation(world, &case, committed)));
                    st.du = (st.du * 0.5).max(du_min);
                    continue;
                }
                st.du *= 0.5;
                if st.du < du_min * (1.0 - 1e-12) {
                    let message = eq.failure.clone().unwrap_or_default();
                    smallest_step_failure = Some(message.clone());
                    match after_smallest_step(world, &case, &eq, message, du_min) {
                        Ok(r) => st.relax = Some(r),
                        Err(end) => return end,
                    }
                }
            }
        }
    }
}

/// The step size of dissipation control once switched: τ (mJ) starts at τ₀, is halved when an
/// attempt fails, and grows by 1.5 after an easy converged step unless that step came right after
/// a halving (a halving that bracketed a fibre rupture, or a hard step, is not undone at once:
/// growing there repeated the failed attempt, `attempts.csv` of the main job). The stepper gives
/// up on τ below τ₀/64; after a relaxation at fixed U comes to rest, loading resumes at τ₀/16
/// (or, when such a resumption failed already, under displacement control).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DissipationStepSize {
    /// The first step τ₀ (mJ), from [`first_dissipation_step`].
    pub tau0: f64,
    /// The current step τ (mJ).
    pub tau: f64,
    /// The last attempt failed and halved τ.
    pub cut: bool,
}

impl DissipationStepSize {
    /// Starts at τ₀ (mJ).
    pub fn new(tau0: f64) -> Self {
        Self {
            tau0,
            tau: tau0,
            cut: false,
        }
    }

    /// The smallest τ the stepper tries (mJ): τ₀/64.
    pub fn smallest(&self) -> f64 {
        self.tau0 / 64.0
    }

    /// After a converged step: τ grows by 1.5 when the step was `easy` and did not follow a
    /// halving, and never by more than `limit` (which may also shrink it: the factor that keeps
    /// the next |ΔU| under the cap), nor above `largest` (mJ, `solver.max_dissipation_step`,
    /// ∞ when unset). Returns whether the step counted as easy for growth.
    pub fn converged(&mut self, easy: bool, limit: f64, largest: f64) -> bool {
        let grow = easy && !self.cut;
        self.tau *= (if grow { 1.5f64 } else { 1.0 }).min(limit);
        self.tau = self.tau.min(largest);
        self.cut = false;
        grow
    }

    /// After a failed attempt: halves τ. Returns true when τ is now below the smallest step.
    pub fn failed(&mut self) -> bool {
        self.tau *= 0.5;
        self.cut = true;
        self.tau < self.smallest() * (1.0 - 1e-12)
    }

    /// After a quiet relaxation step: loading resumes at τ₀/16.
    pub fn restart(&mut self) {
        self.tau = self.tau0 / 16.0;
    }
}

/// Switches the stepper to dissipation control at U = `committed` (mm): books the first switch in
/// [`PathFollowingStats`] and returns τ₀ (mJ) from [`first_dissipation_step`].
fn switch_to_dissipation(world: &mut World, case: &CaseConfig, committed: f64) -> f64 {
    let tau0 = first_dissipation_step(world, case);
    let mut st = world.resource_mut::<PathFollowingStats>();
    if st.switched_at_mm.is_none() {
        st.switched_at_mm = Some(committed);
        st.first_step_mj = tau0;
    }
    tau0
}

/// Relaxation at fixed U in progress: the pseudo-time step `dt` as a fraction of ΔU_min/U_max,
/// and the displacement the next step first adds (`push`: ΔU_min for the rupture step, else 0).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Relaxation {
    dt: f64,
    push: f64,
}

/// What follows a failed attempt at the smallest step: relaxation at fixed U when it is
/// configured (after an attempt that ruptured fibres it starts with the rupture step, a viscous
/// displacement step of `du_min`), else the end: as an unstable rupture if the attempt ruptured
/// fibres, without convergence otherwise (with `message`).
fn after_smallest_step(
    world: &World,
    case: &CaseConfig,
    eq: &Equilibrium,
    message: String,
    du_min: f64,
) -> Result<Relaxation, Termination> {
    if case.solver.rupture_step_available() {
        let push = if eq.ruptures_at_failure > 0 { du_min } else { 0.0 };
        return Ok(Relaxation { dt: 1.0, push });
    }
    if eq.ruptures_at_failure > 0 {
        return Err(unstable_rupture(world, eq));
    }
    Err(Termination::NoConvergence(message))
}

/// The end of a run whose smallest step fails in a fibre-rupture cascade.
fn unstable_rupture(world: &World, eq: &Equilibrium) -> Termination {
    Termination::UnstableRupture {
        at_mm: world.resource::<LoadState>().committed,
        ruptures: eq.ruptures_at_failure,
        detail: eq.failure.clone().unwrap_or_default(),
    }
}

/// Undoes a rejected attempt: its crack insertions and its fibre ruptures.
///
/// Augmentation is undone first: it reinserts the integration states saved when an element was
/// cut, and those carry the rupture flags of ruptures earlier in the attempt; the rupture rollback
/// then clears the flags on whatever state is in place. (In the other order an element ruptured
/// and then cut in one rejected attempt stayed ruptured in the committed state: measured on the
/// DNT at le = 0.4 mm, a residual of 0.17–0.32 of the reaction at the start of the next attempt.)
pub fn rollback_attempt(world: &mut World) {
    systems::crack::rollback_augmentation(world);
    systems::damage::rollback_pending_damage(world);
}

/// Appends the attempt just run to `attempts.csv` (when the output folder is open): `increment`
/// is the number it gets in the history if accepted, `committed` U before it (mm).
fn log_attempt(world: &mut World, control: &str, (increment, committed): (usize, f64), eq: &Equilibrium) {
    if world
        .get_resource::<crate::output::AttemptSink>()
        .is_none_or(|s| s.file.is_none())
    {
        return;
    }
    let l = *world.resource::<LoadState>();
    let ruptures = world.resource::<systems::damage::PendingDamage>().ruptured.len();
    let target = if control == "dissipation" && !eq.fell_back_to_displacement {
        String::new()
    } else if control == "dissipation" {
        format!("{:e}", l.displacement_target)
    } else {
        format!("{:e}", l.applied)
    };
    let tau = l.dissipation_step.map(|t| format!("{t:e}")).unwrap_or_default();
    let failure = eq.failure.as_deref().unwrap_or("").replace('"', "'");
    let row = format!(
        "{increment},{control},{:e},{target},{tau},{},{:e},{},{},{ruptures},\"{failure}\"",
        committed, eq.converged, l.applied, eq.rounds, eq.iterations
    );
    world.resource_mut::<crate::output::AttemptSink>().write_line(&row);
}

/// Reaction force of the last committed increment (N; 0 before the first).
fn last_reaction_force(world: &World) -> f64 {
    world
        .resource::<History>()
        .rows
        .last()
        .map(|r| r.reaction_force_n)
        .unwrap_or(0.0)
}

/// An easy increment: at most `per_round` Newton iterations per damage round. The iterations
/// that phases ended at a cycle would still have taken count too
/// ([`crate::systems::solve::CycleSavings`]): the step control is that of the full iteration.
fn easy_increment(world: &World, per_round: usize) -> bool {
    let eq = world.resource::<Equilibrium>();
    let skipped = world.resource::<crate::systems::solve::CycleSavings>().attempt;
    eq.iterations + skipped <= per_round * eq.rounds.max(1)
}

/// Books a converged dissipation-controlled step of size τ in [`PathFollowingStats`].
fn note_dissipation_step(world: &mut World, tau: f64, fell_back: bool) {
    let mut st = world.resource_mut::<PathFollowingStats>();
    if fell_back {
        st.displacement_steps_after_switch += 1;
    }
    if st.dissipation_steps == 0 {
        st.step_range_mj = [tau, tau];
    } else {
        st.step_range_mj = [st.step_range_mj[0].min(tau), st.step_range_mj[1].max(tau)];
    }
    st.dissipation_steps += 1;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The step-size rule of [`DissipationStepSize`] as documented: ×1.5 after an easy step,
    /// ×0.5 on failure, no growth on the step right after a halving, the cap factor applied
    /// always, the smallest step τ₀/64 after six halvings, the restart at τ₀/16. Exact (powers
    /// of two and 1.5 in binary floating point).
    #[test]
    fn dissipation_step_size_follows_its_rule() {
        let mut s = DissipationStepSize::new(1.0);
        assert!(s.converged(true, f64::INFINITY, f64::INFINITY));
        assert_eq!(s.tau, 1.5);
        assert!(!s.converged(false, f64::INFINITY, f64::INFINITY));
        assert_eq!(s.tau, 1.5);
        assert!(!s.failed());
        assert_eq!(s.tau, 0.75);
        // Right after the halving an easy step keeps τ; the one after grows it.
        assert!(!s.converged(true, f64::INFINITY, f64::INFINITY));
        assert_eq!(s.tau, 0.75);
        assert!(s.converged(true, f64::INFINITY, f64::INFINITY));
        assert_eq!(s.tau, 1.125);
        // The cap factor bounds the growth and may shrink τ on a hard step.
        assert!(s.converged(true, 1.25, f64::INFINITY));
        assert_eq!(s.tau, 1.40625);
        assert!(!s.converged(false, 0.5, f64::INFINITY));
        assert_eq!(s.tau, 0.703125);
        // `solver.max_dissipation_step` bounds τ whatever the growth (and τ₀ in
        // `first_dissipation_step`).
        assert!(s.converged(true, f64::INFINITY, 0.9));
        assert_eq!(s.tau, 0.9);
        assert!(s.converged(true, f64::INFINITY, 0.9));
        assert_eq!(s.tau, 0.9);
        let mut s = DissipationStepSize::new(1.0);
        for _ in 0..6 {
            assert!(!s.failed());
        }
        assert_eq!(s.tau, s.smallest());
        assert!(s.failed());
        s.restart();
        assert_eq!(s.tau, 1.0 / 16.0);
    }

    /// An element that ruptures and is then cut in the same attempt is intact again after the
    /// rollback (the saved integration state, taken after the rupture, must not bring the flags
    /// back). Reference: DESIGN.md 5, a cut-back attempt leaves no trace, so the state after the
    /// rollback is the committed state before the attempt (intact element, no pending rupture);
    /// exact. Case: `assets/verification/notched_rupture.toml`.
    #[test]
    fn rollback_clears_a_rupture_saved_by_a_later_cut() {
        let path = crate::source_root().join("assets/verification/notched_rupture.toml");
        let case = CaseConfig::load(&path).expect("case loads");
        let (mut world, _) = crate::model::build_world(&case, 1).expect("world builds");
        let e = world
            .query_filtered::<Entity, With<crate::components::PlyIntegration>>()
            .iter(&world)
            .next()
            .expect("a ply element");
        // A rupture in round k, as check_fibre_rupture records it ...
        for c in world
            .get_mut::<crate::components::PlyIntegration>(e)
            .unwrap()
            .committed
            .iter_mut()
        {
            c.ruptured = true;
        }
        *world.get_mut::<crate::components::FibreRupture>(e).unwrap() = crate::components::FibreRupture {
            ruptured: true,
            dissipated_mj: 1.0,
            ..Default::default()
        };
        world.resource_mut::<systems::damage::PendingDamage>().ruptured.push(e);
        // ... then a cut of the same element in round k + 1 saves its state.
        systems::crack::save_entity(&mut world, e);
        rollback_attempt(&mut world);
        let ip = world.get::<crate::components::PlyIntegration>(e).unwrap();
        assert!(
            ip.committed.iter().all(|c| !c.ruptured),
            "the rupture survived the rollback"
        );
        assert!(!world.get::<crate::components::FibreRupture>(e).unwrap().ruptured);
        assert!(world.resource::<systems::damage::PendingDamage>().ruptured.is_empty());
    }
}
