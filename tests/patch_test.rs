//! Reference: DESIGN.md 7.3 — the patch test for the 4-node plane-stress ply quadrilateral
//! (`afem::element::quad4_ply`) with a rotated orthotropic ply (θ = 30°, linear shear).
//!
//! A patch of distorted quads (4 around one interior node moved off-centre, and a 3×3 patch with
//! four distorted interior nodes) is assembled by hand from the element kernel; a linear
//! displacement field u = a + A x (all three constant strains plus a rigid rotation and
//! translation) is imposed on the boundary nodes and the interior nodes are solved for with a
//! small dense solve. A conforming, consistent element must reproduce the linear field exactly:
//!
//! * interior displacements equal the linear field (1e-9 relative to the largest displacement);
//! * every integration-point strain equals ε and every stress equals D·ε, with D = Tᵀ Q T written
//!   out here independently of the library (1e-9 relative);
//! * the interior nodal forces vanish and each boundary node's force equals the consistent
//!   traction load t σ·(n₁ℓ₁ + n₂ℓ₂)/2 of its two boundary edges (1e-9 relative).
//!
//! All tolerances are round-off level: any element-level inconsistency (wrong Jacobian, wrong B,
//! wrong rotation of D) shows up as an O(1) error on distorted geometry.

use afem::element::{quad4_ply, GAUSS_2X2};
use afem::material::{PlyLaw, PlyPoint};

const THICKNESS: f64 = 0.127;
const TOL: f64 = 1e-9;

fn law(angle_deg: f64) -> PlyLaw {
    PlyLaw {
        e1: 43900.0,
        e2: 15400.0,
        nu12: 0.3,
        g12: 4340.0,
        angle: angle_deg.to_radians(),
        shear: None,
        rupture_strain: None,
    }
}

/// Rotated plane-stress stiffness Q̄ (Jones, Mechanics of Composite Materials, eq. 2.84),
/// row-major, for engineering shear strain.
fn q_bar(l: &PlyLaw) -> [f64; 9] {
    let nu21 = l.nu12 * l.e2 / l.e1;
    let d = 1.0 - l.nu12 * nu21;
    let (q11, q22, q12, q66) = (l.e1 / d, l.e2 / d, l.nu12 * l.e2 / d, l.g12);
    let (s, c) = l.angle.sin_cos();
    let (c2, s2) = (c * c, s * s);
    let b11 = q11 * c2 * c2 + 2.0 * (q12 + 2.0 * q66) * s2 * c2 + q22 * s2 * s2;
    let b12 = (q11 + q22 - 4.0 * q66) * s2 * c2 + q12 * (s2 * s2 + c2 * c2);
    let b22 = q11 * s2 * s2 + 2.0 * (q12 + 2.0 * q66) * s2 * c2 + q22 * c2 * c2;
    let b16 = (q11 - q12 - 2.0 * q66) * s * c2 * c + (q12 - q22 + 2.0 * q66) * s2 * s * c;
    let b26 = (q11 - q12 - 2.0 * q66) * s2 * s * c + (q12 - q22 + 2.0 * q66) * s * c2 * c;
    let b66 = (q11 + q22 - 2.0 * q12 - 2.0 * q66) * s2 * c2 + q66 * (s2 * s2 + c2 * c2);
    [b11, b12, b16, b12, b22, b26, b16, b26, b66]
}

/// A patch: node coordinates, quads (counter-clockwise), which nodes are interior.
struct Patch {
    nodes: Vec<[f64; 2]>,
    quads: Vec<[usize; 4]>,
    interior: Vec<bool>,
}

/// A structured (n+1)×(n+1)-node patch on [0, n]² whose nodes are moved by `perturb(i, j)`.
fn grid_patch(n: usize, perturb: impl Fn(usize, usize) -> [f64; 2]) -> Patch {
    let id = |i: usize, j: usize| j * (n + 1) + i;
    let mut nodes = Vec::new();
    let mut interior = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let d = perturb(i, j);
            nodes.push([i as f64 + d[0], j as f64 + d[1]]);
            interior.push(i > 0 && i < n && j > 0 && j < n);
        }
    }
    let mut quads = Vec::new();
    for j in 0..n {
        for i in 0..n {
            quads.push([id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Patch { nodes, quads, interior }
}

/// Linear field u = a + A x: strains (εx, εy, γxy), rotation ω and translation (a, b).
#[derive(Clone, Copy)]
struct Linear {
    eps: [f64; 3],
    omega: f64,
    shift: [f64; 2],
}

impl Linear {
    fn at(&self, p: [f64; 2]) -> [f64; 2] {
        let [ex, ey, g] = self.eps;
        [
            self.shift[0] + ex * p[0] + (0.5 * g - self.omega) * p[1],
            self.shift[1] + (0.5 * g + self.omega) * p[0] + ey * p[1],
        ]
    }
}

fn element_xy(p: &Patch, q: usize) -> [[f64; 2]; 4] {
    p.quads[q].map(|n| p.nodes[n])
}

/// Evaluates element q at nodal displacements `u` (global vector): (k, f, trial points).
fn eval(p: &Patch, q: usize, u: &[f64], l: &PlyLaw) -> (afem::element::Matrix8, [f64; 8], [PlyPoint; 4]) {
    let xy = element_xy(p, q);
    let mut ue = [0.0; 8];
    for (a, &n) in p.quads[q].iter().enumerate() {
        ue[2 * a] = u[2 * n];
        ue[2 * a + 1] = u[2 * n + 1];
    }
    let committed = [PlyPoint::default(); 4];
    let mut trial = [PlyPoint::default(); 4];
    let mut k = afem::element::Matrix8::zeros();
    let mut f = [0.0; 8];
    quad4_ply(
        &xy,
        &ue,
        THICKNESS,
        l,
        &GAUSS_2X2,
        &committed,
        &mut trial,
        Some(&mut k),
        &mut f,
    );
    (k, f, trial)
}

/// Dense solve A x = b by Gaussian elimination with partial pivoting (A is n×n row-major).
fn solve_dense(mut a: Vec<f64>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for col in 0..n {
        let piv = (col..n)
            .max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs()))
            .unwrap();
        assert!(a[piv * n + col].abs() > 0.0, "singular patch matrix");
        if piv != col {
            for c in 0..n {
                a.swap(piv * n + c, col * n + c);
            }
            b.swap(piv, col);
        }
        for r in col + 1..n {
            let m = a[r * n + col] / a[col * n + col];
            for c in col..n {
                a[r * n + c] -= m * a[col * n + c];
            }
            b[r] -= m * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|c| a[r * n + c] * x[c]).sum();
        x[r] = (b[r] - s) / a[r * n + r];
    }
    x
}

/// Runs the patch test for one patch, law and linear field; returns the worst relative errors
/// (displacement, strain, stress, nodal force).
fn patch_test(p: &Patch, l: &PlyLaw, field: Linear) -> [f64; 4] {
    patch_test_with(p, l, field, |_, v| v)
}

/// As [`patch_test`], with boundary node n given the value `bc(n, field value)`.
fn patch_test_with(p: &Patch, l: &PlyLaw, field: Linear, bc: impl Fn(usize, [f64; 2]) -> [f64; 2]) -> [f64; 4] {
    let nn = p.nodes.len();
    let ndof = 2 * nn;
    // Every integration point of the distorted patch must have det J > 0.
    for q in 0..p.quads.len() {
        let xy = element_xy(p, q);
        for g in GAUSS_2X2 {
            let (_, det) = afem::element::physical_derivatives(&xy, g[0], g[1]);
            assert!(det > 0.0, "element {q} is inverted (det J = {det})");
        }
    }
    // Assemble K (the law is linear, so K does not depend on u).
    let zero = vec![0.0; ndof];
    let mut kg = vec![0.0; ndof * ndof];
    for q in 0..p.quads.len() {
        let (k, _, _) = eval(p, q, &zero, l);
        let dofs: Vec<usize> = p.quads[q].iter().flat_map(|&n| [2 * n, 2 * n + 1]).collect();
        for (a, &da) in dofs.iter().enumerate() {
            for (b, &db) in dofs.iter().enumerate() {
                kg[da * ndof + db] += k[(a, b)];
            }
        }
    }
    // Boundary values from the linear field; interior solved from K_ii u_i = −K_ib u_b.
    let mut u = vec![0.0; ndof];
    let free: Vec<usize> = (0..ndof).filter(|&d| p.interior[d / 2]).collect();
    for n in 0..nn {
        if !p.interior[n] {
            let v = bc(n, field.at(p.nodes[n]));
            u[2 * n] = v[0];
            u[2 * n + 1] = v[1];
        }
    }
    let nf = free.len();
    let mut a = vec![0.0; nf * nf];
    let mut rhs = vec![0.0; nf];
    for (i, &di) in free.iter().enumerate() {
        for (j, &dj) in free.iter().enumerate() {
            a[i * nf + j] = kg[di * ndof + dj];
        }
        rhs[i] = -(0..ndof)
            .filter(|&d| !p.interior[d / 2])
            .map(|d| kg[di * ndof + d] * u[d])
            .sum::<f64>();
    }
    let x = solve_dense(a, rhs);
    for (i, &d) in free.iter().enumerate() {
        u[d] = x[i];
    }

    // Interior displacements against the linear field.
    let umax = (0..nn)
        .map(|n| {
            let v = field.at(p.nodes[n]);
            v[0].abs().max(v[1].abs())
        })
        .fold(0.0, f64::max);
    let mut err_u: f64 = 0.0;
    for n in (0..nn).filter(|&n| p.interior[n]) {
        let v = field.at(p.nodes[n]);
        err_u = err_u.max((u[2 * n] - v[0]).abs().max((u[2 * n + 1] - v[1]).abs()) / umax);
    }

    // Integration-point strains and stresses; assembled internal forces.
    let d = q_bar(l);
    let lib_d = l.elastic_global();
    for i in 0..9 {
        assert!(
            (d[i] - lib_d[i]).abs() <= 1e-12 * d[0].abs(),
            "library D[{i}] = {} vs Q̄ = {}",
            lib_d[i],
            d[i]
        );
    }
    let eps = field.eps;
    let sig = [
        d[0] * eps[0] + d[1] * eps[1] + d[2] * eps[2],
        d[3] * eps[0] + d[4] * eps[1] + d[5] * eps[2],
        d[6] * eps[0] + d[7] * eps[1] + d[8] * eps[2],
    ];
    let emax = eps.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    let smax = sig.iter().fold(0.0f64, |m, s| m.max(s.abs()));
    let (mut err_e, mut err_s): (f64, f64) = (0.0, 0.0);
    let mut fg = vec![0.0; ndof];
    for q in 0..p.quads.len() {
        let (_, f, trial) = eval(p, q, &u, l);
        for pt in &trial {
            for i in 0..3 {
                err_e = err_e.max((pt.strain[i] - eps[i]).abs() / emax);
                err_s = err_s.max((pt.stress[i] - sig[i]).abs() / smax);
            }
        }
        for (a, &n) in p.quads[q].iter().enumerate() {
            fg[2 * n] += f[2 * a];
            fg[2 * n + 1] += f[2 * a + 1];
        }
    }

    // Nodal forces: zero inside, consistent traction loads on the boundary. The boundary is the
    // set of element edges used by one element only; an edge a→b (counter-clockwise) has the
    // outward normal times length (y_b − y_a, −(x_b − x_a)).
    let mut expected = vec![0.0; ndof];
    let mut edges: Vec<(usize, usize)> = Vec::new();
    for quad in &p.quads {
        for a in 0..4 {
            edges.push((quad[a], quad[(a + 1) % 4]));
        }
    }
    for &(na, nb) in &edges {
        if edges.iter().any(|&(c, d)| c == nb && d == na) {
            continue; // interior edge
        }
        let (pa, pb) = (p.nodes[na], p.nodes[nb]);
        let nl = [pb[1] - pa[1], -(pb[0] - pa[0])]; // n·ℓ
        let tx = sig[0] * nl[0] + sig[2] * nl[1];
        let ty = sig[2] * nl[0] + sig[1] * nl[1];
        for n in [na, nb] {
            expected[2 * n] += 0.5 * THICKNESS * tx;
            expected[2 * n + 1] += 0.5 * THICKNESS * ty;
        }
    }
    let fmax = expected.iter().fold(0.0f64, |m, f| m.max(f.abs()));
    let err_f = (0..ndof)
        .map(|i| (fg[i] - expected[i]).abs() / fmax)
        .fold(0.0, f64::max);
    [err_u, err_e, err_s, err_f]
}

fn fields() -> Vec<(&'static str, Linear)> {
    let none = Linear {
        eps: [0.0; 3],
        omega: 0.0,
        shift: [0.0; 2],
    };
    vec![
        (
            "εx",
            Linear {
                eps: [1e-3, 0.0, 0.0],
                ..none
            },
        ),
        (
            "εy",
            Linear {
                eps: [0.0, 1e-3, 0.0],
                ..none
            },
        ),
        (
            "γxy",
            Linear {
                eps: [0.0, 0.0, 1e-3],
                ..none
            },
        ),
        (
            "combined + rigid motion",
            Linear {
                eps: [1.2e-3, -4.5e-4, 8.0e-4],
                omega: 3.0e-3,
                shift: [0.02, -0.01],
            },
        ),
    ]
}

fn check(name: &str, p: &Patch, angle: f64) {
    let l = law(angle);
    for (fname, field) in fields() {
        let [eu, ee, es, ef] = patch_test(p, &l, field);
        println!("{name}, θ = {angle}°, {fname}: u {eu:.1e}, ε {ee:.1e}, σ {es:.1e}, f {ef:.1e}");
        assert!(eu < TOL, "{name} {fname}: interior displacement error {eu:e}");
        assert!(ee < TOL, "{name} {fname}: strain error {ee:e}");
        assert!(es < TOL, "{name} {fname}: stress ≠ D·ε by {es:e}");
        assert!(ef < TOL, "{name} {fname}: nodal force error {ef:e}");
    }
}

/// Four distorted quads around one interior node moved off-centre (corners moved too).
fn four_quad_patch() -> Patch {
    grid_patch(2, |i, j| match (i, j) {
        (1, 1) => [-0.31, 0.27], // the interior node, well off-centre
        (0, 0) => [0.05, -0.08],
        (1, 0) => [0.12, 0.10],
        (2, 0) => [-0.06, -0.15],
        (0, 1) => [-0.14, -0.05],
        (2, 1) => [0.18, 0.09],
        (0, 2) => [0.10, 0.04],
        (1, 2) => [-0.2, 0.16],
        _ => [-0.09, -0.12],
    })
}

#[test]
fn four_distorted_quads_rotated_ply() {
    check("4-quad patch", &four_quad_patch(), 30.0);
}

#[test]
fn nine_distorted_quads_several_angles() {
    // Deterministic pseudo-random distortion of every node by up to ±0.3 of the spacing.
    let patch = grid_patch(3, |i, j| {
        let h = |k: u64| {
            let mut x = (i as u64 * 7919 + j as u64 * 104_729 + k * 15_485_863) ^ 0x9E37_79B9;
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            ((x >> 33) as f64 / (1u64 << 31) as f64) - 0.5
        };
        [0.6 * h(1), 0.6 * h(2)]
    });
    for angle in [30.0, -45.0, 75.0] {
        check("9-quad patch", &patch, angle);
    }
}

#[test]
fn patch_test_detects_a_non_linear_field() {
    // The checks must be able to fail: moving one boundary node's prescribed value off the
    // linear field (by 10 % of the field's largest displacement gradient times the spacing)
    // leaves non-constant strains in the patch.
    let p = four_quad_patch();
    let field = fields()[3].1;
    let [_, ee, es, ef] = patch_test_with(
        &p,
        &law(30.0),
        field,
        |n, v| {
            if n == 1 {
                [v[0] + 1e-4, v[1]]
            } else {
                v
            }
        },
    );
    println!("perturbed boundary value: ε {ee:.1e}, σ {es:.1e}, f {ef:.1e}");
    assert!(
        ee > 1e-3 && es > 1e-3 && ef > 1e-3,
        "a non-linear field went undetected"
    );
}
