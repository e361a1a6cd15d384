use rockcut_engine::calibrate::*;
use rockcut_proto::*;

fn granite() -> RockMaterial {
    RockMaterial { density_kg_m3: 2630.0, radius_min_m: 1e-3, radius_max_m: 1.5e-3, model: RockModel::Macro(MacroProperties::default()) }
}

#[test]
fn lac_du_bonnet() {
    let t = std::time::Instant::now();
    let r = calibrate_report(&granite(), &MacroProperties::default()).unwrap();
    let mut r2 = r.clone();
    r2.iterations.clear();
    println!("{r2:#?}");
    for s in &r.iterations { println!("{} Eb {:.4e} a {:.4} sb {:.4e} -> E {:?} nu {:?} S {:.4e} broken {} steps {} {:.2}s", s.stage, s.bond.modulus_pa, s.bond.shear_stiffness_ratio, s.bond.shear_strength_pa, s.young_modulus_pa, s.poisson_ratio, s.strength_pa, s.bonds_broken, s.steps, s.wall_time_s); }
    println!("total {:.1}s", t.elapsed().as_secs_f64());
}
