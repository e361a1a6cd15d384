//! 2D calibration (virtual biaxial and Brazilian tests): the biaxial modulus
//! of a triangular lattice against its closed form, and E, UCS and σt of a
//! random 2D rock. `cargo test -p rockcut-engine --test plane_lab -- --nocapture`
//! prints the figures.
use rockcut_engine::plane::lab::{
    biaxial, biaxial_packing, brazilian, cut_disc, hexagonal, Loading, PlaneRock,
};
use rockcut_engine::plane::packing::pack_rectangle;
use rockcut_engine::plane::Vec2;
use rockcut_proto::{BondSpec, ContactSpec};

const E_BOND: f64 = 50e9;
const KT_RATIO: f64 = 0.25;

fn rock(strength_pa: f64, r_min: f64, r_max: f64) -> PlaneRock {
    let bond = serde_json::json!({"modulus_pa": E_BOND, "shear_stiffness_ratio": KT_RATIO,
        "tensile_strength_pa": strength_pa, "shear_strength_pa": strength_pa});
    let contact = serde_json::json!({"young_modulus_pa": E_BOND, "friction": 0.5,
        "shear_stiffness_ratio": KT_RATIO});
    PlaneRock {
        radius_min_m: r_min,
        radius_max_m: r_max,
        density_kg_m3: 2700.0,
        bond: serde_json::from_value::<BondSpec>(bond).unwrap(),
        contact: serde_json::from_value::<ContactSpec>(contact).unwrap(),
        thickness_m: 0.01,
    }
}

fn loading(max_strain: f64, speed_ratio: f64) -> Loading {
    Loading {
        speed_ratio,
        local_damping: 0.7,
        max_strain,
        sample_steps: 20,
        seed: 4,
    }
}

/// A triangular lattice of equal discs bonded to its six neighbours is
/// affine under uniform strain, so its modulus has the closed form
/// E = 2√3 kn (kn + kt) / (3 kn + kt) / t with kn = E_b λ t (Griffiths &
/// Mustoe 2001). A strip of finite width has free edges that soften it by
/// O(1/n_x) (measured: 10.1 % at 10 discs across, 5.3 % at 20, 2.8 % at 40),
/// so the biaxial's E (gauge strain, frictionless platens, slow loading) of
/// strips 10 and 20 discs wide is extrapolated to infinite width
/// (E∞ = 2 E₂₀ − E₁₀) and compared with the closed form: within 1 %.
#[test]
fn the_biaxial_modulus_of_a_triangular_lattice_matches_its_closed_form_within_1_percent() {
    let r = 1e-3;
    let rock = rock(1e30, r, r);
    let mut load = loading(2e-4, 3e-6);
    load.local_damping = 0.3;
    let modulus = |nx: usize| {
        let res = biaxial(&rock, hexagonal(nx, 40, r), &load).unwrap();
        let bonds = nx * 40 * 3 - 2 * 40 - 2 * nx + 1;
        assert_eq!(res.bonds, bonds, "every neighbour bonded");
        res.young_modulus_pa
    };
    let (e10, e20) = (modulus(10), modulus(20));
    let (kn, kt) = (
        E_BOND * rock.thickness_m,
        KT_RATIO * E_BOND * rock.thickness_m,
    );
    let exact = 2.0 * 3f64.sqrt() * kn * (kn + kt) / (3.0 * kn + kt) / rock.thickness_m;
    let extrapolated = 2.0 * e20 - e10;
    let error = (extrapolated - exact).abs() / exact;
    println!(
        "lattice biaxial: E(10 wide) = {e10:.4e} Pa, E(20 wide) = {e20:.4e} Pa, extrapolated \
         {extrapolated:.4e} Pa, closed form {exact:.4e} Pa, error {:.3} %",
        100.0 * error
    );
    assert!(e10 < e20 && e20 < exact, "the edges soften a finite strip");
    assert!(error < 0.01, "E = {extrapolated:.4e}, expected {exact:.4e}");
}

/// A random 2D rock fails in the biaxial (a peak, then the stress falls below
/// half of it) and the Brazilian; compression is stronger than tension, and
/// its modulus is below the fully bonded lattice's (fewer bonds per disc).
#[test]
fn a_random_2d_rock_gives_e_ucs_and_brazilian_tensile_strength() {
    let rock = rock(50e6, 1e-3, 1.5e-3);
    let packing = biaxial_packing(&rock, 0.04, 0.08, 4).unwrap();
    let b = biaxial(&rock, packing, &loading(0.02, 1e-4)).unwrap();
    let square = pack_rectangle(
        Vec2::zeros(),
        Vec2::new(0.06, 0.06),
        rock.radius_min_m,
        rock.radius_max_m,
        4,
        &rockcut_engine::never,
        "square",
    )
    .unwrap();
    let d = 0.06;
    let z = brazilian(&rock, cut_disc(&square, d), d, &loading(0.02, 1e-4)).unwrap();
    println!(
        "random 2D rock: E = {:.4e} Pa, UCS = {:.4e} Pa ({} of {} bonds broken, {} steps); \
         Brazilian sigma_t = 2F/(pi D t) = {:.4e} Pa (F = {:.4e} N, {} broken, {} steps); UCS/sigma_t = {:.2}",
        b.young_modulus_pa,
        b.strength_pa,
        b.bonds_broken,
        b.bonds,
        b.steps,
        z.tensile_strength_pa,
        z.peak_force_n,
        z.bonds_broken,
        z.steps,
        b.strength_pa / z.tensile_strength_pa
    );
    let kn = E_BOND;
    let lattice = 2.0 * 3f64.sqrt() * kn * (kn + KT_RATIO * kn) / (3.0 * kn + KT_RATIO * kn);
    assert!(b.young_modulus_pa > 0.05 * lattice && b.young_modulus_pa < lattice);
    let (last_b, last_z) = (b.curve.last().unwrap()[1], z.curve.last().unwrap()[1]);
    assert!(
        last_b < 0.5 * b.strength_pa && b.bonds_broken > 0,
        "biaxial failed"
    );
    assert!(
        last_z < 0.5 * z.peak_force_n && z.bonds_broken > 0,
        "Brazilian failed"
    );
    let expected = 2.0 * z.peak_force_n / (std::f64::consts::PI * d * rock.thickness_m);
    assert_eq!(z.tensile_strength_pa, expected);
    assert!(b.strength_pa > z.tensile_strength_pa);
}
