//! The paper's asserted claims (model page §6 items 1-6) hold on the coarse grids, and the reported
//! items are computed. This is the same code path as `reproduce_paper --fast`.

use nereis_paper::paper::{
    self, BladeStudy, RatioLaw, RatioStudy, Resolution, SandStudy, TurningStudy,
};

#[test]
fn asserted_claims_hold_on_the_fast_grids() {
    let res = Resolution::fast();
    let viscous = RatioStudy::run(RatioLaw::Viscous, &res, None).unwrap();
    let coulomb = RatioStudy::run(RatioLaw::Coulomb, &res, None).unwrap();
    let sand = SandStudy::run(&res, None).unwrap();
    let blades = BladeStudy::run(&res, None).unwrap();
    let turning = TurningStudy::run(&res, 10.0).unwrap();
    let claims = paper::claims(&viscous, &coulomb, &sand, &blades, &turning);
    assert_eq!(
        claims.iter().map(|c| c.item).collect::<Vec<_>>(),
        (1..=8).collect::<Vec<_>>()
    );
    for c in claims.iter().filter(|c| c.asserted) {
        assert!(
            c.holds,
            "item {} does not hold: {}\n  computed: {}",
            c.item, c.claim, c.figure
        );
    }
    // Independent anchors from the paper: Table I's single-blade perpendicular row fits mu ~ 0.88,
    // and the fine-sand speeds are of the order of the paper's 90-200 m/h.
    let mid = sand.value(1, 1, |m| m.velocity_m_per_h); // A = 30 deg, f = 1 Hz
    assert!(
        (90.0..=250.0).contains(&mid),
        "fine sand at 30 deg, 1 Hz: {mid} m/h"
    );
    let table = paper::summary_table(&claims);
    assert!(table.contains("[8]"));
}
