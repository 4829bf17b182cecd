//! DoF numbering and the global sparse system.
//!
//! * [`DofMap`]: global dof `2·(ply·n_nodes + node) + component`, then ghost dofs appended by
//!   augmentation; each dof is free (with an index into the reduced system) or prescribed
//!   (`u = factor · U`, factor 0 for a symmetry plane, 1 on the loaded end).
//! * [`SparsePattern`]: the CSC pattern of the lower triangle (row ≥ column) of the free × free
//!   tangent, built once per dof topology from the element dof lists, plus
//!   [`SparsePattern::slots`], which maps an element's local (a, b) entries to value indices so that
//!   every Newton iteration scatters element matrices straight into the value array. The tangent is
//!   symmetric and the LDLᵀ factorization reads one triangle, so the upper one is not stored: the
//!   scatter writes half the entries, and the LU fallback mirrors the triangle when it needs it.

use nalgebra::DMatrix;

/// Marker for a prescribed dof in `free_index`, or a skipped slot.
pub const NONE: u32 = u32::MAX;

/// The dof map: free numbering and prescribed values.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct DofMap {
    /// Total number of dofs (physical + ghost).
    pub n_dofs: usize,
    /// Reduced index of each dof, or [`NONE`] for a prescribed dof.
    pub free_index: Vec<u32>,
    /// Number of free dofs.
    pub n_free: usize,
    /// Prescribed dofs and the factor multiplying the applied displacement U.
    pub prescribed: Vec<(usize, f64)>,
}

impl DofMap {
    /// Builds the map from the total count and the prescribed dofs (duplicates: the last wins).
    pub fn new(n_dofs: usize, prescribed: &[(usize, f64)]) -> Self {
        let mut factor = vec![None; n_dofs];
        for &(d, f) in prescribed {
            factor[d] = Some(f);
        }
        let mut free_index = vec![NONE; n_dofs];
        let mut n_free = 0;
        let mut pres = Vec::new();
        for (d, f) in factor.iter().enumerate() {
            match f {
                None => {
                    free_index[d] = n_free as u32;
                    n_free += 1;
                }
                Some(f) => pres.push((d, *f)),
            }
        }
        Self {
            n_dofs,
            free_index,
            n_free,
            prescribed: pres,
        }
    }
}

/// CSC pattern of the lower triangle (row ≥ column) of the reduced (free × free) tangent.
#[derive(Clone, Debug, Default)]
pub struct SparsePattern {
    /// Order.
    pub n: usize,
    /// Column pointers (n + 1).
    pub col_ptr: Vec<usize>,
    /// Row indices, sorted within each column, each ≥ its column.
    pub row_idx: Vec<usize>,
}

impl SparsePattern {
    /// Lower-triangle pattern of the union of the element dof lists (global dofs mapped through
    /// `map`).
    pub fn build<'a>(map: &DofMap, elements: impl Iterator<Item = &'a [usize]> + Clone) -> Self {
        let n = map.n_free;
        // Two passes over the element cliques: count the (duplicated) entries per column, then
        // write them into one flat array at the column offsets; then sort and deduplicate each
        // column in place and compact (no per-column allocations).
        let mut count = vec![1usize; n]; // the diagonal, kept even for an isolated dof
        for dofs in elements.clone() {
            for &dj in dofs {
                let j = map.free_index[dj];
                if j == NONE {
                    continue;
                }
                count[j as usize] += dofs
                    .iter()
                    .filter(|&&di| {
                        let i = map.free_index[di];
                        i != NONE && i >= j
                    })
                    .count();
            }
        }
        let mut start = Vec::with_capacity(n + 1);
        start.push(0usize);
        for c in &count {
            start.push(start.last().copied().unwrap_or(0) + c);
        }
        let mut flat = vec![0u32; start[n]];
        let mut fill: Vec<usize> = start[..n].to_vec();
        for (j, f) in fill.iter_mut().enumerate() {
            flat[*f] = j as u32;
            *f += 1;
        }
        for dofs in elements {
            for &dj in dofs {
                let j = map.free_index[dj];
                if j == NONE {
                    continue;
                }
                let f = &mut fill[j as usize];
                for &di in dofs {
                    let i = map.free_index[di];
                    if i != NONE && i >= j {
                        flat[*f] = i;
                        *f += 1;
                    }
                }
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0);
        let mut row_idx = Vec::with_capacity(start[n] / 2);
        for j in 0..n {
            let col = &mut flat[start[j]..start[j + 1]];
            col.sort_unstable();
            let mut last = u32::MAX;
            for &i in col.iter() {
                if i != last {
                    row_idx.push(i as usize);
                    last = i;
                }
            }
            col_ptr.push(row_idx.len());
        }
        Self { n, col_ptr, row_idx }
    }

    /// Number of stored entries (lower triangle).
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Number of non-zeros of the full symmetric matrix (both triangles).
    pub fn nnz_full(&self) -> usize {
        2 * self.row_idx.len() - self.n
    }

    /// `y += A x` for the symmetric matrix whose lower triangle `values` holds.
    pub fn symmetric_mul_add(&self, values: &[f64], x: &[f64], y: &mut [f64]) {
        lower_symmetric_mul_add(&self.col_ptr, &self.row_idx, values, x, y);
    }

    /// Value index of entry (row, col), if stored (row ≥ col: the upper triangle is not).
    pub fn find(&self, row: usize, col: usize) -> Option<usize> {
        let (s, e) = (self.col_ptr[col], self.col_ptr[col + 1]);
        self.row_idx[s..e].binary_search(&row).ok().map(|k| s + k)
    }

    /// Slots of an element: for local entry (a, b) (row-major, `a·n + b`), the value index of
    /// (free(a), free(b)), or [`NONE`] when either dof is prescribed or the entry lies in the
    /// upper triangle (free(a) < free(b)). Written into `out`.
    pub fn slots(&self, map: &DofMap, dofs: &[usize], out: &mut Vec<u32>) {
        out.clear();
        for &da in dofs {
            let i = map.free_index[da];
            for &db in dofs {
                let j = map.free_index[db];
                if i == NONE || j == NONE || i < j {
                    out.push(NONE);
                } else {
                    out.push(
                        self.find(i as usize, j as usize)
                            .expect("pattern holds every element entry") as u32,
                    );
                }
            }
        }
    }
}

/// `y += A x` for a symmetric A stored as its lower triangle in CSC (`col_ptr`, `row_idx`,
/// `values`): each stored a_ij (i ≥ j) adds a_ij x_j to y_i and, off the diagonal, a_ij x_i to y_j.
pub fn lower_symmetric_mul_add(col_ptr: &[usize], row_idx: &[usize], values: &[f64], x: &[f64], y: &mut [f64]) {
    for j in 0..col_ptr.len() - 1 {
        let (xj, mut yj) = (x[j], 0.0);
        for k in col_ptr[j]..col_ptr[j + 1] {
            let i = row_idx[k];
            y[i] += values[k] * xj;
            if i != j {
                yj += values[k] * x[i];
            }
        }
        y[j] += yj;
    }
}

/// Splits `0..n` into `parts` contiguous ranges that balance a parallel scatter: returns the
/// `parts + 1` boundaries. Item `i` reads `weight_i` entries and touches the indices
/// `span_i[0] ..= span_i[1]` (an empty span, `span[0] > span[1]`, touches none); a thread scans
/// every item whose span meets its range, so the cost of `[a, b)` is
///
/// ```text
/// C(a, b) = W − Σ_{span[1] < a} w − Σ_{span[0] ≥ b} w,
/// ```
///
/// W the total weight (prefix sums over the items sorted by each end: O(log m) per range). The
/// largest per-range cost M is minimised by bisection on M with greedy ranges (each extended as
/// far as C ≤ M allows). Any contiguous split sums every entry in the same order, so the choice
/// changes the time of a scatter, never its result.
pub fn balanced_ranges(spans: &[[u32; 2]], weights: &[u32], n: usize, parts: usize) -> Vec<usize> {
    let parts = parts.max(1);
    let mut lo_end: Vec<(u32, u64)> = Vec::with_capacity(spans.len());
    let mut hi_end: Vec<(u32, u64)> = Vec::with_capacity(spans.len());
    for (sp, &w) in spans.iter().zip(weights) {
        if sp[0] <= sp[1] {
            lo_end.push((sp[0], w as u64));
            hi_end.push((sp[1], w as u64));
        }
    }
    lo_end.sort_unstable();
    hi_end.sort_unstable();
    let prefix = |v: &[(u32, u64)]| {
        let mut p = Vec::with_capacity(v.len() + 1);
        p.push(0u64);
        for e in v {
            p.push(p.last().copied().unwrap_or(0) + e.1);
        }
        p
    };
    let (p_lo, p_hi) = (prefix(&lo_end), prefix(&hi_end));
    let total = p_lo[lo_end.len()];
    // Weight of the items ending before a / starting at or after b.
    let before = |a: usize| p_hi[hi_end.partition_point(|e| (e.0 as usize) < a)];
    let after = |b: usize| total - p_lo[lo_end.partition_point(|e| (e.0 as usize) < b)];
    let cost = |a: usize, b: usize| total - before(a) - after(b);
    // Greedy boundaries for a bound M; None if `parts` ranges cannot cover 0..n.
    let greedy = |m: u64| -> Option<Vec<usize>> {
        let mut bounds = vec![0usize];
        let mut a = 0usize;
        for _ in 0..parts {
            if a >= n {
                break;
            }
            // Largest b in (a, n] with C(a, b) ≤ m (C grows with b); at least one index.
            let (mut l, mut h) = (a + 1, n);
            if cost(a, l) > m {
                return None;
            }
            while l < h {
                let mid = l + (h - l).div_ceil(2);
                if cost(a, mid) <= m {
                    l = mid;
                } else {
                    h = mid - 1;
                }
            }
            bounds.push(l);
            a = l;
        }
        (a >= n).then_some(bounds)
    };
    let (mut lo, mut hi) = (0u64, total.max(1));
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if greedy(mid).is_some() {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    let mut bounds = greedy(lo).unwrap_or_else(|| vec![0, n]);
    // Fewer ranges than parts when fewer suffice: pad with empty ranges at the end.
    while bounds.len() < parts + 1 {
        bounds.push(n);
    }
    bounds
}

/// Splits `out` into the contiguous ranges with boundaries `bounds` (one per thread of the
/// compute pool, [`crate::assembly::balanced_ranges`]; equal ranges if `bounds` does not cover
/// `out`) and runs `fill(start, range)` on each, in parallel. A scatter that adds into its range
/// in the stable element order then sums every entry in the same order for any split and any
/// thread count.
pub fn for_each_thread_range(out: &mut [f64], bounds: &[usize], fill: impl Fn(usize, &mut [f64]) + Sync) {
    let pool = bevy_tasks::ComputeTaskPool::get_or_init(bevy_tasks::TaskPool::default);
    let n = out.len();
    let equal: Vec<usize>;
    let bounds = if bounds.first() == Some(&0) && bounds.last() == Some(&n) && bounds.len() >= 2 {
        bounds
    } else {
        let parts = pool.thread_num().max(1);
        let chunk = n.div_ceil(parts).max(1);
        equal = (0..=parts).map(|c| (c * chunk).min(n)).collect();
        &equal
    };
    let fill = &fill;
    pool.scope(|scope| {
        let mut rest = out;
        for w in bounds.windows(2) {
            let (range, tail) = std::mem::take(&mut rest).split_at_mut(w[1] - w[0]);
            rest = tail;
            let start = w[0];
            if !range.is_empty() {
                scope.spawn(async move { fill(start, range) });
            }
        }
    });
}

/// Scatters one element's matrix into one range of the value array: `values[slot − lo] += k_ab`
/// for every slot in `lo .. lo + values.len()`, the entries taken in the slots' row-major order
/// (one thread's share of a parallel scatter; local entries in the upper triangle or on a
/// prescribed dof have the slot [`NONE`] and are skipped).
#[inline]
pub fn scatter_matrix_range(slots: &[u32], k: &DMatrix<f64>, lo: u32, values: &mut [f64]) {
    let len = values.len() as u32;
    let n = k.nrows();
    if n == 0 {
        return;
    }
    debug_assert_eq!(slots.len(), n * n, "slots built for another element size");
    for (a, row) in slots.chunks_exact(n).take(n).enumerate() {
        for (b, &slot) in row.iter().enumerate() {
            // NONE wraps far past len, like any slot below lo.
            let local = slot.wrapping_sub(lo);
            if local < len {
                values[local as usize] += k[(a, b)];
            }
        }
    }
}

/// Scatters one element's force into one range of the global force vector: `force[dof − lo] += f`
/// for every dof of the element in `lo .. lo + force.len()` (one thread's share of a parallel
/// scatter).
#[inline]
pub fn scatter_vector_range(dofs: &[usize], f: &[f64], lo: usize, force: &mut [f64]) {
    let len = force.len();
    for (&dof, &fv) in dofs.iter().zip(f) {
        let local = dof.wrapping_sub(lo);
        if local < len {
            force[local] += fv;
        }
    }
}

/// The tangent predictor's term of one element: `rhs[free(a)] −= Σ_b k_ab du_b` over the
/// prescribed dofs b with increments `du`.
#[inline]
pub fn scatter_predictor(map: &DofMap, dofs: &[usize], k: &DMatrix<f64>, du: &[f64], rhs: &mut [f64]) {
    for (b, &db) in dofs.iter().enumerate() {
        let dub = du[db];
        if dub == 0.0 || map.free_index[db] != NONE {
            continue;
        }
        for (a, &da) in dofs.iter().enumerate() {
            let i = map.free_index[da];
            if i != NONE {
                rhs[i as usize] -= k[(a, b)] * dub;
            }
        }
    }
}

/// Border terms of dissipation control for one element: with û the prescribed dofs' factors
/// (`u_d = û_d U`), `rhs[free(a)] −= Σ_b k_ab û_b` over prescribed b (the column `−K_fp û`) and
/// `kuu += Σ_{a,b prescribed} û_a k_ab û_b` (the corner `ûᵀ K_pp û`).
#[inline]
pub fn scatter_border(map: &DofMap, dofs: &[usize], k: &DMatrix<f64>, u_hat: &[f64], rhs: &mut [f64], kuu: &mut f64) {
    for (b, &db) in dofs.iter().enumerate() {
        let ub = u_hat[db];
        if ub == 0.0 {
            continue;
        }
        for (a, &da) in dofs.iter().enumerate() {
            let i = map.free_index[da];
            if i != NONE {
                rhs[i as usize] -= k[(a, b)] * ub;
            } else {
                *kuu += u_hat[da] * k[(a, b)] * ub;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    //! Reference: the assembled pattern must contain exactly the union of element couplings
    //! (checked entry by entry on a two-element chain) and slots must address them.
    use super::*;

    /// Reference: brute force over every pair of boundaries (the cost of a range counted item by
    /// item): two balanced ranges reach the smallest possible largest cost, and every split
    /// covers 0..n contiguously.
    #[test]
    fn balanced_ranges_minimise_the_largest_scan() {
        // Ply-blocked dofs: "ply" items local to either half, "interface" items spanning both.
        let mut spans = Vec::new();
        let mut weights = Vec::new();
        // The lower half holds more values (the interfaces' coupling entries sit in its
        // columns), so the equal split falls inside it and its upper range scans every interface.
        for i in 0..40u32 {
            spans.push([2 * i, 2 * i + 2]);
            weights.push(4);
            spans.push([82 + i, 84 + i]);
            weights.push(4);
            spans.push([2 * i, 84 + i]);
            weights.push(16);
        }
        spans.push([7, 3]); // no stored entry
        weights.push(100);
        let n = 124usize;
        let cost = |a: usize, b: usize| -> u64 {
            spans
                .iter()
                .zip(&weights)
                .filter(|(s, _)| s[0] <= s[1] && (s[1] as usize) >= a && (s[0] as usize) < b)
                .map(|(_, &w)| w as u64)
                .sum()
        };
        let best = (1..n).map(|c| cost(0, c).max(cost(c, n))).min().unwrap();
        let b = balanced_ranges(&spans, &weights, n, 2);
        assert_eq!((b.len(), b[0], b[2]), (3, 0, n));
        assert_eq!(cost(0, b[1]).max(cost(b[1], n)), best);
        // The equal split is worse here (the interfaces all meet the upper half).
        assert!(cost(0, n / 2).max(cost(n / 2, n)) > best);
        for parts in [1, 3, 5, 200] {
            let b = balanced_ranges(&spans, &weights, n, parts);
            assert_eq!(b.len(), parts + 1);
            assert!(b.windows(2).all(|w| w[0] <= w[1]) && b[0] == 0 && b[parts] == n);
        }
    }

    /// Reference: the border terms equal the explicit products of the element matrix,
    /// `−K_fp û` and `ûᵀ K_pp û`, on a 4-dof element with two prescribed dofs.
    #[test]
    fn border_terms_are_the_prescribed_column_products() {
        // dofs 0, 3 prescribed with factors 1 and 0.5; 1, 2 free.
        let map = DofMap::new(4, &[(0, 1.0), (3, 0.5)]);
        let dofs = [0usize, 1, 2, 3];
        let k = DMatrix::from_fn(4, 4, |a, b| {
            let i = 4 * a + b;
            (i as f64 * 0.37).sin() + if i % 5 == 0 { 4.0 } else { 0.0 }
        });
        let u_hat = [1.0, 0.0, 0.0, 0.5];
        let mut rhs = vec![0.0; map.n_free];
        let mut kuu = 0.0;
        scatter_border(&map, &dofs, &k, &u_hat, &mut rhs, &mut kuu);
        for &(a, i) in [(1usize, 0usize), (2, 1)].iter() {
            let expect = -(k[(a, 0)] * 1.0 + k[(a, 3)] * 0.5);
            assert!((rhs[i] - expect).abs() < 1e-15);
        }
        let expect_kuu = k[(0, 0)] + 0.5 * k[(0, 3)] + 0.5 * k[(3, 0)] + 0.25 * k[(3, 3)];
        assert!((kuu - expect_kuu).abs() < 1e-14);
    }

    #[test]
    fn pattern_and_slots() {
        let map = DofMap::new(6, &[(0, 0.0)]);
        let e1 = [0usize, 1, 2, 3];
        let e2 = [2usize, 3, 4, 5];
        let p = SparsePattern::build(&map, [&e1[..], &e2[..]].into_iter());
        assert_eq!(p.n, 5);
        // free dofs 1..=5 → 0..=4; dof 1 couples 1,2,3 → rows 0,1,2 (all on or below the diagonal)
        assert_eq!(&p.row_idx[p.col_ptr[0]..p.col_ptr[1]], &[0, 1, 2]);
        // free dof 1 couples 0..=4: rows 1..=4 below the diagonal
        assert_eq!(&p.row_idx[p.col_ptr[1]..p.col_ptr[2]], &[1, 2, 3, 4]);
        // the last column holds its diagonal only
        assert_eq!(&p.row_idx[p.col_ptr[4]..p.col_ptr[5]], &[4]);
        assert_eq!(p.nnz_full(), 3 * 3 + 4 * 4 - 2 * 2);
        let mut s = Vec::new();
        p.slots(&map, &e1, &mut s);
        assert_eq!(s[0], NONE);
        assert_eq!(s[5] as usize, p.find(0, 0).unwrap());
        // local (1, 2) is free (0, 1): upper, not stored; (2, 1) is its lower mirror
        assert_eq!(s[6], NONE);
        assert_eq!(s[9] as usize, p.find(1, 0).unwrap());
    }

    /// Reference: a scatter split into value ranges (any number of them) gives the same bits as
    /// one range over the whole array (every value is summed in the same element order), and
    /// skips NONE slots.
    #[test]
    fn range_split_scatter_is_bit_identical() {
        let slots: Vec<Vec<u32>> = (0..40u32)
            .map(|e| {
                (0..16)
                    .map(|s| if s % 5 == 3 { NONE } else { (e * 7 + s * 13) % 97 })
                    .collect()
            })
            .collect();
        let ks: Vec<DMatrix<f64>> = (0..40)
            .map(|e| DMatrix::from_fn(4, 4, |a, b| ((e * 16 + 4 * a + b) as f64 * 0.731).sin() * 1e3))
            .collect();
        let mut whole = vec![0.0; 97];
        for (s, k) in slots.iter().zip(&ks) {
            scatter_matrix_range(s, k, 0, &mut whole);
        }
        for parts in [2usize, 3, 7] {
            let chunk = 97usize.div_ceil(parts);
            let mut split = vec![0.0; 97];
            for (c, v) in split.chunks_mut(chunk).enumerate() {
                for (s, k) in slots.iter().zip(&ks) {
                    scatter_matrix_range(s, k, (c * chunk) as u32, v);
                }
            }
            assert!(
                whole.iter().zip(&split).all(|(a, b)| a.to_bits() == b.to_bits()),
                "{parts} ranges"
            );
        }
        assert!(whole.iter().any(|v| *v != 0.0));
    }

    /// Reference: the force scatter split into dof ranges (any number of them) gives the same
    /// bits as the serial sum `force[dof] += f` in element order, with the dof lists of a
    /// sparse assembly (repeated dofs within and across elements).
    #[test]
    fn range_split_force_scatter_is_bit_identical() {
        let dofs: Vec<Vec<usize>> = (0..50usize)
            .map(|e| (0..12).map(|a| (e * 5 + a * 11) % 83).collect())
            .collect();
        let fs: Vec<Vec<f64>> = (0..50)
            .map(|e| (0..12).map(|a| ((e * 12 + a) as f64 * 0.377).cos() * 1e2).collect())
            .collect();
        let mut serial = vec![0.0; 83];
        for (d, f) in dofs.iter().zip(&fs) {
            for (&i, &v) in d.iter().zip(f) {
                serial[i] += v;
            }
        }
        for parts in [1usize, 2, 3, 8] {
            let chunk = 83usize.div_ceil(parts);
            let mut split = vec![0.0; 83];
            for (c, v) in split.chunks_mut(chunk).enumerate() {
                for (d, f) in dofs.iter().zip(&fs) {
                    scatter_vector_range(d, f, c * chunk, v);
                }
            }
            assert!(
                serial.iter().zip(&split).all(|(a, b)| a.to_bits() == b.to_bits()),
                "{parts} ranges"
            );
        }
        assert!(serial.iter().all(|v| *v != 0.0));
    }

    /// Reference: the symmetric product from the lower triangle equals the dense product of the
    /// full matrix assembled from the same element matrices (1e-14).
    #[test]
    fn symmetric_product_from_the_lower_triangle() {
        let map = DofMap::new(6, &[(0, 0.0)]);
        let elems = [[0usize, 1, 2, 3], [2, 3, 4, 5]];
        let p = SparsePattern::build(&map, elems.iter().map(|e| &e[..]));
        let mut values = vec![0.0; p.nnz()];
        let mut dense = [[0.0f64; 5]; 5];
        let mut slots = Vec::new();
        for (m, e) in elems.iter().enumerate() {
            // a symmetric element matrix
            let k: Vec<f64> = (0..16)
                .map(|s| {
                    let (a, b) = (s / 4, s % 4);
                    ((a + b + m) as f64 * 0.7).cos() + if a == b { 3.0 } else { 0.0 }
                })
                .collect();
            p.slots(&map, e, &mut slots);
            for (s, &slot) in slots.iter().enumerate() {
                if slot != NONE {
                    values[slot as usize] += k[s];
                }
                let (ia, ib) = (map.free_index[e[s / 4]], map.free_index[e[s % 4]]);
                if ia != NONE && ib != NONE {
                    dense[ia as usize][ib as usize] += k[s];
                }
            }
        }
        let x: Vec<f64> = (0..5).map(|i| 1.0 + 0.3 * i as f64).collect();
        let mut y = vec![0.0; 5];
        p.symmetric_mul_add(&values, &x, &mut y);
        for i in 0..5 {
            let yd: f64 = (0..5).map(|j| dense[i][j] * x[j]).sum();
            assert!(
                (y[i] - yd).abs() < 1e-14 * yd.abs().max(1.0),
                "row {i}: {} vs {yd}",
                y[i]
            );
        }
    }
}
