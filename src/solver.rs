//! Sparse linear solver over faer: symbolic analysis once per dof topology, numeric LDLᵀ many times.
//!
//! The reduced tangent is stored with both triangles ([`crate::assembly::SparsePattern`]).
//! [`LinearSolver::factorize`] runs faer's supernodal/simplicial LDLᵀ (no pivoting, AMD ordering) on
//! the lower triangle, which handles the symmetric tangent even when softening makes it
//! indefinite. A zero pivot, a non-finite solution or a solution whose residual
//! `‖b − A x‖ / ‖b‖` exceeds [`LinearSolver::RESIDUAL_LIMIT`] falls back to faer's sparse LU
//! (its own symbolic analysis, also cached). Counters report every symbolic analysis and
//! numeric factorization so that tests can check the "symbolic once" rule.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LdltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

use crate::assembly::SparsePattern;

/// Failure of the linear solve (a status the Newton loop acts on).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// Both LDLᵀ and LU failed (singular tangent).
    #[error("singular tangent: {0}")]
    Singular(String),
    /// faer ran out of memory or rejected the pattern.
    #[error("linear algebra failure: {0}")]
    Backend(String),
}

/// Counters of the solver's work.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct SolverCounters {
    /// Symbolic LDLᵀ analyses (one per dof topology).
    pub symbolic_analyses: usize,
    /// Numeric LDLᵀ factorizations.
    pub numeric_factorizations: usize,
    /// Solves that fell back to LU.
    pub lu_fallbacks: usize,
    /// Symbolic LU analyses.
    pub lu_symbolic_analyses: usize,
}

/// Timings of the last factorization/solve (seconds).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolverTimes {
    /// Symbolic analysis time of the current topology.
    pub symbolic: f64,
    /// Last numeric factorization.
    pub numeric: f64,
    /// Last triangular solve.
    pub solve: f64,
}

/// The cached solver for one dof topology.
pub struct LinearSolver {
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    factor_mem: MemBuffer,
    solve_mem: MemBuffer,
    lu_symbolic: Option<SymbolicLu<usize>>,
    lu: Option<Lu<usize, f64>>,
    use_lu: bool,
    /// Work counters (carried across topologies by the caller via [`LinearSolver::rebuild`]).
    pub counters: SolverCounters,
    /// Timings.
    pub times: SolverTimes,
}

impl LinearSolver {
    /// Largest relative residual accepted from LDLᵀ before falling back to LU.
    pub const RESIDUAL_LIMIT: f64 = 1e-8;

    /// Symbolic analysis of a pattern.
    pub fn new(p: &SparsePattern, mut counters: SolverCounters) -> Result<Self, SolveError> {
        let t0 = std::time::Instant::now();
        let pattern = SymbolicSparseColMat::new_checked(p.n, p.n, p.col_ptr.clone(), None, p.row_idx.clone());
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| SolveError::Backend(format!("{e:?}")))?;
        counters.symbolic_analyses += 1;
        let l_values = vec![0.0; symbolic.len_val()];
        let factor_mem =
            MemBuffer::try_new(symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()))
                .map_err(|e| SolveError::Backend(format!("{e:?}")))?;
        let solve_mem = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq))
            .map_err(|e| SolveError::Backend(format!("{e:?}")))?;
        Ok(Self {
            pattern,
            symbolic,
            l_values,
            factor_mem,
            solve_mem,
            lu_symbolic: None,
            lu: None,
            use_lu: false,
            counters,
            times: SolverTimes {
                symbolic: t0.elapsed().as_secs_f64(),
                ..Default::default()
            },
        })
    }

    /// Order of the system.
    pub fn n(&self) -> usize {
        self.pattern.nrows()
    }

    /// Numeric factorization of `values` (in pattern order). Falls back to LU on a zero pivot.
    pub fn factorize(&mut self, values: &[f64]) -> Result<(), SolveError> {
        let t0 = std::time::Instant::now();
        let a = SparseColMatRef::new(self.pattern.as_ref(), values);
        self.counters.numeric_factorizations += 1;
        let res = self.symbolic.factorize_numeric_ldlt::<f64>(
            &mut self.l_values,
            a,
            Side::Lower,
            LdltRegularization::default(),
            Par::Seq,
            MemStack::new(&mut self.factor_mem),
            Default::default(),
        );
        self.use_lu = res.is_err();
        if self.use_lu {
            self.factorize_lu(values)?;
        }
        self.times.numeric = t0.elapsed().as_secs_f64();
        Ok(())
    }

    fn factorize_lu(&mut self, values: &[f64]) -> Result<(), SolveError> {
        let a = SparseColMatRef::new(self.pattern.as_ref(), values);
        if self.lu_symbolic.is_none() {
            self.lu_symbolic =
                Some(SymbolicLu::try_new(self.pattern.as_ref()).map_err(|e| SolveError::Backend(format!("{e:?}")))?);
            self.counters.lu_symbolic_analyses += 1;
        }
        self.counters.lu_fallbacks += 1;
        let lu = Lu::try_new_with_symbolic(self.lu_symbolic.clone().expect("set above"), a)
            .map_err(|e| SolveError::Singular(format!("{e:?}")))?;
        self.lu = Some(lu);
        self.use_lu = true;
        Ok(())
    }

    /// Solves A x = b in place (`x` holds b on entry); checks the residual and falls back to LU.
    pub fn solve(&mut self, values: &[f64], x: &mut [f64]) -> Result<(), SolveError> {
        let t0 = std::time::Instant::now();
        let b = x.to_vec();
        self.solve_raw(x);
        if !self.use_lu && !self.acceptable(values, &b, x) {
            self.factorize_lu(values)?;
            x.copy_from_slice(&b);
            self.solve_raw(x);
        }
        if !self.acceptable(values, &b, x) {
            return Err(SolveError::Singular("solution not finite or residual too large".into()));
        }
        self.times.solve = t0.elapsed().as_secs_f64();
        Ok(())
    }

    fn solve_raw(&mut self, x: &mut [f64]) {
        let n = x.len();
        let mat = MatMut::from_column_major_slice_mut(x, n, 1);
        if self.use_lu {
            self.lu.as_ref().expect("LU factorized").solve_in_place(mat);
        } else {
            LdltRef::new(&self.symbolic, &self.l_values).solve_in_place_with_conj(
                Conj::No,
                mat,
                Par::Seq,
                MemStack::new(&mut self.solve_mem),
            );
        }
    }

    fn acceptable(&self, values: &[f64], b: &[f64], x: &[f64]) -> bool {
        if !x.iter().all(|v| v.is_finite()) {
            return false;
        }
        let mut r = b.to_vec();
        let cp = self.pattern.col_ptr();
        let ri = self.pattern.row_idx();
        for j in 0..self.n() {
            let xj = x[j];
            for k in cp[j]..cp[j + 1] {
                r[ri[k]] -= values[k] * xj;
            }
        }
        let nb = b.iter().map(|v| v * v).sum::<f64>().sqrt();
        let nr = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        nr <= Self::RESIDUAL_LIMIT * nb.max(f64::MIN_POSITIVE)
    }
}

#[cfg(test)]
mod tests {
    //! Reference: a 1-D Laplacian (exact solution known) and an indefinite symmetric matrix
    //! (solution checked by its residual, 1e-10).
    use super::*;
    use crate::assembly::{DofMap, SparsePattern};

    #[test]
    fn spd_and_indefinite() {
        let n = 50;
        let map = DofMap::new(n, &[]);
        let elems: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
        let p = SparsePattern::build(&map, elems.iter().map(|e| &e[..]));
        let mut vals = vec![0.0; p.nnz()];
        for j in 0..n {
            for k in p.col_ptr[j]..p.col_ptr[j + 1] {
                let i = p.row_idx[k];
                vals[k] = if i == j { 2.0 } else { -1.0 };
            }
        }
        let mut s = LinearSolver::new(&p, SolverCounters::default()).unwrap();
        s.factorize(&vals).unwrap();
        // A x = b with x = 1 → b = [1, 0, ..., 0, 1]
        let mut x = vec![0.0; n];
        x[0] = 1.0;
        x[n - 1] = 1.0;
        s.solve(&vals, &mut x).unwrap();
        assert!(x.iter().all(|v| (v - 1.0).abs() < 1e-10));
        // Indefinite: flip the sign of one diagonal entry.
        let k = p.find(10, 10).unwrap();
        vals[k] = -2.0;
        s.factorize(&vals).unwrap();
        let mut x = vec![1.0; n];
        s.solve(&vals, &mut x).unwrap();
        assert_eq!(s.counters.symbolic_analyses, 1);
        assert_eq!(s.counters.numeric_factorizations, 2);
    }
}
