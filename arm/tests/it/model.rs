//! The robot model of `srx_arm::model` against its defining identities:
//! the regressor reproduces M qrdd + C qrd, C is the Christoffel matrix of M
//! (so Mdot - 2C is skew-symmetric), the Jacobians are the derivatives of the
//! maps they belong to, and inverse kinematics inverts forward kinematics.

use nalgebra::{Matrix2, Vector2, Vector3};
use proptest::prelude::*;
use srx_arm::model::{ArmParams, Camera, coriolis, forward_dynamics, inertia, inertia_dot, kinetic_energy, regressor};

type V2 = Vector2<f64>;
type M2 = Matrix2<f64>;

fn angle() -> std::ops::Range<f64> {
    -std::f64::consts::PI..std::f64::consts::PI
}
fn rate() -> std::ops::Range<f64> {
    -5.0..5.0f64
}
fn v2(s: impl Strategy<Value = f64> + Clone) -> impl Strategy<Value = V2> {
    (s.clone(), s).prop_map(|(a, b)| V2::new(a, b))
}
/// Physically meaningful parameters: th1, th3 > 0, th1 th3 > th2^2 margin.
fn theta() -> impl Strategy<Value = Vector3<f64>> {
    (0.2..3.0f64, 0.0..0.5f64, 0.05..0.5f64).prop_map(|(a, b, c)| {
        // keep M positive definite for every q2: th1 > th3 + 2|th2| + margin
        Vector3::new(a + c + 2.0 * b + 0.01, b, c)
    })
}

const H: f64 = 1e-6;

fn close(a: &M2, b: &M2, tol: f64) -> bool {
    (a - b).abs().max() <= tol * (1.0 + b.abs().max())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]

    /// Y_d theta = M(q) qrdd + C(q, qd) qrd at random states, to 1e-12.
    #[test]
    fn regressor_reproduces_the_dynamics(th in theta(), q in v2(angle()), qd in v2(rate()), qrd in v2(rate()), qrdd in v2(-20.0..20.0f64)) {
        let direct = inertia(&th, &q) * qrdd + coriolis(&th, &q, &qd) * qrd;
        let via_y = regressor(&q, &qd, &qrd, &qrdd) * th;
        let scale = 1.0 + direct.abs().max();
        prop_assert!((direct - via_y).abs().max() <= 1e-12 * scale, "{direct} vs {via_y}");
    }

    /// Mdot - 2C is skew-symmetric, and inertia_dot is the time derivative of M.
    #[test]
    fn mdot_minus_2c_is_skew(th in theta(), q in v2(angle()), qd in v2(rate())) {
        let n = inertia_dot(&th, &q, &qd) - coriolis(&th, &q, &qd) * 2.0;
        prop_assert!((n + n.transpose()).abs().max() <= 1e-12 * (1.0 + n.abs().max()));
        let fd = (inertia(&th, &(q + qd * H)) - inertia(&th, &(q - qd * H))) / (2.0 * H);
        prop_assert!(close(&inertia_dot(&th, &q, &qd), &fd, 1e-7));
    }

    /// C is the Christoffel matrix of M: C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k.
    /// (Skew-symmetry alone would also accept C + any skew matrix.)
    #[test]
    fn coriolis_is_christoffel(th in theta(), q in v2(angle()), qd in v2(rate())) {
        let dm = |k: usize| {
            let mut e = V2::zeros();
            e[k] = H;
            (inertia(&th, &(q + e)) - inertia(&th, &(q - e))) / (2.0 * H)
        };
        let d = [dm(0), dm(1)];
        let mut c = M2::zeros();
        for i in 0..2 {
            for j in 0..2 {
                for k in 0..2 {
                    c[(i, j)] += 0.5 * (d[k][(i, j)] + d[j][(i, k)] - d[i][(j, k)]) * qd[k];
                }
            }
        }
        prop_assert!(close(&coriolis(&th, &q, &qd), &c, 1e-7), "{} vs {c}", coriolis(&th, &q, &qd));
    }

    /// Forward dynamics solves (3): M qdd + C qd = tau; and the power balance
    /// d/dt (1/2 qd^T M qd) = qd^T tau holds (passivity of the arm).
    #[test]
    fn forward_dynamics_solves_and_is_passive(th in theta(), q in v2(angle()), qd in v2(rate()), tau in v2(-10.0..10.0f64)) {
        let qdd = forward_dynamics(&th, &q, &qd, &tau).expect("M is positive definite");
        let lhs = inertia(&th, &q) * qdd + coriolis(&th, &q, &qd) * qd;
        prop_assert!((lhs - tau).abs().max() <= 1e-10 * (1.0 + tau.abs().max()));
        let ke = |s: f64| kinetic_energy(&th, &(q + qd * s + qdd * (0.5 * s * s)), &(qd + qdd * s));
        let de = (ke(H) - ke(-H)) / (2.0 * H);
        prop_assert!((de - qd.dot(&tau)).abs() <= 1e-6 * (1.0 + qd.dot(&tau).abs() + de.abs()));
    }

    /// J_r(q) against central differences of r(q); Jdot_r against differences of J_r.
    #[test]
    fn jacobians_match_finite_differences(q in v2(angle()), qd in v2(rate())) {
        let kin = ArmParams::default().kinematics();
        let mut fd = M2::zeros();
        for k in 0..2 {
            let mut e = V2::zeros();
            e[k] = H;
            fd.set_column(k, &((kin.position(&(q + e)) - kin.position(&(q - e))) / (2.0 * H)));
        }
        prop_assert!(close(&kin.jacobian(&q), &fd, 1e-8));
        let fd_dot = (kin.jacobian(&(q + qd * H)) - kin.jacobian(&(q - qd * H))) / (2.0 * H);
        prop_assert!(close(&kin.jacobian_dot(&q, &qd), &fd_dot, 1e-7));
    }

    /// J = J_I J_r (2) is the derivative of q -> image(position(q)), and
    /// to_plane inverts image.
    #[test]
    fn camera_jacobian_and_inverse(q in v2(angle()), k in 5.0..50.0f64, phi in angle(), o in v2(-10.0..10.0f64)) {
        let kin = ArmParams::default().kinematics();
        let cam = Camera { k, phi, offset: [o[0], o[1]] };
        let mut fd = M2::zeros();
        for j in 0..2 {
            let mut e = V2::zeros();
            e[j] = H;
            let xp = cam.image(&kin.position(&(q + e)));
            let xm = cam.image(&kin.position(&(q - e)));
            fd.set_column(j, &((xp - xm) / (2.0 * H)));
        }
        prop_assert!(close(&cam.joint_jacobian(&kin, &q), &fd, 1e-7));
        let r = kin.position(&q);
        prop_assert!((cam.to_plane(&cam.image(&r)) - r).norm() <= 1e-12);
    }

    /// Inverse kinematics: r(inverse(r(q))) = r(q), and with the elbow sign of q
    /// the angles themselves come back (modulo 2 pi).
    #[test]
    fn inverse_kinematics_round_trip(q1 in angle(), q2 in prop_oneof![0.05..3.09f64, -3.09..-0.05f64]) {
        let kin = ArmParams::default().kinematics();
        let q = V2::new(q1, q2);
        let r = kin.position(&q);
        let back = kin.inverse(&r, q2 >= 0.0).expect("a reachable point");
        prop_assert!((kin.position(&back) - r).norm() <= 1e-12);
        let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
        prop_assert!(wrap(back[0] - q1).abs() <= 1e-9 && wrap(back[1] - q2).abs() <= 1e-9, "{q} -> {back}");
        let other = kin.inverse(&r, q2 < 0.0).expect("a reachable point");
        prop_assert!((kin.position(&other) - r).norm() <= 1e-12);
    }
}

/// Points out of reach have no inverse kinematics; the boundary ones do.
#[test]
fn inverse_kinematics_reach() {
    let kin = ArmParams::default().kinematics();
    assert!(kin.inverse(&V2::new(0.61, 0.0), true).is_none());
    assert!(kin.inverse(&V2::new(0.05, 0.0), true).is_none());
    assert!(kin.inverse(&V2::new(0.0, 0.6), true).is_some());
}

/// M(q) of the default arm is symmetric positive definite over the whole range of q2.
#[test]
fn default_inertia_is_positive_definite() {
    let th = ArmParams::default().theta();
    for i in 0..=360 {
        let q = V2::new(0.0, (i as f64).to_radians());
        let m = inertia(&th, &q);
        assert_eq!(m[(0, 1)], m[(1, 0)]);
        assert!(m[(0, 0)] > 0.0 && m.determinant() > 0.0, "q2 = {i} deg: {m}");
    }
}
