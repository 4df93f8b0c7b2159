//! The suite can fail: a simulated ECU with one rule broken (a fake in front
//! of it that rewrites or drops what it receives) fails the step that checks
//! that rule, and still passes a step that does not depend on it.

use crate::support::{bus, config};
use srx_driver::frame::TimedFrame;
use srx_driver::messages::{ControllerCmd, ControllerCmdAckFault, ControllerCmdCommand, Sync, TorqueCmd};
use srx_driver::secoc::{self, Authenticator, Key};
use srx_ecu_conformance::report::{Report, Verdict};
use srx_ecu_conformance::{Options, run};
use srx_sim_ecu::SimEcu;
use srx_testkit::EcuThread;
use std::collections::VecDeque;
use std::sync::atomic::AtomicBool;

/// Runs the steps `only` against the simulated ECU behind `filter`.
fn run_broken<F>(name: &str, only: &[&str], filter: F) -> Report
where
    F: FnMut(&SimEcu, TimedFrame) -> Vec<TimedFrame> + Send + 'static,
{
    run_broken_keyed(name, only, None, filter)
}

/// The same, the ECU and the suite sharing `key` if given.
fn run_broken_keyed<F>(name: &str, only: &[&str], key: Option<Key>, filter: F) -> Report
where
    F: FnMut(&SimEcu, TimedFrame) -> Vec<TimedFrame> + Send + 'static,
{
    let (_bus, ecu_ep, mut ep) = bus(name);
    let ecu = EcuThread::broken(ecu_ep, config(), key, filter);
    let opts = Options {
        only: only.iter().map(|s| s.to_string()).collect(),
        key,
        ..Options::default()
    };
    let report = run(&mut ep, &opts, &AtomicBool::new(false));
    let _ = ecu.stop();
    let report = report.unwrap_or_else(|e| panic!("{e}"));
    println!("{}", report.table());
    report
}

fn verdict(r: &Report, step: &str) -> Verdict {
    r.step(step)
        .unwrap_or_else(|| panic!("no step {step} in\n{}", r.table()))
        .result
}

fn seen(r: &Report, step: &str) -> String {
    let s = r.step(step).unwrap_or_else(|| panic!("no step {step}"));
    format!(
        "{} / {}",
        s.expected.clone().unwrap_or_default(),
        s.seen.clone().unwrap_or_default()
    )
}

#[test]
fn an_ecu_that_drops_a_command_with_the_previous_sequence_fails_estop_same_sequence() {
    // The protocol 1.0 rule: any command with the previous one's Sequence is
    // a repeat, so an EmergencyStop with the Enable's Sequence is lost.
    let mut last_seq = None;
    let r = run_broken(
        "conformance-drops-estop",
        &["disable", "estop-same-sequence", "quick-stop"],
        move |_, tf| {
            if let Ok(c) = ControllerCmd::from_frame(&tf.frame) {
                let seq = c.sequence_raw();
                if last_seq.replace(seq) == Some(seq) {
                    return vec![];
                }
            }
            vec![tf]
        },
    );
    assert_eq!(verdict(&r, "disable"), Verdict::Pass, "{}", r.table());
    assert_eq!(verdict(&r, "estop-same-sequence"), Verdict::Fail, "{}", r.table());
    assert!(
        seen(&r, "estop-same-sequence").contains("EmergencyStop acted on"),
        "{}",
        seen(&r, "estop-same-sequence")
    );
    assert_eq!(verdict(&r, "quick-stop"), Verdict::Fail, "{}", r.table());
    assert!(!r.passed());
}

#[test]
fn an_ecu_that_resets_without_the_acknowledged_fault_fails_reset_ack_and_estop_latched() {
    // Every ResetFaults reaches the ECU as if it acknowledged the current code.
    let r = run_broken(
        "conformance-resets-without-ack",
        &["reset-ack", "sync-samples", "estop-latched"],
        |ecu, mut tf| {
            if let Ok(c) = ControllerCmd::from_frame(&tf.frame) {
                if c.crc_ok() && c.command() == ControllerCmdCommand::ResetFaults {
                    let seq = c.sequence_raw();
                    let ack = ControllerCmdAckFault::from_raw(ecu.fault().to_raw());
                    tf.frame = ControllerCmd::new(ControllerCmdCommand::ResetFaults, seq as f64, ack)
                        .unwrap()
                        .sealed(seq)
                        .to_frame();
                }
            }
            vec![tf]
        },
    );
    assert_eq!(verdict(&r, "sync-samples"), Verdict::Pass, "{}", r.table());
    for step in ["reset-ack", "estop-latched"] {
        assert_eq!(verdict(&r, step), Verdict::Fail, "{step}\n{}", r.table());
        assert!(seen(&r, step).contains("refused"), "{step}: {}", seen(&r, step));
    }
}

#[test]
fn an_ecu_whose_watchdog_never_fires_fails_the_watchdog_step() {
    // A fake that feeds the ECU the last TorqueCmd again for every cycle the
    // controller left without one: the old torque is held forever.
    let mut last: Option<TorqueCmd> = None;
    let mut commanded = true;
    let mut cycle = None;
    let r = run_broken("conformance-no-watchdog", &["enable-echo", "watchdog"], move |_, tf| {
        if let Ok(c) = TorqueCmd::from_frame(&tf.frame) {
            if c.crc_ok() {
                last = Some(c);
                commanded = true;
            }
        } else if let Ok(s) = Sync::from_frame(&tf.frame) {
            let mut feed = Vec::new();
            if let (false, Some(c), Some(k)) = (commanded, last, cycle) {
                feed.push(TimedFrame {
                    frame: c.sealed(k).to_frame(),
                    ..tf
                });
            }
            cycle = Some(s.cycle_raw());
            commanded = false;
            feed.push(tf);
            return feed;
        }
        vec![tf]
    });
    assert_eq!(verdict(&r, "enable-echo"), Verdict::Pass, "{}", r.table());
    assert_eq!(verdict(&r, "watchdog"), Verdict::Fail, "{}", r.table());
    assert!(
        seen(&r, "watchdog").contains("still Enabled"),
        "{}",
        seen(&r, "watchdog")
    );
}

#[test]
fn an_ecu_that_checks_the_torque_cmd_mac_but_not_its_freshness_fails_auth_rejections() {
    // A fake in front of a keyed ECU: a TorqueCmd byte for byte one it saw
    // before (a replay) reaches the ECU signed for the current cycle, as if
    // the ECU checked the MAC against the frame's own cycle, not the Sync's.
    let key = Key::from_bytes([0x3c; 16]);
    let a = Authenticator::new(&key);
    let mut seen_before: VecDeque<Vec<u8>> = VecDeque::new();
    let r = run_broken_keyed(
        "conformance-replay-blind",
        &["enable-echo", "auth-rejections"],
        Some(key),
        move |ecu, mut tf| {
            if tf.frame.id == TorqueCmd::ID && tf.frame.data().len() == TorqueCmd::DLC {
                let data = tf.frame.data().to_vec();
                if seen_before.contains(&data) {
                    if let Some(k) = ecu.truth().cycle {
                        a.sign_frame(&secoc::TORQUE_CMD, &mut tf.frame, k as u32).unwrap();
                    }
                } else {
                    seen_before.push_back(data);
                    if seen_before.len() > 4096 {
                        seen_before.pop_front();
                    }
                }
            }
            vec![tf]
        },
    );
    assert_eq!(verdict(&r, "enable-echo"), Verdict::Pass, "{}", r.table());
    assert_eq!(verdict(&r, "auth-rejections"), Verdict::Fail, "{}", r.table());
    let s = seen(&r, "auth-rejections");
    assert!(
        s.contains("sent again in cycle") && s.contains("the torque echo stays the genuine command's"),
        "{s}"
    );
}

#[test]
fn an_ecu_that_acts_on_a_controller_cmd_without_a_mac_fails_auth_rejections() {
    // A fake in front of a keyed ECU: a ControllerCmd with Mac = 0 reaches the
    // ECU signed for the counter its Sequence stands for, as if the ECU took
    // commands from a node without the key.
    let key = Key::from_bytes([0xa5; 16]);
    let a = Authenticator::new(&key);
    let mut window = secoc::CounterWindow::new();
    let r = run_broken_keyed(
        "conformance-keyless-commands",
        &["auth-rejections"],
        Some(key),
        move |_, mut tf| {
            if let Ok(c) = ControllerCmd::from_frame(&tf.frame)
                && c.crc_ok()
                && let Some(counter) = window.candidate(c.sequence_raw() as u8)
            {
                let genuine = a.verify(&secoc::CONTROLLER_CMD, c.payload(), counter).is_ok();
                if c.mac_raw() == 0 {
                    a.sign_frame(&secoc::CONTROLLER_CMD, &mut tf.frame, counter).unwrap();
                }
                if genuine || c.mac_raw() == 0 {
                    let _ = window.accept(counter);
                }
            }
            vec![tf]
        },
    );
    assert_eq!(verdict(&r, "auth-rejections"), Verdict::Fail, "{}", r.table());
    let s = seen(&r, "auth-rejections");
    assert!(
        s.contains("a Disable with Mac = 0 (a node without the key) rejected: the ECU stays Enabled/None")
            && s.contains("Ready"),
        "{s}"
    );
}
