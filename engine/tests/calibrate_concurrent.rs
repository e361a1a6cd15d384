//! Two calibrations of different rocks run side by side (no process-wide lock
//! serialises them) and each ends with its own result.
use rockcut_engine::calibrate::*;
use rockcut_engine::never;
use rockcut_proto::*;
use std::time::Instant;

fn rock(target: &MacroProperties) -> RockMaterial {
    RockMaterial {
        density_kg_m3: 2630.0,
        radius_min_m: 1e-3,
        radius_max_m: 1.5e-3,
        model: RockModel::Macro(target.clone()),
        joints: Vec::new(),
        materials: Vec::new(),
        layers: Vec::new(),
    }
}

/// Calibrate on this thread; (report, when its first virtual test ended, when it ended).
fn timed_calibration(target: MacroProperties) -> (Calibration, Instant, Instant) {
    let mut first = None;
    let input = CalibrationInput::of(&rock(&target)).unwrap();
    let r = calibrate(&input, &never, &mut |_| {
        first.get_or_insert_with(Instant::now);
    })
    .unwrap();
    (r, first.expect("progress was reported"), Instant::now())
}

#[test]
fn two_rocks_calibrate_concurrently_with_their_own_results() {
    let a = MacroProperties::default();
    let b = MacroProperties {
        young_modulus_pa: 0.5 * a.young_modulus_pa,
        ucs_pa: 0.5 * a.ucs_pa,
        tensile_strength_pa: 0.5 * a.tensile_strength_pa,
        ..a.clone()
    };
    let (ta, tb) = std::thread::scope(|s| {
        let ha = s.spawn(|| timed_calibration(a.clone()));
        let hb = s.spawn(|| timed_calibration(b.clone()));
        (ha.join().unwrap(), hb.join().unwrap())
    });
    // They overlapped: each had finished a virtual test before the other ended.
    assert!(
        ta.1 < tb.2 && tb.1 < ta.2,
        "the calibrations ran one after the other"
    );
    for (r, target) in [(&ta.0, &a), (&tb.0, &b)] {
        assert_eq!(&r.input.target, target);
        // Each reached its own E within the calibration's 5 % requirement.
        assert!(r.converged, "{r:?}");
        let e = r.fit(YOUNG_MODULUS).unwrap();
        assert_eq!(e.target, target.young_modulus_pa);
        assert!(e.rel_error.abs() < 0.05, "{e:?}");
    }
}
