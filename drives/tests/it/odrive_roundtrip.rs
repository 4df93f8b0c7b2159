//! CANSimple: round trips over the whole value range, ids, error names.

use proptest::prelude::*;
use srx_drives::odrive::{
    AxisError, AxisState, ControlMode, Heartbeat, InputMode, Message, OdriveError, ProcedureResult, can_id, decode,
    encode, split_id,
};

fn any_message() -> impl Strategy<Value = Message> {
    let f = any::<f32>().prop_filter("NaN has no equality", |v| !v.is_nan());
    prop_oneof![
        (any::<u32>(), any::<u8>(), any::<u8>(), any::<bool>()).prop_map(|(e, s, r, t)| Message::Heartbeat(
            Heartbeat {
                axis_error: AxisError(e),
                axis_state: AxisState::from_raw(s),
                procedure_result: ProcedureResult::from_raw(r),
                trajectory_done: t,
            }
        )),
        Just(Message::Estop),
        (any::<u32>(), any::<u32>()).prop_map(|(a, d)| Message::GetError {
            active_errors: AxisError(a),
            disarm_reason: AxisError(d)
        }),
        any::<u8>().prop_map(|s| Message::SetAxisState(AxisState::from_raw(s))),
        (f.clone(), f.clone()).prop_map(|(p, v)| Message::EncoderEstimates {
            pos_turns: p,
            vel_turns_s: v
        }),
        (any::<u32>(), any::<u32>()).prop_map(|(c, i)| Message::SetControllerMode {
            control: ControlMode::from_raw(c),
            input: InputMode::from_raw(i)
        }),
        (f.clone(), f.clone()).prop_map(|(v, t)| Message::SetInputVel {
            vel_turns_s: v,
            torque_ff_nm: t
        }),
        f.clone().prop_map(Message::SetInputTorque),
        (f.clone(), f.clone()).prop_map(|(s, m)| Message::Iq {
            setpoint_a: s,
            measured_a: m
        }),
        any::<u8>().prop_map(Message::Reboot),
        any::<bool>().prop_map(|identify| Message::ClearErrors { identify }),
        (f.clone(), f).prop_map(|(t, e)| Message::Torques {
            target_nm: t,
            estimate_nm: e
        }),
    ]
}

proptest! {
    #[test]
    fn every_message_decodes_to_itself_for_every_node(node in 0u8..=63, m in any_message()) {
        let f = encode(node, &m);
        prop_assert_eq!(split_id(f.id), (node, m.cmd()));
        prop_assert_eq!(decode(&f), Ok((node, m)));
    }

    #[test]
    fn no_frame_makes_the_decoder_panic(id in 0u32..0x800, data in proptest::collection::vec(any::<u8>(), 0..=8)) {
        let f = srx_protocol::frame::Frame::new(id, &data).unwrap();
        let _ = decode(&f);
    }
}

#[test]
fn ids_follow_node_shift_five_or_command() {
    for node in 0..=63u8 {
        for c in 0..=31u8 {
            assert_eq!(can_id(node, c), (u32::from(node) << 5) | u32::from(c));
        }
    }
}

#[test]
fn axis_errors_read_as_the_vendors_names() {
    let e = AxisError(OdriveError::WATCHDOG_TIMER_EXPIRED | OdriveError::ESTOP_REQUESTED);
    assert_eq!(e.to_string(), "WATCHDOG_TIMER_EXPIRED|ESTOP_REQUESTED");
    assert_eq!(AxisError(0).to_string(), "NONE");
    assert_eq!(AxisError(0x8000_0000).to_string(), "UNKNOWN_0x80000000");
    assert_eq!(OdriveError::bit_of("drv_fault"), Some(OdriveError::DRV_FAULT));
    assert_eq!(AxisState::from_raw(8).name(), "CLOSED_LOOP_CONTROL");
    assert_eq!(ProcedureResult::from_raw(13).name(), "INVALID_STATE");
}
