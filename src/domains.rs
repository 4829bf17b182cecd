//! Two-domain LDLᵀ: the tangent factorized as two independent halves and a dense separator, so
//! that the two cores share the factorization and the triangular solves.
//!
//! # Method
//!
//! The dofs are split into two domains A, B and a separator S such that no entry of the matrix
//! couples A with B: S is one level set of a breadth-first search of the matrix graph from a
//! pseudo-peripheral dof (George–Liu), the level where the count of the levels before it reaches
//! half the dofs. In the order (A, B, S)
//!
//! ```text
//!     K = ⎡ Kaa  0   Kas ⎤        M_H = ⎡ Khh  Khs ⎤ = L_H D_H L_Hᵀ,   L_H = ⎡ L11  0  ⎤
//!         ⎢ 0    Kbb Kbs ⎥              ⎣ Ksh  Kss ⎦                          ⎣ L21 L22 ⎦
//!         ⎣ Ksa  Ksb Kss ⎦
//! ```
//!
//! Each half H ∈ {A, B} is the principal submatrix M_H on H ∪ S (positive definite whenever K
//! is), ordered by AMD within H with S last, and factorized by faer's supernodal LDLᵀ on its own
//! thread. The trailing block of its factor is the Schur complement of Khh in M_H,
//! Σ_H = Kss − Ksh Khh⁻¹ Khs = L22 D2 L22ᵀ, so the separator's Schur complement of K is
//!
//! ```text
//!     Σ = Kss − Ksa Kaa⁻¹ Kas − Ksb Kbb⁻¹ Kbs = Σ_A + Σ_B − Kss,
//! ```
//!
//! a dense |S| × |S| matrix, factorized by LU with partial pivoting (it is indefinite where the
//! tangent is). A solve K x = b runs on each half the forward substitution over the columns of H
//! only, from (b_H, 0): it leaves y1 = L11⁻¹ b_H in H and −L21 y1 = −Ksh Khh⁻¹ b_H in S. Then
//!
//! ```text
//!     Σ x_S = b_S − Ksa Kaa⁻¹ b_A − Ksb Kbb⁻¹ b_B,
//!     x_H  = L11⁻ᵀ (D1⁻¹ y1 − L21ᵀ x_S)      (the back substitution over H with S held at x_S).
//! ```
//!
//! Every number is computed in one fixed order whatever the thread count (the halves run as two
//! tasks of the compute pool, or one after the other on one thread): the same bits on any.
//!
//! The split pays where the halves' factors are of similar size and S is small: on the DNT
//! baseline (24 872 dofs, |S| = 174) the two halves take 16–17 ms each against 34 ms for the
//! whole matrix. [`TwoDomainLdlt::new`] returns `None` where no useful split exists (a small or
//! disconnected graph, a lopsided split, a large separator); the caller then factorizes the
//! whole matrix.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::solvers::{PartialPivLu, Solve};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Accum, Mat, MatMut, Par, Side};

use crate::assembly::SparsePattern;
use crate::solver::{amd_order, permuted_triangles};

/// Smallest system split into two domains (dofs).
pub const MIN_DOFS: usize = 4000;

/// One half: the principal submatrix on H ∪ S, H first (AMD order), S last (separator order).
struct Half {
    /// Dof at each position of the half's order.
    dof: Vec<usize>,
    /// |H|.
    nh: usize,
    /// Lower triangle of M_H in the half's order, and per entry the stored value it takes.
    lower: SymbolicSparseColMat<usize>,
    gather: Vec<usize>,
    values: Vec<f64>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    factor_mem: MemBuffer,
    /// Σ_H (|S| × |S|), and the dense L22 and D2 it is built from.
    sigma: Mat<f64>,
    l22: Mat<f64>,
    l22_d: Mat<f64>,
    /// Work vector of the solves (the half's order).
    x: Vec<f64>,
}

/// The two-domain factorization of one dof topology (symbolic once, numeric many).
pub struct TwoDomainLdlt {
    /// Separator dofs, in separator order.
    separator: Vec<usize>,
    halves: [Half; 2],
    /// Lower-triangle entries of Kss: (row, column) in separator order and the stored index.
    kss: Vec<(usize, usize, usize)>,
    /// LU of Σ (after a successful [`TwoDomainLdlt::factorize`]).
    schur: Option<PartialPivLu<f64>>,
    /// Separator right-hand side / solution.
    rhs_s: Vec<f64>,
}

/// Why a numeric two-domain factorization failed (the caller factorizes the whole matrix).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitFailed;

impl TwoDomainLdlt {
    /// The split and the symbolic analyses of both halves, or `None` where no useful split exists.
    pub fn new(p: &SparsePattern) -> Option<Self> {
        let n = p.n;
        if n < MIN_DOFS {
            return None;
        }
        let part = bisect(p)?;
        let separator: Vec<usize> = (0..n).filter(|&i| part[i] == 2).collect();
        let ns = separator.len();
        let halves = [0u8, 1u8].map(|h| build_half(p, &part, h, &separator));
        let [Some(a), Some(b)] = halves else {
            return None;
        };
        let mut spos = vec![usize::MAX; n];
        for (k, &d) in separator.iter().enumerate() {
            spos[d] = k;
        }
        let mut kss = Vec::new();
        for &j in &separator {
            for k in p.col_ptr[j]..p.col_ptr[j + 1] {
                let i = p.row_idx[k];
                if spos[i] != usize::MAX {
                    kss.push((spos[i], spos[j], k));
                }
            }
        }
        Some(Self {
            separator,
            halves: [a, b],
            kss,
            schur: None,
            rhs_s: vec![0.0; ns],
        })
    }

    /// Dofs of the separator.
    pub fn separator_len(&self) -> usize {
        self.separator.len()
    }

    /// The dof that half `h` (0 or 1) eliminates first.
    pub fn first_pivot(&self, h: usize) -> usize {
        self.halves[h].dof[0]
    }

    /// Dofs of the two domains (without the separator).
    pub fn domain_lens(&self) -> [usize; 2] {
        [self.halves[0].nh, self.halves[1].nh]
    }

    /// Numeric factorization of `values` (the stored lower triangle, pattern order): both halves
    /// on the compute pool, then the separator's Schur complement. Fails on a zero pivot in a half
    /// or a non-finite Schur complement.
    pub fn factorize(&mut self, values: &[f64]) -> Result<(), SplitFailed> {
        self.schur = None;
        let pool = bevy_tasks::ComputeTaskPool::get_or_init(bevy_tasks::TaskPool::default);
        let [a, b] = &mut self.halves;
        let results = pool.scope(|scope| {
            scope.spawn(async { a.factorize(values) });
            scope.spawn(async { b.factorize(values) });
        });
        if results.iter().any(|r| r.is_err()) {
            return Err(SplitFailed);
        }
        let ns = self.separator.len();
        let mut sigma = Mat::<f64>::zeros(ns, ns);
        for j in 0..ns {
            for i in 0..ns {
                sigma[(i, j)] = self.halves[0].sigma[(i, j)] + self.halves[1].sigma[(i, j)];
            }
        }
        for &(i, j, k) in &self.kss {
            sigma[(i, j)] -= values[k];
            if i != j {
                sigma[(j, i)] -= values[k];
            }
        }
        if !(0..ns).all(|j| (0..ns).all(|i| sigma[(i, j)].is_finite())) {
            return Err(SplitFailed);
        }
        self.schur = Some(sigma.partial_piv_lu());
        Ok(())
    }

    /// Solves K x = b in place (`x` holds b on entry, dof order) with the last factorization.
    pub fn solve(&mut self, x: &mut [f64]) {
        let Some(schur) = &self.schur else {
            x.fill(f64::NAN);
            return;
        };
        let pool = bevy_tasks::ComputeTaskPool::get_or_init(bevy_tasks::TaskPool::default);
        let [a, b] = &mut self.halves;
        let xr = &*x;
        pool.scope(|scope| {
            scope.spawn(async { a.forward(xr) });
            scope.spawn(async { b.forward(xr) });
        });
        let (na, nb) = (self.halves[0].nh, self.halves[1].nh);
        for (k, &d) in self.separator.iter().enumerate() {
            self.rhs_s[k] = x[d] + self.halves[0].x[na + k] + self.halves[1].x[nb + k];
        }
        let ns = self.rhs_s.len();
        schur.solve_in_place(MatMut::from_column_major_slice_mut(&mut self.rhs_s, ns, 1));
        let xs = &self.rhs_s;
        let [a, b] = &mut self.halves;
        pool.scope(|scope| {
            scope.spawn(async { a.backward(xs) });
            scope.spawn(async { b.backward(xs) });
        });
        for h in &self.halves {
            for (p, &d) in h.dof[..h.nh].iter().enumerate() {
                x[d] = h.x[p];
            }
        }
        for (k, &d) in self.separator.iter().enumerate() {
            x[d] = xs[k];
        }
    }
}

/// The level-set bisection: 0 = A, 1 = B, 2 = S per dof; `None` if the graph is disconnected or
/// the split is lopsided (a domain under a quarter of the dofs) or the separator large (over a
/// tenth).
fn bisect(p: &SparsePattern) -> Option<Vec<u8>> {
    let n = p.n;
    // Adjacency (both triangles) in CSR form.
    let mut deg = vec![0usize; n + 1];
    for j in 0..n {
        for &i in &p.row_idx[p.col_ptr[j]..p.col_ptr[j + 1]] {
            if i != j {
                deg[i + 1] += 1;
                deg[j + 1] += 1;
            }
        }
    }
    for i in 0..n {
        deg[i + 1] += deg[i];
    }
    let mut next = deg.clone();
    let mut adj = vec![0usize; deg[n]];
    for j in 0..n {
        for &i in &p.row_idx[p.col_ptr[j]..p.col_ptr[j + 1]] {
            if i != j {
                adj[next[i]] = j;
                next[i] += 1;
                adj[next[j]] = i;
                next[j] += 1;
            }
        }
    }
    let mut level = vec![usize::MAX; n];
    let mut queue = Vec::with_capacity(n);
    let mut bfs = |start: usize, level: &mut Vec<usize>| -> (usize, usize) {
        level.fill(usize::MAX);
        queue.clear();
        level[start] = 0;
        queue.push(start);
        let mut head = 0;
        while head < queue.len() {
            let v = queue[head];
            head += 1;
            for &w in &adj[deg[v]..deg[v + 1]] {
                if level[w] == usize::MAX {
                    level[w] = level[v] + 1;
                    queue.push(w);
                }
            }
        }
        (queue.len(), *queue.last().expect("start is queued"))
    };
    let (reached, far) = bfs(0, &mut level);
    if reached < n {
        return None;
    }
    let (_, far) = bfs(far, &mut level);
    bfs(far, &mut level);
    let levels = level.iter().max().copied().unwrap_or(0) + 1;
    let mut count = vec![0usize; levels];
    for &l in &level {
        count[l] += 1;
    }
    let mut before = 0;
    let mut cut = levels;
    for (l, &c) in count.iter().enumerate() {
        if 2 * (before + c) >= n {
            cut = l;
            break;
        }
        before += c;
    }
    let (na, ns) = (before, count.get(cut).copied().unwrap_or(0));
    let nb = n - na - ns;
    if 4 * na < n || 4 * nb < n || 10 * ns > n {
        return None;
    }
    Some(
        level
            .iter()
            .map(|&l| match l.cmp(&cut) {
                std::cmp::Ordering::Less => 0,
                std::cmp::Ordering::Greater => 1,
                std::cmp::Ordering::Equal => 2,
            })
            .collect(),
    )
}

/// Order and symbolic analysis of half `h`: AMD within H, then the separator; `None` if faer
/// does not pick its supernodal factorization (the Schur block is read off its supernodes).
fn build_half(p: &SparsePattern, part: &[u8], h: u8, separator: &[usize]) -> Option<Half> {
    let n = p.n;
    let own: Vec<usize> = (0..n).filter(|&d| part[d] == h).collect();
    let nh = own.len();
    let mut position = vec![usize::MAX; n];
    for (k, &d) in own.iter().enumerate() {
        position[d] = k;
    }
    let (h_lower, _, _) = permuted_triangles(&p.col_ptr, &p.row_idx, nh, &position);
    let (order, _) = amd_order(&h_lower).ok()?;
    drop(h_lower);
    let mut dof: Vec<usize> = order.iter().map(|&k| own[k]).collect();
    dof.extend_from_slice(separator);
    let m = dof.len();
    position.fill(usize::MAX);
    for (k, &d) in dof.iter().enumerate() {
        position[d] = k;
    }
    let (lower, upper, gather) = permuted_triangles(&p.col_ptr, &p.row_idx, m, &position);
    let symbolic = factorize_symbolic_cholesky(
        upper.as_ref(),
        Side::Upper,
        SymmetricOrdering::Identity,
        CholeskySymbolicParams::default(),
    )
    .ok()?;
    if !matches!(symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_)) {
        return None;
    }
    let factor_mem =
        MemBuffer::try_new(symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default())).ok()?;
    let ns = separator.len();
    Some(Half {
        dof,
        nh,
        values: vec![0.0; gather.len()],
        lower,
        gather,
        l_values: vec![0.0; symbolic.len_val()],
        symbolic,
        factor_mem,
        sigma: Mat::zeros(ns, ns),
        l22: Mat::zeros(ns, ns),
        l22_d: Mat::zeros(ns, ns),
        x: vec![0.0; m],
    })
}

/// The supernodal structure of a half's symbolic analysis (checked on construction).
fn supernodal(
    symbolic: &SymbolicCholesky<usize>,
) -> &faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky<usize> {
    match symbolic.raw() {
        SymbolicCholeskyRaw::Supernodal(s) => s,
        SymbolicCholeskyRaw::Simplicial(_) => unreachable!("checked supernodal on construction"),
    }
}

impl Half {
    /// LDLᵀ of M_H and Σ_H = L22 D2 L22ᵀ.
    fn factorize(&mut self, values: &[f64]) -> Result<(), SplitFailed> {
        for (v, &k) in self.values.iter_mut().zip(&self.gather) {
            *v = values[k];
        }
        let a = SparseColMatRef::new(self.lower.as_ref(), &self.values);
        self.symbolic
            .factorize_numeric_ldlt::<f64>(
                &mut self.l_values,
                a,
                Side::Lower,
                LdltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.factor_mem),
                Default::default(),
            )
            .map_err(|_| SplitFailed)?;
        let nh = self.nh;
        let sn = supernodal(&self.symbolic);
        let (begin, end, val_ptr) = (sn.supernode_begin(), sn.supernode_end(), sn.col_ptr_for_val());
        let mut l22 = std::mem::replace(&mut self.l22, Mat::zeros(0, 0));
        let mut l22_d = std::mem::replace(&mut self.l22_d, Mat::zeros(0, 0));
        l22.fill(0.0);
        for s in 0..sn.n_supernodes() {
            let (s0, s1) = (begin[s], end[s]);
            if s1 <= nh {
                continue;
            }
            let pattern = sn.supernode(s).pattern();
            let w = s1 - s0;
            let rows = w + pattern.len();
            let v = &self.l_values[val_ptr[s]..val_ptr[s + 1]];
            for c in nh.saturating_sub(s0)..w {
                let col = &v[c * rows..(c + 1) * rows];
                let j = s0 + c - nh;
                let d = col[c];
                l22[(j, j)] = 1.0;
                for r in c + 1..w {
                    l22[(s0 + r - nh, j)] = col[r];
                }
                for (k, &r) in pattern.iter().enumerate() {
                    l22[(r - nh, j)] = col[w + k];
                }
                for i in 0..l22.nrows() {
                    l22_d[(i, j)] = l22[(i, j)] * d;
                }
            }
        }
        faer::linalg::matmul::matmul(
            self.sigma.as_mut(),
            Accum::Replace,
            l22_d.as_ref(),
            l22.as_ref().transpose(),
            1.0,
            Par::Seq,
        );
        self.l22 = l22;
        self.l22_d = l22_d;
        Ok(())
    }

    /// Forward substitution over the columns of H from (b_H, 0), then D1⁻¹ on H: `x` holds
    /// D1⁻¹ L11⁻¹ b_H in H and −L21 L11⁻¹ b_H in S.
    fn forward(&mut self, b: &[f64]) {
        let nh = self.nh;
        let mut x = std::mem::take(&mut self.x);
        for (xp, &d) in x[..nh].iter_mut().zip(&self.dof) {
            *xp = b[d];
        }
        x[nh..].fill(0.0);
        let sn = supernodal(&self.symbolic);
        let (begin, end, val_ptr) = (sn.supernode_begin(), sn.supernode_end(), sn.col_ptr_for_val());
        let mut acc = Vec::new();
        for s in 0..sn.n_supernodes() {
            let (s0, s1) = (begin[s], end[s]);
            if s0 >= nh {
                break;
            }
            let pattern = sn.supernode(s).pattern();
            let w = s1 - s0;
            let rows = w + pattern.len();
            let v = &self.l_values[val_ptr[s]..val_ptr[s + 1]];
            acc.clear();
            acc.resize(pattern.len(), 0.0);
            for c in 0..(s1.min(nh) - s0) {
                let col = &v[c * rows..(c + 1) * rows];
                let xc = x[s0 + c];
                for (xi, &l) in x[s0 + c + 1..s1].iter_mut().zip(&col[c + 1..w]) {
                    *xi -= l * xc;
                }
                for (a, &l) in acc.iter_mut().zip(&col[w..]) {
                    *a += l * xc;
                }
                x[s0 + c] = xc / col[c];
            }
            for (&r, &a) in pattern.iter().zip(&acc) {
                x[r] -= a;
            }
        }
        self.x = x;
    }

    /// Back substitution over the columns of H with S held at `xs`: `x` holds x_H in H.
    fn backward(&mut self, xs: &[f64]) {
        let nh = self.nh;
        let mut x = std::mem::take(&mut self.x);
        x[nh..].copy_from_slice(xs);
        let sn = supernodal(&self.symbolic);
        let (begin, end, val_ptr) = (sn.supernode_begin(), sn.supernode_end(), sn.col_ptr_for_val());
        let mut gathered = Vec::new();
        for s in (0..sn.n_supernodes()).rev() {
            let (s0, s1) = (begin[s], end[s]);
            if s0 >= nh {
                continue;
            }
            let pattern = sn.supernode(s).pattern();
            let w = s1 - s0;
            let rows = w + pattern.len();
            let v = &self.l_values[val_ptr[s]..val_ptr[s + 1]];
            gathered.clear();
            gathered.extend(pattern.iter().map(|&r| x[r]));
            for c in (0..(s1.min(nh) - s0)).rev() {
                let col = &v[c * rows..(c + 1) * rows];
                let mut sum = 0.0;
                for (&xi, &l) in x[s0 + c + 1..s1].iter().zip(&col[c + 1..w]) {
                    sum += l * xi;
                }
                for (&g, &l) in gathered.iter().zip(&col[w..]) {
                    sum += l * g;
                }
                x[s0 + c] -= sum;
            }
        }
        self.x = x;
    }
}

#[cfg(test)]
mod tests {
    //! Reference: the whole-matrix solution of the same system (faer's LDLᵀ through
    //! [`crate::solver::LinearSolver`]), to a relative 1e-10, and the residual ‖b − K x‖/‖b‖ < 1e-10
    //! (100 times below the solver's acceptance limit), on the pattern of bilinear
    //! quadrilaterals, definite and indefinite.
    use super::*;
    use crate::assembly::{DofMap, SparsePattern};

    /// Lower triangle on the pattern of bilinear quadrilaterals over an nx × ny grid of nodes with
    /// two unknowns each; diagonally dominant plus `shift` on the diagonal (negative: indefinite).
    fn grid(nx: usize, ny: usize, shift: f64) -> (SparsePattern, Vec<f64>) {
        let id = |i: usize, j: usize| j * nx + i;
        let map = DofMap::new(2 * nx * ny, &[]);
        let mut elems = Vec::new();
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let nodes = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
                elems.push(nodes.iter().flat_map(|&a| [2 * a, 2 * a + 1]).collect::<Vec<_>>());
            }
        }
        let p = SparsePattern::build(&map, elems.iter().map(|e| e.as_slice()));
        let mut vals = vec![0.0; p.nnz()];
        for j in 0..p.n {
            for k in p.col_ptr[j]..p.col_ptr[j + 1] {
                let i = p.row_idx[k];
                vals[k] = if i == j {
                    10.0 + (j % 7) as f64 + shift
                } else {
                    -0.5 - 0.01 * ((i + 3 * j) % 5) as f64
                };
            }
        }
        (p, vals)
    }

    fn residual(p: &SparsePattern, vals: &[f64], b: &[f64], x: &[f64]) -> f64 {
        let mut ax = vec![0.0; b.len()];
        crate::assembly::lower_symmetric_mul_add(&p.col_ptr, &p.row_idx, vals, x, &mut ax);
        let nr: f64 = b.iter().zip(&ax).map(|(a, c)| (a - c) * (a - c)).sum::<f64>().sqrt();
        nr / b.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    #[test]
    fn two_domains_solve_the_whole_system() {
        for shift in [0.0, -10.2] {
            let (p, vals) = grid(80, 40, shift);
            let mut dd = TwoDomainLdlt::new(&p).expect("a balanced split of a grid");
            let [na, nb] = dd.domain_lens();
            assert_eq!(na + nb + dd.separator_len(), p.n);
            assert!(dd.separator_len() < p.n / 10);
            dd.factorize(&vals).expect("no zero pivot");
            let b: Vec<f64> = (0..p.n).map(|i| ((i * 37) % 11) as f64 - 5.0).collect();
            let mut x = b.clone();
            dd.solve(&mut x);
            let r = residual(&p, &vals, &b, &x);
            assert!(r < 1e-10, "shift {shift}: residual {r:e}");
            let mut whole = crate::solver::LinearSolver::new(&p, Default::default()).unwrap();
            whole.factorize(&vals).unwrap();
            let mut y = b.clone();
            whole.solve(&vals, &mut y).unwrap();
            let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let diff = x.iter().zip(&y).fold(0.0f64, |m, (a, c)| m.max((a - c).abs()));
            assert!(
                diff < 1e-10 * scale,
                "shift {shift}: differs from the whole solve by {diff:e}"
            );
        }
    }

    #[test]
    fn small_or_disconnected_systems_are_not_split() {
        let (p, _) = grid(20, 20, 0.0);
        assert!(p.n < MIN_DOFS && TwoDomainLdlt::new(&p).is_none());
        // Two grids side by side without a coupling entry.
        let map = DofMap::new(2 * MIN_DOFS, &[]);
        let elems: Vec<[usize; 2]> = (0..2 * MIN_DOFS - 1)
            .filter(|&i| i != MIN_DOFS - 1)
            .map(|i| [i, i + 1])
            .collect();
        let p = SparsePattern::build(&map, elems.iter().map(|e| &e[..]));
        assert!(TwoDomainLdlt::new(&p).is_none());
    }
}
