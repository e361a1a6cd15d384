//! A build and a calibration are cancellable: the packing and the lab runs ask
//! the driver's cancel check and give up with `EngineError::Cancelled` when it
//! says so.
mod common;
use rockcut_engine::{build_cancellable, calibrate, CalibrationInput, EngineError};
use rockcut_proto::*;
use std::cell::Cell;

/// A check that answers true from its `n`-th call on, counting its calls.
fn after(n: usize, calls: &Cell<usize>) -> impl Fn() -> bool + '_ {
    move || {
        calls.set(calls.get() + 1);
        calls.get() >= n
    }
}

#[test]
fn packing_a_block_stops_when_cancelled() {
    let calls = Cell::new(0);
    let r = build_cancellable(
        &common::bonded_block(3000, 1e7, 0.0),
        None,
        &after(3, &calls),
    );
    assert_eq!(r.err(), Some(EngineError::Cancelled));
    assert_eq!(calls.get(), 3, "asked until it said yes, then not again");
    // Never cancelled, the same scene builds (and asks along the way).
    let calls = Cell::new(0);
    assert!(build_cancellable(
        &common::bonded_block(3000, 1e7, 0.0),
        None,
        &after(usize::MAX, &calls)
    )
    .is_ok());
    assert!(calls.get() > 3);
}

#[test]
fn a_calibration_stops_when_cancelled() {
    let rock = RockMaterial {
        density_kg_m3: 2630.0,
        radius_min_m: 0.002,
        radius_max_m: 0.003,
        model: RockModel::Macro(MacroProperties {
            young_modulus_pa: 31e9,
            poisson_ratio: 0.21,
            ucs_pa: 1.31e8,
            tensile_strength_pa: 1.05e7,
            friction: 0.5,
            match_strength: Default::default(),
            law: None,
            fracture_toughness_pa_m05: None,
        }),
        joints: Vec::new(),
        materials: Vec::new(),
        layers: Vec::new(),
    };
    let input = CalibrationInput::of(&rock).unwrap();
    let calls = Cell::new(0);
    // Somewhere in the calibration (its specimen packings or its lab runs).
    let r = calibrate(&input, &after(2000, &calls), &mut |_| {});
    assert_eq!(r.err(), Some(EngineError::Cancelled));
    assert_eq!(calls.get(), 2000);
}
