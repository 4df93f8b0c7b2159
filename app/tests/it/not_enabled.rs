//! A run whose arm was never enabled says so: with the operator's
//! confirmation declined, unanswered, or never given before the run's end,
//! `srx-controller run`'s verdict is "not enabled: ..." with exit 5, and no
//! summary calls such a run completed. The loop runs against the real
//! simulated ECU on the memory bus, as `run` would against the arm.

use srx_app::verdict::{self, EXIT_NOT_ENABLED, Refusal};
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{self, ClockMode, Confirmation, NullSink, Outcome, RunResult};
use srx_controller::paper_law::PaperLaw;
use srx_driver::bus::SystemClock;
use srx_driver::bus::mem::MemBus;
use srx_sim_ecu::SimConfig;
use srx_testkit::EcuThread;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// The setpoint experiment for `duration_s`, its loop given the terminal's
/// confirmation object that nobody confirms; `stop` already set ends it at
/// its first cycle, as the prompt does on a refusal.
fn unconfirmed_run(name: &str, duration_s: f64, stop: bool) -> RunResult {
    let path = srx_testkit::experiment_path("setpoint.toml");
    let mut ctl_cfg = ControllerConfig::load(&path).unwrap();
    let mut sim_cfg = SimConfig::load(&path).unwrap();
    ctl_cfg.experiment.duration_s = duration_s;
    sim_cfg.experiment.duration_s = duration_s;
    let bus = MemBus::new(name, Arc::new(SystemClock));
    let mut ctl = bus.endpoint();
    let ecu = EcuThread::spawn(bus.endpoint(), sim_cfg);
    let mut law = PaperLaw::new(ctl_cfg.law().unwrap());
    let loop_cfg = ctl_cfg.loop_config(ClockMode::Lockstep, false);
    assert!(!loop_cfg.confirmed, "run's loop is not confirmed before the prompt");
    let conf = Confirmation::new();
    let stop = AtomicBool::new(stop);
    let r = cycle::run_with(
        &mut ctl,
        &mut law,
        &mut NullSink,
        ctl_cfg.safety_limits(),
        &loop_cfg,
        &stop,
        Some(&conf),
    );
    ecu.stop().unwrap();
    r
}

#[test]
fn a_declined_or_unanswered_confirmation_ends_the_run_not_enabled_with_exit_5() {
    let r = unconfirmed_run("not-enabled-declined", 2.0, true);
    assert_eq!(r.outcome, Outcome::Stopped);
    assert!(!r.reached_enabled);
    assert!(r.stats.cycles < 10, "ended before its cycles: {}", r.stats.cycles);
    for (refusal, says) in [
        (Refusal::Declined("no".into()), "declined (answered \"no\""),
        (
            Refusal::Unanswered(Duration::from_secs(60)),
            "no answer at the prompt within 60 s",
        ),
        (Refusal::NoInput, "input ended"),
    ] {
        let v = verdict::verdict(&r, Some(&refusal), None, false);
        assert_eq!(v.exit, EXIT_NOT_ENABLED, "{v:?}");
        assert!(
            v.outcome.starts_with("not enabled: ") && v.outcome.contains(says),
            "{v:?}"
        );
        assert!(!v.completed());
    }
}

#[test]
fn a_run_that_ran_its_cycles_without_ever_enabling_is_not_called_completed() {
    let r = unconfirmed_run("not-enabled-unconfirmed", 1.0, false);
    // The loop itself ran all its cycles, observing only.
    assert_eq!(r.outcome, Outcome::Completed);
    assert_eq!(r.stats.cycles, 500);
    assert!(!r.reached_enabled);
    let v = verdict::verdict(&r, None, None, false);
    assert_eq!(v.exit, EXIT_NOT_ENABLED, "{v:?}");
    assert!(
        v.outcome
            .starts_with("not enabled: the arm never reached Enabled in the run's 500 cycles"),
        "{v:?}"
    );
    // A dry run never enables by design: it completes.
    assert!(verdict::verdict(&r, None, None, true).completed());
    // Nor does the demo's summary of such a run say completed.
    let path = srx_testkit::experiment_path("setpoint.toml");
    let mut ctl_cfg = ControllerConfig::load(&path).unwrap();
    ctl_cfg.experiment.duration_s = 0.5;
    let sim_cfg = SimConfig::load(&path).unwrap();
    let bus = MemBus::new("never-enabled-summary", Arc::new(SystemClock));
    let mut ctl = bus.endpoint();
    let ecu = EcuThread::spawn(bus.endpoint(), sim_cfg.clone());
    let (result, summary) =
        srx_app::demo::run_on_bus("never-enabled", &ctl_cfg, &sim_cfg, &mut ctl, &mut NullSink, |l| {
            l.confirmed = false
        })
        .unwrap();
    ecu.stop().unwrap();
    assert!(!result.reached_enabled);
    assert!(summary.outcome.starts_with("not enabled: "), "{}", summary.outcome);
}

/// Not about enabling, but about the same report: frames the controller's bus
/// dropped before the loop read them (its receive queue full, what
/// SO_RXQ_OVFL counts on SocketCAN) are counted in the run's statistics and
/// its summary, so that "every frame delivered is recorded" is exact.
#[test]
fn frames_a_full_receive_queue_dropped_are_counted_in_the_summary() {
    let path = srx_testkit::experiment_path("setpoint.toml");
    let mut ctl_cfg = ControllerConfig::load(&path).unwrap();
    ctl_cfg.experiment.duration_s = 0.1;
    let sim_cfg = SimConfig::load(&path).unwrap();
    // Room for two frames: the ECU answers each Sync with more.
    let bus = MemBus::with_queue_len("receive-drops", Arc::new(SystemClock), 2);
    let mut ctl = bus.endpoint();
    let ecu = EcuThread::spawn(bus.endpoint(), sim_cfg.clone());
    let (result, summary) =
        srx_app::demo::run_on_bus("receive-drops", &ctl_cfg, &sim_cfg, &mut ctl, &mut NullSink, |l| {
            l.stop_on_fault = false;
            // Cycles whose frames were dropped wait this long, not the demo's 10 s.
            l.lockstep_timeout = Duration::from_millis(20);
        })
        .unwrap();
    ecu.stop().unwrap();
    let drops = result.stats.receive_drops.expect("a memory bus counts its drops");
    assert!(drops > 0, "{}", result.stats);
    assert_eq!(summary.receive_drops, Some(drops));
    assert!(
        result.stats.to_string().contains(&format!("receive drops {drops}")),
        "{}",
        result.stats
    );
}
