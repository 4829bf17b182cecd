//! Sparse linear solver over faer: symbolic analysis once per dof topology, numeric LDLᵀ many times.
//!
//! The reduced tangent is stored as its lower triangle ([`crate::assembly::SparsePattern`]).
//! [`LinearSolver::factorize`] runs faer's supernodal/simplicial LDLᵀ (no pivoting, AMD ordering) on
//! it, which handles the symmetric tangent even when softening makes it indefinite. The AMD
//! permutation is applied to the pattern once per dof topology: the solver keeps the permuted
//! lower triangle and, per entry, the stored value it takes, so each factorization gathers the
//! values into it and faer factorizes with the identity ordering. On the supernodal path (every
//! DNT mesh) that is the same factor, bit for bit, as faer's own AMD path, which permutes the
//! whole matrix (building its index arrays) at every numeric factorization: about a tenth of the
//! factorization time at le = 0.2 mm. (faer's simplicial path, which it picks for small sparse
//! systems, sums in the order of the permuted entries, so there the last bits may differ.) A zero
//! pivot, a non-finite solution or a solution whose residual `‖b − A x‖ / ‖b‖` exceeds
//! [`LinearSolver::RESIDUAL_LIMIT`] falls back first to faer's Bunch–Kaufman LBLᵀ, pivoted
//! (1×1 or 2×2 pivots) within each supernode, on the same symbolic structure and in the same
//! factor storage, so without more memory; and if its solution fails the same check, to faer's
//! sparse LU on the full matrix (the triangle mirrored; the full pattern and its symbolic
//! analysis built on the first fallback and cached), which needs about three times the memory of
//! the LDLᵀ factor. Counters report every symbolic analysis, numeric factorization and fallback
//! so that tests can check the "symbolic once" rule.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::solvers::Solve;
use faer::perm::PermRef;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, IntranodeLbltRef, LdltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

use crate::assembly::SparsePattern;
use crate::domains::TwoDomainLdlt;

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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SolverCounters {
    /// Symbolic LDLᵀ analyses (one per dof topology).
    pub symbolic_analyses: usize,
    /// Numeric LDLᵀ factorizations.
    pub numeric_factorizations: usize,
    /// Factorizations that fell back to the pivoted LBLᵀ (a zero pivot or an inaccurate LDLᵀ
    /// solution).
    pub lblt_fallbacks: usize,
    /// Solves that fell back to LU.
    pub lu_fallbacks: usize,
    /// Symbolic LU analyses.
    pub lu_symbolic_analyses: usize,
    /// Numeric factorizations done as two domains and a separator ([`crate::domains`]); not
    /// kept in a checkpoint (a resumed run counts from its restart).
    #[serde(skip)]
    pub two_domain_factorizations: usize,
    /// Two-domain factorizations or solves that failed (a zero pivot in a half, a non-finite or
    /// inaccurate solution) and were redone on the whole matrix; not kept in a checkpoint.
    #[serde(skip)]
    pub two_domain_fallbacks: usize,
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
    /// Symbolic analysis made after construction (the whole matrix's, on the first fallback of
    /// a two-domain solver), not yet booked by the caller.
    pub late_symbolic: f64,
}

/// The factorization that holds the current factor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Factor {
    /// Unpivoted LDLᵀ (the default).
    Ldlt,
    /// Bunch–Kaufman LBLᵀ, pivoted within each supernode, on the same symbolic structure.
    Lblt,
    /// Sparse LU of the mirrored full matrix.
    Lu,
    /// Two domains and a separator ([`TwoDomainLdlt`]).
    TwoDomain,
}

/// Buffers of the pivoted LBLᵀ.
struct Lblt {
    subdiag: Vec<f64>,
    forward: Vec<usize>,
    inverse: Vec<usize>,
    mem: MemBuffer,
}

/// The cached solver for one dof topology.
pub struct LinearSolver {
    /// The stored lower triangle (dof order): the residual check and the LU fallback use it.
    pattern: SymbolicSparseColMat<usize>,
    /// The whole-matrix LDLᵀ (built on construction, or on the first fallback of a two-domain
    /// solver).
    whole: Option<Whole>,
    lu_symbolic: Option<SymbolicLu<usize>>,
    /// Full (both triangles) pattern for LU, and for each of its entries the index of the stored
    /// lower-triangle value it mirrors (built on the first fallback).
    lu_full: Option<(SymbolicSparseColMat<usize>, Vec<usize>)>,
    lu: Option<Lu<usize, f64>>,
    /// The pivoted LBLᵀ's 2×2-pivot subdiagonal, its pivot permutation and its scratch (built on
    /// the first fallback), sharing the LDLᵀ's symbolic structure and factor values.
    lblt: Option<Lblt>,
    /// The two-domain factorization of this topology, where a useful split exists and it was
    /// asked for ([`LinearSolver::with_domains`]).
    two: Option<TwoDomainLdlt>,
    /// Which factorization holds the current factor.
    factor: Factor,
    /// Work counters (carried across topologies by the caller via [`LinearSolver::rebuild`]).
    pub counters: SolverCounters,
    /// Timings.
    pub times: SolverTimes,
}

/// The whole-matrix LDLᵀ of one topology: AMD order, the pattern permuted by it, its symbolic
/// analysis and factor.
struct Whole {
    /// The lower triangle in the AMD order, which the LDLᵀ factorizes.
    permuted: SymbolicSparseColMat<usize>,
    /// For each entry of `permuted`, the index of the stored value it holds.
    gather: Vec<usize>,
    /// `permuted`'s values (filled from the stored ones at each factorization).
    permuted_values: Vec<f64>,
    /// AMD order: `order[i]` is the dof at position i.
    order: Vec<usize>,
    /// Right-hand side / solution in the AMD order.
    permuted_rhs: Vec<f64>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    factor_mem: MemBuffer,
    solve_mem: MemBuffer,
}

impl LinearSolver {
    /// Largest relative residual accepted from LDLᵀ before falling back to LU.
    pub const RESIDUAL_LIMIT: f64 = 1e-8;

    /// Symbolic analysis of a pattern: faer's AMD ordering (with the parameters of its symbolic
    /// Cholesky), the pattern permuted by it, and the symbolic factorization of that.
    pub fn new(p: &SparsePattern, counters: SolverCounters) -> Result<Self, SolveError> {
        Self::with_domains(p, counters, false)
    }

    /// Like [`LinearSolver::new`], and with `split` the two-domain factorization of
    /// [`crate::domains`] where the system has a useful split: then every factorization is tried
    /// that way first, on both threads, and redone on the whole matrix if it fails (whose
    /// symbolic analysis is then made, once).
    pub fn with_domains(p: &SparsePattern, mut counters: SolverCounters, split: bool) -> Result<Self, SolveError> {
        let t0 = std::time::Instant::now();
        let n = p.n;
        let pattern = SymbolicSparseColMat::new_checked(n, n, p.col_ptr.clone(), None, p.row_idx.clone());
        let two = if split { TwoDomainLdlt::new(p) } else { None };
        let whole = match two {
            Some(_) => {
                // The split's symbolic analysis (both halves) stands for this topology's.
                counters.symbolic_analyses += 1;
                None
            }
            None => {
                counters.symbolic_analyses += 1;
                Some(Whole::new(&pattern)?)
            }
        };
        Ok(Self {
            pattern,
            whole,
            lu_symbolic: None,
            lu_full: None,
            lu: None,
            lblt: None,
            two,
            factor: Factor::Ldlt,
            counters,
            times: SolverTimes {
                symbolic: t0.elapsed().as_secs_f64(),
                ..Default::default()
            },
        })
    }

    /// The whole-matrix LDLᵀ, its symbolic analysis made now if it was not (timed into
    /// `times.late_symbolic`, counted).
    fn whole(&mut self) -> Result<&mut Whole, SolveError> {
        if self.whole.is_none() {
            let t0 = std::time::Instant::now();
            self.whole = Some(Whole::new(&self.pattern)?);
            self.counters.symbolic_analyses += 1;
            self.times.late_symbolic += t0.elapsed().as_secs_f64();
        }
        Ok(self.whole.as_mut().expect("built above"))
    }
}

impl Whole {
    /// faer's AMD ordering (with the parameters of its symbolic Cholesky), the pattern permuted
    /// by it, and the symbolic factorization of that.
    fn new(pattern: &SymbolicSparseColMat<usize>) -> Result<Self, SolveError> {
        let backend = |e: faer::sparse::FaerError| SolveError::Backend(format!("{e:?}"));
        let n = pattern.nrows();
        let (order, position) = amd_order(pattern)?;
        let (permuted, upper, gather) = permuted_triangles(pattern.col_ptr(), pattern.row_idx(), n, &position);
        let symbolic = factorize_symbolic_cholesky(
            upper.as_ref(),
            Side::Upper,
            SymmetricOrdering::Identity,
            CholeskySymbolicParams::default(),
        )
        .map_err(backend)?;
        let l_values = vec![0.0; symbolic.len_val()];
        let factor_mem =
            MemBuffer::try_new(symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()))
                .map_err(|e| SolveError::Backend(format!("{e:?}")))?;
        let solve_mem = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq))
            .map_err(|e| SolveError::Backend(format!("{e:?}")))?;
        let permuted_values = vec![0.0; gather.len()];
        Ok(Self {
            permuted,
            gather,
            permuted_values,
            order,
            permuted_rhs: vec![0.0; n],
            symbolic,
            l_values,
            factor_mem,
            solve_mem,
        })
    }
}

/// faer's AMD ordering of a symmetric pattern (either triangle), with the parameters of its
/// symbolic Cholesky: `order[i]` is the dof at position i, `position[d]` the position of dof d.
pub(crate) fn amd_order(pattern: &SymbolicSparseColMat<usize>) -> Result<(Vec<usize>, Vec<usize>), SolveError> {
    let backend = |e: String| SolveError::Backend(e);
    let n = pattern.nrows();
    let (mut order, mut position) = (vec![0usize; n], vec![0usize; n]);
    let mut mem = MemBuffer::try_new(amd::order_maybe_unsorted_scratch::<usize>(n, pattern.row_idx().len()))
        .map_err(|e| backend(format!("{e:?}")))?;
    amd::order_maybe_unsorted(
        &mut order,
        &mut position,
        pattern.as_ref(),
        CholeskySymbolicParams::default().amd_params,
        MemStack::new(&mut mem),
    )
    .map_err(|e| backend(format!("{e:?}")))?;
    Ok((order, position))
}

/// The lower triangle of the principal submatrix on the dofs d with `position[d] != usize::MAX`,
/// in the order `position` (entry (i, j) of the stored lower triangle `col_ptr`/`row_idx` goes to
/// (position[i], position[j]), reflected below the diagonal), with, per entry, the index of the
/// stored value it takes; and its transpose, the upper triangle, which faer's symbolic analysis
/// reads without an ordering. Counting sorts: entries by permuted column, rows sorted within
/// each column; `m` is the count of positioned dofs.
pub(crate) fn permuted_triangles(
    col_ptr: &[usize],
    row_idx: &[usize],
    m: usize,
    position: &[usize],
) -> (SymbolicSparseColMat<usize>, SymbolicSparseColMat<usize>, Vec<usize>) {
    let entry = |k: usize, j: usize| -> Option<(usize, usize)> {
        let (a, b) = (position[row_idx[k]], position[j]);
        if a == usize::MAX || b == usize::MAX {
            return None;
        }
        Some(if a >= b { (a, b) } else { (b, a) })
    };
    let n = col_ptr.len() - 1;
    let mut ptr = vec![0usize; m + 1];
    for j in 0..n {
        for k in col_ptr[j]..col_ptr[j + 1] {
            if let Some((_, c)) = entry(k, j) {
                ptr[c + 1] += 1;
            }
        }
    }
    for c in 0..m {
        ptr[c + 1] += ptr[c];
    }
    let mut next = ptr.clone();
    let mut entries = vec![(0usize, 0usize); ptr[m]];
    for j in 0..n {
        for k in col_ptr[j]..col_ptr[j + 1] {
            if let Some((r, c)) = entry(k, j) {
                entries[next[c]] = (r, k);
                next[c] += 1;
            }
        }
    }
    for c in 0..m {
        entries[ptr[c]..ptr[c + 1]].sort_unstable();
    }
    let rows: Vec<usize> = entries.iter().map(|e| e.0).collect();
    let gather: Vec<usize> = entries.iter().map(|e| e.1).collect();
    drop(entries);
    // Transpose: column c of the upper triangle holds the columns of row c of the lower one, in
    // increasing order when the lower triangle is walked column by column.
    let mut up_ptr = vec![0usize; m + 1];
    for &r in &rows {
        up_ptr[r + 1] += 1;
    }
    for c in 0..m {
        up_ptr[c + 1] += up_ptr[c];
    }
    let mut up_next = up_ptr.clone();
    let mut up_rows = vec![0usize; rows.len()];
    for c in 0..m {
        for &r in &rows[ptr[c]..ptr[c + 1]] {
            up_rows[up_next[r]] = c;
            up_next[r] += 1;
        }
    }
    (
        SymbolicSparseColMat::new_checked(m, m, ptr, None, rows),
        SymbolicSparseColMat::new_checked(m, m, up_ptr, None, up_rows),
        gather,
    )
}

impl LinearSolver {
    /// Whether factorizations go through two domains ([`LinearSolver::with_domains`]); the
    /// separator's and the two domains' dof counts.
    pub fn split(&self) -> Option<(usize, [usize; 2])> {
        self.two.as_ref().map(|t| (t.separator_len(), t.domain_lens()))
    }

    /// Order of the system.
    pub fn n(&self) -> usize {
        self.pattern.nrows()
    }

    /// Numeric factorization of `values` (in pattern order). Falls back to LU on a zero pivot.
    pub fn factorize(&mut self, values: &[f64]) -> Result<(), SolveError> {
        let t0 = std::time::Instant::now();
        if let Some(two) = self.two.as_mut() {
            self.counters.numeric_factorizations += 1;
            if two.factorize(values).is_ok() {
                self.counters.two_domain_factorizations += 1;
                self.factor = Factor::TwoDomain;
                self.times.numeric = t0.elapsed().as_secs_f64();
                return Ok(());
            }
            self.counters.numeric_factorizations -= 1;
            self.counters.two_domain_fallbacks += 1;
        }
        self.factorize_whole(values)?;
        self.times.numeric = t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// Numeric LDLᵀ of the whole matrix (LBLᵀ on a zero pivot).
    fn factorize_whole(&mut self, values: &[f64]) -> Result<(), SolveError> {
        self.whole()?;
        let w = self.whole.as_mut().expect("built above");
        // The gather into the permuted order, on all threads of the compute pool (a copy).
        let gather = &w.gather;
        crate::assembly::for_each_thread_range(&mut w.permuted_values, &[], |start, out| {
            for (v, &k) in out.iter_mut().zip(&gather[start..]) {
                *v = values[k];
            }
        });
        let a = SparseColMatRef::new(w.permuted.as_ref(), &w.permuted_values);
        let res = w.symbolic.factorize_numeric_ldlt::<f64>(
            &mut w.l_values,
            a,
            Side::Lower,
            LdltRegularization::default(),
            Par::Seq,
            MemStack::new(&mut w.factor_mem),
            Default::default(),
        );
        self.counters.numeric_factorizations += 1;
        self.factor = Factor::Ldlt;
        if res.is_err() {
            self.factorize_lblt()?;
        }
        Ok(())
    }

    /// The full symmetric pattern of the stored lower triangle and, per full entry, the lower
    /// value it mirrors.
    fn mirror_pattern(&self) -> (SymbolicSparseColMat<usize>, Vec<usize>) {
        let n = self.n();
        let (cp, ri) = (self.pattern.col_ptr(), self.pattern.row_idx());
        let mut cols: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
        for j in 0..n {
            for k in cp[j]..cp[j + 1] {
                let i = ri[k];
                cols[j].push((i, k));
                if i != j {
                    cols[i].push((j, k));
                }
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let (mut row_idx, mut source) = (Vec::new(), Vec::new());
        col_ptr.push(0);
        for col in &mut cols {
            col.sort_unstable();
            row_idx.extend(col.iter().map(|e| e.0));
            source.extend(col.iter().map(|e| e.1));
            col_ptr.push(row_idx.len());
        }
        (SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx), source)
    }

    /// Bunch–Kaufman LBLᵀ of the gathered values (`permuted_values`), pivoting within each
    /// supernode: the same symbolic structure and factor storage as the LDLᵀ, so no more memory
    /// than it (LU needs about three times as much at 84 k dofs).
    fn factorize_lblt(&mut self) -> Result<(), SolveError> {
        let n = self.n();
        self.whole()?;
        let w = self.whole.as_mut().expect("built above");
        if self.lblt.is_none() {
            let req = w
                .symbolic
                .factorize_numeric_intranode_lblt_scratch::<f64>(Par::Seq, Default::default());
            self.lblt = Some(Lblt {
                subdiag: vec![0.0; n],
                forward: vec![0; n],
                inverse: vec![0; n],
                mem: MemBuffer::try_new(req).map_err(|e| SolveError::Backend(format!("{e:?}")))?,
            });
        }
        let b = self.lblt.as_mut().expect("set above");
        let a = SparseColMatRef::new(w.permuted.as_ref(), &w.permuted_values);
        w.symbolic.factorize_numeric_intranode_lblt::<f64>(
            &mut w.l_values,
            &mut b.subdiag,
            &mut b.forward,
            &mut b.inverse,
            a,
            Side::Lower,
            Par::Seq,
            MemStack::new(&mut b.mem),
            Default::default(),
        );
        self.counters.lblt_fallbacks += 1;
        self.factor = Factor::Lblt;
        Ok(())
    }

    fn factorize_lu(&mut self, values: &[f64]) -> Result<(), SolveError> {
        if self.lu_full.is_none() {
            self.lu_full = Some(self.mirror_pattern());
        }
        let (full, source) = self.lu_full.as_ref().expect("set above");
        let full_values: Vec<f64> = source.iter().map(|&k| values[k]).collect();
        let a = SparseColMatRef::new(full.as_ref(), &full_values);
        if self.lu_symbolic.is_none() {
            self.lu_symbolic =
                Some(SymbolicLu::try_new(full.as_ref()).map_err(|e| SolveError::Backend(format!("{e:?}")))?);
            self.counters.lu_symbolic_analyses += 1;
        }
        self.counters.lu_fallbacks += 1;
        let lu = Lu::try_new_with_symbolic(self.lu_symbolic.clone().expect("set above"), a)
            .map_err(|e| SolveError::Singular(format!("{e:?}")))?;
        self.lu = Some(lu);
        self.factor = Factor::Lu;
        Ok(())
    }

    /// Solves A x = b in place (`x` holds b on entry); checks the residual and falls back to LU.
    pub fn solve(&mut self, values: &[f64], x: &mut [f64]) -> Result<(), SolveError> {
        let t0 = std::time::Instant::now();
        let b = x.to_vec();
        self.solve_raw(x);
        let mut ok = self.acceptable(values, &b, x);
        // An inaccurate two-domain solution: the whole matrix, from its LDLᵀ on.
        if !ok && self.factor == Factor::TwoDomain {
            self.counters.two_domain_fallbacks += 1;
            self.factorize_whole(values)?;
            x.copy_from_slice(&b);
            self.solve_raw(x);
            ok = self.acceptable(values, &b, x);
        }
        // An inaccurate solution goes to the pivoted LBLᵀ, then to LU.
        if !ok && self.factor == Factor::Ldlt {
            self.factorize_lblt()?;
            x.copy_from_slice(&b);
            self.solve_raw(x);
            ok = self.acceptable(values, &b, x);
        }
        if !ok && self.factor != Factor::Lu {
            self.factorize_lu(values)?;
            x.copy_from_slice(&b);
            self.solve_raw(x);
            ok = self.acceptable(values, &b, x);
        }
        if !ok {
            return Err(SolveError::Singular("solution not finite or residual too large".into()));
        }
        self.times.solve = t0.elapsed().as_secs_f64();
        Ok(())
    }

    fn solve_raw(&mut self, x: &mut [f64]) {
        let n = x.len();
        if self.factor == Factor::TwoDomain {
            self.two.as_mut().expect("two-domain factor").solve(x);
            return;
        }
        if self.factor == Factor::Lu {
            let mat = MatMut::from_column_major_slice_mut(x, n, 1);
            self.lu.as_ref().expect("LU factorized").solve_in_place(mat);
            return;
        }
        let w = self.whole.as_mut().expect("an LDLt or LBLt factor of the whole matrix");
        // In the AMD order, solved, and back (the permutation faer's ordered solve applies).
        for (xp, &d) in w.permuted_rhs.iter_mut().zip(&w.order) {
            *xp = x[d];
        }
        let rhs = MatMut::from_column_major_slice_mut(&mut w.permuted_rhs, n, 1);
        let stack = MemStack::new(&mut w.solve_mem);
        match (self.factor, &self.lblt) {
            (Factor::Lblt, Some(b)) => {
                let perm = PermRef::new_checked(&b.forward, &b.inverse, n);
                IntranodeLbltRef::new(&w.symbolic, &w.l_values, &b.subdiag, perm).solve_in_place_with_conj(
                    Conj::No,
                    rhs,
                    Par::Seq,
                    stack,
                )
            }
            _ => LdltRef::new(&w.symbolic, &w.l_values).solve_in_place_with_conj(Conj::No, rhs, Par::Seq, stack),
        }
        for (&xp, &d) in w.permuted_rhs.iter().zip(&w.order) {
            x[d] = xp;
        }
    }

    fn acceptable(&self, values: &[f64], b: &[f64], x: &[f64]) -> bool {
        if !x.iter().all(|v| v.is_finite()) {
            return false;
        }
        // r = b − A x, A symmetric from its lower triangle.
        let mut ax = vec![0.0; b.len()];
        crate::assembly::lower_symmetric_mul_add(self.pattern.col_ptr(), self.pattern.row_idx(), values, x, &mut ax);
        let r: Vec<f64> = b.iter().zip(&ax).map(|(bi, ai)| bi - ai).collect();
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

    /// The lower triangle of a matrix on the pattern of bilinear quadrilaterals over a 70 × 50
    /// grid of nodes with two unknowns each (7 000 dofs): diagonal `d0 + d1 (j mod 7)`, 0.5
    /// between a node's two unknowns, about −1 between neighbours.
    fn quad_grid_matrix(d0: f64, d1: f64) -> (SparsePattern, Vec<f64>) {
        let (nx, ny) = (70, 50);
        let n = 2 * nx * ny;
        let map = DofMap::new(n, &[]);
        let node = |i: usize, j: usize| i + nx * j;
        let mut elems: Vec<Vec<usize>> = Vec::new();
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let quad = [node(i, j), node(i + 1, j), node(i + 1, j + 1), node(i, j + 1)];
                elems.push(quad.iter().flat_map(|&a| [2 * a, 2 * a + 1]).collect());
            }
        }
        let p = SparsePattern::build(&map, elems.iter().map(|e| &e[..]));
        let mut vals = vec![0.0; p.nnz()];
        for j in 0..n {
            for k in p.col_ptr[j]..p.col_ptr[j + 1] {
                let i = p.row_idx[k];
                vals[k] = if i == j {
                    d0 + d1 * ((j % 7) as f64)
                } else if i / 2 == j / 2 {
                    0.5
                } else {
                    -1.0 + 1e-3 * ((i + 3 * j) % 11) as f64
                };
            }
        }
        (p, vals)
    }

    /// Reference: faer's own AMD path (`SymmetricOrdering::Amd`, the matrix permuted inside each
    /// numeric factorization and each solve). On the supernodal path the solver's pre-permuted
    /// pattern must give the same factor and the same solution bit for bit: the pattern of
    /// bilinear quadrilaterals on a 70 × 50 grid of nodes with two unknowns each (7 000 dofs),
    /// with values that make it indefinite.
    #[test]
    fn pre_permuted_factor_is_faers_amd_factor_bit_for_bit() {
        let (p, vals) = quad_grid_matrix(4.0, -0.3);
        let n = p.n;
        let mut s = LinearSolver::new(&p, SolverCounters::default()).unwrap();
        s.factorize(&vals).unwrap();
        assert_eq!(s.factor, Factor::Ldlt);
        let b: Vec<f64> = (0..n).map(|i| ((i * 37) % 13) as f64 - 6.0).collect();
        let mut x = b.clone();
        s.solve(&vals, &mut x).unwrap();

        let pattern = SymbolicSparseColMat::new_checked(n, n, p.col_ptr.clone(), None, p.row_idx.clone());
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .unwrap();
        use faer::sparse::linalg::cholesky::SymbolicCholeskyRaw;
        assert!(matches!(symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_)));
        assert!(matches!(
            s.whole.as_ref().unwrap().symbolic.raw(),
            SymbolicCholeskyRaw::Supernodal(_)
        ));
        let mut l = vec![0.0; symbolic.len_val()];
        let mut mem = MemBuffer::new(symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()));
        symbolic
            .factorize_numeric_ldlt::<f64>(
                &mut l,
                SparseColMatRef::new(pattern.as_ref(), &vals),
                Side::Lower,
                LdltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .unwrap();
        let mut y = b.clone();
        let mut mem = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        LdltRef::new(&symbolic, &l).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut y, n, 1),
            Par::Seq,
            MemStack::new(&mut mem),
        );
        let whole = s.whole.as_ref().unwrap();
        assert_eq!(l.len(), whole.l_values.len());
        assert!(
            l.iter().zip(&whole.l_values).all(|(a, b)| a.to_bits() == b.to_bits()),
            "factors differ"
        );
        assert!(
            x.iter().zip(&y).all(|(a, b)| a.to_bits() == b.to_bits()),
            "solutions differ"
        );
    }

    /// Reference: the residual ‖b − A x‖/‖b‖ of the returned solution, computed from the stored
    /// lower triangle by [`crate::assembly::lower_symmetric_mul_add`] (independent of the
    /// factorization), must be at rounding level (1e-12). The 7 000-dof quadrilateral pattern of
    /// the test above, with the diagonal of the first eliminated dof set to zero: the unpivoted
    /// LDLᵀ meets a zero pivot, the pivoted LBLᵀ (a 2×2 pivot with the node's other dof, in the
    /// same supernode) solves it, without LU. A second factorization of regular values goes back
    /// to LDLᵀ.
    #[test]
    fn zero_pivot_is_solved_by_the_pivoted_lblt_without_lu() {
        let (p, mut vals) = quad_grid_matrix(8.0, 0.3);
        let n = p.n;
        let regular = vals.clone();
        let mut s = LinearSolver::new(&p, SolverCounters::default()).unwrap();
        let first = s.whole.as_ref().unwrap().order[0];
        vals[p.find(first, first).unwrap()] = 0.0;
        s.factorize(&vals).unwrap();
        assert_eq!(s.factor, Factor::Lblt);
        let b: Vec<f64> = (0..n).map(|i| ((i * 37) % 13) as f64 - 6.0).collect();
        let mut x = b.clone();
        s.solve(&vals, &mut x).unwrap();
        assert_eq!((s.counters.lblt_fallbacks, s.counters.lu_fallbacks), (1, 0));
        let residual = |vals: &[f64], x: &[f64]| {
            let mut ax = vec![0.0; n];
            crate::assembly::lower_symmetric_mul_add(&p.col_ptr, &p.row_idx, vals, x, &mut ax);
            let r: f64 = ax.iter().zip(&b).map(|(a, c)| (c - a) * (c - a)).sum::<f64>().sqrt();
            r / b.iter().map(|c| c * c).sum::<f64>().sqrt()
        };
        let r = residual(&vals, &x);
        assert!(r < 1e-12, "LBLt residual {r:e}");
        s.factorize(&regular).unwrap();
        assert_eq!(s.factor, Factor::Ldlt);
        let mut x = b.clone();
        s.solve(&regular, &mut x).unwrap();
        let r = residual(&regular, &x);
        assert!(r < 1e-12, "LDLt residual {r:e}");
        assert_eq!(s.counters.lblt_fallbacks, 1);
    }

    /// Reference: the residual ‖b − A x‖/‖b‖ < 1e-12. A two-domain solver ([`crate::domains`]) whose
    /// first half meets a zero pivot (the first dof it eliminates given a zero diagonal) redoes
    /// the factorization on the whole matrix (its symbolic analysis made then, once, a second
    /// one of the topology after the split's), and the
    /// next regular matrix is factorized as two domains again.
    #[test]
    fn two_domain_zero_pivot_falls_back_to_the_whole_matrix() {
        let (p, mut vals) = quad_grid_matrix(8.0, 0.3);
        let n = p.n;
        let regular = vals.clone();
        let mut s = LinearSolver::with_domains(&p, SolverCounters::default(), true).unwrap();
        assert!(s.split().is_some() && s.whole.is_none());
        assert_eq!(s.counters.symbolic_analyses, 1);
        let first = s.two.as_ref().unwrap().first_pivot(0);
        vals[p.find(first, first).unwrap()] = 0.0;
        s.factorize(&vals).unwrap();
        assert_ne!(s.factor, Factor::TwoDomain);
        assert_eq!(s.counters.two_domain_fallbacks, 1);
        assert_eq!(s.counters.symbolic_analyses, 2);
        assert!(s.times.late_symbolic > 0.0);
        let b: Vec<f64> = (0..n).map(|i| ((i * 37) % 13) as f64 - 6.0).collect();
        let residual = |vals: &[f64], x: &[f64]| {
            let mut ax = vec![0.0; n];
            crate::assembly::lower_symmetric_mul_add(&p.col_ptr, &p.row_idx, vals, x, &mut ax);
            let r: f64 = ax.iter().zip(&b).map(|(a, c)| (c - a) * (c - a)).sum::<f64>().sqrt();
            r / b.iter().map(|c| c * c).sum::<f64>().sqrt()
        };
        let mut x = b.clone();
        s.solve(&vals, &mut x).unwrap();
        let r = residual(&vals, &x);
        assert!(r < 1e-12, "whole-matrix residual {r:e}");
        s.factorize(&regular).unwrap();
        assert_eq!(s.factor, Factor::TwoDomain);
        let mut x = b.clone();
        s.solve(&regular, &mut x).unwrap();
        let r = residual(&regular, &x);
        assert!(r < 1e-12, "two-domain residual {r:e}");
        assert_eq!(s.counters.two_domain_factorizations, 1);
        assert_eq!(s.counters.numeric_factorizations, 2);
        assert_eq!((s.counters.two_domain_fallbacks, s.counters.symbolic_analyses), (1, 2));
    }

    /// Reference: A = [[0, 1, 0], [1, 0, 0], [0, 0, 2]] is regular but has no unpivoted LDLᵀ
    /// (zero first pivot in any order that starts in the 2×2 block): the solver falls back to LU on
    /// the mirrored full matrix, and A x = b with b = (1, 2, 4) gives x = (2, 1, 2) to 1e-12.
    #[test]
    fn zero_pivot_falls_back_to_lu_on_the_mirrored_matrix() {
        let map = DofMap::new(3, &[]);
        let p = SparsePattern::build(&map, [[0usize, 1], [2, 2]].iter().map(|e| &e[..]));
        assert_eq!(p.nnz(), 4); // (0,0), (1,0), (1,1), (2,2)
        let mut vals = vec![0.0; p.nnz()];
        vals[p.find(1, 0).unwrap()] = 1.0;
        vals[p.find(2, 2).unwrap()] = 2.0;
        let mut s = LinearSolver::new(&p, SolverCounters::default()).unwrap();
        s.factorize(&vals).unwrap();
        let mut x = vec![1.0, 2.0, 4.0];
        s.solve(&vals, &mut x).unwrap();
        assert_eq!(s.counters.lu_fallbacks, 1, "the zero pivot must send the solve to LU");
        for (xi, e) in x.iter().zip([2.0, 1.0, 2.0]) {
            assert!((xi - e).abs() < 1e-12, "{x:?}");
        }
    }
}
