//! The generated protocol types (contract A) on every signal of
//! `dbc/srx4ch.dbc`: physical round trip within half a resolution step,
//! out-of-range values refused (never clamped), decode-then-encode keeps every
//! bit, the `decode` dispatcher, E2E sealing, and agreement with the run-time
//! decoder on random frames.

use proptest::prelude::*;
use srx_dbc::{Database, Lookup};
use srx_protocol::e2e::{E2eChecker, E2eStatus, crc8_j1850, e2e_crc};
use srx_protocol::frame::Frame;
use srx_protocol::messages::*;

/// Calls `$m!(Message, getter, setter, raw getter, raw setter, SPEC, kind)` for every signal.
macro_rules! for_each_signal {
    ($m:ident) => {
        $m!(ControllerCmd, crc, set_crc, crc_raw, set_crc_raw, CRC, phys);
        $m!(ControllerCmd, alive_counter, set_alive_counter, alive_counter_raw, set_alive_counter_raw, ALIVE_COUNTER, phys);
        $m!(ControllerCmd, command, set_command, command_raw, set_command_raw, COMMAND, enum ControllerCmdCommand);
        $m!(ControllerCmd, sequence, set_sequence, sequence_raw, set_sequence_raw, SEQUENCE, phys);
        $m!(ControllerCmd, ack_fault, set_ack_fault, ack_fault_raw, set_ack_fault_raw, ACK_FAULT, enum ControllerCmdAckFault);
        $m!(ControllerCmd, mac, set_mac, mac_raw, set_mac_raw, MAC, phys);
        $m!(Sync, cycle, set_cycle, cycle_raw, set_cycle_raw, CYCLE, phys);
        $m!(TorqueCmd, crc, set_crc, crc_raw, set_crc_raw, CRC, phys);
        $m!(TorqueCmd, alive_counter, set_alive_counter, alive_counter_raw, set_alive_counter_raw, ALIVE_COUNTER, phys);
        $m!(TorqueCmd, enable, set_enable, enable_raw, set_enable_raw, ENABLE, enum TorqueCmdEnable);
        $m!(TorqueCmd, tau1, set_tau1, tau1_raw, set_tau1_raw, TAU1, phys);
        $m!(TorqueCmd, tau2, set_tau2, tau2_raw, set_tau2_raw, TAU2, phys);
        $m!(TorqueCmd, mac, set_mac, mac_raw, set_mac_raw, MAC, phys);
        $m!(JointState, crc, set_crc, crc_raw, set_crc_raw, CRC, phys);
        $m!(JointState, alive_counter, set_alive_counter, alive_counter_raw, set_alive_counter_raw, ALIVE_COUNTER, phys);
        $m!(JointState, q1, set_q1, q1_raw, set_q1_raw, Q1, phys);
        $m!(JointState, q2, set_q2, q2_raw, set_q2_raw, Q2, phys);
        $m!(JointState, tau_echo1, set_tau_echo1, tau_echo1_raw, set_tau_echo1_raw, TAU_ECHO1, phys);
        $m!(JointVelocity, crc, set_crc, crc_raw, set_crc_raw, CRC, phys);
        $m!(JointVelocity, alive_counter, set_alive_counter, alive_counter_raw, set_alive_counter_raw, ALIVE_COUNTER, phys);
        $m!(JointVelocity, qd1, set_qd1, qd1_raw, set_qd1_raw, QD1, phys);
        $m!(JointVelocity, qd2, set_qd2, qd2_raw, set_qd2_raw, QD2, phys);
        $m!(JointVelocity, tau_echo2, set_tau_echo2, tau_echo2_raw, set_tau_echo2_raw, TAU_ECHO2, phys);
        $m!(ForceSensor, crc, set_crc, crc_raw, set_crc_raw, CRC, phys);
        $m!(ForceSensor, alive_counter, set_alive_counter, alive_counter_raw, set_alive_counter_raw, ALIVE_COUNTER, phys);
        $m!(ForceSensor, status, set_status, status_raw, set_status_raw, STATUS, enum ForceSensorStatus);
        $m!(ForceSensor, handle_switch, set_handle_switch, handle_switch_raw, set_handle_switch_raw, HANDLE_SWITCH, enum ForceSensorHandleSwitch);
        $m!(ForceSensor, fx, set_fx, fx_raw, set_fx_raw, FX, phys);
        $m!(ForceSensor, fy, set_fy, fy_raw, set_fy_raw, FY, phys);
        $m!(PsdCamera, crc, set_crc, crc_raw, set_crc_raw, CRC, phys);
        $m!(PsdCamera, alive_counter, set_alive_counter, alive_counter_raw, set_alive_counter_raw, ALIVE_COUNTER, phys);
        $m!(PsdCamera, spot_valid, set_spot_valid, spot_valid_raw, set_spot_valid_raw, SPOT_VALID, enum PsdCameraSpotValid);
        $m!(PsdCamera, x1, set_x1, x1_raw, set_x1_raw, X1, phys);
        $m!(PsdCamera, x2, set_x2, x2_raw, set_x2_raw, X2, phys);
        $m!(PsdCamera, intensity, set_intensity, intensity_raw, set_intensity_raw, INTENSITY, phys);
        $m!(EcuStatus, crc, set_crc, crc_raw, set_crc_raw, CRC, phys);
        $m!(EcuStatus, alive_counter, set_alive_counter, alive_counter_raw, set_alive_counter_raw, ALIVE_COUNTER, phys);
        $m!(EcuStatus, state, set_state, state_raw, set_state_raw, STATE, enum EcuStatusState);
        $m!(EcuStatus, fault_code, set_fault_code, fault_code_raw, set_fault_code_raw, FAULT_CODE, enum EcuStatusFaultCode);
        $m!(EcuStatus, rejected_crc, set_rejected_crc, rejected_crc_raw, set_rejected_crc_raw, REJECTED_CRC, phys);
        $m!(EcuStatus, rejected_counter, set_rejected_counter, rejected_counter_raw, set_rejected_counter_raw, REJECTED_COUNTER, phys);
        $m!(EcuStatus, rejected_limit, set_rejected_limit, rejected_limit_raw, set_rejected_limit_raw, REJECTED_LIMIT, phys);
        $m!(EcuStatus, rejected_state, set_rejected_state, rejected_state_raw, set_rejected_state_raw, REJECTED_STATE, phys);
        $m!(EcuStatus, rejected_auth, set_rejected_auth, rejected_auth_raw, set_rejected_auth_raw, REJECTED_AUTH, phys);
        $m!(EcuStatus, command_timeouts, set_command_timeouts, command_timeouts_raw, set_command_timeouts_raw, COMMAND_TIMEOUTS, phys);
        $m!(EcuStatus, torque_active, set_torque_active, torque_active_raw, set_torque_active_raw, TORQUE_ACTIVE, enum EcuStatusTorqueActive);
        $m!(EcuStatus, at_rest, set_at_rest, at_rest_raw, set_at_rest_raw, AT_REST, enum EcuStatusAtRest);
    };
}

/// Every signal is listed above: the count matches the DBC.
#[test]
fn every_dbc_signal_is_covered() {
    let mut n = 0;
    macro_rules! count {
        ($($t:tt)*) => {
            n += 1;
        };
    }
    for_each_signal!(count);
    let db = Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
    let total: usize = db.messages().iter().map(|m| m.signals.len()).sum();
    assert_eq!(n, total);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Physical signals: in range -> within half a step and no other signal
    /// touched; beyond the range -> error, payload unchanged. Enum signals:
    /// every raw value of the bits goes through the enum and back.
    #[test]
    fn every_signal_round_trips(u in 0.0f64..=1.0, beyond in 1.01f64..1000.0, bytes in any::<[u8; 8]>()) {
        macro_rules! check {
            ($msg:ident, $get:ident, $set:ident, $raw:ident, $set_raw:ident, $spec:ident, phys) => {{
                let spec = $msg::$spec;
                let mut m = $msg::from_payload(&bytes[..$msg::DLC]).unwrap();
                let before = m;
                let v = spec.min + u * (spec.max - spec.min);
                m.$set(v).unwrap();
                let back = m.$get();
                prop_assert!((back - v).abs() <= spec.factor / 2.0 + 1e-9,
                    "{}.{}: set {} got {}", $msg::NAME, stringify!($get), v, back);
                // Only this signal's bits changed.
                for (name, other) in $msg::SIGNALS {
                    if other != spec {
                        prop_assert_eq!(other.extract(m.payload()), other.extract(before.payload()), "{}", name);
                    }
                }
                let kept = m;
                let step = spec.factor;
                prop_assert!(m.$set(spec.max + beyond * step).is_err());
                prop_assert!(m.$set(spec.min - beyond * step).is_err());
                prop_assert!(m.$set(f64::NAN).is_err());
                prop_assert_eq!(m, kept);
                // Decode then encode gives back the same bits.
                let mut again = before;
                again.$set(before.$get()).unwrap();
                prop_assert_eq!(again, before);
                let mut again = before;
                again.$set_raw(before.$raw()).unwrap();
                prop_assert_eq!(again, before);
            }};
            ($msg:ident, $get:ident, $set:ident, $raw:ident, $set_raw:ident, $spec:ident, enum $en:ident) => {{
                let spec = $msg::$spec;
                let mut m = $msg::from_payload(&bytes[..$msg::DLC]).unwrap();
                let before = m;
                let max_raw = (1u64 << spec.len) - 1;
                let raw = ((u * max_raw as f64).round() as u64).min(max_raw);
                m.$set($en::from_raw(raw)).unwrap();
                prop_assert_eq!(m.$raw(), raw);
                prop_assert_eq!(m.$get().to_raw(), raw);
                prop_assert_eq!($en::from_raw(raw).to_raw(), raw);
                let kept = m;
                prop_assert!(m.$set($en::Other(max_raw + 1)).is_err());
                prop_assert_eq!(m, kept);
                let mut again = before;
                again.$set(before.$get()).unwrap();
                prop_assert_eq!(again, before);
            }};
        }
        for_each_signal!(check);
    }

    /// The generated types and the run-time decoder agree on random payloads.
    #[test]
    fn generated_types_agree_with_runtime_decoder(bytes in any::<[u8; 8]>()) {
        let db = Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
        macro_rules! agree {
            ($msg:ident, $get:ident, $set:ident, $raw:ident, $set_raw:ident, $spec:ident, $($kind:tt)*) => {{
                let data = bytes[..$msg::DLC].to_vec();
                let m = $msg::from_payload(&data).unwrap();
                let f = Frame::new($msg::ID, &data).unwrap();
                let Ok(Lookup::Known(d)) = db.decode(&f) else { panic!("{} unknown", $msg::NAME) };
                prop_assert_eq!(d.name(), $msg::NAME);
                let sv = d.signals().find(|s| s.def.name == $msg::SIGNALS.iter().find(|(_, s)| *s == $msg::$spec).unwrap().0).unwrap();
                let mask = if $msg::$spec.len == 64 { u64::MAX } else { (1u64 << $msg::$spec.len) - 1 };
                prop_assert_eq!(sv.raw, (m.$raw() as i64 as u64) & mask);
                agree!(@val m.$get(), sv, $($kind)*);
            }};
            (@val $e:expr, $sv:ident, phys) => { prop_assert_eq!($e, $sv.value) };
            (@val $e:expr, $sv:ident, enum $en:ident) => {{
                prop_assert_eq!($e.to_raw(), $sv.raw);
                prop_assert_eq!($e.label(), $sv.label);
            }};
        }
        for_each_signal!(agree);
    }
}

#[test]
fn raw_accessors_use_signedness() {
    let mut t = TorqueCmd::new(TorqueCmdEnable::Off, -1.0, 0.0).unwrap();
    assert_eq!(t.tau1_raw(), -50);
    t.set_tau1_raw(-8192).unwrap();
    assert_eq!(t.tau1(), -163.84);
    assert!(t.set_tau1_raw(8192).is_err());
    let e = t.set_tau2(100.0).unwrap_err();
    assert_eq!((e.message, e.signal), ("TorqueCmd", "Tau2"));
}

#[test]
fn constructors_take_physical_values_and_enums() {
    let c = ControllerCmd::new(ControllerCmdCommand::EmergencyStop, 7.0, ControllerCmdAckFault::None).unwrap();
    assert_eq!(c.payload(), &[0, 0x40, 7, 0, 0, 0, 0, 0]);
    let c = c.sealed(7);
    assert_eq!(c.payload()[1], 0x47, "AliveCounter = Sequence mod 16 in the low nibble");
    assert!(c.crc_ok());
    let r = ControllerCmd::new(ControllerCmdCommand::ResetFaults, 18.0, ControllerCmdAckFault::PowerUp).unwrap();
    assert_eq!(&r.payload()[1..4], &[0x30, 18, 8]);
    assert_eq!(
        ControllerCmdAckFault::ControllerStop.to_raw(),
        EcuStatusFaultCode::ControllerStop.to_raw()
    );
    let s = EcuStatus::new(
        EcuStatusState::QuickStop,
        EcuStatusFaultCode::E2eError,
        EcuStatusTorqueActive::On,
        EcuStatusAtRest::AtRest,
        1.0,
        2.0,
        3.0,
        4.0,
        6.0,
        5.0,
    )
    .unwrap();
    // Six 7-bit counters from bit 22 (protocol 3.0), checked against cantools' encoding.
    assert_eq!(s.payload(), &[0, 0x50, 114, 64, 48, 32, 24, 10]);
    assert_eq!(
        (s.rejected_state_raw(), s.rejected_auth_raw(), s.command_timeouts_raw()),
        (4, 6, 5)
    );
    assert_eq!(s.fault_code().label(), Some("E2eError"));
    let e = JointVelocity::new(0.5, -0.25, -30.0).unwrap().sealed(33);
    assert!(e.crc_ok() && e.alive_counter_raw() == 1 && e.qd2() == -0.25 && e.tau_echo2() == -30.0);
    assert!(
        JointState::new(0.0, 2.7, 0.0).is_err(),
        "q is within +/-2.62 rad since protocol 3.0"
    );
    let p = PsdCamera::new(PsdCameraSpotValid::Seen, -16.384, 16.3835, 102.0).unwrap();
    assert_eq!(p.x1(), -16.384);
    assert_eq!(p.intensity(), 102.0);
    assert!(PsdCamera::new(PsdCameraSpotValid::Seen, 0.0, 0.0, 102.4).is_err());
    assert_eq!(Sync::new(4294967295.0).unwrap().payload(), &[0xFF; 4]);
    assert!(Sync::new(4294967296.0).is_err());
    assert!(Sync::new(-1.0).is_err());
    assert_eq!(TorqueCmd::CYCLE_TIME_MS, Some(2));
    assert_eq!(ControllerCmd::CYCLE_TIME_MS, None);
    assert_eq!(EcuStatus::CYCLE_TIME_MS, Some(100));
    assert_eq!(JointVelocity::CYCLE_TIME_MS, Some(2));
    const {
        assert!(
            TorqueCmd::E2E
                && JointState::E2E
                && JointVelocity::E2E
                && ForceSensor::E2E
                && PsdCamera::E2E
                && ControllerCmd::E2E
                && EcuStatus::E2E
        )
    };
    const { assert!(!Sync::E2E) };
}

#[test]
fn dispatcher_decodes_every_id() {
    let db = Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
    assert_eq!(IDS.len(), db.messages().len());
    for m in db.messages() {
        let data = vec![0u8; m.size];
        let msg = decode(m.id, &data).unwrap();
        assert_eq!(msg.id(), m.id);
        assert_eq!(msg.name(), m.name);
        assert_eq!(msg.payload(), &data[..]);
        assert_eq!(msg.to_frame(), Frame::new(m.id, &data).unwrap());
        assert_eq!(decode_frame(&msg.to_frame()).unwrap(), msg);
        // One byte short and one too many: typed errors.
        if m.size > 0 {
            assert_eq!(
                decode(m.id, &data[..m.size - 1]),
                Err(DecodeError::WrongLength {
                    id: m.id,
                    expected: m.size,
                    got: m.size - 1
                })
            );
        }
        let long = vec![0u8; m.size + 1];
        assert_eq!(
            decode(m.id, &long),
            Err(DecodeError::WrongLength {
                id: m.id,
                expected: m.size,
                got: m.size + 1
            })
        );
    }
    assert_eq!(decode(0x7FF, &[]), Err(DecodeError::UnknownId { id: 0x7FF }));
    assert_eq!(decode(0x45, &[0; 7]), Err(DecodeError::UnknownId { id: 0x45 }));
    let ext = Frame::new_extended(68, &[0; 8]).unwrap();
    assert!(decode_frame(&ext).is_err());
    assert!(TorqueCmd::from_frame(&ext).is_err());
    let remote = Frame::new_remote(68, false, 8).unwrap();
    assert_eq!(decode_frame(&remote), Err(DecodeError::NotData { id: 68 }));
    let other = JointState::new(0.0, 0.0, 0.0).unwrap().to_frame();
    assert_eq!(
        TorqueCmd::from_frame(&other),
        Err(DecodeError::WrongId {
            expected: 68,
            got: 128,
            extended: false
        })
    );
    assert!(matches!(decode(68, &[0; 8]), Ok(Message::TorqueCmd(_))));
    assert!(matches!(decode(32, &[0; 4]), Ok(Message::Sync(_))));
}

#[test]
fn e2e_seal_and_check() {
    assert_eq!(crc8_j1850(b"123456789"), 0x4B);
    let mut checker = E2eChecker::new();
    for cycle in 100..140u64 {
        let js = JointState::new(0.5, -0.25, 0.0).unwrap().sealed(cycle);
        assert!(js.crc_ok());
        assert_eq!(js.alive_counter_raw(), cycle % 16);
        assert_eq!(js.crc_raw() as u8, e2e_crc(JointState::ID, js.payload()));
        assert_eq!(
            checker.check_for_cycle(JointState::ID, js.payload(), cycle),
            E2eStatus::Ok
        );
    }
    let mut js = JointState::new(0.5, -0.25, 0.0).unwrap().sealed(7);
    js.set_q1(0.6).unwrap();
    assert!(!js.crc_ok(), "changing a signal after sealing breaks the CRC");
    // The id is part of the CRC: the same payload under another id fails.
    let t = TorqueCmd::new(TorqueCmdEnable::On, 1.0, 1.0).unwrap().sealed(3);
    let mut c = E2eChecker::new();
    assert_eq!(c.check(JointState::ID, t.payload()), E2eStatus::CrcError);
    assert_eq!(c.check(TorqueCmd::ID, t.payload()), E2eStatus::Ok);
    assert_eq!(c.check(TorqueCmd::ID, t.payload()), E2eStatus::Repeated);
    let t5 = t.sealed(6);
    assert_eq!(c.check(TorqueCmd::ID, t5.payload()), E2eStatus::CounterJump { lost: 2 });
}
