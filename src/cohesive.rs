//! Mixed-mode cohesive law of Yang & Cox (2005), mode separated (DESIGN.md §3.1).
//!
//! Units: mm, N, MPa (tractions, strengths), N/mm (toughness, energies per unit area),
//! N/mm³ (stiffnesses).
//!
//! # The law
//!
//! Three modes, index `0` = mode I (normal opening δn), `1` = mode II (sliding δs),
//! `2` = mode III (sliding δt). Each mode has its own traction–separation curve f(δ), a
//! trapezoid with peak σ̂, initial stiffness K, plateau length p ≥ 0 and toughness Γ:
//!
//! ```text
//!     δ1 = σ̂/K,   δ2 = δ1 + p,   Γ = σ̂ (δ3 + δ2 − δ1)/2  ⇒  δ3 = 2Γ/σ̂ − δ2 + δ1 = 2Γ/σ̂ − p
//!
//!            ⎧ K δ                          0  ≤ δ < δ1   (rise)
//!     f(δ) = ⎨ σ̂                            δ1 ≤ δ < δ2   (plateau)
//!            ⎪ σ̂ (δ3 − δ)/(δ3 − δ2)         δ2 ≤ δ < δ3   (softening)
//!            ⎩ 0                            δ3 ≤ δ
//! ```
//!
//! The law is admissible iff δ3 > δ2 (for the triangle, p = 0: K > σ̂²/(2Γ)).
//!
//! * Mode I: law (σ̂n, GIc) for δn ≥ 0. Compression δn < 0 is linear contact,
//!   t = K_I δn with tangent K_I, which never damages the point and acts even after failure.
//! * Modes II/III are odd in the slip: t = sgn(δ) f(|δ|) (and the secant analogue below).
//! * Irreversibility: each mode keeps its maximum separation δmax,i (mode I: largest positive δn,
//!   modes II/III: largest |δ|). With s = |δ| (mode I: s = δn ≥ 0) and δmax the committed maximum:
//!   - loading, s ≥ δmax: t = f(s), tangent f′(s) (K on the rise, 0 on the plateau, −σ̂/(δ3 − δ2)
//!     on softening);
//!   - unloading/reloading, s < δmax: elastic t = K s when δmax ≤ δ1, otherwise along the secant
//!     to the origin, t = f(δmax)/δmax · s, tangent f(δmax)/δmax.
//! * Failure: the energy absorbed per mode is the integral of the monotonic curve,
//!   G_i = ∫₀^δmax,i f_i(δ) dδ, and the failure index is
//!
//!   ```text
//!       D = GI/GIc + GII/GIIc + GIII/GIIIc.
//!   ```
//!
//!   When D ≥ 1, or any δmax,i ≥ δ3,i, the point is failed for good: all tractions and tangents
//!   are zero, except the mode-I compressive contact.
//!
//! # Energy ledger
//!
//! Per unit area (N/mm = mJ/mm²):
//!
//! ```text
//!   stored      = Σ ½ t_i δ_i on the current elastic/secant branch (contact: ½ K_I δn²;
//!                 failed: contact only)
//!   dissipated  = Σ [G_i(δmax,i) − ½ f_i(δmax,i) δmax,i]      (not failed; 0 on the rise)
//!               = Σ [G_i(δ*max,i) − ½ f_i(δ*max,i) δ*max,i + ½ k_i(δ*max,i) s*_i²]   (failed)
//! ```
//!
//! so that the work done by the tractions equals stored + dissipated along any path of loading
//! and secant unloading/reloading. At failure the elastic energy still stored is released into
//! `dissipated`. The starred values are those where the straight path from the committed
//! separations to the trial ones first meets the failure condition (found by bisection): an
//! evaluation that steps past failure books only the work done up to it, and a failed point's
//! δmax is frozen, so sliding on after failure (no traction, no work) books nothing. Without
//! this, a delaminated interface point that went on sliding across its first direction of slip
//! booked the toughness of the second mode as well: up to 2 Γ per failed area (measured on the
//! short DNT before the fix: 1.7–2.3 N/mm against GIIc = 0.9 N/mm, and an energy balance off by
//! 20 %).
//!
//! Reference: Q. D. Yang and B. N. Cox, "Cohesive models for damage evolution in laminated
//! composites", Int. J. Fracture 133 (2005) 107–137.

use std::fmt;

/// Factor M of the cohesive-zone length estimate l = M·E·Γ/σ̂² used by
/// [`ModeLaw::zone_length`]: M = 0.88 (Hui et al. 2003, as used by Turon et al. 2007).
pub const ZONE_LENGTH_FACTOR: f64 = 0.88;

/// Human-readable names of the three modes, by index.
pub const MODE_NAMES: [&str; 3] = ["mode I", "mode II", "mode III"];

/// One mode's trapezoidal traction–separation law.
///
/// Rise with stiffness K to the peak σ̂ at δ1 = σ̂/K, plateau at σ̂ up to δ2 = δ1 + p, linear
/// softening to zero at δ3 = 2Γ/σ̂ − p, so that the area under the curve is Γ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeLaw {
    /// Peak traction σ̂ (MPa).
    pub strength: f64,
    /// Toughness Γ, the area under the curve (N/mm).
    pub toughness: f64,
    /// Initial (penalty / interface) stiffness K (N/mm³).
    pub stiffness: f64,
    /// Plateau length p = δ2 − δ1 ≥ 0 (mm); 0 gives the triangular law.
    pub plateau: f64,
}

impl ModeLaw {
    /// Triangular law (p = 0): δ2 = δ1 = σ̂/K, δ3 = 2Γ/σ̂.
    pub fn triangular(strength: f64, toughness: f64, stiffness: f64) -> Self {
        Self::trapezoidal(strength, toughness, stiffness, 0.0)
    }

    /// Trapezoidal law with plateau length `plateau` = δ2 − δ1 (mm).
    pub fn trapezoidal(strength: f64, toughness: f64, stiffness: f64, plateau: f64) -> Self {
        Self {
            strength,
            toughness,
            stiffness,
            plateau,
        }
    }

    /// End of the rise, δ1 = σ̂/K (mm).
    pub fn delta1(&self) -> f64 {
        self.strength / self.stiffness
    }

    /// End of the plateau, δ2 = δ1 + p (mm).
    pub fn delta2(&self) -> f64 {
        self.delta1() + self.plateau
    }

    /// Separation at zero traction, δ3 = 2Γ/σ̂ − δ2 + δ1 = 2Γ/σ̂ − p (mm).
    pub fn delta3(&self) -> f64 {
        2.0 * self.toughness / self.strength - self.plateau
    }

    /// Monotonic curve value f(s) for s ≥ 0 (MPa):
    /// K s on [0, δ1), σ̂ on [δ1, δ2), σ̂ (δ3 − s)/(δ3 − δ2) on [δ2, δ3), 0 from δ3 on.
    /// Returns 0 for s < 0 (the curve is not defined there) and NaN for NaN.
    pub fn curve(&self, s: f64) -> f64 {
        if s.is_nan() {
            return f64::NAN;
        }
        if s <= 0.0 {
            return 0.0;
        }
        let (d1, d2, d3) = (self.delta1(), self.delta2(), self.delta3());
        if s < d1 {
            self.stiffness * s
        } else if s < d2 {
            self.strength
        } else if s < d3 {
            self.strength * (d3 - s) / (d3 - d2)
        } else {
            0.0
        }
    }

    /// Slope f′(s) of the monotonic curve for s ≥ 0 (N/mm³), taken from the right at kinks:
    /// K on [0, δ1), 0 on [δ1, δ2), −σ̂/(δ3 − δ2) on [δ2, δ3), 0 from δ3 on (and for s < 0).
    pub fn slope(&self, s: f64) -> f64 {
        if s.is_nan() {
            return f64::NAN;
        }
        if s < 0.0 {
            return 0.0;
        }
        let (d1, d2, d3) = (self.delta1(), self.delta2(), self.delta3());
        if s < d1 {
            self.stiffness
        } else if s < d2 {
            0.0
        } else if s < d3 {
            -self.strength / (d3 - d2)
        } else {
            0.0
        }
    }

    /// Energy absorbed along the monotonic curve, G(s) = ∫₀^s f(δ) dδ (N/mm):
    ///
    /// ```text
    ///   ½ K s²                          0  ≤ s < δ1
    ///   ½ σ̂ δ1 + σ̂ (s − δ1)             δ1 ≤ s < δ2
    ///   Γ − ½ f(s) (δ3 − s)             δ2 ≤ s < δ3   (Γ minus the remaining triangle)
    ///   Γ                               δ3 ≤ s
    /// ```
    ///
    /// and 0 for s ≤ 0.
    pub fn absorbed(&self, s: f64) -> f64 {
        if s.is_nan() {
            return f64::NAN;
        }
        if s <= 0.0 {
            return 0.0;
        }
        let (d1, d2, d3) = (self.delta1(), self.delta2(), self.delta3());
        if s < d1 {
            0.5 * self.stiffness * s * s
        } else if s < d2 {
            0.5 * self.strength * d1 + self.strength * (s - d1)
        } else if s < d3 {
            self.toughness - 0.5 * self.curve(s) * (d3 - s)
        } else {
            self.toughness
        }
    }

    /// Ok if the law is admissible: σ̂, Γ, K finite and > 0, p finite and ≥ 0, and δ3 > δ2 ≥ δ1,
    /// i.e. σ̂/K + 2p < 2Γ/σ̂ (triangle: K > σ̂²/(2Γ)); otherwise an error naming the failing
    /// quantity and its value.
    pub fn check(&self) -> Result<(), LawError> {
        for (quantity, value) in [
            ("strength", self.strength),
            ("toughness", self.toughness),
            ("stiffness", self.stiffness),
        ] {
            if !value.is_finite() {
                return Err(LawError::NotFinite { quantity, value });
            }
            if value <= 0.0 {
                return Err(LawError::NotPositive { quantity, value });
            }
        }
        if !self.plateau.is_finite() {
            return Err(LawError::NotFinite {
                quantity: "plateau",
                value: self.plateau,
            });
        }
        if self.plateau < 0.0 {
            return Err(LawError::NegativePlateau { value: self.plateau });
        }
        let (d2, d3) = (self.delta2(), self.delta3());
        if d3 <= d2 {
            // Inputs are finite and positive here, so neither δ is NaN.
            // δ3 > δ2  ⇔  σ̂/K < 2Γ/σ̂ − 2p  ⇔  K > σ̂ / (2Γ/σ̂ − 2p)  (if 2Γ/σ̂ − 2p > 0).
            let room = 2.0 * self.toughness / self.strength - 2.0 * self.plateau;
            let min_stiffness = if room > 0.0 {
                self.strength / room
            } else {
                f64::INFINITY
            };
            return Err(LawError::Inadmissible {
                delta2: d2,
                delta3: d3,
                stiffness: self.stiffness,
                min_stiffness,
            });
        }
        Ok(())
    }

    /// Cohesive-zone length estimate (mm) for a bulk modulus `modulus` E (MPa):
    ///
    /// ```text
    ///   l = M · E · Γ / σ̂²,   M = ZONE_LENGTH_FACTOR = 0.88
    /// ```
    ///
    /// (Hui et al. 2003, as used by Turon et al. 2007 for mesh-size selection; Hillerborg's
    /// characteristic length E·Γ/σ̂² times 0.88; Rice's model would use 9π/32 ≈ 0.884). Use the
    /// modulus governing the opening mode (e.g. the transverse modulus E2 for a split).
    pub fn zone_length(&self, modulus: f64) -> f64 {
        ZONE_LENGTH_FACTOR * modulus * self.toughness / (self.strength * self.strength)
    }
}

/// Why a cohesive law is not admissible.
#[derive(Clone, Debug, PartialEq)]
pub enum LawError {
    /// A parameter is NaN or infinite.
    NotFinite {
        /// Which parameter (`strength`, `toughness`, `stiffness`, `plateau`).
        quantity: &'static str,
        /// Its value.
        value: f64,
    },
    /// A parameter that must be > 0 is not.
    NotPositive {
        /// Which parameter (`strength`, `toughness`, `stiffness`).
        quantity: &'static str,
        /// Its value.
        value: f64,
    },
    /// The plateau length is negative.
    NegativePlateau {
        /// The plateau length (mm).
        value: f64,
    },
    /// δ3 ≤ δ2: the stiffness is too low (or the plateau too long) for the strength and toughness.
    Inadmissible {
        /// End of the plateau δ2 (mm).
        delta2: f64,
        /// Separation at zero traction δ3 (mm).
        delta3: f64,
        /// The given stiffness K (N/mm³).
        stiffness: f64,
        /// The stiffness that K must exceed, σ̂/(2Γ/σ̂ − 2p) (triangle: σ̂²/(2Γ)); infinite when
        /// the plateau alone is too long (p ≥ Γ/σ̂).
        min_stiffness: f64,
    },
    /// An error in one mode of a multi-mode law.
    InMode {
        /// Mode index (0 = I, 1 = II, 2 = III).
        mode: usize,
        /// The error of that mode's law.
        error: Box<LawError>,
    },
}

fn unit_of(quantity: &str) -> &'static str {
    match quantity {
        "strength" => "MPa",
        "toughness" => "N/mm",
        "stiffness" => "N/mm^3",
        "plateau" => "mm",
        _ => "",
    }
}

impl fmt::Display for LawError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LawError::NotFinite { quantity, value } => {
                write!(f, "{quantity} = {value} {} is not finite", unit_of(quantity))
            }
            LawError::NotPositive { quantity, value } => {
                write!(f, "{quantity} = {value} {} must be positive", unit_of(quantity))
            }
            LawError::NegativePlateau { value } => {
                write!(f, "plateau = {value} mm must be >= 0")
            }
            LawError::Inadmissible {
                delta2,
                delta3,
                stiffness,
                min_stiffness,
            } => {
                write!(
                    f,
                    "inadmissible law: softening end delta3 = {delta3:e} mm must exceed \
                     plateau end delta2 = {delta2:e} mm; "
                )?;
                if min_stiffness.is_finite() {
                    write!(
                        f,
                        "stiffness = {stiffness:e} N/mm^3 must exceed {min_stiffness:e} N/mm^3 \
                         (strength/(2 toughness/strength - 2 plateau))"
                    )
                } else {
                    write!(
                        f,
                        "the plateau must be shorter than toughness/strength for any stiffness"
                    )
                }
            }
            LawError::InMode { mode, error } => {
                let name = MODE_NAMES.get(*mode).copied().unwrap_or("mode ?");
                write!(f, "{name}: {error}")
            }
        }
    }
}

impl std::error::Error for LawError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LawError::InMode { error, .. } => Some(error.as_ref()),
            _ => None,
        }
    }
}

/// Committed (or trial) state of one cohesive integration point. Plain data; `Default` is the
/// virgin state.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CohesivePoint {
    /// Largest separation reached per mode, δmax,i ≥ 0 (mm): mode I the largest positive δn,
    /// modes II/III the largest |δ|.
    pub max_separation: [f64; 3],
    /// Fully failed for good (only mode-I compressive contact remains).
    pub failed: bool,
    /// Separations (δn, δs, δt) of this state (mm): the start of the next increment's viscous
    /// rate (see [`crate::element::CohesiveMode::viscosity`]).
    pub separation: [f64; 3],
    /// Energy dissipated by the viscous regularisation so far (N/mm).
    pub viscous_energy: f64,
    /// Energy per unit area (N/mm) the point dissipated up to and including its failure: the
    /// work its tractions did on the straight path from the committed separations to the
    /// crossing of the failure condition (set by [`CohesiveLaw::evaluate`] when the point fails;
    /// 0 while it has not failed). A failed point does no more work, so this stays fixed.
    pub failure_energy: f64,
}

/// Result of one evaluation of a cohesive law.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CohesiveResponse {
    /// Tractions (tn, ts, tt) (MPa).
    pub traction: [f64; 3],
    /// Diagonal of the consistent tangent ∂t_i/∂δ_i (N/mm³); the law is mode separated, so the
    /// off-diagonal terms are zero.
    pub tangent: [f64; 3],
    /// Trial state: commit it once the increment has converged.
    pub state: CohesivePoint,
    /// Failure index D of the trial state.
    pub damage_index: f64,
}

/// A cohesive law. Another law (e.g. bilinear with Benzeggagh–Kenane mixing) is one more impl of
/// this trait.
pub trait CohesiveLaw: Send + Sync {
    /// Evaluate at separation `sep` = (δn, δs, δt) from the committed state `committed`; pure,
    /// no allocation. The returned state is the trial state.
    fn evaluate(&self, committed: &CohesivePoint, sep: [f64; 3]) -> CohesiveResponse;
    /// Failure index D of a state.
    fn damage_index(&self, state: &CohesivePoint) -> f64;
    /// Recoverable energy per unit area (N/mm) at separation `sep` with (trial) state `state`.
    fn stored_energy(&self, state: &CohesivePoint, sep: [f64; 3]) -> f64;
    /// Energy per unit area (N/mm) dissipated so far in state `state`.
    fn dissipated_energy(&self, state: &CohesivePoint) -> f64;
}

/// The Yang & Cox (2005) mode-separated law: one [`ModeLaw`] per mode (I, II, III).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YangCoxLaw {
    /// Laws of mode I (normal), mode II and mode III (sliding).
    pub modes: [ModeLaw; 3],
}

/// Traction magnitude and tangent of one mode for s ≥ 0 given the committed maximum `max`:
/// loading (s ≥ max) on the curve, else elastic (max ≤ δ1) or secant f(max)/max.
fn mode_branch(law: &ModeLaw, s: f64, max: f64) -> (f64, f64) {
    if s >= max {
        (law.curve(s), law.slope(s))
    } else {
        let k = secant_stiffness(law, max);
        (k * s, k)
    }
}

/// Secant stiffness of the unloading branch from `max`: K if max ≤ δ1, else f(max)/max.
fn secant_stiffness(law: &ModeLaw, max: f64) -> f64 {
    if max <= law.delta1() {
        law.stiffness
    } else {
        law.curve(max) / max
    }
}

impl YangCoxLaw {
    /// Law from the three mode laws (I, II, III).
    pub fn new(modes: [ModeLaw; 3]) -> Self {
        Self { modes }
    }

    /// Law with mode III identical to mode II.
    pub fn with_shear(normal: ModeLaw, shear: ModeLaw) -> Self {
        Self {
            modes: [normal, shear, shear],
        }
    }

    /// Ok if every mode's law is admissible ([`ModeLaw::check`]); the error names the mode.
    pub fn check(&self) -> Result<(), LawError> {
        for (mode, law) in self.modes.iter().enumerate() {
            law.check().map_err(|error| LawError::InMode {
                mode,
                error: Box::new(error),
            })?;
        }
        Ok(())
    }

    /// Energies absorbed per mode, G_i = ∫₀^δmax,i f_i dδ (N/mm).
    pub fn absorbed_energies(&self, state: &CohesivePoint) -> [f64; 3] {
        let mut g = [0.0; 3];
        for (i, law) in self.modes.iter().enumerate() {
            g[i] = law.absorbed(state.max_separation[i]);
        }
        g
    }

    /// Whether state `state` meets the failure condition: D ≥ 1 or any δmax,i ≥ δ3,i.
    pub fn meets_failure(&self, state: &CohesivePoint) -> bool {
        self.damage_index(state) >= 1.0 || (0..3).any(|i| state.max_separation[i] >= self.modes[i].delta3())
    }

    /// Where the straight path δ(λ) = δ0 + λ (δ − δ0), λ ∈ [0, 1], from the committed
    /// separations δ0 = `committed.separation` to `sep` first meets the failure condition, for
    /// a committed state that has not failed and a trial one that does.
    ///
    /// Along the path s_i(λ) = |δ_i(λ)| (mode I: max(δn, 0)) is convex in λ, so the running
    /// maximum is m_i(λ) = max(δmax,i, s_i(λ)) and the failure condition is monotone in λ: the
    /// crossing λ* is found by bisection (to the failing side, 60 halvings). Returns m(λ*) and
    /// the energy the point has dissipated at failure,
    ///
    /// ```text
    ///   Σ_i [G_i(m_i) − ½ f_i(m_i) m_i + ½ k_i(m_i) s_i²]   at λ*
    /// ```
    ///
    /// with k_i the elastic/secant stiffness: the dissipation so far plus the elastic energy the
    /// failure releases (G_i(m_i) for a mode loading at λ*, less for a mode then unloaded).
    fn failure_crossing(&self, committed: &CohesivePoint, sep: [f64; 3]) -> ([f64; 3], f64) {
        // Separations along the path (mode I opening only: contact is not released at failure)
        // and the running maxima.
        let at = |lambda: f64| {
            let mut d = [0.0; 3];
            let mut m = [0.0; 3];
            for i in 0..3 {
                d[i] = committed.separation[i] + lambda * (sep[i] - committed.separation[i]);
            }
            d[0] = d[0].max(0.0);
            for i in 0..3 {
                m[i] = committed.max_separation[i].max(d[i].abs());
            }
            (d, m)
        };
        let fails = |m: [f64; 3]| {
            let probe = CohesivePoint {
                max_separation: m,
                ..*committed
            };
            self.meets_failure(&probe)
        };
        let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
        if fails(at(0.0).1) {
            hi = 0.0;
        } else {
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if fails(at(mid).1) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
        }
        // Dissipated so far plus the elastic energy the failure releases, both of the intact
        // state at the crossing.
        let (d, m) = at(hi);
        let intact = CohesivePoint {
            max_separation: m,
            ..*committed
        };
        (m, self.dissipated_energy(&intact) + self.stored_energy(&intact, d))
    }
}

impl CohesiveLaw for YangCoxLaw {
    /// Trial state δmax,i = max(committed δmax,i, s_i) with s = (max(δn, 0), |δs|, |δt|); the
    /// point fails in this evaluation if D(trial) ≥ 1 or any δmax,i ≥ δ3,i. Then:
    ///
    /// * failed: t = 0, tangent 0, except tn = K_I δn, tangent K_I for δn < 0;
    /// * mode I, δn < 0: tn = K_I δn, tangent K_I (no damage);
    /// * otherwise t_i = sgn(δ_i) g_i with (g_i, k_i) = (f(s), f′(s)) if s ≥ committed δmax,
    ///   else (k s, k) with k = K (δmax ≤ δ1) or k = f(δmax)/δmax.
    fn evaluate(&self, committed: &CohesivePoint, sep: [f64; 3]) -> CohesiveResponse {
        let magnitude = [sep[0].max(0.0), sep[1].abs(), sep[2].abs()];
        let mut state = *committed;
        let damage_index = if committed.failed {
            self.damage_index(&state)
        } else {
            for (i, m) in magnitude.iter().enumerate() {
                state.max_separation[i] = committed.max_separation[i].max(*m);
            }
            let d = self.damage_index(&state);
            if d >= 1.0 || (0..3).any(|i| state.max_separation[i] >= self.modes[i].delta3()) {
                let (max, energy) = self.failure_crossing(committed, sep);
                state.max_separation = max;
                state.failure_energy = energy;
                state.failed = true;
                self.damage_index(&state)
            } else {
                d
            }
        };
        let mut traction = [0.0; 3];
        let mut tangent = [0.0; 3];
        let k_contact = self.modes[0].stiffness;
        if sep[0] < 0.0 {
            traction[0] = k_contact * sep[0];
            tangent[0] = k_contact;
        }
        if !state.failed {
            if sep[0] >= 0.0 {
                let (t, k) = mode_branch(&self.modes[0], sep[0], committed.max_separation[0]);
                traction[0] = t;
                tangent[0] = k;
            }
            for i in 1..3 {
                let (t, k) = mode_branch(&self.modes[i], magnitude[i], committed.max_separation[i]);
                traction[i] = if sep[i] < 0.0 { -t } else { t };
                tangent[i] = k;
            }
        }
        CohesiveResponse {
            traction,
            tangent,
            state,
            damage_index,
        }
    }

    /// D = Σ G_i(δmax,i)/Γ_i.
    fn damage_index(&self, state: &CohesivePoint) -> f64 {
        let g = self.absorbed_energies(state);
        (0..3).map(|i| g[i] / self.modes[i].toughness).sum()
    }

    /// Σ ½ k_i s_i² with k_i the elastic/secant stiffness of max(δmax,i, s_i) (equal to ½ t_i δ_i
    /// of [`evaluate`](CohesiveLaw::evaluate)); mode-I compression ½ K_I δn²; failed: contact only.
    fn stored_energy(&self, state: &CohesivePoint, sep: [f64; 3]) -> f64 {
        let mut w = 0.0;
        if sep[0] < 0.0 {
            w += 0.5 * self.modes[0].stiffness * sep[0] * sep[0];
        }
        if state.failed {
            return w;
        }
        let magnitude = [sep[0].max(0.0), sep[1].abs(), sep[2].abs()];
        for (i, law) in self.modes.iter().enumerate() {
            let s = magnitude[i];
            if s > 0.0 {
                let k = secant_stiffness(law, state.max_separation[i].max(s));
                w += 0.5 * k * s * s;
            }
        }
        w
    }

    /// Not failed: Σ [G_i(δmax,i) − ½ f_i(δmax,i) δmax,i] (0 while δmax,i ≤ δ1,i);
    /// failed: the energy booked at failure, [`CohesivePoint::failure_energy`].
    fn dissipated_energy(&self, state: &CohesivePoint) -> f64 {
        if state.failed {
            return state.failure_energy;
        }
        let mut w = 0.0;
        for (i, law) in self.modes.iter().enumerate() {
            let m = state.max_separation[i];
            if m > law.delta1() {
                w += law.absorbed(m) - 0.5 * law.curve(m) * m;
            }
        }
        w
    }
}

#[cfg(test)]
mod tests {
    //! Single-point tests of the Yang & Cox (2005) cohesive law.
    //!
    //! Reference: DESIGN.md §3.1 (the law) and §7.1 (verification case 1: peak tractions,
    //! dissipated work = Γ per mode to round-off, mixed-mode failure exactly on D = 1, secant
    //! unloading). Material: E-glass/913, σ̂n = 120 MPa, GIc = 0.25 N/mm, τ̂ = 80 MPa,
    //! GIIc = GIIIc = 0.9 N/mm, K = 1e5 N/mm³; triangular laws and trapezoidal laws with
    //! plateau p = 0.5·δ1.
    //!
    //! Tolerances: peak traction 1e-12 relative; work to failure in pure modes 1e-9 relative
    //! (trapezoid rule with the kinks on the grid, so exact up to round-off); D at the bisected
    //! failure point 1e-9; secant ratios 1e-12 relative; load–unload–reload ledger 1e-9
    //! relative; tangents vs central finite differences 1e-6 relative (points away from kinks);
    //! random-path ledger 1e-4 relative to the largest work so far.
    use super::*;

    const SN: f64 = 120.0;
    const GIC: f64 = 0.25;
    const TS: f64 = 80.0;
    const GIIC: f64 = 0.9;
    const K: f64 = 1e5;

    fn triangular() -> YangCoxLaw {
        YangCoxLaw::with_shear(ModeLaw::triangular(SN, GIC, K), ModeLaw::triangular(TS, GIIC, K))
    }

    fn plateau() -> YangCoxLaw {
        YangCoxLaw::with_shear(
            ModeLaw::trapezoidal(SN, GIC, K, 0.5 * SN / K),
            ModeLaw::trapezoidal(TS, GIIC, K, 0.5 * TS / K),
        )
    }

    fn laws() -> [YangCoxLaw; 2] {
        [triangular(), plateau()]
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
    }

    fn along(mode: usize, s: f64) -> [f64; 3] {
        let mut v = [0.0; 3];
        v[mode] = s;
        v
    }

    /// Drives a point along a path, committing every step, integrating the work of the
    /// tractions with the trapezoid rule.
    struct Driver<'a> {
        law: &'a YangCoxLaw,
        state: CohesivePoint,
        sep: [f64; 3],
        last: CohesiveResponse,
        work: f64,
        max_work: f64,
        peak: [f64; 3],
    }

    impl<'a> Driver<'a> {
        fn new(law: &'a YangCoxLaw) -> Self {
            let last = law.evaluate(&CohesivePoint::default(), [0.0; 3]);
            Self {
                law,
                state: CohesivePoint::default(),
                sep: [0.0; 3],
                last,
                work: 0.0,
                max_work: 0.0,
                peak: [0.0; 3],
            }
        }

        fn step_to(&mut self, sep: [f64; 3]) -> CohesiveResponse {
            let r = self.law.evaluate(&self.state, sep);
            for (i, &x) in sep.iter().enumerate() {
                self.work += 0.5 * (self.last.traction[i] + r.traction[i]) * (x - self.sep[i]);
                self.peak[i] = self.peak[i].max(r.traction[i].abs());
            }
            self.max_work = self.max_work.max(self.work);
            self.state = r.state;
            // As the element kernels do (`element::add_viscous`): the state records its
            // separations, the start of the next evaluation's path.
            self.state.separation = sep;
            self.sep = sep;
            self.last = r;
            r
        }

        /// Linear ramp to `target` in `n` steps, the last one exactly on `target`; calls `f`
        /// after every step.
        fn ramp_with(&mut self, target: [f64; 3], n: usize, mut f: impl FnMut(&Self, &CohesiveResponse)) {
            let start = self.sep;
            for k in 1..=n {
                let a = k as f64 / n as f64;
                let sep = if k == n {
                    target
                } else {
                    [
                        start[0] + a * (target[0] - start[0]),
                        start[1] + a * (target[1] - start[1]),
                        start[2] + a * (target[2] - start[2]),
                    ]
                };
                let r = self.step_to(sep);
                f(self, &r);
            }
        }

        fn ramp(&mut self, target: [f64; 3], n: usize) {
            self.ramp_with(target, n, |_, _| {});
        }

        fn ledger(&self) -> f64 {
            self.law.stored_energy(&self.state, self.sep) + self.law.dissipated_energy(&self.state)
        }
    }

    #[test]
    fn laws_are_admissible_and_lengths_are_right() {
        for law in laws() {
            law.check().unwrap();
            for m in law.modes {
                assert!(rel(m.delta1(), m.strength / m.stiffness) < 1e-15);
                assert!(rel(m.delta3(), 2.0 * m.toughness / m.strength - m.delta2() + m.delta1()) < 1e-12);
                // Area of the trapezoid equals Γ.
                let area = 0.5 * m.strength * (m.delta3() + m.delta2() - m.delta1());
                assert!(rel(area, m.toughness) < 1e-14);
                // Closed-form absorbed energy is continuous at the kinks.
                for d in [m.delta1(), m.delta2(), m.delta3()] {
                    let below = m.absorbed(d * (1.0 - 1e-13));
                    assert!((below - m.absorbed(d)).abs() < 1e-12 * m.toughness);
                }
                assert_eq!(m.absorbed(m.delta3()), m.toughness);
            }
        }
        let m = ModeLaw::triangular(SN, GIC, K);
        let e2 = 13_000.0;
        assert!(rel(m.zone_length(e2), 0.88 * e2 * GIC / (SN * SN)) < 1e-15);
    }

    /// 1. Peak traction equals σ̂ in every mode, both signs of slip.
    #[test]
    fn peak_traction_equals_strength() {
        for law in laws() {
            for mode in 0..3 {
                let signs: &[f64] = if mode == 0 { &[1.0] } else { &[1.0, -1.0] };
                for &sign in signs {
                    let m = law.modes[mode];
                    // Grid with the kinks on it.
                    let mut d = Driver::new(&law);
                    d.ramp(along(mode, sign * m.delta1()), 1000);
                    d.ramp(along(mode, sign * m.delta2()), 500);
                    d.ramp(along(mode, sign * m.delta3() * 0.999), 2000);
                    assert!(!d.state.failed);
                    assert!(
                        rel(d.peak[mode], m.strength) <= 1e-12,
                        "mode {mode}: peak {} vs {}",
                        d.peak[mode],
                        m.strength
                    );
                    // A uniform grid that misses the kinks never exceeds σ̂.
                    let mut u = Driver::new(&law);
                    u.ramp(along(mode, sign * m.delta3() * 0.999), 3337);
                    assert!(u.peak[mode] <= m.strength * (1.0 + 1e-12));
                    assert!(u.peak[mode] >= m.strength * (1.0 - 1e-3));
                    // No traction in the other modes.
                    for j in (0..3).filter(|&j| j != mode) {
                        assert_eq!(d.peak[j], 0.0);
                    }
                }
            }
        }
    }

    /// 2. Work done to failure equals Γ in each pure mode; failure at δ3 with D = 1.
    #[test]
    fn work_to_failure_equals_toughness() {
        for law in laws() {
            for mode in 0..3 {
                let m = law.modes[mode];
                let sign = if mode == 2 { -1.0 } else { 1.0 };
                let mut d = Driver::new(&law);
                d.ramp(along(mode, sign * m.delta1()), 2000);
                d.ramp(along(mode, sign * m.delta2()), 1000);
                d.ramp_with(along(mode, sign * m.delta3()), 20_000, |dr, r| {
                    if dr.sep[mode].abs() < m.delta3() {
                        assert!(!r.state.failed);
                        assert!(r.damage_index < 1.0);
                    }
                });
                assert!(d.state.failed);
                assert_eq!(d.last.damage_index, 1.0);
                assert!(
                    rel(d.work, m.toughness) < 1e-9,
                    "mode {mode}: {} vs {}",
                    d.work,
                    m.toughness
                );
                assert!(rel(law.dissipated_energy(&d.state), m.toughness) < 1e-14);
                assert_eq!(law.stored_energy(&d.state, d.sep), 0.0);
                // Further opening does no work.
                d.ramp(along(mode, sign * 2.0 * m.delta3()), 100);
                assert!(rel(d.work, m.toughness) < 1e-9);
                assert_eq!(d.last.traction, [0.0; 3]);

                // Exact check from the virgin state: just below δ3 intact, at δ3 failed, D = 1.
                let virgin = CohesivePoint::default();
                let below = law.evaluate(&virgin, along(mode, sign * m.delta3() * (1.0 - 1e-6)));
                assert!(!below.state.failed && below.damage_index < 1.0);
                assert!(below.traction[mode].abs() > 0.0);
                let at = law.evaluate(&virgin, along(mode, sign * m.delta3()));
                assert!(at.state.failed);
                assert_eq!(at.damage_index, 1.0);
                assert_eq!(at.traction, [0.0; 3]);
                assert_eq!(at.tangent, [0.0; 3]);
            }
        }
    }

    /// 3. Mixed-mode proportional loading fails exactly when D crosses 1.
    #[test]
    fn mixed_mode_failure_on_d_equal_one() {
        let dirs = [[1.0, 1.5, 0.0], [1.0, 1.5, -0.8], [0.0, -1.0, 1.0], [1.0, 0.0, 3.0]];
        let virgin = CohesivePoint::default();
        for law in laws() {
            for dir in dirs {
                let at = |lambda: f64| law.evaluate(&virgin, dir.map(|x| x * lambda));
                let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
                assert!(at(hi).state.failed);
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if mid <= lo || mid >= hi {
                        break;
                    }
                    if at(mid).state.failed {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                let (r_lo, r_hi) = (at(lo), at(hi));
                assert!(!r_lo.state.failed && r_hi.state.failed);
                assert!((r_hi.damage_index - 1.0).abs() <= 1e-9, "D = {}", r_hi.damage_index);
                assert!((r_lo.damage_index - 1.0).abs() <= 1e-9);
                assert!(r_hi.damage_index >= 1.0 && r_lo.damage_index < 1.0);
                // Failure came from D, not from a δ3 (mixed mode reaches D = 1 first).
                for i in 0..3 {
                    assert!(r_hi.state.max_separation[i] < law.modes[i].delta3());
                }
                // Tractions are present just before and zero just after, for good.
                for (t, &x) in r_lo.traction.iter().zip(&dir) {
                    if x != 0.0 {
                        assert!(t.abs() > 0.0);
                    }
                }
                assert_eq!(r_hi.traction, [0.0; 3]);
                let after = law.evaluate(&r_hi.state, dir.map(|x| x * hi * 1.001));
                assert_eq!(after.traction, [0.0; 3]);
                let back = law.evaluate(&r_hi.state, dir.map(|x| x * lo * 0.5));
                assert!(back.state.failed);
                assert_eq!(back.traction, [0.0; 3]);
                // Driving in steps: the first failed step is the first with D >= 1.
                let mut d = Driver::new(&law);
                let mut first = None;
                d.ramp_with(dir, 5000, |dr, r| {
                    if r.state.failed && first.is_none() {
                        first = Some((r.damage_index, dr.sep));
                    }
                    if !r.state.failed {
                        assert!(r.damage_index < 1.0);
                    }
                });
                let (dfirst, _) = first.unwrap();
                assert!(dfirst >= 1.0);
            }
        }
    }

    /// 4. Secant unloading and reloading; the ledger closes around the cycle.
    #[test]
    fn secant_unloading_and_reloading() {
        for law in laws() {
            for (mode, sign) in [(0, 1.0), (1, 1.0), (1, -1.0), (2, -1.0)] {
                let m = law.modes[mode];
                let dmax = m.delta2() + 0.4 * (m.delta3() - m.delta2());
                let t_max = m.curve(dmax);
                let secant = t_max / dmax;
                let mut d = Driver::new(&law);
                d.ramp(along(mode, sign * m.delta1()), 500);
                d.ramp(along(mode, sign * m.delta2()), 500);
                d.ramp(along(mode, sign * dmax), 2000);
                assert!(rel(d.last.traction[mode], sign * t_max) < 1e-12);
                assert!(rel(d.work, m.absorbed(dmax)) < 1e-9);
                assert!(rel(d.ledger(), d.work) < 1e-9);
                let check_secant = |dr: &Driver, r: &CohesiveResponse| {
                    let s = dr.sep[mode];
                    if s != 0.0 && (mode != 0 || s > 0.0) {
                        assert!(rel(r.traction[mode] / s, secant) < 1e-12);
                        // At |δ| = δmax itself the point is loading again (tangent f'(δmax)).
                        if s.abs() < dmax {
                            assert!(rel(r.tangent[mode], secant) < 1e-12);
                        }
                    }
                    assert_eq!(r.state.max_separation[mode], dmax);
                    assert!(rel(dr.ledger(), dr.work) < 1e-9);
                };
                // Unload to 0.3 δmax, to zero, past zero (compression in mode I, reversed slip in
                // II/III), and reload to δmax.
                d.ramp_with(along(mode, sign * 0.3 * dmax), 700, check_secant);
                d.ramp_with(along(mode, 0.0), 300, check_secant);
                d.ramp_with(along(mode, -sign * 0.5 * dmax), 500, check_secant);
                if mode == 0 {
                    assert!(rel(d.last.traction[0], m.stiffness * d.sep[0]) < 1e-12);
                }
                d.ramp_with(along(mode, sign * dmax), 1500, check_secant);
                // Back to the same point, having only dissipated what the first loading did.
                assert!(rel(d.last.traction[mode], sign * t_max) < 1e-12);
                assert!(rel(d.work, m.absorbed(dmax)) < 1e-9);
                assert!(rel(d.ledger(), d.work) < 1e-9);
                // Continue on the curve.
                let further = dmax + 0.2 * (m.delta3() - dmax);
                d.ramp_with(along(mode, sign * further), 1000, |dr, r| {
                    let s = dr.sep[mode].abs();
                    assert!(rel(r.traction[mode], sign * m.curve(s)) < 1e-12);
                    assert!(rel(r.tangent[mode], m.slope(s)) < 1e-12);
                    assert!(rel(dr.ledger(), dr.work) < 1e-9);
                });
                assert!(!d.state.failed);

                // Unloading from the rise is elastic, no dissipation.
                let mut e = Driver::new(&law);
                e.ramp(along(mode, sign * 0.7 * m.delta1()), 700);
                e.ramp_with(along(mode, sign * 0.2 * m.delta1()), 500, |dr, r| {
                    assert!(rel(r.traction[mode], m.stiffness * dr.sep[mode]) < 1e-12);
                    assert_eq!(r.tangent[mode], m.stiffness);
                });
                assert_eq!(law.dissipated_energy(&e.state), 0.0);
                assert!(rel(e.ledger(), e.work) < 1e-9);
            }
            // Unloading from the plateau goes along σ̂/δmax.
            let m = law.modes[1];
            if m.plateau > 0.0 {
                let dmax = m.delta1() + 0.5 * m.plateau;
                let state = law.evaluate(&CohesivePoint::default(), along(1, dmax)).state;
                let r = law.evaluate(&state, along(1, 0.25 * dmax));
                assert!(rel(r.traction[1], m.strength * 0.25) < 1e-12);
                assert!(rel(r.tangent[1], m.strength / dmax) < 1e-12);
            }
        }
    }

    /// 5. Mode-I compression: linear contact, no damage, also after failure.
    #[test]
    fn compression_is_contact_without_damage() {
        for law in laws() {
            let kn = law.modes[0].stiffness;
            let virgin = CohesivePoint::default();
            for dn in [-1e-4, -1e-3, -0.1, -10.0] {
                let r = law.evaluate(&virgin, [dn, 0.0, 0.0]);
                assert!(rel(r.traction[0], kn * dn) < 1e-15);
                assert_eq!(r.tangent[0], kn);
                assert_eq!(r.state, virgin);
                assert_eq!(r.damage_index, 0.0);
                assert!(rel(law.stored_energy(&r.state, [dn, 0.0, 0.0]), 0.5 * kn * dn * dn) < 1e-15);
                assert_eq!(law.dissipated_energy(&r.state), 0.0);
            }
            // Compression with shear: shear unaffected (mode separated).
            let s = 0.5 * law.modes[1].delta1();
            let r = law.evaluate(&virgin, [-1e-3, s, -s]);
            assert!(rel(r.traction[1], law.modes[1].stiffness * s) < 1e-15);
            assert!(rel(r.traction[2], -law.modes[2].stiffness * s) < 1e-15);
            assert_eq!(r.state.max_separation[0], 0.0);
            // Damaged in mode I, then compressed.
            let m = law.modes[0];
            let dmax = m.delta2() + 0.5 * (m.delta3() - m.delta2());
            let damaged = law.evaluate(&virgin, [dmax, 0.0, 0.0]).state;
            let r = law.evaluate(&damaged, [-2e-3, 0.0, 0.0]);
            assert!(rel(r.traction[0], kn * -2e-3) < 1e-15);
            assert_eq!(r.tangent[0], kn);
            assert_eq!(r.state, damaged);
            // Failed: contact remains, tension and shear carry nothing.
            let failed = law.evaluate(&virgin, [2.0 * m.delta3(), 0.0, 0.0]).state;
            assert!(failed.failed);
            let r = law.evaluate(&failed, [-2e-3, 1e-3, 1e-3]);
            assert!(rel(r.traction[0], kn * -2e-3) < 1e-15);
            assert_eq!(r.tangent, [kn, 0.0, 0.0]);
            assert_eq!(r.traction[1..], [0.0, 0.0]);
            assert_eq!(r.state.max_separation[0], failed.max_separation[0]);
            assert!(rel(law.stored_energy(&r.state, [-2e-3, 1e-3, 1e-3]), 0.5 * kn * 4e-6) < 1e-15);
            let r = law.evaluate(&failed, [1e-4, 0.0, 0.0]);
            assert_eq!(r.traction, [0.0; 3]);
            assert_eq!(r.tangent, [0.0; 3]);
            // Failed by shear: compressive contact still acts.
            let failed_ii = law.evaluate(&virgin, [0.0, 2.0 * law.modes[1].delta3(), 0.0]).state;
            assert!(failed_ii.failed);
            let r = law.evaluate(&failed_ii, [-1e-3, 0.0, 0.0]);
            assert!(rel(r.traction[0], -kn * 1e-3) < 1e-15);
        }
    }

    /// 6. Tangent against central finite differences on every branch.
    #[test]
    fn tangent_matches_finite_differences() {
        let tri = triangular();
        let pla = plateau();
        let virgin = CohesivePoint::default();
        // (law, committed state, separation, label)
        let mut cases: Vec<(YangCoxLaw, CohesivePoint, [f64; 3], String)> = Vec::new();
        for (name, law) in [("tri", tri), ("plateau", pla)] {
            for mode in 0..3 {
                let m = law.modes[mode];
                let (d1, d2, d3) = (m.delta1(), m.delta2(), m.delta3());
                let soft = d2 + 0.5 * (d3 - d2);
                let signs: &[f64] = if mode == 0 { &[1.0] } else { &[1.0, -1.0] };
                for &sg in signs {
                    cases.push((
                        law,
                        virgin,
                        along(mode, sg * 0.5 * d1),
                        format!("{name} m{mode} rise {sg}"),
                    ));
                    cases.push((
                        law,
                        virgin,
                        along(mode, sg * soft),
                        format!("{name} m{mode} softening {sg}"),
                    ));
                    if m.plateau > 0.0 {
                        cases.push((
                            law,
                            virgin,
                            along(mode, sg * (d1 + 0.5 * m.plateau)),
                            format!("{name} m{mode} plateau {sg}"),
                        ));
                        let st = law.evaluate(&virgin, along(mode, d1 + 0.7 * m.plateau)).state;
                        cases.push((
                            law,
                            st,
                            along(mode, sg * 0.4 * d1),
                            format!("{name} m{mode} plateau secant {sg}"),
                        ));
                    }
                    let st = law.evaluate(&virgin, along(mode, soft)).state;
                    cases.push((
                        law,
                        st,
                        along(mode, sg * 0.5 * soft),
                        format!("{name} m{mode} secant {sg}"),
                    ));
                    let st = law.evaluate(&virgin, along(mode, 0.8 * d1)).state;
                    cases.push((
                        law,
                        st,
                        along(mode, sg * 0.4 * d1),
                        format!("{name} m{mode} elastic unload {sg}"),
                    ));
                }
            }
            let n = law.modes[0];
            let st = law
                .evaluate(&virgin, [n.delta2() + 0.5 * (n.delta3() - n.delta2()), 0.0, 0.0])
                .state;
            cases.push((
                law,
                virgin,
                [-0.5 * n.delta1(), 0.0, 0.0],
                format!("{name} compression"),
            ));
            cases.push((
                law,
                st,
                [-0.5 * n.delta1(), 0.0, 0.0],
                format!("{name} compression damaged"),
            ));
            let failed = law.evaluate(&virgin, [2.0 * n.delta3(), 0.0, 0.0]).state;
            cases.push((
                law,
                failed,
                [-0.5 * n.delta1(), 0.0, 0.0],
                format!("{name} compression failed"),
            ));
            // Mixed point: rise in I, softening in II (negative), rise in III.
            let s = law.modes[1];
            let mixed = [
                0.5 * n.delta1(),
                -(s.delta2() + 0.1 * (s.delta3() - s.delta2())),
                0.3 * s.delta1(),
            ];
            cases.push((law, virgin, mixed, format!("{name} mixed")));
        }
        for (law, committed, sep, label) in cases {
            let r = law.evaluate(&committed, sep);
            assert!(!r.state.failed || sep[0] < 0.0, "{label}: failed");
            for mode in 0..3 {
                let h = 1e-6 * law.modes[mode].delta1();
                let mut p = sep;
                let mut q = sep;
                p[mode] += h;
                q[mode] -= h;
                let rp = law.evaluate(&committed, p);
                let rq = law.evaluate(&committed, q);
                for j in 0..3 {
                    let fd = (rp.traction[j] - rq.traction[j]) / (2.0 * h);
                    let exact = if j == mode { r.tangent[mode] } else { 0.0 };
                    let tol = 1e-6 * exact.abs().max(1.0);
                    assert!(
                        (fd - exact).abs() <= tol,
                        "{label}: d t{j}/d sep{mode}: fd {fd} vs tangent {exact}"
                    );
                }
            }
        }
        // The branches were really exercised: softening tangents are negative, plateau zero.
        let m = tri.modes[0];
        let r = tri.evaluate(&virgin, [m.delta1() + 0.5 * (m.delta3() - m.delta1()), 0.0, 0.0]);
        assert!(r.tangent[0] < 0.0);
        let m = pla.modes[1];
        let r = pla.evaluate(&virgin, [0.0, -(m.delta1() + 0.5 * m.plateau), 0.0]);
        assert_eq!(r.tangent[1], 0.0);
        assert_eq!(r.traction[1], -m.strength);
    }

    /// 7. check() rejects inadmissible laws.
    #[test]
    fn check_rejects_bad_laws() {
        for (s, g) in [(SN, GIC), (TS, GIIC)] {
            let k_min = s * s / (2.0 * g);
            assert!(ModeLaw::triangular(s, g, 1.001 * k_min).check().is_ok());
            for k in [k_min, 0.999 * k_min, 0.5 * k_min] {
                match ModeLaw::triangular(s, g, k).check() {
                    Err(LawError::Inadmissible {
                        min_stiffness,
                        stiffness,
                        ..
                    }) => {
                        assert!(rel(min_stiffness, k_min) < 1e-12);
                        assert_eq!(stiffness, k);
                    }
                    other => panic!("K = {k}: expected Inadmissible, got {other:?}"),
                }
            }
        }
        let bad = |law: ModeLaw| law.check().unwrap_err();
        assert_eq!(
            bad(ModeLaw::triangular(-120.0, GIC, K)),
            LawError::NotPositive {
                quantity: "strength",
                value: -120.0
            }
        );
        assert_eq!(
            bad(ModeLaw::triangular(SN, -0.25, K)),
            LawError::NotPositive {
                quantity: "toughness",
                value: -0.25
            }
        );
        assert_eq!(
            bad(ModeLaw::triangular(SN, 0.0, K)),
            LawError::NotPositive {
                quantity: "toughness",
                value: 0.0
            }
        );
        assert_eq!(
            bad(ModeLaw::triangular(SN, GIC, 0.0)),
            LawError::NotPositive {
                quantity: "stiffness",
                value: 0.0
            }
        );
        assert!(matches!(
            bad(ModeLaw::triangular(f64::NAN, GIC, K)),
            LawError::NotFinite {
                quantity: "strength",
                ..
            }
        ));
        assert_eq!(
            bad(ModeLaw::trapezoidal(SN, GIC, K, -1e-4)),
            LawError::NegativePlateau { value: -1e-4 }
        );
        // Plateau too long for any stiffness.
        match bad(ModeLaw::trapezoidal(SN, GIC, K, GIC / SN)) {
            LawError::Inadmissible { min_stiffness, .. } => assert!(min_stiffness.is_infinite()),
            other => panic!("expected Inadmissible, got {other:?}"),
        }
        // Multi-mode check names the mode; messages name the quantity and value.
        let mut law = triangular();
        law.modes[2].toughness = -0.9;
        let e = law.check().unwrap_err();
        assert!(matches!(&e, LawError::InMode { mode: 2, .. }));
        let msg = e.to_string();
        assert!(
            msg.contains("mode III") && msg.contains("toughness") && msg.contains("-0.9"),
            "{msg}"
        );
        assert!(std::error::Error::source(&e).is_some());
        let msg = ModeLaw::triangular(SN, GIC, 1000.0).check().unwrap_err().to_string();
        assert!(
            msg.contains("delta3") && msg.contains("stiffness") && msg.contains("2.88e4"),
            "{msg}"
        );
        assert!(triangular().check().is_ok() && plateau().check().is_ok());
    }

    /// 8. Energy ledger along a pseudo-random mixed-mode load/unload path.
    #[test]
    fn energy_ledger_on_random_path() {
        for (seed, law) in laws().into_iter().enumerate() {
            let mut x: u64 = 0x9E37_79B9_7F4A_7C15 ^ seed as u64;
            let mut uniform = move || {
                x = x
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                (x >> 11) as f64 / (1u64 << 53) as f64
            };
            let (n, s) = (law.modes[0], law.modes[1]);
            let mut d = Driver::new(&law);
            let mut unloads = 0;
            // Amplitudes reach 5 % into softening in every mode: D stays below 1
            // (max 0.62 for the triangle, 0.94 for the plateau law).
            let top_n = n.delta2() + 0.05 * (n.delta3() - n.delta2());
            let top_s = s.delta2() + 0.05 * (s.delta3() - s.delta2());
            for _ in 0..60 {
                let target = [
                    -0.3 * n.delta1() + uniform().sqrt() * (top_n + 0.3 * n.delta1()),
                    (2.0 * uniform() - 1.0) * top_s,
                    (2.0 * uniform() - 1.0) * top_s,
                ];
                let before = d.state;
                d.ramp_with(target, 1000, |dr, r| {
                    assert!(!r.state.failed, "path failed; pick smaller amplitudes");
                    let err = (dr.work - dr.ledger()).abs();
                    assert!(
                        err <= 1e-4 * dr.max_work.max(1e-12),
                        "work {} vs stored + dissipated {}",
                        dr.work,
                        dr.ledger()
                    );
                });
                if (0..3).any(|i| d.state.max_separation[i] == before.max_separation[i]) {
                    unloads += 1;
                }
            }
            // The path went into softening in every mode and unloaded along the way.
            for i in 0..3 {
                assert!(
                    d.state.max_separation[i] > law.modes[i].delta2(),
                    "mode {i} not softened"
                );
            }
            assert!(law.dissipated_energy(&d.state) > 0.0);
            assert!(law.damage_index(&d.state) < 1.0);
            assert!(unloads > 10);
            let err = (d.work - d.ledger()).abs() / d.max_work;
            assert!(err < 1e-4, "final ledger error {err}");
        }
    }

    /// 8b. Energy ledger through failure: mode II into softening, then mode II unloads while
    /// mode III loads until D = 1 is crossed, then the point slides on in both modes. The work of
    /// the tractions (trapezoid, fine steps) equals stored + dissipated before, at and after
    /// failure; after failure nothing more is booked. One coarse evaluation that jumps far past
    /// failure books at most Γ (D = 1 at the crossing, equal mode II/III toughness), not Σ Γ_i.
    #[test]
    fn energy_ledger_through_failure() {
        for law in laws() {
            let s = law.modes[1];
            let mut d = Driver::new(&law);
            let soft = s.delta2() + 0.6 * (s.delta3() - s.delta2());
            d.ramp([0.0, soft, 0.0], 4000);
            assert!(!d.state.failed);
            // Unload mode II to half, load mode III: D crosses 1 on the way.
            let mut failed_at = None;
            d.ramp_with([0.0, 0.5 * soft, 0.9 * s.delta3()], 40_000, |dr, r| {
                if r.state.failed && failed_at.is_none() {
                    failed_at = Some(dr.work);
                }
            });
            assert!(d.state.failed, "the path must fail");
            let tol = 1e-4 * s.toughness;
            let ledger = law.dissipated_energy(&d.state) + law.stored_energy(&d.state, d.sep);
            assert!(
                (d.work - ledger).abs() <= tol,
                "at failure: work {} vs ledger {ledger}",
                d.work
            );
            // Mode II was unloaded at failure: less than Γ_II + Γ_III, and about Γ (D = 1).
            assert!(law.dissipated_energy(&d.state) <= s.toughness * (1.0 + 1e-9));
            let booked = law.dissipated_energy(&d.state);
            let frozen = d.state.max_separation;
            // Slide on in both modes, far past δ3: no traction, no work, nothing booked.
            d.ramp([0.0, -3.0 * s.delta3(), 2.5 * s.delta3()], 500);
            assert_eq!(law.dissipated_energy(&d.state), booked);
            assert_eq!(d.state.max_separation, frozen);
            assert!(
                (d.work - booked).abs() <= tol,
                "after failure: work {} vs {booked}",
                d.work
            );

            // One coarse evaluation from the softened mode-II state far into mode III.
            let mut c = Driver::new(&law);
            c.ramp([0.0, soft, 0.0], 4000);
            let r = law.evaluate(&c.state, [0.0, soft, 5.0 * s.delta3()]);
            assert!(r.state.failed);
            let e = law.dissipated_energy(&r.state);
            assert!(
                e <= s.toughness * (1.0 + 1e-9) && e > law.dissipated_energy(&c.state),
                "coarse step books {e} (Γ = {})",
                s.toughness
            );
            assert!((law.damage_index(&r.state) - 1.0).abs() <= 1e-9);
        }
    }

    #[test]
    fn virgin_zero_and_trait_object() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<YangCoxLaw>();
        let law = triangular();
        let l: &dyn CohesiveLaw = &law;
        let r = l.evaluate(&CohesivePoint::default(), [0.0; 3]);
        assert_eq!(r.traction, [0.0; 3]);
        assert_eq!(r.tangent, [K, K, K]);
        assert_eq!(r.state, CohesivePoint::default());
        assert_eq!(l.damage_index(&r.state), 0.0);
        assert_eq!(l.stored_energy(&r.state, [0.0; 3]), 0.0);
        assert_eq!(l.dissipated_energy(&r.state), 0.0);
        // The committed state is not modified by evaluate (pure).
        let c = CohesivePoint {
            max_separation: [1e-3, 0.0, 0.0],
            failed: false,
            ..Default::default()
        };
        let copy = c;
        let _ = l.evaluate(&c, [3e-3, 1e-3, 0.0]);
        assert_eq!(c, copy);
    }
}
