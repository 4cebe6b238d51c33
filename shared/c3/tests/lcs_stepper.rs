//! A kept `LcsStepper` steps an LCS exactly as a fresh `Lcs::simulate` does — after other
//! problems of the same size went through its solver — and refuses an LCS of another size.

mod common;

use common::random_qp;
use knead_c3::LcsStepper;
use knead_lcp::generate::Rng;
use nalgebra::DVector;

#[test]
fn a_kept_stepper_gives_a_fresh_solvers_steps_bit_for_bit() {
    let mut rng = Rng::new(5);
    // Trials 7, 15, 23, 31 and 39 share m = 8 (1 + trial % 8): one stepper for all of them.
    let mut stepper = LcsStepper::new(8).unwrap();
    let mut stepped = 0;
    for trial in 0..40 {
        let (lcs, _, _, _, x0) = random_qp(trial, &mut rng);
        if lcs.nlambda() != 8 {
            continue;
        }
        let u = DVector::from_element(lcs.nu(), 0.1);
        let mut x = x0.clone();
        for k in 0..lcs.horizon() {
            let fresh = lcs.simulate(k, &x, &u);
            let kept = stepper.step(&lcs, k, &x, &u);
            assert_eq!(fresh, kept, "trial {trial}, step {k}");
            match kept {
                Some((next, _)) => x = next,
                None => break,
            }
            stepped += 1;
        }
    }
    assert!(stepped >= 5, "{stepped} steps compared");
    let (other, _, _, _, x0) = random_qp(0, &mut rng);
    assert_ne!(other.nlambda(), 8);
    let u = DVector::zeros(other.nu());
    assert!(stepper.step(&other, 0, &x0, &u).is_none());
}
