//! Property tests for the plant's and the sensors' math.

use proptest::prelude::*;
use srx_arm::experiment::ExperimentSection;
use srx_arm::model::Vec2;
use srx_sim_ecu::SimConfig;
use srx_sim_ecu::plant::{Plant, smooth_sign};
use srx_sim_ecu::sensors::quantise;
use srx_testkit::sim_ecu::unforced_energies;

fn config() -> SimConfig {
    SimConfig::with_experiment(ExperimentSection {
        name: "prop".into(),
        description: String::new(),
        duration_s: 1.0,
        rate_hz: 500.0,
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn quantised_positions_are_the_nearest_count(x in -5.0f64..5.0, res in 1e-6f64..1e-3) {
        let q = quantise(x, res);
        prop_assert!((q - x).abs() <= res / 2.0 * (1.0 + 1e-9));
        prop_assert_eq!(quantise(q, res), q);
    }

    #[test]
    fn smooth_sign_is_tanh_to_a_few_ulp(x in -50.0f64..50.0) {
        let (a, b) = (smooth_sign(x), x.tanh());
        prop_assert!((a - b).abs() <= 4.0 * f64::EPSILON * b.abs().max(f64::MIN_POSITIVE), "{} {} {}", x, a, b);
    }

    #[test]
    fn fast_dynamics_equal_the_shared_model(
        q1 in -3.0f64..3.0, q2 in -3.0f64..3.0, w1 in -5.0f64..5.0, w2 in -5.0f64..5.0,
        t1 in -60.0f64..60.0, t2 in -30.0f64..30.0,
    ) {
        let c = config();
        let p = Plant::new(&c.plant, c.internal_step_s());
        let (q, qd, tau) = (Vec2::new(q1, q2), Vec2::new(w1, w2), Vec2::new(t1, t2));
        let (a, b) = (p.acceleration(&q, &qd, &tau), p.acceleration_reference(&q, &qd, &tau));
        prop_assert!((a - b).norm() <= 1e-9 * (1.0 + b.norm()), "{:?} {:?}", a, b);
    }

    #[test]
    fn without_torque_or_person_energy_never_rises(
        q1 in -2.0f64..2.0, q2 in -2.0f64..2.0, w1 in -3.0f64..3.0, w2 in -3.0f64..3.0,
    ) {
        let mut c = config();
        c.plant.q0_rad = [q1, q2];
        c.plant.qd0_rad_s = [w1, w2];
        c.plant.bias_torque_nm = [0.0, 0.0];
        for w in unforced_energies(&c, 2000).windows(2) {
            let (e, e1) = (w[0], w[1]);
            prop_assert!(e1 <= e * (1.0 + 1e-9) + 1e-12, "{} -> {}", e, e1);
        }
    }
}
