//! Shear plasticity inside the sub-domains of cut (augmented) elements conserves energy.
//!
//! Reference: the energy ledger of DESIGN.md 5 (external work = stored + dissipated) must hold
//! within 1 % on every increment; the Ramberg–Osgood law of DESIGN.md 3.4 acts at every ply
//! integration point, including the sub-domain points of mathematical elements ME1 and ME2.
//! Case: the DNT baseline on a coarse mesh (le = 0.4 mm) loaded to U = 0.25 mm, where the split
//! and transverse cracks have formed near the notch and the shear there is past τ0.
//! Tolerances: balance ≤ 1 %; plastic shear strain > 1e-6 in at least one point of each of ME1
//! and ME2 of some cut element; the plastic dissipation ledger equals the sum of the point
//! dissipations (1e-9 relative).

use afem::components::{CutElement, Ply, PlyElement, PlyIntegration};
use afem::config::CaseConfig;
use afem::element::physical_derivatives;
use afem::resources::{History, MeshGeometry};
use afem::run::{run_case, RunOptions};

#[test]
fn plasticity_in_cut_elements_conserves_energy() {
    let path = afem::source_root().join("assets/dnt_baseline.toml");
    let mut case = CaseConfig::load(&path).unwrap();
    case.mesh.element_size = 0.4;
    case.load.max_displacement = 0.25;
    case.load.increments = 10;
    case.validate().unwrap();
    let mut o = run_case(&case, &RunOptions::in_memory(1), |_| {}).unwrap();
    let h = o.world.resource::<History>().clone();
    assert!(!h.rows.is_empty());
    for r in &h.rows {
        assert!(
            r.energy_balance_error < 0.01,
            "increment {}: balance error {}",
            r.increment,
            r.energy_balance_error
        );
    }
    let last = h.rows.last().unwrap();
    assert!(last.cut_elements > 0, "no element was augmented");
    assert!(last.plastic_energy_mj > 0.0);

    let mesh = o.world.resource::<MeshGeometry>().clone();
    let mut q = o.world.query::<(&PlyElement, &PlyIntegration, Option<&CutElement>)>();
    let mut plies = o.world.query::<&Ply>();
    let thickness: Vec<f64> = {
        let mut t: Vec<(usize, f64)> = plies.iter(&o.world).map(|p| (p.index, p.thickness_mm)).collect();
        t.sort_by_key(|x| x.0);
        t.into_iter().map(|x| x.1).collect()
    };
    let mut both_sides_plastic = 0;
    let mut dissipation = 0.0;
    let ro = afem::plasticity::RambergOsgood {
        g12: 4340.0,
        tau0: 30.0,
        alpha: 0.01,
        n: 6.8,
    };
    for (el, ip, cut) in q.iter(&o.world) {
        let xy = el.nodes.map(|n| mesh.mesh.nodes[n]);
        for (pt, st) in ip.points.iter().zip(&ip.committed) {
            let det = physical_derivatives(&xy, pt[0], pt[1]).1;
            dissipation += ro.dissipation(st.shear.accumulated) * pt[2] * det * thickness[el.ply_index];
        }
        if let Some(c) = cut {
            let me1 = ip.committed[..c.split].iter().any(|s| s.shear.accumulated > 1e-6);
            let me2 = ip.committed[c.split..].iter().any(|s| s.shear.accumulated > 1e-6);
            if me1 && me2 {
                both_sides_plastic += 1;
            }
        }
    }
    assert!(
        both_sides_plastic > 0,
        "no cut element has plastic strain in both sub-domains"
    );
    assert!(
        (dissipation - last.plastic_energy_mj).abs() <= 1e-9 * last.plastic_energy_mj,
        "point dissipation {dissipation} vs ledger {}",
        last.plastic_energy_mj
    );
    println!(
        "cut elements {}, with plasticity on both sides {both_sides_plastic}; plastic energy {:.4e} mJ; max balance error {:.2e}",
        last.cut_elements,
        last.plastic_energy_mj,
        h.rows.iter().map(|r| r.energy_balance_error).fold(0.0, f64::max)
    );
}
