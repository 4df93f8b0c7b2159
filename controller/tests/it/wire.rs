//! The controller's wire mapping (wire.rs) against the ECU's frames
//! (srx_testkit::frames): sensor frames round-trip and are E2E-checked for
//! the cycle, TorqueCmd encodes signed values and refuses out-of-range ones,
//! status and PSD frames decode.

use srx_controller::wire::*;
use srx_driver::frame::Frame;
use srx_testkit::frames::{
    decode_controller_cmd_full, decode_sync, decode_torque_cmd, ecu_status, joint_state, joint_state_echo,
    joint_velocity_echo, psd_camera,
};

#[test]
fn sensor_frames_round_trip_and_check_the_cycle() {
    let f = joint_state(21, [0.5, -1.25]).unwrap();
    let mut dec = Decoder::new();
    match dec.classify(&f, Some(21)) {
        Rx::Sensor {
            id: SensorId::JointState,
            value: SensorValue::JointState { q, .. },
        } => {
            assert!((q[0] - 0.5).abs() < 1e-9 && (q[1] + 1.25).abs() < 1e-9);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        dec.classify(&f, Some(22)),
        Rx::BadSensor {
            id: SensorId::JointState,
            error: E2eError::Counter { got: 5, expected: 6 }
        }
    );
    let mut d = [0u8; 8];
    d.copy_from_slice(f.data());
    d[3] ^= 0x10;
    let bad = Frame::new(JOINT_STATE_ID, &d).unwrap();
    assert_eq!(
        Decoder::new().classify(&bad, Some(21)),
        Rx::BadSensor {
            id: SensorId::JointState,
            error: E2eError::Crc
        }
    );
}

#[test]
fn torque_cmd_encodes_signed_values_and_refuses_out_of_range() {
    let f = torque_cmd(33, true, [-1.5, 2.24]).unwrap();
    let (c, en, tau, ok) = decode_torque_cmd(&f).unwrap();
    assert_eq!((c, en, ok), (1, true, true));
    assert!((tau[0] + 1.5).abs() < 1e-9 && (tau[1] - 2.24).abs() < 1e-9);
    assert!(torque_cmd(0, true, [300.0, 0.0]).is_err());
    assert!(torque_cmd(0, true, [f64::NAN, 0.0]).is_err());
    assert_eq!(
        Decoder::new().classify(&f, Some(33)),
        Rx::ForeignMaster { id: TORQUE_CMD_ID }
    );
}

#[test]
fn status_and_psd_decode() {
    let s = ecu_status(EcuState::Fault, 1, 9);
    match Decoder::new().classify(&s, Some(0)) {
        Rx::Status(st) => {
            assert_eq!(st.state, EcuState::Fault);
            assert_eq!(st.fault_code, 1);
            assert_eq!((st.alive_counter, st.lost), (9, 0));
            assert!(st.at_rest);
        }
        o => panic!("{o:?}"),
    }
    let p = psd_camera(3, true, [-2.5, 1.0], 80.0).unwrap();
    match Decoder::new().classify(&p, Some(3)) {
        Rx::Sensor {
            value: SensorValue::PsdCamera { seen, x, intensity },
            ..
        } => {
            assert!(seen);
            assert!((x[0] + 2.5).abs() < 1e-9 && (x[1] - 1.0).abs() < 1e-9);
            assert!((intensity - 80.0).abs() < 1e-9);
        }
        o => panic!("{o:?}"),
    }
    assert_eq!(decode_sync(&sync(1 << 33 | 7)), Some(7));
}

#[test]
fn ecu_status_is_e2e_checked_and_a_lost_status_is_counted() {
    let mut dec = Decoder::new();
    assert!(matches!(
        dec.classify(&ecu_status(EcuState::Ready, 0, 14), None),
        Rx::Status(_)
    ));
    assert!(matches!(
        dec.classify(&ecu_status(EcuState::Ready, 0, 15), None),
        Rx::Status(EcuStatus { lost: 0, .. })
    ));
    // The same counter again: a repeat, not used.
    assert_eq!(
        dec.classify(&ecu_status(EcuState::Ready, 0, 15), None),
        Rx::BadStatus {
            error: E2eError::Repeated
        }
    );
    // Two skipped: usable, with the loss counted.
    assert!(matches!(
        dec.classify(&ecu_status(EcuState::Enabled, 0, 2), None),
        Rx::Status(EcuStatus {
            lost: 2,
            state: EcuState::Enabled,
            ..
        })
    ));
    // A flipped bit: CRC.
    let f = ecu_status(EcuState::Ready, 0, 3);
    let mut d = [0u8; 8];
    d.copy_from_slice(f.data());
    d[1] ^= 0x20; // State Ready -> Enabled without a new CRC
    assert_eq!(
        dec.classify(&Frame::new(ECU_STATUS_ID, &d).unwrap(), None),
        Rx::BadStatus { error: E2eError::Crc }
    );
    // Protocol 1.0's status (no CRC) is refused the same way.
    let old = Frame::new(ECU_STATUS_ID, &[0x01, 0, 0, 0, 0, 0, 0, 7]).unwrap();
    assert_eq!(
        Decoder::new().classify(&old, None),
        Rx::BadStatus { error: E2eError::Crc }
    );
}

#[test]
fn controller_cmd_is_sealed_with_sequence_and_ack_fault() {
    let f = controller_cmd(Command::ResetFaults, 33, 8);
    assert_eq!(f.data().len(), 8);
    let c = decode_controller_cmd_full(&f).expect("E2E valid");
    assert_eq!((c.command, c.sequence, c.ack_fault), (3, 33, 8));
    assert_eq!(f.data()[1] & 0x0F, 33 % 16, "AliveCounter = Sequence mod 16");
    assert_eq!(&f.data()[4..], &[0; 4], "Reserved 0");
    let q = controller_cmd(Command::QuickStop, 255, 0);
    assert_eq!(decode_controller_cmd_full(&q).map(|c| c.command), Some(5));
    assert_eq!(fault_code_of("powerup"), Some(8));
    assert_eq!(fault_code_of("CommandTimeout"), Some(1));
    assert_eq!(fault_code_of("bogus"), None);
    assert_eq!(fault_code_name(9), "ControllerStop");
}

#[test]
fn the_torque_echo_rides_in_the_joint_frames_of_the_cycle() {
    let js = joint_state_echo(40, [0.1, 0.2], 1.25).unwrap();
    let jv = joint_velocity_echo(40, [0.0, 0.0], -0.5).unwrap();
    let mut dec = Decoder::new();
    match dec.classify(&js, Some(40)) {
        Rx::Sensor {
            id: SensorId::JointState,
            value: SensorValue::JointState { tau_echo, .. },
        } => assert_eq!(tau_echo, 1.25),
        o => panic!("{o:?}"),
    }
    match dec.classify(&jv, Some(40)) {
        Rx::Sensor {
            id: SensorId::JointVelocity,
            value: SensorValue::JointVelocity { tau_echo, .. },
        } => assert_eq!(tau_echo, -0.5),
        o => panic!("{o:?}"),
    }
    assert!(matches!(
        Decoder::new().classify(&js, Some(41)),
        Rx::BadSensor {
            id: SensorId::JointState,
            error: E2eError::Counter { .. }
        }
    ));
}

#[test]
fn signed_commands_carry_a_mac_for_their_freshness_and_keep_the_e2e_header() {
    use srx_controller::wire::{controller_cmd_auth, torque_cmd_auth};
    use srx_driver::secoc::{self, Authenticator, Key};
    let a = Authenticator::new(&Key::from_bytes([9; 16]));
    let plain = torque_cmd(70_000, true, [1.0, -0.5]).unwrap();
    let signed = torque_cmd_auth(70_000, true, [1.0, -0.5], Some(&a)).unwrap();
    assert_eq!(&plain.data()[1..5], &signed.data()[1..5], "the signals are the same");
    assert_eq!(&plain.data()[5..], &[0, 0, 0], "no key: Mac 0");
    assert!(a.verify(&secoc::TORQUE_CMD, signed.data(), 70_000).is_ok());
    assert!(a.verify(&secoc::TORQUE_CMD, signed.data(), 70_001).is_err());
    let (c, en, _, crc_ok) = decode_torque_cmd(&signed).unwrap();
    assert_eq!(
        (u64::from(c), en, crc_ok),
        (70_000 % 16, true, true),
        "the CRC covers the MAC"
    );
    let cmd = controller_cmd_auth(Command::Disable, 0x1_02_03, 0, Some(&a));
    let m = srx_driver::messages::ControllerCmd::from_frame(&cmd).unwrap();
    assert!(m.crc_ok());
    assert_eq!(
        (m.sequence_raw(), m.alive_counter_raw()),
        (0x03, 0x03),
        "Sequence = counter mod 256"
    );
    assert!(a.verify(&secoc::CONTROLLER_CMD, cmd.data(), 0x1_02_03).is_ok());
    assert_eq!(
        controller_cmd_auth(Command::Disable, 3, 0, None),
        controller_cmd(Command::Disable, 3, 0)
    );
}

#[test]
fn every_fault_code_the_dbc_names_is_shown_by_its_dbc_name() {
    use srx_driver::messages::EcuStatusFaultCode;
    for raw in 0..16u8 {
        let dbc = EcuStatusFaultCode::from_raw(u64::from(raw)).label();
        match dbc {
            Some(name) => {
                assert_eq!(fault_code_name(raw), name, "FaultCode {raw}");
                assert_eq!(fault_code_of(name), Some(raw), "--ack-fault {name}");
            }
            None => assert_eq!(fault_code_name(raw), "undefined", "FaultCode {raw}"),
        }
    }
    assert_eq!(fault_code_name(10), "BusOff");
}
