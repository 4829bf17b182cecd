//! Equilibrium: the Newton–Raphson loop (its own schedule, single-threaded executor) and the
//! damage rounds that re-equilibrate at the same load until nothing changes.

use bevy_ecs::prelude::*;

use crate::pipeline::{DamageRound, NewtonIteration};
use crate::resources::{Case, Dofs, Equilibrium, GlobalSystem, MeshGeometry, StageTimers};

/// Relative residual of the last Newton iterate, and the largest reaction norm of a converged
/// state so far (N), the floor of the residual's reference force.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct LastResidual(pub f64, pub f64);

/// Number of attempts accepted by the stall rule (residual between `solver.residual_tolerance`
/// and `solver.stall_tolerance` after every Newton phase).
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct StalledIncrements(pub usize);

/// The iterate with the smallest relative residual below `solver.stall_tolerance` seen in the
/// current attempt (its displacements), the state the stall rule accepts.
#[derive(Resource, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct BestIterate {
    /// Its relative residual (∞ when none).
    pub rel: f64,
    /// Its displacements.
    pub u: Vec<f64>,
    /// Its applied end displacement U (mm; moves under dissipation control).
    pub applied: f64,
}

/// Work saved by ending Newton phases that entered a cycle ([`CycleWatch`]): the iterations
/// such a phase would still have taken to its iteration limit, per attempt and over the run.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct CycleSavings {
    /// Iterations saved in the current attempt (reset by [`solve_equilibrium`]).
    pub attempt: usize,
    /// Phases ended at a cycle over the run.
    pub phases: usize,
    /// Iterations saved over the run.
    pub iterations: usize,
}

/// Secant-phase steps extrapolated past α = 1 (`solver.secant_extrapolation`) over the run.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct SecantExtrapolations(pub usize);

/// Newton phases ended because an iterate moved a dof farther than the model's size
/// ([`runaway_displacement`]) over the run, all attempts.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct RunawayIterates(pub usize);

/// The largest |u| of the iterate and the limit it broke, when an iterate has run away: some
/// dof (a mesh node's or a ghost copy's) has moved farther than the model's largest extent
/// (`MeshGeometry::modelled_length`/`modelled_width`; 50 mm for the DNT quarter). A
/// small-strain model whose load end moves about a millimetre has no equilibrium there: such
/// an iterate follows a mode that nothing holds (a cut-off fragment whose shear tangent has
/// collapsed), and the residual, judged against the reaction, can stay moderate because that
/// mode carries no force. On the DNT cases such a phase never came back: on the fine one it went
/// on to physical nodes at 80–121 mm and ghost copies at 3.5e6 mm, where every factorization, LU
/// included, failed the solve's residual check (and the LU cost 1.3 GB). So the phase ends as
/// diverged there, before the next solve, and the attempt goes on as after any failed phase.
pub fn runaway_displacement(world: &World) -> Option<(f64, f64)> {
    let g = world.resource::<MeshGeometry>();
    let limit = g.modelled_length.max(g.modelled_width);
    let umax = world.resource::<Dofs>().u.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    (umax > limit).then_some((umax, limit))
}

/// The drag ζ_f = η/Δt (N/mm³) on failed cohesive points with which [`newton_with_fallback`]
/// retries a Newton sequence that ran away, for the current step (η = `solver.viscosity`, Δt the
/// step's pseudo-time); 0 = no retry (no viscosity, `solver.viscous_failed_points` off, or a
/// step at held U, whose drag is on from the start). Set by [`solve_equilibrium`].
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct RunawayRetryDrag(pub f64);

/// Newton sequences retried with the drag on failed points after a runaway iterate
/// ([`newton_with_fallback`]), over the run, all attempts.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct DragRetries(pub usize);

/// Secant-phase steps solved with the factor of an earlier iteration of the phase (chord steps,
/// `solver.secant_factor_reuse`) over the run, all attempts.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct ChordSteps(pub usize);

/// Energy look-aheads (`solver.energy_lookahead`): iterates that met the residual tolerance
/// with the lagged energy above its tolerance, whose next correction was solved with the last
/// factor to judge the energy there, over the run, all attempts.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct EnergyLookaheads(pub usize);

/// Secant phases started from an iterate of the failed consistent phase before them
/// (`solver.secant_start` = "last" or "best") instead of from the Newton sequence's start, over
/// the run, all attempts.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct SecantRestarts(pub usize);

/// The run-level ledgers of the Newton phases, one resource each, taken together: the residual
/// scale, the best iterate, and the counters of stalls, cycles, extrapolations, runaways, drag
/// retries and chord steps. Both places that keep what an attempt changes besides the model
/// state take them through this one value: the stepper's snapshot before an attempt, put back
/// when the attempt is abandoned on interruption (`pipeline`), and the restart file
/// (`checkpoint`, whose byte layout is these fields in this order). A new ledger resource of
/// the solve goes here, so that neither misses it (and the model starts from its default).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct SolveLedgers {
    /// [`LastResidual`].
    pub last_residual: LastResidual,
    /// [`StalledIncrements`].
    pub stalled: StalledIncrements,
    /// [`BestIterate`].
    pub best: BestIterate,
    /// [`CycleSavings`].
    pub cycles: CycleSavings,
    /// [`SecantExtrapolations`].
    pub extrapolations: SecantExtrapolations,
    /// [`RunawayIterates`].
    pub runaways: RunawayIterates,
    /// [`RunawayRetryDrag`].
    pub retry_drag: RunawayRetryDrag,
    /// [`DragRetries`].
    pub drag_retries: DragRetries,
    /// [`ChordSteps`].
    pub chords: ChordSteps,
    /// [`EnergyLookaheads`]. Not in the restart file (its format stays 2): a resumed run
    /// counts them from its restart.
    #[serde(skip)]
    pub lookaheads: EnergyLookaheads,
    /// [`SecantRestarts`]. Not in the restart file either (counted from the restart).
    #[serde(skip)]
    pub secant_restarts: SecantRestarts,
}

impl SolveLedgers {
    /// The world's ledgers (copies).
    pub fn capture(world: &World) -> Self {
        Self {
            last_residual: *world.resource::<LastResidual>(),
            stalled: *world.resource::<StalledIncrements>(),
            best: world.resource::<BestIterate>().clone(),
            cycles: *world.resource::<CycleSavings>(),
            extrapolations: *world.resource::<SecantExtrapolations>(),
            runaways: *world.resource::<RunawayIterates>(),
            retry_drag: *world.resource::<RunawayRetryDrag>(),
            drag_retries: *world.resource::<DragRetries>(),
            chords: *world.resource::<ChordSteps>(),
            lookaheads: *world.resource::<EnergyLookaheads>(),
            secant_restarts: *world.resource::<SecantRestarts>(),
        }
    }

    /// Puts them into the world (each resource replaced).
    pub fn restore(self, world: &mut World) {
        world.insert_resource(self.last_residual);
        world.insert_resource(self.stalled);
        world.insert_resource(self.best);
        world.insert_resource(self.cycles);
        world.insert_resource(self.extrapolations);
        world.insert_resource(self.runaways);
        world.insert_resource(self.retry_drag);
        world.insert_resource(self.drag_retries);
        world.insert_resource(self.chords);
        world.insert_resource(self.lookaheads);
        world.insert_resource(self.secant_restarts);
    }
}

/// Detects a Newton phase caught in a cycle. From its second iteration on, a phase's next
/// iterate is a function of the current one, (u, U) ↦ (u', U'): the tangent, the correction,
/// the line search and the backtracking are all computed from the state that the evaluation at
/// (u, U) leaves. An iterate that comes back exactly to an earlier one therefore repeats the
/// same p iterates to the iteration limit: points hop between the branches of their laws
/// (loading and unloading, contact and opening) in a fixed sequence. In floating point the
/// repeats are not exact, and cycles also attract: measured on the short DNT (every return of
/// an iterate to its closest predecessor in the phase), 32 returns came to 1e-17 to 1e-13 mm,
/// the rounding of a repeat, and the rest formed a continuum from 1e-12 mm up, among them
/// cycles closing in geometrically (the distance halving at each iteration while the residual
/// stays at 1). A return to within [`CycleWatch::TOLERANCE`] of max |u| is taken as a cycle;
/// that is a choice, not a proof: on the short DNT the run's path is the same bit for bit with
/// and without the check (`tests/dnt_load_drop.rs`). Keeps copies of the last
/// [`CycleWatch::WINDOW`] iterates (periods up to that length are caught).
struct CycleWatch {
    /// (iteration, relative residual, U, u) of the last iterates, oldest first.
    entries: std::collections::VecDeque<(usize, f64, f64, Vec<f64>)>,
}

impl CycleWatch {
    /// Longest period detected.
    const WINDOW: usize = 32;
    /// A return closer than this fraction of max |u| (and of |U|) counts as a repeat.
    const TOLERANCE: f64 = 1e-9;

    fn new() -> Self {
        Self {
            entries: std::collections::VecDeque::with_capacity(Self::WINDOW),
        }
    }

    /// The earlier iterate that (u, U) returns to, if any: its iteration and its position.
    fn find(&self, u: &[f64], applied: f64) -> Option<(usize, usize)> {
        let scale = u.iter().fold(applied.abs(), |m, x| m.max(x.abs()));
        let tol = Self::TOLERANCE * scale;
        self.entries.iter().enumerate().find_map(|(pos, e)| {
            let close = (e.2 - applied).abs() <= tol && e.3.iter().zip(u).all(|(a, b)| (a - b).abs() <= tol);
            close.then_some((e.0, pos))
        })
    }

    fn push(&mut self, iter: usize, rel: f64, u: &[f64], applied: f64) {
        let mut buf = if self.entries.len() == Self::WINDOW {
            self.entries.pop_front().map(|e| e.3).unwrap_or_default()
        } else {
            Vec::with_capacity(u.len())
        };
        buf.clear();
        buf.extend_from_slice(u);
        self.entries.push_back((iter, rel, applied, buf));
    }
}

/// Set by damage systems when they changed the model (rupture, new cracks): triggers another
/// equilibrium at the same load.
#[derive(Resource, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct DamageChanged(pub bool);

/// Dissipation control of one increment (the dissipation-based arc length of Gutiérrez 2004 and
/// Verhoosel, Remmers & Gutiérrez 2009, in a secant form with an unloading lever). U becomes an
/// unknown, tied by
///
/// ```text
///   g(U, P) = ½ (P₀ (U − U₀) − ℓ (P − P₀)) − τ = 0,    ℓ = P₀/k_u
/// ```
///
/// to the load P = Σ_d f_d R_d conjugate to U (`dW = P dU`), from the committed state (U₀, P₀)
/// whose condensed unloading stiffness is k_u (cohesive points on their secants, plastic points
/// elastic). If the structure unloads linearly, ½(P₀ΔU − ℓΔP) is the energy the increment dissipates:
/// zero along the unloading line, positive on any path that departs from it — rising with
/// hardening, falling past a limit point, or snapping back with U and P both falling. When
/// unloading is secant (cohesive laws, no plasticity) ℓ = U₀ and this is the secant form
/// ½(P₀ΔU − U₀ΔP). With shear plasticity, unloading is stiffer than the secant, ℓ < U₀, and the
/// secant form would count elastic unloading as dissipation. Linearised with the bordered tangent
///
/// ```text
///   [ K_ff            K_fp û              ] [δu_f]     [ r_f ]
///   [ g_P ûᵀK_pf   g_P ûᵀK_pp û + g_U     ] [δU  ] = − [ g   ],   g_P = −½ℓ, g_U = ½P₀,
/// ```
///
/// solved by bordering with one factorization and two solves: `K_ff a = −r_f`,
/// `K_ff b = −K_fp û`, `K_t = ûᵀK_pp û + (K_fp û)·b` (the condensed tangent dP/dU), then
/// `δU = −(g − ½ℓ (K_fp û)·a) / (½(P₀ − ℓ K_t))` and `δu_f = a + δU b`. The denominator is
/// ½ℓ(k_u − K_t): positive while the tangent is below the unloading stiffness (δU > 0), negative
/// on a snap-back (δU < 0), zero on an elastic branch — there the step falls back to displacement
/// control.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DissipationConstraint {
    /// U at the committed state (mm).
    pub u0: f64,
    /// P at the committed state (N).
    pub p0: f64,
    /// Unloading lever ℓ = P₀/k_u (mm), in (0, U₀]: k_u is the condensed unloading stiffness of
    /// the committed state (`unloading_stiffness`), or the estimate P₀²/(2E₀) when that fails.
    pub lever: f64,
    /// Dissipation of the increment τ (mJ), > 0.
    pub tau: f64,
    /// Largest |δU| of a step (mm): ten times the largest displacement step. A predictor above it
    /// fails (the stepper halves τ); correctors are clamped to it.
    pub du_cap: f64,
}

impl DissipationConstraint {
    /// The constraint from the committed state (U₀, P₀, E₀): ℓ = 2E₀/P₀, kept in (0, U₀] (ℓ = U₀
    /// when E₀ or P₀ is not positive).
    pub fn new(u0: f64, p0: f64, e0: f64, tau: f64, du_cap: f64) -> Self {
        let l = 2.0 * e0 / p0;
        let lever = if l.is_finite() && l > 0.0 { l.min(u0) } else { u0 };
        Self {
            u0,
            p0,
            lever,
            tau,
            du_cap,
        }
    }

    /// g(U, P) (mJ).
    pub fn residual(&self, u: f64, p: f64) -> f64 {
        0.5 * (self.p0 * (u - self.u0) - self.lever * (p - self.p0)) - self.tau
    }
}

/// Marker of a Newton failure under dissipation control that asks the stepper for a displacement
/// step instead (the predictor found an elastic response).
pub const FALLBACK_TO_DISPLACEMENT: &str = "dissipation predictor unusable (elastic response)";

/// The failure of an attempt abandoned because the run was interrupted
/// ([`crate::pipeline::INTERRUPTED`], set by Ctrl-C): every Newton phase checks the flag before
/// each iteration and returns at once with this message, past every fallback (secant phase,
/// drag retry, best-iterate acceptance), so that the stepper rolls the attempt back within one
/// iteration's time ([`crate::resources::Equilibrium::interrupted`]).
pub const INTERRUPTED_FAILURE: &str = "interrupted";

/// Runs the Newton schedule to convergence, then the damage round; repeats while the damage
/// round changed anything (bounded by `solver.max_damage_rounds`).
pub fn solve_equilibrium(world: &mut World) {
    let settings = world.resource::<Case>().0.solver.clone();
    // A step at held U (rupture or relaxation: the stepper sets the pseudo-time step).
    let held = {
        let l = world.resource::<crate::resources::LoadState>();
        l.pseudo_dt > 0.0 && l.dissipation_step.is_none()
    };
    let retry_drag = {
        // Pseudo-time of the increment for the viscous regularisation: ΔU / U_max.
        let umax = world.resource::<Case>().0.load.max_displacement;
        let l = world.resource::<crate::resources::LoadState>();
        let dt = if l.pseudo_dt > 0.0 {
            l.pseudo_dt
        } else {
            ((l.applied - l.committed) / umax).abs()
        };
        // No viscosity under dissipation control: its ζ stiffens the tangent of every point that
        // has not failed above the secant stiffness, which the constraint reads as a snap-back.
        let viscous = settings.viscosity > 0.0 && dt > 0.0 && l.dissipation_step.is_none();
        let mut mode = world.resource_mut::<crate::resources::TangentMode>();
        mode.viscosity = if viscous { settings.viscosity / dt } else { 0.0 };
        mode.failed_drag = if viscous && held && settings.viscous_failed_points {
            mode.viscosity
        } else {
            0.0
        };
        mode.secant_scale = settings.secant_scale;
        // A sequence that runs away is retried with the drag on failed points (also under
        // dissipation control, where the viscous term is otherwise off).
        if settings.viscosity > 0.0 && settings.viscous_failed_points && dt > 0.0 && mode.failed_drag == 0.0 {
            settings.viscosity / dt
        } else {
            0.0
        }
    };
    world.insert_resource(RunawayRetryDrag(retry_drag));
    let mut eq = Equilibrium::default();
    world.resource_mut::<CycleSavings>().attempt = 0;
    let arc = {
        let l = world.resource::<crate::resources::LoadState>();
        let load = &world.resource::<Case>().0.load;
        let du_cap = 10.0 * load.max_displacement / load.increments as f64 * load.max_increment_factor;
        let e0 = world
            .resource::<crate::resources::History>()
            .rows
            .last()
            .map(|r| r.stored_energy_mj)
            .unwrap_or(0.0);
        l.dissipation_step
            .map(|tau| DissipationConstraint::new(l.committed, l.committed_force, e0, tau, du_cap))
    };
    // The unloading stiffness of the committed state, exactly: the condensed stiffness with every
    // cohesive point on its secant and every plastic point elastic (the secant tangent mode at
    // zero increment).
    let arc = arc.map(|mut c| {
        if let Some(ku) = unloading_stiffness(world) {
            let l = c.p0 / ku;
            if l.is_finite() && l > 0.0 {
                c.lever = l.min(c.u0);
            }
        }
        c
    });
    // Under dissipation control U moves in every round: the work is summed round by round from
    // the prescribed dofs' (force, displacement) at the previous equilibrium.
    let mut prev_prescribed: Vec<(usize, f64, f64)> = Vec::new();
    if arc.is_some() {
        let h = world.resource::<crate::resources::History>();
        let dofs = world.resource::<Dofs>();
        let last = h.rows.last();
        prev_prescribed = dofs
            .map
            .prescribed
            .iter()
            .map(|&(d, _)| {
                let f = last.map(|r| r.prescribed_force(d)).unwrap_or(0.0);
                (d, f, dofs.u_committed[d])
            })
            .collect();
        eq.round_work = Some(0.0);
    }
    // (mechanical energy U + D at the last equilibrium, ruptures pending before its damage round)
    let mut before: Option<(f64, usize)> = None;
    // What the last pass booked the rupture release from: (U + D, ruptures pending, work done
    // since). A polish pass re-books those ruptures over both passes, so that the release of a
    // cascade round is the drop to the equilibrium of the full tolerance, not to the relaxed
    // state (whose remainder no law would book).
    let mut booked_from: Option<(f64, usize, f64)> = None;
    // Set once a damage round ruptured fibres: the rest of the increment is re-equilibrated at
    // fixed U. A rupture is brittle (it releases a finite energy at once, far more than τ), so
    // the constraint cannot be met on the failure branch; kept on, it found the unloading root
    // instead (measured on the DNT: the specimen unloaded elastically to 10 MPa). At fixed U the
    // rupture cascade runs round by round and the load drops, as under displacement control.
    let mut hold_u = false;
    // `solver.cascade_tolerance`: the settings of an equilibrium after fibre ruptures of this
    // load level, whether the last pass was solved with them, and whether the current pass
    // takes the state of the last one on to the full tolerance (its damage round changed
    // nothing). A pass is one equilibrium and its damage round; `round` counts the damage rounds
    // that changed the model.
    let relaxed = cascade_settings(&settings);
    let ruptures_at_start = world.resource::<crate::systems::damage::PendingDamage>().ruptured.len();
    let mut polish = false;
    let mut round = 0usize;
    let mut pass = 0usize;
    while round < settings.max_damage_rounds {
        eq.rounds = round + 1;
        let round_arc = if hold_u { None } else { arc };
        let in_cascade = world.resource::<crate::systems::damage::PendingDamage>().ruptured.len() > ruptures_at_start;
        let pass_settings = match &relaxed {
            Some(r) if in_cascade && !polish => r,
            _ => &settings,
        };
        let last_relaxed = relaxed.is_some() && in_cascade && !polish;
        if polish {
            debug_phase("polish (solver.cascade_tolerance)");
        }
        let mut result = newton_with_fallback(world, pass_settings, pass == 0, round_arc);
        if let Err((iters, msg)) = &result {
            if msg == FALLBACK_TO_DISPLACEMENT {
                // The committed state responds elastically (the dissipation predictor is not
                // usable): the first equilibrium of this increment is a displacement step to the
                // stepper's target; the damage rounds that follow keep the dissipation constraint.
                eq.iterations += iters;
                eq.fell_back_to_displacement = true;
                prepare_displacement_step(world);
                result = newton_with_fallback(world, pass_settings, true, None);
            }
        }
        match result {
            Ok((iters, res)) => {
                eq.iterations += iters;
                eq.residual = res;
            }
            Err((iters, msg)) if msg == INTERRUPTED_FAILURE => {
                eq.iterations += iters;
                eq.failure = Some(msg);
                world.insert_resource(eq);
                return;
            }
            Err((iters, msg)) => {
                eq.iterations += iters;
                let ruptures = world.resource::<crate::systems::damage::PendingDamage>().ruptured.len();
                eq.ruptures_at_failure = ruptures;
                eq.failure = Some(if round == 0 {
                    msg
                } else if hold_u {
                    format!("damage round {round}, at fixed U after {ruptures} fibre ruptures: {msg}")
                } else {
                    format!("damage round {round}: {msg}")
                });
                world.insert_resource(eq);
                return;
            }
        }
        let mut work_round = 0.0;
        if arc.is_some() {
            let dofs = world.resource::<Dofs>();
            let sys = world.resource::<GlobalSystem>();
            for p in prev_prescribed.iter_mut() {
                let (f_new, u_new) = (sys.force[p.0], dofs.u[p.0]);
                work_round += 0.5 * (p.1 + f_new) * (u_new - p.2);
                p.1 = f_new;
                p.2 = u_new;
            }
            eq.round_work = eq.round_work.map(|w| w + work_round);
        }
        if round == 0 {
            // External work is done on the way to the first equilibrium; damage rounds run at
            // fixed prescribed displacements and do no work.
            let dofs = world.resource::<Dofs>();
            let sys = world.resource::<GlobalSystem>();
            eq.first_forces = dofs.map.prescribed.iter().map(|&(d, _)| (d, sys.force[d])).collect();
        }
        let total = mechanical_energy(world);
        if polish {
            if let Some((e_before, n_before, work)) = booked_from {
                let work = work + work_round;
                book_rupture_release(world, n_before, e_before + work - total);
                booked_from = Some((e_before, n_before, work));
            }
        } else if let Some((e_before, n_before)) = before {
            book_rupture_release(world, n_before, e_before + work_round - total);
            booked_from = Some((e_before, n_before, work_round));
        }
        let n_pending = world.resource::<crate::systems::damage::PendingDamage>().ruptured.len();
        before = Some((total, n_pending));
        world.resource_mut::<DamageChanged>().0 = false;
        let t0 = std::time::Instant::now();
        world.run_schedule(DamageRound);
        if debug_newton() {
            // The round may have added dofs (augmentation): the force vector is then that of the
            // old numbering until the next evaluation.
            let (dofs, force) = (world.resource::<Dofs>(), &world.resource::<GlobalSystem>().force);
            let pulled = if force.len() == dofs.map.n_dofs {
                format!("{:.6e} N", conjugate_load(dofs, force))
            } else {
                "not evaluated since the dofs changed".to_string()
            };
            eprintln!(
                "damage round {round}: changed {} iterations {} pulled-end force {pulled}",
                world.resource::<DamageChanged>().0,
                eq.iterations
            );
        }
        world.resource_mut::<StageTimers>().damage += t0.elapsed().as_secs_f64();
        let n_ruptured = world.resource::<crate::systems::damage::PendingDamage>().ruptured.len();
        if n_ruptured > n_pending {
            // With the rupture step available, an attempt that ruptures fibres is rejected at
            // once, in the damage round of its first ruptures, unless it is itself a step at held
            // U (the rupture and relaxation steps take their cascades): the stepper halves τ
            // under dissipation control, and under displacement control cuts the step back (or,
            // with `path_following = "dissipation"`, switches to dissipation control), until the
            // rupture displacement is bracketed within the smallest step; then the viscous
            // rupture step takes the cascade. Under dissipation control, re-equilibrating the
            // cascade at fixed U first only failed, later and dearer: on the main job 8 attempts,
            // 2 716 Newton iterations. Under displacement control, accepted, such a step ran the
            // cascade at its full ΔU, and the strength was the last increment before it, up to a
            // whole step short of the peak (measured on the short DNT with G_IIc +10 % and
            // `secant_scale = 0.02`: 243.7 MPa at U = 0.34 mm, the step to 0.36 mm ruptured 15
            // elements; bracketed, 251.0 MPa).
            if settings.rupture_step_available() && !held {
                eq.ruptures_at_failure = n_ruptured;
                let (control, why) = if arc.is_some() {
                    ("dissipation", "the rupture step takes the cascade")
                } else {
                    (
                        "displacement",
                        "the rupture is bracketed within the smallest step, and the rupture step takes the cascade",
                    )
                };
                eq.failure = Some(format!(
                    "damage round {round}: {n_ruptured} fibre ruptures under {control} control (rejected: {why})"
                ));
                world.insert_resource(eq);
                return;
            }
            if arc.is_some() {
                hold_u = true;
            }
        }
        pass += 1;
        if world.resource::<DamageChanged>().0 {
            round += 1;
            polish = false;
            continue;
        }
        if last_relaxed && eq.residual > settings.residual_tolerance {
            // The damage round changed nothing on a state solved to the cascade tolerance: solve
            // it on to the full one, and look at the damage again there.
            polish = true;
            continue;
        }
        if let Some(c) = arc {
            // The constraint has a second root on the unloading line when the tangent of
            // the phase that converged exceeds k_u: refuse a step that unloaded without
            // booked dissipation, when it inserted no crack.
            // Fibre ruptures count with their booked release (after the first rupture of the
            // DNT the constraint found that root: measured, the specimen unloaded to 10 MPa).
            let l = *world.resource::<crate::resources::LoadState>();
            let mut booked =
                crate::resources::AssemblyOrder::sum_energy(world, |e| e.dissipated) - l.committed_dissipation;
            let ruptured = world
                .resource::<crate::systems::damage::PendingDamage>()
                .ruptured
                .clone();
            for e in &ruptured {
                booked += world
                    .get::<crate::components::FibreRupture>(*e)
                    .map(|f| f.dissipated_mj)
                    .unwrap_or(0.0);
            }
            // A root far along the constraint: legitimate steps move U by less than the five
            // largest displacement steps the stepper aims at (measured on the DNT: a step from
            // U = 0.420 mm converged at U = −0.081 mm, in compression, with reverse shear
            // plasticity booked as its dissipation). Refused; the halved τ finds the near root.
            if (l.applied - c.u0).abs() > 0.5 * c.du_cap {
                eq.failure = Some(format!(
                    "dissipation control: the step moved U by {:.3e} mm, more than five largest \
                     displacement steps (a far root of the constraint)",
                    l.applied - c.u0
                ));
                world.insert_resource(eq);
                return;
            }
            if (eq.rounds == 1 || !ruptured.is_empty()) && l.applied < c.u0 && booked < 0.1 * c.tau {
                eq.failure = Some(format!(
                    "dissipation control: the step unloaded elastically (booked dissipation \
                     {booked:.3e} mJ for τ = {:.3e} mJ)",
                    c.tau
                ));
                world.insert_resource(eq);
                return;
            }
            // A step that converged past U_max: the run is to end at U_max, which a
            // displacement step from the committed state reaches (the stepper takes it).
            let u_max = world.resource::<Case>().0.load.max_displacement;
            if l.applied > u_max * (1.0 + 1e-12) {
                eq.past_max_displacement = true;
                eq.failure = Some(format!(
                    "dissipation control: the step converged at U = {:.6e} mm, past U_max = {u_max} mm \
                     (refused: a displacement step to U_max ends the run)",
                    l.applied
                ));
                world.insert_resource(eq);
                return;
            }
        }
        eq.converged = true;
        world.insert_resource(eq);
        return;
    }
    eq.ruptures_at_failure = world.resource::<crate::systems::damage::PendingDamage>().ruptured.len();
    eq.failure = Some(format!(
        "damage did not settle within {} re-equilibrations at one load level",
        settings.max_damage_rounds
    ));
    world.insert_resource(eq);
}

/// Energy tolerance of an equilibrium solved to `solver.cascade_tolerance` (raised to this when
/// `solver.energy_tolerance` is smaller): the energy error of a relative residual ρ is of order
/// ρ², so 1e-6 goes with ρ = 1e-3, as in the secant phase's relaxed stop.
const CASCADE_ENERGY_TOLERANCE: f64 = 1e-6;

/// The solver settings of an equilibrium inside a fibre-rupture cascade under
/// `solver.cascade_tolerance` ([`solve_equilibrium`]): the residual tolerance raised to it and
/// the energy tolerance to [`CASCADE_ENERGY_TOLERANCE`] (if below). None when it is unset or not
/// above `residual_tolerance`.
fn cascade_settings(s: &crate::config::SolverConfig) -> Option<crate::config::SolverConfig> {
    let t = s.cascade_tolerance.filter(|&t| t > s.residual_tolerance)?;
    let mut r = s.clone();
    r.residual_tolerance = t;
    r.energy_tolerance = r.energy_tolerance.max(CASCADE_ENERGY_TOLERANCE);
    Some(r)
}

/// The condensed unloading stiffness k_u = dP/dU of the current (committed) state (N/mm): the
/// tangent in secant mode (cohesive points on their secants, plastic points elastic at zero
/// increment), condensed on U by one factorization and one solve. None if the solve fails.
fn unloading_stiffness(world: &mut World) -> Option<f64> {
    // The secant itself (scale 1), whatever `solver.secant_scale` the Newton phases use.
    let saved = *world.resource::<crate::resources::TangentMode>();
    {
        let mut mode = world.resource_mut::<crate::resources::TangentMode>();
        mode.secant = true;
        mode.secant_scale = 1.0;
    }
    world.resource_mut::<GlobalSystem>().border = true;
    let _ = evaluate(world);
    world.resource_mut::<GlobalSystem>().border = false;
    world.insert_resource(saved);
    factorize_tangent(world).ok()?;
    let (_, ku) = condensed_tangent(world).ok()?;
    (ku.is_finite() && ku > 0.0).then_some(ku)
}

/// Turns the current increment into a displacement step to `LoadState.displacement_target`:
/// sets U and the prescribed increments for the tangent predictor (from the committed state, as
/// `apply_load` does).
fn prepare_displacement_step(world: &mut World) {
    let (target, committed) = {
        let mut l = world.resource_mut::<crate::resources::LoadState>();
        l.applied = l.displacement_target;
        (l.applied, l.committed)
    };
    {
        let mut dofs = world.resource_mut::<Dofs>();
        let dofs = &mut *dofs;
        dofs.u.copy_from_slice(&dofs.u_committed);
        dofs.du_prescribed.fill(0.0);
        for &(d, f) in &dofs.map.prescribed {
            dofs.du_prescribed[d] = f * (target - committed);
        }
    }
    // As the rest of a dissipation-controlled increment: no viscosity.
    world.resource_mut::<crate::resources::TangentMode>().viscosity = 0.0;
}

type Trials = (
    Vec<Vec<crate::cohesive::CohesivePoint>>,
    Vec<Vec<crate::cohesive::CohesivePoint>>,
);

/// `solver.secant_start = "best"`: the consistent phase's iterate of the smallest relative
/// residual so far (that residual and the state), kept while the phase runs.
#[derive(Resource, Default)]
struct ConsistentBest(Option<(f64, IterateState)>);

/// A Newton iterate to come back to: the displacements, U and the cohesive trial states.
struct IterateState {
    u: Vec<f64>,
    applied: f64,
    trials: Trials,
}

impl IterateState {
    fn save(world: &mut World) -> Self {
        Self {
            u: world.resource::<Dofs>().u.clone(),
            applied: world.resource::<crate::resources::LoadState>().applied,
            trials: save_trials(world),
        }
    }

    fn restore(&self, world: &mut World) {
        world.resource_mut::<Dofs>().u.copy_from_slice(&self.u);
        world.resource_mut::<crate::resources::LoadState>().applied = self.applied;
        restore_trials(world, &self.trials);
    }
}

/// Copies the cohesive trial states (interfaces, segments) in query order.
fn save_trials(world: &mut World) -> Trials {
    let mut qi = world.query::<&crate::components::InterfacePoints>();
    let a = qi.iter(world).map(|p| p.trial.clone()).collect();
    let mut qs = world.query::<&crate::components::SegmentPoints>();
    let b = qs.iter(world).map(|p| p.trial.clone()).collect();
    (a, b)
}

/// Restores what [`save_trials`] copied (same entities, same order).
fn restore_trials(world: &mut World, t: &Trials) {
    let mut qi = world.query::<&mut crate::components::InterfacePoints>();
    for (mut p, v) in qi.iter_mut(world).zip(&t.0) {
        p.trial.copy_from_slice(v);
    }
    let mut qs = world.query::<&mut crate::components::SegmentPoints>();
    for (mut p, v) in qs.iter_mut(world).zip(&t.1) {
        p.trial.copy_from_slice(v);
    }
}

/// Stored plus dissipated energy of every assembled entity (mJ), rupture releases excluded.
fn mechanical_energy(world: &mut World) -> f64 {
    crate::resources::AssemblyOrder::sum_energy(world, |e| e.stored + e.dissipated)
}

/// Fibre rupture happens at fixed displacement: the energy the structure releases while it
/// re-equilibrates after the ruptures of the last damage round (the drop of U + D_other) is the
/// rupture dissipation. It is shared among those elements in proportion to their fixed-strain
/// release (computed when they ruptured). Booking the same elements again (a polish pass of
/// `solver.cascade_tolerance`) replaces their release and keeps the shares, since the weights
/// are then the last booking (if that one was positive; else the shares become equal).
fn book_rupture_release(world: &mut World, n_before: usize, release: f64) {
    let new: Vec<Entity> = world.resource::<crate::systems::damage::PendingDamage>().ruptured[n_before..].to_vec();
    if new.is_empty() {
        return;
    }
    let weights: Vec<f64> = new
        .iter()
        .map(|&e| {
            world
                .get::<crate::components::FibreRupture>(e)
                .map(|f| f.dissipated_mj)
                .unwrap_or(0.0)
        })
        .collect();
    let total: f64 = weights.iter().sum();
    for (&e, &w) in new.iter().zip(&weights) {
        let share = if total > 0.0 { w / total } else { 1.0 / new.len() as f64 };
        if let Some(mut fr) = world.get_mut::<crate::components::FibreRupture>(e) {
            fr.dissipated_mj = share * release;
        }
    }
}

/// Evaluates the Newton schedule at the current displacements and returns (‖r_f‖, reference force).
fn evaluate(world: &mut World) -> (Vec<f64>, f64) {
    world.run_schedule(NewtonIteration);
    let dofs = world.resource::<Dofs>();
    let sys = world.resource::<GlobalSystem>();
    let mut r = vec![0.0; dofs.map.n_free];
    for (d, &i) in dofs.map.free_index.iter().enumerate() {
        if i != crate::assembly::NONE {
            r[i as usize] = sys.force[d];
        }
    }
    let fref = dofs
        .map
        .prescribed
        .iter()
        .map(|&(d, _)| sys.force[d] * sys.force[d])
        .sum::<f64>()
        .sqrt();
    (r, fref)
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn add_free(world: &mut World, step: &[f64], scale: f64) {
    let mut dofs = world.resource_mut::<Dofs>();
    let dofs = &mut *dofs;
    for (d, &i) in dofs.map.free_index.iter().enumerate() {
        if i != crate::assembly::NONE {
            dofs.u[d] += scale * step[i as usize];
        }
    }
}

/// Adds `scale` times a Newton step: `step` on the free dofs and, under dissipation control, the
/// load step `du_load` on U (every prescribed dof moves by its factor times it).
fn add_step(world: &mut World, step: &[f64], du_load: f64, scale: f64) {
    add_free(world, step, scale);
    if du_load != 0.0 {
        let mut dofs = world.resource_mut::<Dofs>();
        let dofs = &mut *dofs;
        for &(d, f) in &dofs.map.prescribed {
            dofs.u[d] += scale * du_load * f;
        }
        world.resource_mut::<crate::resources::LoadState>().applied += scale * du_load;
    }
}

/// The load P = Σ_d f_d R_d conjugate to U (N), at the last evaluation.
pub fn conjugate_load(dofs: &Dofs, force: &[f64]) -> f64 {
    dofs.map.prescribed.iter().map(|&(d, f)| f * force[d]).sum()
}

/// Which bordered step [`bordered_step`] takes.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum BorderedStep {
    /// The first step of an increment: refused (with [`FALLBACK_TO_DISPLACEMENT`]) when the
    /// response is (nearly) elastic, P₀ ≈ U₀·K_t, and failed when |δU| exceeds the cap.
    Predictor,
    /// A step at fixed U (δU = 0).
    FixedU,
    /// A corrector, |δU| clamped to the cap.
    Corrector,
}

/// One bordered step of dissipation control ([`DissipationConstraint`]): on entry `x = −r_f`, on
/// exit `x = δu_f`; returns δU. With `chord` the step solves with the last factorization and
/// the border terms assembled with it (a chord step of the whole bordered system) instead of
/// factorizing the tangent of the last evaluation. A predictor is refused with [`FALLBACK_TO_DISPLACEMENT`] when the
/// response is elastic (secant and tangent stiffness equal to 0.1 %). The denominator ½(P₀ − U₀K_t) is positive while the response
/// hardens or softens stably (δU > 0) and negative on a snap-back (K_t above the secant
/// stiffness: δU < 0, U falls with the load).
fn bordered_step(
    world: &mut World,
    c: &DissipationConstraint,
    x: &mut [f64],
    mode: BorderedStep,
    chord: bool,
) -> Result<f64, String> {
    let (u, p) = load_point(world);
    solve_step(world, x, chord)?;
    if mode == BorderedStep::FixedU {
        return Ok(0.0);
    }
    let (w, kt) = condensed_tangent(world)?;
    let border_x = dot(&world.resource::<GlobalSystem>().border_rhs, x);
    let den = 0.5 * (c.p0 - c.lever * kt);
    let g = c.residual(u, p);
    let mut du = -(g + 0.5 * c.lever * border_x) / den;
    if debug_newton() {
        eprintln!(
            "  dissipation control ({mode:?}): U {u:.6e} P {p:.6e} g {g:.3e} K_t {kt:.4e} secant {:.4e} unloading {:.4e} dU {du:.3e}",
            c.p0 / c.u0.max(1e-300),
            c.p0 / c.lever.max(1e-300)
        );
    }
    // (Nearly) elastic: the unloading and tangent stiffnesses agree to 0.1 %.
    let elastic = (c.p0 - c.lever * kt).abs() <= 1e-3 * c.p0.abs();
    if mode == BorderedStep::Predictor && elastic {
        return Err(FALLBACK_TO_DISPLACEMENT.to_string());
    }
    if mode == BorderedStep::Predictor && !(du.abs() <= c.du_cap) {
        return Err(format!(
            "dissipation predictor |δU| = {:.3e} mm above the cap {:.3e} mm",
            du.abs(),
            c.du_cap
        ));
    }
    if !du.is_finite() {
        return Err(format!(
            "dissipation control: the constraint is singular (P0 − U0·K_t = {:.3e} N)",
            2.0 * den
        ));
    }
    du = du.clamp(-c.du_cap, c.du_cap);
    for (xi, wi) in x.iter_mut().zip(&w) {
        *xi += du * wi;
    }
    Ok(du)
}

/// Solves with the factorization of the last [`linear_solve`] (another right-hand side).
fn solve_again(world: &mut World, b: &mut [f64]) -> Result<(), String> {
    let mut sys = world.resource_mut::<GlobalSystem>();
    let sys = &mut *sys;
    let solver = sys.solver.as_mut().ok_or("no symbolic factorization")?;
    solver.solve(&sys.values, b).map_err(|e| e.to_string())?;
    let (sol, late) = (solver.times.solve, std::mem::take(&mut solver.times.late_symbolic));
    sys.counters = solver.counters;
    let mut timers = world.resource_mut::<StageTimers>();
    timers.solve += sol;
    timers.symbolic += late;
    Ok(())
}

/// Solves K x = b: with the last factorization (a chord step) or after factorizing the tangent
/// of the last evaluation.
fn solve_step(world: &mut World, b: &mut [f64], chord: bool) -> Result<(), String> {
    if chord {
        solve_again(world, b)
    } else {
        linear_solve(world, b)
    }
}

/// Factorizes the current tangent and solves K x = b.
fn linear_solve(world: &mut World, b: &mut [f64]) -> Result<(), String> {
    factorize_tangent(world)?;
    solve_again(world, b)
}

/// Numeric factorization of the tangent of the last evaluation (scattered first if it is not
/// yet; timed, counted).
fn factorize_tangent(world: &mut World) -> Result<(), String> {
    world.run_schedule(crate::pipeline::TangentAssembly);
    let mut sys = world.resource_mut::<GlobalSystem>();
    let sys = &mut *sys;
    if !matches!(sys.tangent, crate::resources::TangentState::Assembled { .. }) {
        return Err(format!(
            "no tangent to factorize ({:?}: the dofs changed after the last evaluation)",
            sys.tangent
        ));
    }
    let solver = sys.solver.as_mut().ok_or("no symbolic factorization")?;
    solver.factorize(&sys.values).map_err(|e| e.to_string())?;
    let (num, late) = (solver.times.numeric, std::mem::take(&mut solver.times.late_symbolic));
    sys.counters = solver.counters;
    let mut timers = world.resource_mut::<StageTimers>();
    timers.numeric += num;
    timers.symbolic += late;
    Ok(())
}

/// The current (U, P): applied end displacement (mm) and conjugate load (N) at the last evaluation.
fn load_point(world: &World) -> (f64, f64) {
    let p = conjugate_load(world.resource::<Dofs>(), &world.resource::<GlobalSystem>().force);
    (world.resource::<crate::resources::LoadState>().applied, p)
}

/// The last condensed tangent and the factorization and border column it was computed with: a
/// chord step under dissipation control solves with the same factor for the same border column,
/// so it reuses them instead of solving again (the same numbers).
#[derive(Resource, Default)]
struct CondensedCache {
    key: Option<(crate::solver::SolverCounters, usize)>,
    w: Vec<f64>,
    kt: f64,
}

/// With the tangent factorized and the border terms assembled: `w = K_ff⁻¹(−K_fp û)` and the
/// condensed tangent `K_t = ûᵀK_pp û − (−K_fp û)·w` (N/mm), i.e. dP/dU at fixed equilibrium.
fn condensed_tangent(world: &mut World) -> Result<(Vec<f64>, f64), String> {
    let key = {
        let sys = world.resource::<GlobalSystem>();
        sys.solver.as_ref().map(|s| (s.counters, sys.tangent_scatters))
    };
    if let Some(c) = world.get_resource::<CondensedCache>() {
        if key.is_some() && c.key == key {
            return Ok((c.w.clone(), c.kt));
        }
    }
    let mut w = world.resource::<GlobalSystem>().border_rhs.clone();
    solve_again(world, &mut w)?;
    let sys = world.resource::<GlobalSystem>();
    let kt = sys.border_kuu - dot(&sys.border_rhs, &w);
    // The key after the solve: a fallback inside it (LBLᵀ, LU) changed the factor.
    let key = sys.solver.as_ref().map(|s| (s.counters, sys.tangent_scatters));
    world.insert_resource(CondensedCache { key, w: w.clone(), kt });
    Ok((w, kt))
}

/// [`newton_sequence`], and once more from the same start with the drag of
/// [`RunawayRetryDrag`] on failed cohesive points if that sequence failed after an iterate ran
/// away ([`runaway_displacement`]).
///
/// A runaway iterate follows a mode that nothing holds: a fragment cut off by a failed crack, a
/// delaminated interface and a free edge (measured on `dnt_fine` at U = 0.22 → 0.24 mm: a corner
/// chip of a 90° element at the notch flank, its ghost copies at 3.5e6 mm). The drag
/// ζ_f (δ − δ_committed) holds such a fragment where the committed state had it, as it does in
/// the steps at held U; elsewhere failed points open or close freely as before, at the price of
/// the drag's booked viscous energy. Sequences that do not run away, and the steps at held U
/// (whose drag is already on), are unchanged bit for bit. Retries are counted in
/// [`DragRetries`].
fn newton_with_fallback(
    world: &mut World,
    s: &crate::config::SolverConfig,
    predictor: bool,
    arc: Option<DissipationConstraint>,
) -> Result<(usize, f64), (usize, String)> {
    let zeta = world.resource::<RunawayRetryDrag>().0;
    let start = IterateState::save(world);
    let runaways0 = world.resource::<RunawayIterates>().0;
    let (it1, msg) = match newton_sequence(world, s, predictor, arc, &start) {
        Ok(r) => return Ok(r),
        Err(e) => e,
    };
    if zeta <= 0.0
        || msg == FALLBACK_TO_DISPLACEMENT
        || msg == INTERRUPTED_FAILURE
        || world.resource::<RunawayIterates>().0 == runaways0
    {
        return Err((it1, msg));
    }
    world.resource_mut::<DragRetries>().0 += 1;
    start.restore(world);
    let saved = world.resource::<crate::resources::TangentMode>().0.failed_drag;
    world.resource_mut::<crate::resources::TangentMode>().0.failed_drag = zeta;
    debug_phase("drag retry");
    let r = newton_sequence(world, s, predictor, arc, &start);
    world.resource_mut::<crate::resources::TangentMode>().0.failed_drag = saved;
    r.map(|(it2, rel)| (it1 + it2, rel)).map_err(|(it2, msg2)| {
        if msg2 == INTERRUPTED_FAILURE {
            (it1 + it2, msg2)
        } else {
            (it1 + it2, format!("{msg}; retried with drag on failed points: {msg2}"))
        }
    })
}

/// Consistent-tangent Newton; if it fails, the same attempt is restarted from the same point (or,
/// with `solver.secant_start`, from the consistent phase's best or last iterate) with
/// secant stiffness on the softening branches of the cohesive laws (positive semi-definite,
/// linearly convergent, allowed four times the iterations) to a relaxed residual of 1e-4, then
/// finished with the consistent tangent (or, failing that, the secant) to the requested
/// tolerance, before the load stepper cuts back. The iteration limit therefore applies per
/// phase: an attempt may take up to 10 × `solver.max_iterations` iterations in all. `start` is
/// the current state (the caller's copy, so that a retry can restore it too).
fn newton_sequence(
    world: &mut World,
    s: &crate::config::SolverConfig,
    predictor: bool,
    arc: Option<DissipationConstraint>,
    start: &IterateState,
) -> Result<(usize, f64), (usize, String)> {
    world.insert_resource(BestIterate {
        rel: f64::INFINITY,
        u: Vec::new(),
        applied: start.applied,
    });
    world.insert_resource(ConsistentBest(None));
    debug_phase("consistent");
    let (it1, msg) = match newton(world, s, predictor, arc) {
        Ok(r) => return Ok(r),
        Err(e) => e,
    };
    if msg == INTERRUPTED_FAILURE {
        return Err((it1, msg));
    }
    if msg == FALLBACK_TO_DISPLACEMENT {
        start.restore(world);
        return Err((it1, msg));
    }
    // `solver.secant_start`: the consistent phase's last or best iterate, if it is usable (its
    // relative residual below 1; the best one was kept only if it had not run away).
    let consistent_end = match s.secant_start {
        crate::config::SecantStart::Start => None,
        crate::config::SecantStart::Last => (runaway_displacement(world).is_none()
            && world.resource::<LastResidual>().0 < 1.0)
            .then(|| IterateState::save(world)),
        crate::config::SecantStart::Best => world
            .remove_resource::<ConsistentBest>()
            .and_then(|b| b.0)
            .filter(|(rel, _)| *rel < 1.0)
            .map(|(_, st)| st),
    };
    start.restore(world);
    // Secant phase from the same start (or, with `solver.secant_start`, from the consistent
    // phase's best or last iterate), to a relaxed residual (1e-4) or the requested one.
    let predictor = match &consistent_end {
        Some(end) => {
            end.restore(world);
            world.resource_mut::<SecantRestarts>().0 += 1;
            debug_phase("secant from an iterate of the consistent phase");
            false
        }
        None => predictor,
    };
    let mut relaxed = s.clone();
    relaxed.max_iterations = 4 * s.max_iterations;
    relaxed.residual_tolerance = s.residual_tolerance.max(1e-4);
    relaxed.energy_tolerance = s.energy_tolerance.max(1e-6);
    world.resource_mut::<crate::resources::TangentMode>().secant = true;
    debug_phase("secant");
    let r = newton(world, &relaxed, predictor, arc);
    world.resource_mut::<crate::resources::TangentMode>().secant = false;
    let (it2, rel2) = match r {
        Ok(v) => v,
        Err((it2, msg2)) => {
            if msg2 == INTERRUPTED_FAILURE {
                return Err((it1 + it2, msg2));
            }
            if let Some(rel) = accept_best(world, s) {
                return Ok((it1 + it2, rel));
            }
            return Err((it1 + it2, format!("{msg}; secant fallback: {msg2}")));
        }
    };
    if rel2 <= s.residual_tolerance {
        return Ok((it1 + it2, rel2));
    }
    // Close to equilibrium: finish with the consistent tangent, else with the secant.
    let secant_end = IterateState::save(world);
    debug_phase("finish");
    match newton(world, s, false, arc) {
        Ok((it3, rel)) => Ok((it1 + it2 + it3, rel)),
        Err((it3, m)) if m == INTERRUPTED_FAILURE => Err((it1 + it2 + it3, m)),
        Err((it3, _)) => {
            secant_end.restore(world);
            world.resource_mut::<crate::resources::TangentMode>().secant = true;
            let mut full = s.clone();
            full.max_iterations = 4 * s.max_iterations;
            debug_phase("secant-full");
            let r = newton(world, &full, false, arc);
            world.resource_mut::<crate::resources::TangentMode>().secant = false;
            match r {
                Ok((it4, rel)) => Ok((it1 + it2 + it3 + it4, rel)),
                Err((it4, m)) if m == INTERRUPTED_FAILURE => Err((it1 + it2 + it3 + it4, m)),
                Err((it4, msg4)) => match accept_best(world, s) {
                    Some(rel) => Ok((it1 + it2 + it3 + it4, rel)),
                    None => Err((it1 + it2 + it3 + it4, format!("{msg}; secant fallback: {msg4}"))),
                },
            }
        }
    }
}

/// Step length of the extrapolation of a secant correction (`solver.secant_extrapolation`), or
/// None. With s(α) = δu·r(u + α δu) the directional residual along the correction δu, s(0) =
/// `s0` < 0 and s(1) = `s1`: if the full step stopped short (s1 < 0, same sign), the zero of the
/// secant through the two values,
///
/// ```text
///     α* = s0 / (s0 − s1),
/// ```
///
/// capped at `amax`. For a linear residual r = K u − f this is the exact minimiser of the
/// energy along δu; a secant iteration that covers a fraction (1 − ρ) of the error per step
/// gives α* = 1/(1 − ρ). Steps below 1.25 are not worth the extra evaluation (None).
pub fn extrapolated_step(s0: f64, s1: f64, amax: f64) -> Option<f64> {
    if !(s0 < 0.0 && s1 < 0.0 && s1.is_finite()) {
        return None;
    }
    let a = (s0 / (s0 - s1)).min(amax);
    (a > 1.25).then_some(a)
}

/// Whether an extrapolated secant step (see [`extrapolated_step`]) is kept: the energy along
/// the correction is lower at α* than at the full step, by the trapezoid rule on s between them,
/// Π(α*) − Π(1) ≈ ½ (α* − 1)(s(1) + s(α*)) < 0 ⟺ s(α*) < −s(1), and the residual norm has not
/// grown more than tenfold (`n1` at the full step, `n2` at α*). The residual norm alone is the
/// wrong judge: it is dominated by the stiff modes that the extrapolation overshoots and that
/// the next secant iterate corrects at once, while the slow mode it removes is what the
/// secant iteration would take tens of iterations over.
pub fn extrapolation_accepted(s1: f64, s2: f64, n1: f64, n2: f64) -> bool {
    s2.is_finite() && n2.is_finite() && s2 < -s1 && n2 < 10.0 * n1
}

/// |c(U, P)| of the dissipation constraint at the last evaluation's load point (mJ).
fn constraint_error(world: &World, c: &DissipationConstraint) -> f64 {
    let (u, p) = load_point(world);
    c.residual(u, p).abs()
}

/// Whether `AFEM_DEBUG_NEWTON` is set (per-iterate debug output on stderr).
fn debug_newton() -> bool {
    std::env::var_os("AFEM_DEBUG_NEWTON").is_some()
}

/// Debug output (`AFEM_DEBUG_NEWTON`): where the largest free residual component and the largest
/// displacement change since the committed state are, as (ply, node position, component), ghost
/// dofs named by the physical dof they copy.
fn debug_where(world: &World, r: &[f64]) {
    let dofs = world.resource::<Dofs>();
    let mesh = world.resource::<crate::resources::MeshGeometry>();
    let nn = mesh.mesh.nodes.len();
    let name = |d: usize| {
        let p = dofs.ghost_parent.get(&d).copied().unwrap_or(d);
        let ghost = if p != d { "ghost of " } else { "" };
        let xy = mesh.mesh.nodes[(p / 2) % nn];
        format!(
            "{ghost}ply {} ({:.2}, {:.2}) mm comp {}",
            p / (2 * nn),
            xy[0],
            xy[1],
            p % 2
        )
    };
    let mut rmax = (0.0f64, 0usize);
    for (d, &i) in dofs.map.free_index.iter().enumerate() {
        if i != crate::assembly::NONE && r[i as usize].abs() > rmax.0 {
            rmax = (r[i as usize].abs(), d);
        }
    }
    let mut umax = (0.0f64, 0usize);
    for (d, (u, uc)) in dofs.u.iter().zip(&dofs.u_committed).enumerate() {
        if (u - uc).abs() > umax.0 {
            umax = ((u - uc).abs(), d);
        }
    }
    eprintln!(
        "  largest |r| {:.3e} N at {}; largest |u - u_committed| {:.3e} mm at {}",
        rmax.0,
        name(rmax.1),
        umax.0,
        name(umax.1)
    );
}

/// With `AFEM_DEBUG_NEWTON` set, names the Newton phase that starts (stderr).
fn debug_phase(name: &str) {
    if debug_newton() {
        eprintln!("phase {name}");
    }
}

/// The stall rule: when every Newton phase failed, accept the best iterate of the attempt if its
/// relative residual is below `solver.stall_tolerance` (restored and re-evaluated, and counted
/// in [`StalledIncrements`]). Returns its residual, or None.
fn accept_best(world: &mut World, s: &crate::config::SolverConfig) -> Option<f64> {
    let tol = s.stall_tolerance?;
    let best = world.resource::<BestIterate>().clone();
    if !(best.rel <= tol) || best.u.is_empty() {
        return None;
    }
    world.resource_mut::<Dofs>().u.copy_from_slice(&best.u);
    world.resource_mut::<crate::resources::LoadState>().applied = best.applied;
    let (r, fref) = evaluate(world);
    let scale = world.resource::<LastResidual>().1;
    let rel = norm(&r) / fref.max(0.1 * scale).max(1e-12);
    let mut lr = world.resource_mut::<LastResidual>();
    lr.0 = rel;
    lr.1 = lr.1.max(fref);
    world.resource_mut::<StalledIncrements>().0 += 1;
    Some(rel)
}

/// Newton–Raphson at fixed load, or under a [`DissipationConstraint`] (`arc`: U is an unknown and
/// every iterate is the bordered step). With `predictor` (displacement control), the first
/// iteration is the tangent predictor `K_ff δu_f = −r_f − K_fp Δu_p` at the converged state, after
/// which the prescribed increments are applied. Converged when ‖r_f‖ ≤ tol_r · max(F_ref, ε) and
/// |δu·r| ≤ tol_e · |δu₀·r₀|; under dissipation control the residual alone decides (every
/// equilibrium lies on the path; the constraint only picks which one).
/// Returns (iterations, relative residual) or (iterations, failure message).
fn newton(
    world: &mut World,
    s: &crate::config::SolverConfig,
    predictor: bool,
    arc: Option<DissipationConstraint>,
) -> Result<(usize, f64), (usize, String)> {
    world.resource_mut::<GlobalSystem>().border = arc.is_some();
    let r = newton_iterations(world, s, predictor, arc);
    world.resource_mut::<GlobalSystem>().border = false;
    r
}

/// Ends a phase whose iterate `k` returns to iterate `j` (at `pos` in the watch) with the outcome
/// the loop of [`newton_iterations`] would reach: no iterate of the cycle converged or comes
/// under the stall tolerance, so the stall rule fires at iteration b + 6 if the phase found its
/// best iterate at b, else the phase fails at the iteration limit, in the state of the cycle's
/// iterate it would stop at (restored and re-evaluated). The iterations saved go to
/// [`CycleSavings`]; the load stepper's "easy increment" rule counts them as taken.
fn end_cycle(
    world: &mut World,
    s: &crate::config::SolverConfig,
    cycle: &CycleWatch,
    k: usize,
    j: usize,
    pos: usize,
    best_at: Option<usize>,
) -> Result<(usize, f64), (usize, String)> {
    let period = k - j;
    let limit = s.max_iterations;
    let stall_at = best_at.map(|b| (b + 6).max(k)).filter(|&i| i <= limit);
    let nominal = stall_at.unwrap_or(limit.max(k));
    {
        let mut c = world.resource_mut::<CycleSavings>();
        c.attempt += nominal - k;
        c.phases += 1;
        c.iterations += nominal - k;
    }
    if stall_at.is_some() {
        if let Some(rel) = accept_best(world, s) {
            return Ok((k, rel));
        }
    }
    let (_, rel, applied, u) = &cycle.entries[pos + (limit.max(k) - j) % period];
    world.resource_mut::<Dofs>().u.copy_from_slice(u);
    world.resource_mut::<crate::resources::LoadState>().applied = *applied;
    evaluate(world);
    world.resource_mut::<LastResidual>().0 = *rel;
    Err((
        k,
        format!(
            "Newton did not converge in {limit} iterations (relative residual {rel:.3e}; a cycle of period {period} \
             from iteration {j}, ended at {k})"
        ),
    ))
}

/// The iterations of [`newton`] (the border terms are assembled while `arc` is set).
fn newton_iterations(
    world: &mut World,
    s: &crate::config::SolverConfig,
    predictor: bool,
    arc: Option<DissipationConstraint>,
) -> Result<(usize, f64), (usize, String)> {
    // Under dissipation control the first step of an increment is the bordered predictor, and it
    // decides whether the constraint is usable.
    let check_predictor = predictor && arc.is_some();
    let predictor = predictor && arc.is_none();
    let mut iters = 0;
    let mut energy0 = 0.0f64;
    if predictor {
        world.resource_mut::<GlobalSystem>().predictor = true;
        let (r, _) = evaluate(world);
        world.resource_mut::<GlobalSystem>().predictor = false;
        let mut b: Vec<f64> = {
            let sys = world.resource::<GlobalSystem>();
            r.iter().zip(&sys.predictor_rhs).map(|(ri, pi)| -ri + pi).collect()
        };
        let rhs = b.clone();
        linear_solve(world, &mut b).map_err(|m| (0, m))?;
        energy0 = dot(&b, &rhs).abs();
        add_free(world, &b, 1.0);
        let mut dofs = world.resource_mut::<Dofs>();
        let dofs = &mut *dofs;
        for (u, du) in dofs.u.iter_mut().zip(&dofs.du_prescribed) {
            *u += du;
        }
        iters += 1;
    }
    // The secant tangent at the committed state is the unloading stiffness k_u itself, so a
    // bordered predictor with it is degenerate (the constraint reads it as an elastic response):
    // a secant phase under dissipation control takes its predictor with the consistent tangent.
    let consistent_predictor = check_predictor && world.resource::<crate::resources::TangentMode>().secant;
    if consistent_predictor {
        world.resource_mut::<crate::resources::TangentMode>().secant = false;
    }
    let (mut r, mut fref) = evaluate(world);
    if consistent_predictor {
        world.resource_mut::<crate::resources::TangentMode>().secant = true;
    }
    // After the predictor only the residual decides (a linear problem converges in one step).
    let mut last_energy = 0.0;
    // Iteration at which this phase last improved the best iterate (the stall rule's candidate).
    let mut best_at: Option<usize> = None;
    let mut cycle = CycleWatch::new();
    // Chord steps (`solver.secant_factor_reuse`): whether the next solve reuses the last factor
    // (its point was evaluated without element matrices), and how many did since the last
    // factorization. A phase starts with a factorization.
    let mut chord_planned = false;
    let mut chords_since_factor = 0usize;
    loop {
        if crate::pipeline::INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst) {
            return Err((iters, INTERRUPTED_FAILURE.into()));
        }
        let rn = norm(&r);
        if !rn.is_finite() {
            return Err((iters, "residual is not finite".into()));
        }
        if let Some((umax, limit)) = runaway_displacement(world) {
            world.resource_mut::<RunawayIterates>().0 += 1;
            return Err((
                iters,
                format!("Newton diverged (a displacement of {umax:.3e} mm, beyond the model's size {limit} mm)"),
            ));
        }
        // Reference force: the current reaction, but not less than a tenth of the largest
        // converged one (a fully separated specimen carries ~no load, and its residual must
        // still be judged against the forces the model has carried).
        let scale = world.resource::<LastResidual>().1;
        let rel = rn / fref.max(0.1 * scale).max(1e-12);
        world.resource_mut::<LastResidual>().0 = rel;
        // Under dissipation control the constraint must hold too (to 1 % of τ): the committed
        // state is itself an equilibrium, and the increment has to move off it.
        let constraint_ok = arc.is_none_or(|c| constraint_error(world, &c) <= 1e-2 * c.tau);
        if constraint_ok
            && s.secant_start == crate::config::SecantStart::Best
            && !world.resource::<crate::resources::TangentMode>().secant
            && runaway_displacement(world).is_none()
            && world
                .get_resource::<ConsistentBest>()
                .is_some_and(|b| b.0.as_ref().is_none_or(|(r, _)| rel < *r))
        {
            let state = IterateState::save(world);
            world.insert_resource(ConsistentBest(Some((rel, state))));
        }
        if constraint_ok && s.stall_tolerance.is_some_and(|t| rel <= t) && rel < world.resource::<BestIterate>().rel {
            let u = world.resource::<Dofs>().u.clone();
            let applied = world.resource::<crate::resources::LoadState>().applied;
            let mut best = world.resource_mut::<BestIterate>();
            best.rel = rel;
            best.u = u;
            best.applied = applied;
            best_at = Some(iters);
        }
        if debug_newton() {
            let mut qi = world.query::<&crate::components::InterfacePoints>();
            let fi: usize = qi
                .iter(world)
                .map(|p| p.trial.iter().filter(|t| t.failed).count())
                .sum();
            let mut qs = world.query::<&crate::components::SegmentPoints>();
            let fs: usize = qs
                .iter(world)
                .map(|p| p.trial.iter().filter(|t| t.failed).count())
                .sum();
            let ns: usize = qs.iter(world).count();
            // Branch indicators: points loading past their committed δmax, failed crack points in
            // contact (δn < 0).
            let grows = |t: &crate::cohesive::CohesivePoint, c: &crate::cohesive::CohesivePoint| {
                (0..3).any(|i| t.max_separation[i] > c.max_separation[i])
            };
            let li: usize = qi
                .iter(world)
                .map(|p| p.trial.iter().zip(&p.committed).filter(|(t, c)| grows(t, c)).count())
                .sum();
            let ls: usize = qs
                .iter(world)
                .map(|p| p.trial.iter().zip(&p.committed).filter(|(t, c)| grows(t, c)).count())
                .sum();
            let contact: usize = qs
                .iter(world)
                .map(|p| {
                    p.trial
                        .iter()
                        .zip(&p.out)
                        .filter(|(t, o)| t.failed && o.separation[0] < 0.0)
                        .count()
                })
                .sum();
            debug_where(world, &r);
            eprintln!(
                "newton it {iters} rel {rel:.3e} fref {fref:.3e} failed interface pts {fi} segment pts {fs} of {ns} segs; \
                 loading interface pts {li} segment pts {ls}; failed segment pts in contact {contact}"
            );
        }
        let mut energy_ok = energy0 == 0.0 || last_energy <= s.energy_tolerance * energy0;
        // The look-ahead (`solver.energy_lookahead`): the energy of the next correction, solved
        // with the phase's last factor. Kept for the next step when that is a chord step with
        // the same factor.
        let mut lookahead: Option<Vec<f64>> = None;
        if !energy_ok && s.energy_lookahead && arc.is_none() && iters >= 1 && rel <= s.residual_tolerance {
            let mut b: Vec<f64> = r.iter().map(|x| -x).collect();
            if solve_again(world, &mut b).is_ok() {
                let e = dot(&b, &r).abs();
                world.resource_mut::<EnergyLookaheads>().0 += 1;
                if debug_newton() {
                    eprintln!(
                        "energy look-ahead {e:.3e} against {:.3e} (lagged {last_energy:.3e})",
                        s.energy_tolerance * energy0
                    );
                }
                energy_ok = e <= s.energy_tolerance * energy0;
                lookahead = Some(b);
            }
        }
        if rel <= s.residual_tolerance && energy_ok && constraint_ok {
            let mut lr = world.resource_mut::<LastResidual>();
            lr.1 = lr.1.max(fref);
            return Ok((iters, rel));
        }
        if rel > 1e12 {
            return Err((iters, format!("Newton diverged (relative residual {rel:.3e})")));
        }
        // A cycle: end the phase now with the outcome the iterations would reach.
        if iters >= 1 && s.cycle_check {
            let applied = world.resource::<crate::resources::LoadState>().applied;
            let u = &world.resource::<Dofs>().u;
            // Only when no iterate of the cycle is under the stall tolerance: otherwise the stall
            // rule ends the phase within six iterations, on its best iterate.
            let tol = s.stall_tolerance.unwrap_or(0.0);
            let cycling = cycle
                .find(u, applied)
                .filter(|&(_, pos)| cycle.entries.iter().skip(pos).all(|e| e.1 > tol));
            match cycling {
                Some((j, pos)) => return end_cycle(world, s, &cycle, iters, j, pos, best_at),
                None => cycle.push(iters, rel, u, applied),
            }
        }
        // A phase that cycles (points hopping between two branches of a law) without improving
        // the best iterate for six iterations ends early with the stall rule.
        if best_at.is_some_and(|b| iters >= b + 6) {
            if let Some(rel) = accept_best(world, s) {
                return Ok((iters, rel));
            }
        }
        if iters >= s.max_iterations {
            return Err((
                iters,
                format!(
                    "Newton did not converge in {} iterations (relative residual {rel:.3e})",
                    s.max_iterations
                ),
            ));
        }
        // (A look-ahead is only taken under displacement control, so `reuse` implies no `arc`.)
        let reuse = chord_planned && lookahead.is_some();
        let mut b: Vec<f64> = match lookahead {
            Some(b) if reuse => b,
            _ => r.iter().map(|x| -x).collect(),
        };
        let mut du_load = 0.0;
        // A chord step in a secant phase (`solver.secant_factor_reuse`) solves with the factor of
        // the phase's last factorization (a phase factorizes at its first solve); under
        // dissipation control the border terms of that factorization's matrix stay with it (the
        // bordered system is frozen as a whole).
        if let Some(c) = arc {
            // After an insertion (a later round) the first iterate is taken at fixed U: the new
            // crack's tangent is still that of its rising branch, and the constraint linearised
            // there would send U far off.
            let mode = if check_predictor && iters == 0 {
                BorderedStep::Predictor
            } else if !check_predictor && iters == 0 {
                BorderedStep::FixedU
            } else {
                BorderedStep::Corrector
            };
            du_load = bordered_step(world, &c, &mut b, mode, chord_planned).map_err(|m| (iters, m))?;
        } else if !reuse {
            solve_step(world, &mut b, chord_planned).map_err(|m| (iters, m))?;
        }
        if chord_planned {
            world.resource_mut::<ChordSteps>().0 += 1;
            chords_since_factor += 1;
        } else {
            chords_since_factor = 0;
        }
        iters += 1;
        // The evaluations of this iteration precede a chord step (a secant phase, fewer than
        // `secant_factor_reuse` − 1 chord steps since its last factorization): no element
        // matrices.
        chord_planned = world.resource::<crate::resources::TangentMode>().secant
            && chords_since_factor + 1 < s.secant_factor_reuse.max(1);
        world.insert_resource(crate::resources::SkipElementMatrices(chord_planned));
        let s0 = dot(&b, &r);
        if energy0 == 0.0 && arc.is_none() {
            energy0 = s0.abs();
        }
        add_step(world, &b, du_load, 1.0);
        let (mut r_new, mut f_new) = evaluate(world);
        let mut alpha = 1.0;
        if s.line_search {
            // Secant line search on s(α) = δu·r(u + α δu): when the full step overshoots
            // (s(1) of opposite sign and not reduced enough), step to the zero of the secant.
            let s1 = dot(&b, &r_new);
            if s1.is_finite() && s0 < 0.0 && s1 > 0.8 * s0.abs() {
                alpha = (s0 / (s0 - s1)).clamp(0.1, 1.0);
                add_step(world, &b, du_load, alpha - 1.0);
                let (r2, f2) = evaluate(world);
                r_new = r2;
                f_new = f2;
            }
        }
        // Extrapolation along a secant correction (`solver.secant_extrapolation`): the secant
        // phase converges linearly, each step covering a nearly fixed fraction of the remaining
        // error along much the same direction, so s(α) = δu·r(u + α δu) keeps its sign at α = 1.
        // Step to the zero of the secant through s(0) and s(1), at most α_max, and keep it if
        // the energy along the step is lower there ([`extrapolation_accepted`]) and the
        // dissipation constraint is not further off; else back to the full step.
        let amax = s.secant_extrapolation;
        if amax > 1.0 && alpha == 1.0 && world.resource::<crate::resources::TangentMode>().secant {
            let s1 = dot(&b, &r_new);
            if let Some(ae) = extrapolated_step(s0, s1, amax) {
                let n1 = norm(&r_new);
                // Under dissipation control the constraint, which the bordered step meets to
                // first order at α = 1, must not be left further off (to 1 % of τ): a step that
                // stretches the change of U as well can land on the elastic-unloading root.
                let c1 = arc.map(|c| constraint_error(world, &c).max(1e-2 * c.tau));
                add_step(world, &b, du_load, ae - 1.0);
                let (r2, f2) = evaluate(world);
                let (n2, s2) = (norm(&r2), dot(&b, &r2));
                let constraint_kept = arc.zip(c1).is_none_or(|(c, c1)| constraint_error(world, &c) <= c1);
                if debug_newton() {
                    eprintln!(
                        "extrapolate alpha {ae:.3} |r1| {n1:.3e} |r_alpha| {n2:.3e} |r0| {rn:.3e} s1/s0 {:.3} s_alpha/s0 {:.3}",
                        s1 / s0,
                        s2 / s0
                    );
                }
                if constraint_kept && extrapolation_accepted(s1, s2, n1, n2) {
                    alpha = ae;
                    r_new = r2;
                    f_new = f2;
                    world.resource_mut::<SecantExtrapolations>().0 += 1;
                } else {
                    add_step(world, &b, du_load, 1.0 - ae);
                    (r_new, f_new) = evaluate(world);
                }
            }
        }
        // Near convergence a full step that raises the residual is the sign of a point hopping
        // between two branches of a law (contact/opening, loading/unloading): the iterates then
        // cycle. Backtrack along the correction (α = ½, ¼) and keep the smallest residual.
        let rel_old = rn / fref.max(0.1 * world.resource::<LastResidual>().1).max(1e-12);
        if rel_old < 1e-3 && norm(&r_new) > rn {
            let mut best = (norm(&r_new), alpha);
            let mut at = alpha;
            let mut last = (Vec::new(), 0.0);
            for trial in [0.5 * alpha, 0.25 * alpha] {
                add_step(world, &b, du_load, trial - at);
                at = trial;
                last = evaluate(world);
                let n2 = norm(&last.0);
                if n2 < best.0 {
                    best = (n2, trial);
                }
            }
            alpha = best.1;
            if best.1 == at {
                // The last trial is the best: the world holds its evaluation already.
                (r_new, f_new) = last;
            } else {
                add_step(world, &b, du_load, best.1 - at);
                (r_new, f_new) = evaluate(world);
            }
        }
        // Energy norm of the new residual along the last correction (no lag: the test applies
        // to the iterate just computed).
        world.insert_resource(crate::resources::SkipElementMatrices(false));
        last_energy = (alpha * s0).abs();
        r = r_new;
        fref = f_new;
    }
}

#[cfg(test)]
mod tests {
    use super::{extrapolated_step, extrapolation_accepted, CycleWatch};

    /// Extrapolation of a secant step on a linear residual r = K u − f (2 dofs, K symmetric
    /// positive definite), the correction taken with a secant matrix 20 K (a fixed-point
    /// iteration that covers 5 % of the error per step): α* = s0/(s0 − s1) equals the exact
    /// minimiser of the energy along δu, −(δu·r0)/(δu·K δu), and here 20, to 1e-12 relative.
    /// The energy rule keeps α* (s(α*) = 0) and refuses 2α* (s = −s(0), past the minimiser by
    /// as much as the start is before it) and a tenfold residual. A step that overshoots
    /// (s1 > 0), a small gain (α* < 1.25) and the cap are refused or capped.
    #[test]
    fn extrapolated_step_is_the_line_minimiser_of_a_linear_residual() {
        let k = [[4.0, 1.0], [1.0, 3.0]];
        let f = [1.0, 2.0];
        let u0 = [0.3, -0.2];
        let res = |u: [f64; 2]| {
            [
                k[0][0] * u[0] + k[0][1] * u[1] - f[0],
                k[1][0] * u[0] + k[1][1] * u[1] - f[1],
            ]
        };
        // δu = −(20 K)⁻¹ r0
        let r0 = res(u0);
        let det = k[0][0] * k[1][1] - k[0][1] * k[1][0];
        let inv = |r: [f64; 2]| {
            [
                (k[1][1] * r[0] - k[0][1] * r[1]) / det,
                (k[0][0] * r[1] - k[1][0] * r[0]) / det,
            ]
        };
        let ki = inv(r0);
        let du = [-ki[0] / 20.0, -ki[1] / 20.0];
        let dot = |a: [f64; 2], b: [f64; 2]| a[0] * b[0] + a[1] * b[1];
        let s0 = dot(du, r0);
        let s1 = dot(du, res([u0[0] + du[0], u0[1] + du[1]]));
        let kdu = [k[0][0] * du[0] + k[0][1] * du[1], k[1][0] * du[0] + k[1][1] * du[1]];
        let exact = -s0 / dot(du, kdu);
        let a = extrapolated_step(s0, s1, 100.0).unwrap();
        assert!((a - exact).abs() <= 1e-12 * exact, "{a} vs {exact}");
        assert!((a - 20.0).abs() <= 1e-12 * 20.0, "{a}");
        // kept by the energy rule: on the linear residual s(α*) = 0 < −s(1)
        let ua = [u0[0] + a * du[0], u0[1] + a * du[1]];
        let s2 = dot(du, res(ua));
        assert!(s2.abs() <= 1e-12 * s0.abs(), "{s2}");
        let n = |r: [f64; 2]| dot(r, r).sqrt();
        let n1 = n(res([u0[0] + du[0], u0[1] + du[1]]));
        assert!(extrapolation_accepted(s1, s2, n1, n(res(ua))));
        // refused past twice the minimiser (s(2α*) = −s(0) > −s(1)) and on a tenfold residual
        let ub = [u0[0] + 2.0 * a * du[0], u0[1] + 2.0 * a * du[1]];
        assert!(!extrapolation_accepted(s1, dot(du, res(ub)), n1, n(res(ub))));
        assert!(!extrapolation_accepted(s1, s2, n1, 10.0 * n1));
        // capped
        assert_eq!(extrapolated_step(s0, s1, 8.0), Some(8.0));
        // overshoot (sign change) and a step already nearly exact: no extrapolation
        assert_eq!(extrapolated_step(s0, -s1, 100.0), None);
        assert_eq!(extrapolated_step(s0, 0.1 * s0, 100.0), None);
    }

    /// A period-3 sequence of iterates with rounding noise is caught at its first return, with
    /// the position of the iterate it returns to; a return farther than the tolerance is not.
    #[test]
    fn cycle_watch_finds_returns_within_tolerance_only() {
        let base = [vec![0.3, -0.1, 0.2], vec![0.31, -0.1, 0.2], vec![0.3, -0.12, 0.25]];
        let mut w = CycleWatch::new();
        for (k, u) in base.iter().enumerate() {
            assert!(w.find(u, 0.5).is_none());
            w.push(k + 1, 1.0, u, 0.5);
        }
        // back to iterate 2 (position 1) to 1e-16 mm: a cycle of period 3
        let back = vec![0.31 + 1e-16, -0.1, 0.2];
        assert_eq!(w.find(&back, 0.5), Some((2, 1)));
        // 1e-6 mm off (above 1e-9 of max |u| = 0.5 mm): not a return
        let off = vec![0.31 + 1e-6, -0.1, 0.2];
        assert_eq!(w.find(&off, 0.5), None);
        // a different U is not a return either
        assert_eq!(w.find(&back, 0.5 + 1e-6), None);
        // the window keeps the last 32 iterates
        for k in 0..CycleWatch::WINDOW {
            w.push(10 + k, 1.0, &[k as f64, 0.0, 0.0], 0.5);
        }
        assert_eq!(w.find(&base[0], 0.5), None);
        assert_eq!(w.entries.len(), CycleWatch::WINDOW);
    }
}
