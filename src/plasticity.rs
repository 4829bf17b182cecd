//! Ramberg–Osgood in-plane shear plasticity (1-D, isotropic hardening).
//!
//! Units: stresses and moduli in MPa, strains dimensionless, energy densities
//! in MPa = mJ/mm³.
//!
//! # Model
//!
//! The monotonic Ramberg–Osgood curve of the in-plane shear response is
//!
//! ```text
//! γ = τ/G + α (τ0/G) (|τ|/τ0)^n sgn(τ)
//! ```
//!
//! The second term is read as the plastic shear strain γp. Hardening is
//! isotropic in the accumulated plastic strain κ = ∫|dγp|; the current yield
//! stress τy(κ) is the inverse of
//!
//! ```text
//! κ = α (τ0/G) (τy/τ0)^n      ⇔      τy(κ) = τ0 (κ G / (α τ0))^(1/n)
//! ```
//!
//! Unloading is elastic with slope G; reverse loading stays elastic until
//! |τ| = τy(κ) and is then plastic again (isotropic, not kinematic, hardening).
//!
//! The model has no elastic threshold (τy(0) = 0, dτy/dκ = ∞ at κ = 0), so the
//! return mapping is solved for the stress magnitude s rather than for κ:
//!
//! ```text
//! τtr = G (γ − γp_n)
//! elastic  iff  α (τ0/G) (|τtr|/τ0)^n ≤ κ_n          → τ = τtr, dτ/dγ = G
//! plastic: h(s) = α (τ0/G) (s/τ0)^n − κ_n − (|τtr| − s)/G = 0,  s ∈ (0, |τtr|]
//!          τ = s sgn(τtr),  Δκ = (|τtr| − s)/G,  γp = γp_n + Δκ sgn(τtr)
//!          dτ/dγ = 1/h'(s) = G / (1 + n α (s/τ0)^(n−1))
//! ```
//!
//! h is strictly increasing and convex on (0, ∞), so a Newton iteration
//! started to the right of the root converges monotonically; it is still
//! safeguarded by a bracket with bisection fallback and a bounded iteration
//! count.
//!
//! The plastic dissipation is an exact state function of κ for this model:
//!
//! ```text
//! Dp(κ) = ∫ τy dκ = n/(n+1) τy(κ) κ
//! ```
//!
//! and the stored (recoverable) shear energy density is ½ τ²/G.

use std::fmt;

/// Relative tolerance on the stress magnitude in the plastic return mapping.
const RETURN_MAP_RTOL: f64 = 1e-14;

/// Maximum number of safeguarded Newton / bisection iterations.
const RETURN_MAP_MAX_ITER: usize = 200;

/// Ramberg–Osgood parameters of the in-plane shear response.
///
/// Monotonic curve: γ = τ/G + α (τ0/G) (|τ|/τ0)^n sgn(τ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RambergOsgood {
    /// Elastic in-plane shear modulus G12 (MPa), must be > 0.
    pub g12: f64,
    /// Reference shear stress τ0 (MPa), must be > 0.
    pub tau0: f64,
    /// Dimensionless yield offset α, must be ≥ 0 (α = 0 is linear elastic).
    pub alpha: f64,
    /// Hardening exponent n, must be ≥ 1.
    pub n: f64,
}

impl RambergOsgood {
    /// E-glass/913 in-plane shear: G = 4340 MPa, τ0 = 30 MPa, α = 0.01, n = 6.8.
    pub const E_GLASS_913: RambergOsgood = RambergOsgood {
        g12: 4340.0,
        tau0: 30.0,
        alpha: 0.01,
        n: 6.8,
    };

    /// Coefficient a = α τ0 / G of the plastic term: γp = a (|τ|/τ0)^n.
    #[inline]
    fn plastic_coefficient(&self) -> f64 {
        self.alpha * self.tau0 / self.g12
    }

    /// Plastic strain magnitude on the monotonic curve at stress magnitude
    /// `s ≥ 0`: a (s/τ0)^n.
    #[inline]
    fn plastic_at(&self, s: f64) -> f64 {
        self.plastic_coefficient() * (s / self.tau0).powf(self.n)
    }

    /// Total shear strain on the monotonic curve at stress tau (signed).
    ///
    /// γ = τ/G + α (τ0/G) (|τ|/τ0)^n sgn(τ).
    pub fn strain_on_curve(&self, tau: f64) -> f64 {
        let plastic = self.plastic_at(tau.abs());
        let signed = if tau < 0.0 { -plastic } else { plastic };
        tau / self.g12 + signed
    }

    /// Yield stress after accumulated plastic strain kappa.
    ///
    /// τy(κ) = τ0 (κ G / (α τ0))^(1/n), the inverse of κ = α (τ0/G) (τy/τ0)^n.
    /// Returns 0 for κ ≤ 0 (Ramberg–Osgood has no elastic threshold). With
    /// α = 0 (linear elastic) no plastic strain can accumulate; any κ > 0 then
    /// maps to `f64::INFINITY`.
    pub fn yield_stress(&self, kappa: f64) -> f64 {
        if kappa.is_nan() || kappa <= 0.0 {
            return 0.0;
        }
        let a = self.plastic_coefficient();
        if a <= 0.0 {
            return f64::INFINITY;
        }
        self.tau0 * (kappa / a).powf(1.0 / self.n)
    }

    /// Dissipated energy density after accumulated plastic strain kappa.
    ///
    /// Dp(κ) = ∫₀^κ τy dκ' = n/(n+1) τy(κ) κ (MPa = mJ/mm³). Returns 0 for
    /// κ ≤ 0.
    pub fn dissipation(&self, kappa: f64) -> f64 {
        self.dissipation_of(&self.state(0.0, kappa))
    }

    /// [`RambergOsgood::dissipation`] of a state from its kept yield stress
    /// ([`ShearState::yield_stress`]): the same number, without a power.
    pub fn dissipation_of(&self, state: &ShearState) -> f64 {
        let kappa = state.accumulated;
        if kappa.is_nan() || kappa <= 0.0 {
            return 0.0;
        }
        self.n / (self.n + 1.0) * state.yield_stress * kappa
    }

    /// The state with plastic strain γp and accumulated plastic strain κ, its yield stress τy(κ)
    /// computed ([`ShearState::yield_stress`]).
    pub fn state(&self, plastic_strain: f64, accumulated: f64) -> ShearState {
        ShearState {
            plastic_strain,
            accumulated,
            yield_stress: self.yield_stress(accumulated),
        }
    }

    /// Stored (recoverable) elastic shear energy density ½ τ²/G (MPa).
    pub fn stored_energy(&self, tau: f64) -> f64 {
        0.5 * tau * tau / self.g12
    }

    /// Validates: g12 > 0, tau0 > 0, alpha >= 0, n >= 1; Err names the field, value and allowed range.
    ///
    /// All parameters must also be finite.
    pub fn check(&self) -> Result<(), PlasticityError> {
        fn bad(field: &'static str, value: f64, allowed: &'static str) -> PlasticityError {
            PlasticityError::InvalidParameter { field, value, allowed }
        }
        if !(self.g12.is_finite() && self.g12 > 0.0) {
            return Err(bad("g12", self.g12, "finite and > 0 MPa"));
        }
        if !(self.tau0.is_finite() && self.tau0 > 0.0) {
            return Err(bad("tau0", self.tau0, "finite and > 0 MPa"));
        }
        if !(self.alpha.is_finite() && self.alpha >= 0.0) {
            return Err(bad("alpha", self.alpha, "finite and >= 0"));
        }
        if !(self.n.is_finite() && self.n >= 1.0) {
            return Err(bad("n", self.n, "finite and >= 1"));
        }
        Ok(())
    }

    /// Return mapping from the committed state for total shear strain gamma. Pure, allocation free.
    ///
    /// Trial stress τtr = G (γ − γp_n). The step is elastic iff
    /// α (τ0/G) (|τtr|/τ0)^n ≤ κ_n, giving τ = τtr and tangent G with the
    /// state unchanged. Otherwise the stress magnitude s solves
    ///
    /// h(s) = α (τ0/G) (s/τ0)^n − κ_n − (|τtr| − s)/G = 0,  s ∈ [τy(κ_n), |τtr|],
    ///
    /// by safeguarded Newton (bisection fallback, relative tolerance 1e-14,
    /// bounded iterations, one `powf` per iterate shared by h and h′); then
    /// τ = s sgn(τtr), Δκ = (|τtr| − s)/G, γp = γp_n + Δκ sgn(τtr), κ = κ_n + Δκ,
    /// and the consistent tangent is dτ/dγ = 1/h'(s) = G / (1 + n α (s/τ0)^(n−1)),
    /// with h′ of the last Newton iterate (within ~1e-13 of h′ at the returned s).
    ///
    /// With α = 0 every step is elastic: τ = G (γ − γp_n), tangent G.
    /// Parameters are assumed valid (see [`RambergOsgood::check`]).
    pub fn return_map(&self, committed: &ShearState, gamma: f64) -> ShearResponse {
        self.return_map_with(committed, gamma, true)
    }

    /// [`RambergOsgood::return_map`]; `fast` false evaluates every power of the plain algorithm:
    /// the elastic test's a (|τtr|/τ0)^n and τy(rhs) for the Newton start. `fast` decides both
    /// comparisons without them where the committed yield stress settles them with a margin
    /// (the unit test checks the same bits either way).
    #[inline]
    fn return_map_with(&self, committed: &ShearState, gamma: f64, fast: bool) -> ShearResponse {
        let g = self.g12;
        let kappa_n = committed.accumulated;
        let tau_tr = g * (gamma - committed.plastic_strain);
        let s_tr = tau_tr.abs();
        let elastic = ShearResponse {
            stress: tau_tr,
            tangent: g,
            state: *committed,
        };

        // Elastic test: a (|τtr|/τ0)^n ≤ κ_n. The committed yield stress y = τy(κ_n) (computed
        // by the same power formula, so a (y/τ0)^n = κ_n to a few ulps) settles it without a
        // power when r = |τtr|/y is off 1 by more than 1e-11 (r^n ≤ r for r ≤ 1 and ≥ r for
        // r ≥ 1, n ≥ 1). `plastic_tr` is a (|τtr|/τ0)^n when it was computed.
        let y = committed.yield_stress;
        let decided = fast && y > 0.0 && kappa_n > 0.0;
        let mut plastic_tr = None;
        if decided && s_tr <= y * (1.0 - 1e-11) {
            return elastic;
        }
        if !(decided && s_tr >= y * (1.0 + 1e-11)) {
            // NaN trial stresses fall through as "elastic" and propagate NaN without iterating.
            let p = self.plastic_at(s_tr);
            let f_tr = p - kappa_n;
            if f_tr.is_nan() || f_tr <= 0.0 {
                return elastic;
            }
            plastic_tr = Some(p);
        }

        let a = self.plastic_coefficient();
        let n = self.n;
        let tau0 = self.tau0;
        // h(s) = a (s/τ0)^n + s/G − rhs. One power per iterate: with x = s/τ0 and p = x^(n−1),
        // h = a p x + s/G − rhs and h′ = (1 + n α p)/G.
        let rhs = kappa_n + s_tr / g;
        let h_dh = |s: f64| {
            let x = s / tau0;
            let p = x.powf(n - 1.0);
            (a * p * x + s / g - rhs, (1.0 + n * self.alpha * p) / g)
        };

        // Bracket [0, |τtr|]: h(0) = −rhs < 0, h(|τtr|) = f_tr > 0. Start to the right of the
        // root: τy(rhs) ≥ s since a (s/τ0)^n ≤ rhs, and h(τy(rhs)) = τy(rhs)/G > 0. h is convex,
        // so Newton from the right decreases monotonically onto the root (the bisection fallback
        // only guards against rounding).
        let mut lo = 0.0_f64;
        let mut hi = s_tr;
        // τy(rhs) ≥ |τtr| exactly when a (|τtr|/τ0)^n ≤ rhs, i.e. f_tr ≤ |τtr|/G: the start is
        // then |τtr| and its power is not needed (97 % of the plastic calls in the DNT). The
        // margin of 1e-12, far above the few ulps of either power, keeps the comparison the one
        // the computed τy(rhs) would make, so the iterates are the same bits. Without
        // a (|τtr|/τ0)^n, its bound κ_n r^⌈n⌉ (r = |τtr|/y ≥ 1) decides when it is far enough
        // below rhs; else the power is computed.
        let start_skipped = fast
            && match plastic_tr {
                Some(p) => p <= (1.0 - 1e-12) * rhs,
                None => {
                    let r = s_tr / y;
                    kappa_n * r.powi(n.ceil() as i32) * (1.0 + 1e-10) <= (1.0 - 1e-12) * rhs
                        || self.plastic_at(s_tr) <= (1.0 - 1e-12) * rhs
                }
            };
        let mut s = if start_skipped {
            s_tr
        } else {
            self.yield_stress(rhs).min(s_tr)
        };
        if !(s > lo && s <= hi) {
            s = hi;
        }
        // h′ at the last evaluated iterate: the tangent. The last step is below 1e-14 s, so this
        // is h′ at the returned s to ~1e-13 relative.
        let mut dh_last = 1.0 / g;
        for _ in 0..RETURN_MAP_MAX_ITER {
            let (hs, dhs) = h_dh(s);
            dh_last = dhs;
            if hs == 0.0 {
                break;
            }
            if hs > 0.0 {
                hi = s;
            } else {
                lo = s;
            }
            let newton = s - hs / dhs;
            let next = if newton.is_finite() && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            let step = (next - s).abs();
            s = next;
            if step <= RETURN_MAP_RTOL * s || hi - lo <= RETURN_MAP_RTOL * hi {
                break;
            }
        }

        let sign = if tau_tr < 0.0 { -1.0 } else { 1.0 };
        let d_kappa = ((s_tr - s) / g).max(0.0);
        ShearResponse {
            stress: sign * s,
            tangent: 1.0 / dh_last,
            state: self.state(committed.plastic_strain + sign * d_kappa, kappa_n + d_kappa),
        }
    }
}

/// Errors of the plasticity module.
#[derive(Clone, Debug, PartialEq)]
pub enum PlasticityError {
    /// A Ramberg–Osgood parameter is outside its allowed range.
    InvalidParameter {
        /// Name of the offending field (`g12`, `tau0`, `alpha` or `n`).
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// Human-readable allowed range.
        allowed: &'static str,
    },
}

impl fmt::Display for PlasticityError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlasticityError::InvalidParameter { field, value, allowed } => write!(
                f,
                "invalid Ramberg-Osgood parameter `{field}` = {value}: must be {allowed}"
            ),
        }
    }
}

impl std::error::Error for PlasticityError {}

/// Committed or trial state (plain data, Copy, Default = virgin).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShearState {
    /// Signed plastic shear strain γp.
    pub plastic_strain: f64,
    /// Accumulated plastic shear strain κ = ∫|dγp| ≥ 0 (hardening variable).
    pub accumulated: f64,
    /// Yield stress τy(κ) (MPa), [`RambergOsgood::yield_stress`] of `accumulated`, kept with the
    /// state by the return map so that its elastic test and the dissipation need no power. A
    /// state made by hand must set it so ([`RambergOsgood::state`]); 0 with κ > 0 makes the return
    /// map compute the power instead.
    pub yield_stress: f64,
}

/// Result of a return mapping: stress, consistent tangent and updated state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ShearResponse {
    /// Shear stress τ (MPa).
    pub stress: f64,
    /// Consistent (algorithmic) tangent dτ/dγ (MPa).
    pub tangent: f64,
    /// Updated (trial) state; commit it to accept the step.
    pub state: ShearState,
}

// Tests for the Ramberg–Osgood shear plasticity (DESIGN.md §3.4 material law,
// §7.7 verification). Reference: monotonic RO curve
// γ = τ/G + α(τ0/G)(|τ|/τ0)^n sgn τ for E-glass/913 (G = 4340 MPa, τ0 = 30 MPa,
// α = 0.01, n = 6.8), which gives γ = 0.0138, 0.0215, 0.0381, 0.0729 at
// τ = 50, 60, 70, 80 MPa. Tolerances: 0.5 % on the tabulated stresses (3-digit
// strains), 1e-10 relative for points on the curve (return-map solve is 1e-14),
// 1e-12 relative for elastic slopes, 1e-6 relative for tangent vs central
// finite differences, 1e-5 relative for the work/energy balance (trapezoid).
#[cfg(test)]
mod tests {
    use super::*;

    const M: RambergOsgood = RambergOsgood::E_GLASS_913;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    /// Drives γ from the given state to `gamma_end` in `steps` uniform steps,
    /// committing each; returns the (γ, response) history including the start.
    fn drive(
        m: &RambergOsgood,
        start: ShearState,
        gamma_start: f64,
        gamma_end: f64,
        steps: usize,
    ) -> Vec<(f64, ShearResponse)> {
        let mut state = start;
        let mut out = Vec::with_capacity(steps + 1);
        out.push((gamma_start, m.return_map(&state, gamma_start)));
        for i in 1..=steps {
            let g = gamma_start + (gamma_end - gamma_start) * i as f64 / steps as f64;
            let r = m.return_map(&state, g);
            state = r.state;
            out.push((g, r));
        }
        out
    }

    /// Stress at strain `gc` on a monotonic path: map from the committed
    /// state of the last step below `gc`.
    fn stress_at(m: &RambergOsgood, hist: &[(f64, ShearResponse)], gc: f64) -> f64 {
        let i = hist.iter().rposition(|(g, _)| *g <= gc).unwrap();
        m.return_map(&hist[i].1.state, gc).stress
    }

    #[test]
    fn parameters_valid_and_curve_values() {
        assert!(M.check().is_ok());
        for (tau, gam) in [(50.0, 0.0138), (60.0, 0.0215), (70.0, 0.0381), (80.0, 0.0729)] {
            let g = M.strain_on_curve(tau);
            assert!((g - gam).abs() < 0.5e-4, "tau {tau}: gamma {g} vs {gam}");
            assert!(rel(M.strain_on_curve(-tau), -g) < 1e-15);
        }
    }

    #[test]
    fn monotonic_loading_follows_curve() {
        let checks = [(0.0138, 50.0), (0.0215, 60.0), (0.0381, 70.0), (0.0729, 80.0)];
        let mut measured = Vec::new();
        for steps in [10usize, 2000] {
            let hist = drive(&M, ShearState::default(), 0.0, 0.08, steps);
            for (g, r) in &hist {
                let on_curve = M.strain_on_curve(r.stress);
                assert!(
                    (on_curve - g).abs() <= 1e-10 * g.abs().max(1e-12),
                    "steps {steps}: gamma {g}, curve {on_curve}"
                );
                // Monotonic: plastic strain equals accumulated.
                assert!(rel(r.state.plastic_strain, r.state.accumulated) < 1e-12 || *g == 0.0);
            }
            let mut row = Vec::new();
            for (gc, tau_ref) in checks {
                let tau = stress_at(&M, &hist, gc);
                assert!(rel(tau, tau_ref) < 5e-3, "steps {steps}: tau({gc}) = {tau}");
                row.push(tau);
            }
            measured.push(row);
            println!("steps {steps}: tau at check strains = {:?}", measured.last().unwrap());
        }
        // Step-size independence.
        for (a, b) in measured[0].iter().zip(&measured[1]) {
            assert!(rel(*a, *b) < 1e-10, "{a} vs {b}");
        }
        let end10 = drive(&M, ShearState::default(), 0.0, 0.08, 10);
        let end2000 = drive(&M, ShearState::default(), 0.0, 0.08, 2000);
        let (a, b) = (end10.last().unwrap().1, end2000.last().unwrap().1);
        assert!(rel(a.stress, b.stress) < 1e-10);
        assert!(rel(a.state.accumulated, b.state.accumulated) < 1e-10);
    }

    #[test]
    fn unloading_elastic_and_reloading_rejoins_curve() {
        let g70 = M.strain_on_curve(70.0);
        let hist = drive(&M, ShearState::default(), 0.0, g70, 200);
        let top = hist.last().unwrap().1;
        assert!(rel(top.stress, 70.0) < 1e-10);
        let committed = top.state;

        // Unload in steps: elastic, slope G exactly, state unchanged.
        let mut state = committed;
        let mut prev = (g70, top.stress);
        for i in 1..=20 {
            let g = g70 - 0.0005 * i as f64;
            let r = M.return_map(&state, g);
            assert_eq!(r.tangent, M.g12);
            assert_eq!(r.state, committed);
            let slope = (prev.1 - r.stress) / (prev.0 - g);
            assert!(rel(slope, M.g12) < 1e-9, "slope {slope}");
            assert!(rel(r.stress, M.g12 * (g - committed.plastic_strain)) < 1e-15);
            state = r.state;
            prev = (g, r.stress);
        }
        assert!(prev.1 > 0.0 && prev.1 < 70.0);

        // Reload: elastic back to the same point (τ = 70) ...
        let back = M.return_map(&state, g70);
        assert!(rel(back.stress, 70.0) < 1e-10);
        assert!(rel(back.state.accumulated, committed.accumulated) < 1e-12);
        let just_below = M.return_map(&state, g70 - 1e-6);
        assert_eq!(just_below.tangent, M.g12);
        // ... then continues on the monotonic curve.
        let hist2 = drive(&M, back.state, g70, 0.08, 50);
        for (g, r) in hist2.iter().skip(1) {
            assert!(r.tangent < M.g12);
            assert!((M.strain_on_curve(r.stress) - g).abs() <= 1e-10 * g);
        }
        let virgin = drive(&M, ShearState::default(), 0.0, 0.08, 7).last().unwrap().1;
        assert!(rel(hist2.last().unwrap().1.stress, virgin.stress) < 1e-10);
    }

    #[test]
    fn reverse_loading_isotropic_hardening() {
        let g70 = M.strain_on_curve(70.0);
        let top = M.return_map(&ShearState::default(), g70);
        let c = top.state;
        let ty = M.yield_stress(c.accumulated);
        assert!(rel(ty, 70.0) < 1e-10, "tau_y {ty}");

        // Strain at which the elastic reverse stress reaches −τy.
        let g_rev = c.plastic_strain - ty / M.g12;
        // Just before: elastic.
        let e = M.return_map(&c, g_rev + 0.001 * ty / M.g12);
        assert_eq!(e.state, c);
        assert_eq!(e.tangent, M.g12);
        assert!(e.stress < 0.0 && e.stress > -ty);
        // Whole elastic range from +τy to −τy (isotropic: width 2 τy).
        for i in 0..=100 {
            let g = c.plastic_strain + (0.999 * ty / M.g12) * (1.0 - 2.0 * i as f64 / 100.0);
            let r = M.return_map(&c, g);
            assert_eq!(r.state, c, "i = {i}");
        }
        // Just beyond: plastic, |τ| = τy(κ_new) > τy(κ_n).
        let p = M.return_map(&c, g_rev - 0.001 * ty / M.g12);
        assert!(p.state.accumulated > c.accumulated);
        assert!(p.state.plastic_strain < c.plastic_strain);
        assert!(p.tangent < M.g12);
        assert!(p.stress < -ty);
        assert!(rel(-p.stress, M.yield_stress(p.state.accumulated)) < 1e-10);

        // Continue in reverse in steps: each step plastic with |τ| = τy(κ),
        // γp decreasing, κ increasing by |Δγp|.
        let hist = drive(&M, c, g_rev, -0.05, 100);
        let mut prev = c;
        for (_, r) in hist.iter().skip(1) {
            let s = r.state;
            assert!(s.accumulated > prev.accumulated);
            let dk = s.accumulated - prev.accumulated;
            let dgp = prev.plastic_strain - s.plastic_strain;
            assert!(rel(dgp, dk) < 1e-9);
            assert!(rel(-r.stress, M.yield_stress(s.accumulated)) < 1e-10);
            prev = s;
        }
        // Step-size independence of the reverse branch.
        let coarse = drive(&M, c, g_rev, -0.05, 3).last().unwrap().1;
        let fine = hist.last().unwrap().1;
        assert!(rel(coarse.stress, fine.stress) < 1e-10);
        assert!(rel(coarse.state.accumulated, fine.state.accumulated) < 1e-10);
    }

    /// The bracket [lo, hi] of a sign change of an increasing `f` (f(lo) ≤ 0 < f(hi)) after 200
    /// bisections: to the last bit.
    fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> (f64, f64) {
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if f(mid) > 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        (lo, hi)
    }

    /// The return map against the root of h(s) = α (τ0/G)(s/τ0)^n − κ_n − (|τtr| − s)/G found by
    /// 200 bisections on [0, |τtr|] (to the last bit), over mild plasticity (a return of a few
    /// per cent of |τtr|) and strong plasticity (large strain steps from a hardened state), and
    /// over an n that is an integer: the stress to 1e-13
    /// relative, the tangent to 1e-11 relative of G / (1 + n α (s/τ0)^(n−1)) at that root, the
    /// plastic increment to 1e-13 of |τtr|/G.
    #[test]
    fn return_map_solves_the_consistency_condition() {
        let models = [M, RambergOsgood { n: 3.0, ..M }];
        let mut checked = 0;
        for m in models {
            let a = m.alpha * m.tau0 / m.g12;
            for kappa in [0.0, 1e-6, 1e-4, 3e-3] {
                let committed = m.state(kappa, kappa);
                for dg in [1e-5, 1e-4, 1e-3, 3e-3, 1e-2, 5e-2, 0.2] {
                    let gamma = kappa + m.yield_stress(kappa) / m.g12 + dg;
                    let r = m.return_map(&committed, gamma);
                    let s_tr = m.g12 * (gamma - kappa);
                    let h = |s: f64| a * (s / m.tau0).powf(m.n) - kappa - (s_tr - s) / m.g12;
                    let (lo, hi) = bisect(h, 0.0, s_tr);
                    let root = 0.5 * (lo + hi);
                    assert!(
                        rel(r.stress, root) < 1e-13,
                        "n {} κ {kappa} dγ {dg}: {} vs {root}",
                        m.n,
                        r.stress
                    );
                    let tangent = m.g12 / (1.0 + m.n * m.alpha * (root / m.tau0).powf(m.n - 1.0));
                    assert!(rel(r.tangent, tangent) < 1e-11, "n {} κ {kappa} dγ {dg}: tangent", m.n);
                    // Δκ = (|τtr| − s)/G: a difference of the two stresses, to 1e-13 of |τtr|.
                    let d_kappa = r.state.accumulated - kappa;
                    assert!(
                        (d_kappa * m.g12 - (s_tr - root)).abs() < 1e-13 * s_tr,
                        "n {} κ {kappa} dγ {dg}: Δκ",
                        m.n
                    );
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 56);
    }

    /// Reference: the plain return map, which computes the elastic test's power and τy(rhs) for
    /// its Newton start every time. The fast one, which settles both comparisons from the kept
    /// yield stress where a margin allows, must give the same bits (stress, tangent, state, and
    /// the dissipation from the kept yield stress) — over committed states from virgin to
    /// strongly hardened (made by [`RambergOsgood::state`] and by chains of return maps), strain
    /// steps from tiny (the DNT's near-elastic points) to large in both directions, trial
    /// stresses within ±2e-11 of the yield stress (across the 1e-11 margins of the elastic
    /// test), and steps around the switch a (|τtr|/τ0)^n = rhs of the Newton start.
    #[test]
    fn fast_return_map_keeps_the_bits() {
        let mut checked = 0;
        for m in [M, RambergOsgood { n: 3.0, ..M }] {
            let a = m.alpha * m.tau0 / m.g12;
            let mut states: Vec<ShearState> = [0.0, 1e-12, 1e-9, 1e-6, 1e-4, 3e-3, 2e-2]
                .iter()
                .map(|&k| m.state(0.3 * k, k))
                .collect();
            // States reached by return maps: loading, then unloading into reverse plasticity.
            let mut st = ShearState::default();
            for g in [2e-3, 5e-3, 1.2e-2, 3e-2, -1e-2, -4e-2] {
                st = m.return_map(&st, g).state;
                states.push(st);
            }
            for committed in states {
                let kappa = committed.accumulated;
                let y = committed.yield_stress;
                let base = committed.plastic_strain + y / m.g12;
                let mut strains: Vec<f64> = (0..60).map(|i| base + 1e-9 * 1.4_f64.powi(i)).collect();
                for k in -40..=40 {
                    let s_tr = y * (1.0 + k as f64 * 5e-13);
                    strains.push(committed.plastic_strain + s_tr / m.g12);
                }
                strains.extend([committed.plastic_strain + 0.5 * y / m.g12, committed.plastic_strain]);
                // |τtr| where a (|τtr|/τ0)^n = κ + |τtr|/G, by bisection, and steps around it.
                let f = |s: f64| a * (s / m.tau0).powf(m.n) - kappa - s / m.g12;
                let (lo, _) = bisect(f, y.max(1e-9), 1e4);
                for k in -20..=20 {
                    strains.push(committed.plastic_strain + lo * (1.0 + k as f64 * 1e-14) / m.g12);
                }
                for gamma0 in strains {
                    for sign in [1.0, -1.0] {
                        // Mirrored about the plastic strain: the same |τtr| of the other sign.
                        let gamma = if sign > 0.0 {
                            gamma0
                        } else {
                            2.0 * committed.plastic_strain - gamma0
                        };
                        let fast = m.return_map_with(&committed, gamma, true);
                        let plain = m.return_map_with(&committed, gamma, false);
                        let at = format!("n {} κ {kappa} γ {gamma}", m.n);
                        assert_eq!(fast.stress.to_bits(), plain.stress.to_bits(), "{at}");
                        assert_eq!(fast.tangent.to_bits(), plain.tangent.to_bits(), "{at}");
                        assert_eq!(fast.state, plain.state, "{at}");
                        let d = m.dissipation(fast.state.accumulated);
                        assert_eq!(m.dissipation_of(&fast.state).to_bits(), d.to_bits(), "{at}");
                        checked += 1;
                    }
                }
            }
        }
        assert_eq!(checked, 2 * 13 * 184 * 2);
    }

    #[test]
    fn consistent_tangent_matches_finite_differences() {
        let g70 = M.strain_on_curve(70.0);
        let c = M.return_map(&ShearState::default(), g70).state;
        let ty = M.yield_stress(c.accumulated);
        let g_rev = c.plastic_strain - ty / M.g12;
        let h = 1e-7;
        let cases: [(ShearState, f64, bool); 7] = [
            (ShearState::default(), 0.005, true),
            (ShearState::default(), 0.05, true),
            (ShearState::default(), -0.02, true),
            (c, g70 - 0.004, false),   // elastic unloading branch
            (c, g70 + 0.004, true),    // forward plastic branch
            (c, g_rev + 0.002, false), // elastic, negative stress
            (c, g_rev - 0.004, true),  // reverse plastic branch
        ];
        for (st, g, plastic) in cases {
            let r = M.return_map(&st, g);
            assert_eq!(r.state != st, plastic, "branch at gamma {g}");
            let fd = (M.return_map(&st, g + h).stress - M.return_map(&st, g - h).stress) / (2.0 * h);
            assert!(rel(r.tangent, fd) < 1e-6, "gamma {g}: tangent {} vs fd {fd}", r.tangent);
        }
    }

    #[test]
    fn dissipation_balances_work() {
        let steps = 20000;
        let hist = drive(&M, ShearState::default(), 0.0, 0.08, steps);
        let mut work = 0.0;
        for w in hist.windows(2) {
            work += 0.5 * (w[0].1.stress + w[1].1.stress) * (w[1].0 - w[0].0);
        }
        let last = hist.last().unwrap().1;
        let energy = M.stored_energy(last.stress) + M.dissipation(last.state.accumulated);
        println!("work {work}, stored + dissipated {energy}");
        assert!(rel(work, energy) < 1e-5, "work {work} vs {energy}");
        assert!(M.dissipation(0.0) == 0.0);
    }

    #[test]
    fn check_rejects_bad_parameters() {
        let cases = [
            (RambergOsgood { tau0: 0.0, ..M }, "tau0"),
            (RambergOsgood { tau0: -1.0, ..M }, "tau0"),
            (RambergOsgood { alpha: -0.01, ..M }, "alpha"),
            (RambergOsgood { n: 0.5, ..M }, "n"),
            (RambergOsgood { g12: 0.0, ..M }, "g12"),
            (RambergOsgood { g12: f64::NAN, ..M }, "g12"),
        ];
        for (m, field) in cases {
            let err = m.check().unwrap_err();
            let PlasticityError::InvalidParameter { field: f, .. } = &err;
            assert_eq!(*f, field);
            let msg = err.to_string();
            assert!(msg.contains(&format!("`{field}`")), "{msg}");
            assert!(msg.contains("must be"), "{msg}");
            let _: &dyn std::error::Error = &err;
        }
        let msg = RambergOsgood { n: 0.5, ..M }.check().unwrap_err().to_string();
        assert!(msg.contains("0.5") && msg.contains(">= 1"), "{msg}");
        assert!(RambergOsgood {
            alpha: 0.0,
            n: 1.0,
            ..M
        }
        .check()
        .is_ok());
    }

    #[test]
    fn alpha_zero_is_linear_elastic() {
        let m = RambergOsgood { alpha: 0.0, ..M };
        assert!(m.check().is_ok());
        let mut state = ShearState::default();
        for i in -50..=50 {
            let g = 0.002 * i as f64;
            let r = m.return_map(&state, g);
            assert_eq!(r.stress, m.g12 * g);
            assert_eq!(r.tangent, m.g12);
            assert_eq!(r.state, ShearState::default());
            state = r.state;
        }
        assert_eq!(m.strain_on_curve(80.0), 80.0 / m.g12);
        assert_eq!(m.yield_stress(0.0), 0.0);
        assert_eq!(m.dissipation(0.0), 0.0);
    }
}
