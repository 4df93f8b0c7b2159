//! The steps: each a named check of one part of the ECU contract, run in
//! the order of [`STEPS`] on one [`Master`].
//!
//! Every step but the first three brings the ECU to Ready first (Disable,
//! or a ResetFaults acknowledging its FaultCode once the arm is at rest: the
//! operator who starts the suite is the one who acknowledges), so each can
//! run alone (`--only NAME`). A step that fails, or cannot check what it
//! checks (a skip), while the suite itself was disturbed (a Sync 2 T late or more, or 2.5 T or more between two of its
//! TorqueCmds: a loaded machine, where a real ECU's watchdog may rightly
//! fire) runs again, up to [`MAX_ATTEMPTS`] times in all, and the report
//! says so.
//!
//! What the steps send, and the torques:
//! - [`SMALL_TAU_NM`] (0.5 N m on joint 1, -0.25 N m on joint 2) for a few
//!   cycles in the torque-echo, disable, watchdog and stop steps;
//! - one TorqueCmd with Tau2 = [`OVER_LIMIT_NM`] (81.9 N m, the largest
//!   the frame carries, above any command limit below it) while
//!   Enabled, which the ECU must reject; an ECU that wrongly applies it does
//!   so until the next cycle's zero command, one period;
//! - with a key, forged and keyless TorqueCmds of [`FORGED_TAU_NM`]
//!   (-0.5 / 0.25 N m) while Enabled, which the ECU must reject; one that
//!   applies one holds it until the next cycle's genuine command;
//! - the motion steps (`--no-motion` skips them) [`MOTION_TAU_NM`] (3 N m) on
//!   joint 1, towards q1 = 0, until it turns at [`MOTION_SPEED_RAD_S`]
//!   (0.4 rad/s) or for [`MOTION_MAX_S`] (0.8 s) at most, then a stop.
//!
//! With a key ([`Master::authenticate`]) the suite signs every command it
//! means, and:
//! - `auth-rejections` runs (skipped without a key: [`AUTH_NEEDS_A_KEY`]);
//! - `estop-same-sequence` is skipped ([`SAME_SEQUENCE_UNDER_A_KEY`]): a
//!   repeated Sequence is a replay, rejected by design;
//! - `quick-stop` sends its QuickStop with a new counter, not the Enable's;
//! - `torque-cmd-rejections` expects RejectedAuth, not RejectedCounter, for
//!   a frame sealed for another cycle (signed for that cycle: its MAC fails
//!   first) and for a second frame in a cycle (its freshness is used up);
//! - `controller-cmd-rejections` expects RejectedAuth for Mac = 1 (not the
//!   frame's MAC) where an ECU without a key counts RejectedCrc.
//!
//! A rise of RejectedAuth for commands the suite meant as genuine (or the
//! counter at its maximum) is reported with the remedy: the ECU has a key
//! the suite was not given.

use crate::master::{
    Budget, Counters, Cycle, Elapsed, Mark, Master, Plan, ProbeMac, RunError, Status, TorqueProbe, command_name,
    controller_cmd, fault_name, raw_frame, state_name,
};
use srx_driver::messages::{
    ControllerCmd, ControllerCmdAckFault, ControllerCmdCommand as Cmd, EcuStatusFaultCode as Code,
    EcuStatusState as State,
};

/// The small torque of the echo and stop steps \[N m\].
pub const SMALL_TAU_NM: [f64; 2] = [0.5, -0.25];
/// The torque a forged or keyless TorqueCmd carries in `auth-rejections`
/// (the small torque reversed) \[N m\]: applied, it would show in the echo.
pub const FORGED_TAU_NM: [f64; 2] = [-SMALL_TAU_NM[0], -SMALL_TAU_NM[1]];
/// The probe over the command limit: Tau2 \[N m\], the TorqueCmd maximum.
pub const OVER_LIMIT_NM: f64 = srx_driver::messages::TorqueCmd::TAU2.max;
/// The motion steps' torque on joint 1 \[N m\].
pub const MOTION_TAU_NM: f64 = 3.0;
/// The joint-1 speed the motion steps drive to \[rad/s\].
pub const MOTION_SPEED_RAD_S: f64 = 0.4;
/// The longest the motion steps apply [`MOTION_TAU_NM`] \[s\].
pub const MOTION_MAX_S: f64 = 0.8;
/// The contract's rest threshold `rest_qd` \[rad/s\]: a joint "moves" for the
/// suite above twice this.
pub const REST_QD_RAD_S: f64 = 0.05;
/// Torque echo tolerance: absolute part \[N m\].
pub const ECHO_TOL_NM: f64 = 0.05;
/// Torque echo tolerance: relative part (of the commanded torque).
pub const ECHO_TOL_REL: f64 = 0.02;
/// The contract's EcuStatus period \[s\].
pub const STATUS_PERIOD_S: f64 = 0.1;
/// Tolerance on the median status interval \[s\].
pub const STATUS_MEDIAN_TOL_S: f64 = 0.010;
/// Shortest and longest single status interval accepted \[s\].
pub const STATUS_INTERVAL_S: (f64, f64) = (0.070, 0.150);
/// A change of state is reported within 2 T plus this \[s\].
pub const CHANGE_SLACK_S: f64 = 0.010;
/// The contract's watchdog, in periods without a valid TorqueCmd.
pub const WATCHDOG_PERIODS: u32 = 3;
/// The contract's longest quick stop (`stop_max_s`) \[s\].
pub const STOP_MAX_S: f64 = 0.5;
/// The most times a step runs (again only after a failure or a skip while the suite was disturbed).
pub const MAX_ATTEMPTS: u32 = 3;
/// How long the suite waits for the arm to come to rest \[s\].
pub const REST_WAIT_S: f64 = 5.0;

/// Why a step stopped short of passing.
#[derive(Debug)]
pub enum Stop {
    /// The ECU broke the contract.
    Fail {
        /// What the contract asks for.
        expected: String,
        /// What the ECU did.
        seen: String,
    },
    /// The step could not check what it checks.
    Skip(String),
    /// The run cannot go on.
    Run(RunError),
}

impl From<RunError> for Stop {
    fn from(e: RunError) -> Self {
        Stop::Run(e)
    }
}

/// A step's outcome: a pass with what was seen, or why not.
pub type StepResult = Result<String, Stop>;

/// One step of the suite.
pub struct Step {
    /// The name (`--only NAME`).
    pub name: &'static str,
    /// What it checks, in a line.
    pub title: &'static str,
    /// The contract rules it checks (the sections of `docs/ecu-contract.md`).
    pub contract: &'static str,
    /// It moves the arm (skipped with `--no-motion`).
    pub motion: bool,
    /// It may run a second time after a failure while the suite was disturbed.
    pub retry: bool,
    /// The check.
    pub run: fn(&mut Master<'_>) -> StepResult,
}

/// Every step, in the order they run.
pub const STEPS: &[Step] = &[
    Step {
        name: "power-up-latch",
        title: "first EcuStatus Fault/PowerUp, E2E valid, AliveCounter +1 per status; Enable refused while latched",
        contract: "States and transitions (power-up); EcuStatus E2E",
        motion: false,
        retry: false,
        run: power_up_latch,
    },
    Step {
        name: "reset-ack",
        title: "ResetFaults with a wrong AckFault refused; with the FaultCode acknowledged -> Ready",
        contract: "ControllerCmd in each state (ResetFaults, AckFault)",
        motion: false,
        retry: true,
        run: reset_ack,
    },
    Step {
        name: "sync-samples",
        title: "Sync(k) answered by JointState, JointVelocity, ForceSensor, PsdCamera in order, sealed with k",
        contract: "The cycle; E2E",
        motion: false,
        retry: true,
        run: sync_samples,
    },
    Step {
        name: "sync-backwards",
        title: "a repeated and a backwards Sync are ignored: no answer, no state change",
        contract: "The cycle (step 1); Irregular input",
        motion: false,
        retry: true,
        run: sync_backwards,
    },
    Step {
        name: "status-period",
        title: "EcuStatus every 100 ms",
        contract: "Timing (EcuStatus); Frames",
        motion: false,
        retry: true,
        run: status_period,
    },
    Step {
        name: "status-on-change",
        title: "EcuStatus at once on every change of state (Enable, Disable, EmergencyStop, ResetFaults)",
        contract: "States and transitions (every change sends an EcuStatus)",
        motion: false,
        retry: true,
        run: status_on_change,
    },
    Step {
        name: "controller-cmd-rejections",
        title: "ControllerCmd with a bad CRC, Reserved != 0, the wrong length or AliveCounter: rejected and counted, no state change",
        contract: "ControllerCmd in each state (E2E, Reserved); EcuStatus counters",
        motion: false,
        retry: true,
        run: controller_cmd_rejections,
    },
    Step {
        name: "torque-cmd-rejections",
        title: "TorqueCmd checks in the contract's order: length/CRC, counter, state, limit, each counted; over the limit while Enabled -> Fault/TorqueLimit",
        contract: "TorqueCmd in each state; Limits the drive enforces",
        motion: false,
        retry: true,
        run: torque_cmd_rejections,
    },
    Step {
        name: "auth-rejections",
        title: "with --key: a forged, a keyless and a replayed TorqueCmd, keyless Disable and EmergencyStop, replayed ControllerCmds: RejectedAuth, never applied, no state change",
        contract: "Frames: Authentication (2.2); EcuStatus RejectedAuth",
        motion: false,
        retry: true,
        run: auth_rejections,
    },
    Step {
        name: "enable-echo",
        title: "Enable -> Enabled; a small torque echoed in TauEcho1, TauEcho2",
        contract: "States and transitions (Enable); the torque echo",
        motion: false,
        retry: true,
        run: enable_echo,
    },
    Step {
        name: "disable",
        title: "Disable -> Ready, torque off at once (zero echo)",
        contract: "States and transitions (Disable, STO)",
        motion: false,
        retry: true,
        run: disable,
    },
    Step {
        name: "watchdog",
        title: "no TorqueCmd for 3 periods while Enabled -> QuickStop, then Fault/CommandTimeout, echo zero",
        contract: "Watchdog; Quick stop",
        motion: false,
        retry: true,
        run: watchdog,
    },
    Step {
        name: "estop-same-sequence",
        title: "EmergencyStop with the Sequence of the command before it still acts",
        contract: "ControllerCmd in each state (repeats; EmergencyStop always acted on)",
        motion: false,
        retry: true,
        run: estop_same_sequence,
    },
    Step {
        name: "estop-latched",
        title: "Estop latched: Enable and ResetFaults without the right AckFault refused; with it -> Ready",
        contract: "ControllerCmd in each state (EmergencyStop, ResetFaults)",
        motion: false,
        retry: true,
        run: estop_latched,
    },
    Step {
        name: "estop-first-cause",
        title: "EmergencyStop in Fault keeps the first FaultCode, and the reset must acknowledge that one",
        contract: "States and transitions (the FaultCode keeps the first cause)",
        motion: false,
        retry: true,
        run: estop_first_cause,
    },
    Step {
        name: "quick-stop",
        title: "commanded QuickStop -> Fault/ControllerStop (nothing outside Enabled); reset with its ack",
        contract: "ControllerCmd in each state (QuickStop); Quick stop",
        motion: false,
        retry: true,
        run: quick_stop,
    },
    Step {
        name: "refused-while-moving",
        title: "Enable and ResetFaults refused while the arm moves (AtRest = Moving)",
        contract: "ControllerCmd in each state (Enable, ResetFaults need AtRest); EcuStatus AtRest",
        motion: true,
        retry: true,
        run: refused_while_moving,
    },
    Step {
        name: "watchdog-braking",
        title: "the watchdog's quick stop brakes a moving arm to rest on its own, then Fault/CommandTimeout",
        contract: "Watchdog; Quick stop (SS1)",
        motion: true,
        retry: true,
        run: watchdog_braking,
    },
    Step {
        name: "estop-braking",
        title: "EmergencyStop while moving brakes (QuickStop) then Estop; ResetFaults refused during the stop",
        contract: "ControllerCmd in each state (EmergencyStop from Enabled; no reset in QuickStop); Quick stop",
        motion: true,
        retry: true,
        run: estop_braking,
    },
    Step {
        name: "e2e-whole-run",
        title: "every EcuStatus and sample frame of the run E2E valid",
        contract: "E2E; EcuStatus E2E",
        motion: false,
        retry: false,
        run: e2e_whole_run,
    },
];

/// The step called `name`.
pub fn find(name: &str) -> Option<&'static Step> {
    STEPS.iter().find(|s| s.name == name)
}

// ------------------------------------------------------------------ helpers

fn fail(expected: impl Into<String>, seen: impl Into<String>) -> Stop {
    Stop::Fail {
        expected: expected.into(),
        seen: seen.into(),
    }
}

fn skip(why: impl Into<String>) -> Stop {
    Stop::Skip(why.into())
}

/// A budget of `s` seconds on both clocks.
fn within(m: &Master<'_>, s: f64) -> Budget {
    Budget {
        cycles: (s / m.period_s()).ceil() as u64,
        wall: std::time::Duration::from_secs_f64(s),
    }
}

/// How long a fresh status may take: two status periods and some.
const FRESH_WAIT_S: f64 = 0.35;
/// How long a change of state may take to show, when its timing is not what is checked.
const CHANGE_WAIT_S: f64 = 0.25;

fn latest_desc(m: &Master<'_>) -> String {
    m.latest()
        .map_or_else(|| "no EcuStatus at all".to_string(), |s| format!("last EcuStatus {s}"))
}

fn ms(s: f64) -> String {
    format!("{:.1} ms", s * 1e3)
}

/// The latest status, or wait a little for one.
fn status_now(m: &mut Master<'_>) -> Result<Status, Stop> {
    if let Some(s) = m.latest() {
        return Ok(s);
    }
    let mk = m.mark();
    let b = within(m, FRESH_WAIT_S);
    m.wait_status(&mk, b, |_| true)?
        .ok_or_else(|| skip("the ECU sends no EcuStatus (see power-up-latch and status-period)"))
}

/// A status certainly sent after what was sent before `mk`.
fn fresh(m: &mut Master<'_>, mk: &Mark) -> Result<Status, Stop> {
    let b = within(m, FRESH_WAIT_S);
    m.wait_fresh_status(mk, b)?.ok_or_else(|| {
        fail(
            format!("an EcuStatus within {} (the status period is 100 ms)", ms(FRESH_WAIT_S)),
            format!("none; {}", latest_desc(m)),
        )
    })
}

/// A fresh baseline of the counters.
fn baseline(m: &mut Master<'_>) -> Result<Counters, Stop> {
    let mk = m.mark();
    Ok(fresh(m, &mk)?.counters)
}

/// Wait for a status in `want` after `mk`, or fail naming what was asked.
fn expect_state(m: &mut Master<'_>, mk: &Mark, want: State, after: &str) -> Result<Status, Stop> {
    let b = within(m, CHANGE_WAIT_S);
    m.wait_status(mk, b, |s| s.state == want)?.ok_or_else(|| {
        fail(
            format!("{} after {after}", state_name(want)),
            format!("none within {}; {}", ms(CHANGE_WAIT_S), latest_desc(m)),
        )
    })
}

/// Every status since `mk` in `state` with `code`.
fn expect_unchanged(m: &Master<'_>, mk: &Mark, state: State, code: Code, what: &str) -> Result<(), Stop> {
    if let Some(s) = m.statuses_since(mk).find(|s| (s.state, s.fault) != (state, code)) {
        return Err(fail(
            format!("{what}: the ECU stays {}/{}", state_name(state), fault_name(code)),
            format!("EcuStatus {s}"),
        ));
    }
    Ok(())
}

/// Counter rises: `d[i]` for the counter at index `i` of [`Counters::NAMES`].
fn rise(i: usize) -> [i16; Counters::LEN] {
    let mut d = [0; Counters::LEN];
    d[i] = 1;
    d
}
const NO_RISE: [i16; Counters::LEN] = [0; Counters::LEN];
const CRC: usize = 0;
const COUNTER: usize = 1;
const LIMIT: usize = 2;
const STATE: usize = 3;
const AUTH: usize = 4;
const TIMEOUTS: usize = 5;

/// What a rise of RejectedAuth for a command the suite meant means.
const AUTH_HINT: &str = "the ECU rejected commands the suite meant as genuine for their MAC: it authenticates with a key the suite does not have (give the suite the ECU's key with --key)";

/// The largest RejectedAuth on the wire (it saturates there). An ECU that
/// refuses the suite's every TorqueCmd (another key) gets there in a few cycles.
const AUTH_SATURATED: u8 = srx_driver::messages::EcuStatus::REJECTED_AUTH.max as u8;

/// Whether a status says the ECU is refusing what the suite signs: RejectedAuth
/// rose more than `want` or stands at its maximum.
fn refusing_our_macs(got: &[i16; Counters::LEN], want: &[i16; Counters::LEN], after: &Status) -> bool {
    got[AUTH] > want[AUTH] || after.counters.auth >= AUTH_SATURATED
}

fn expect_delta(before: &Counters, after: &Status, want: [i16; Counters::LEN], what: &str) -> Result<(), Stop> {
    let got = after.counters.since(before);
    if got != want {
        let mut seen = Counters::describe_delta(&got);
        if after.counters.auth >= AUTH_SATURATED && got[AUTH] <= want[AUTH] {
            seen = format!("{seen}, RejectedAuth at its maximum {AUTH_SATURATED}");
        }
        if refusing_our_macs(&got, &want, after) {
            seen = format!("{seen}: {AUTH_HINT}");
        }
        return Err(fail(format!("{what}: {}", Counters::describe_delta(&want)), seen));
    }
    Ok(())
}

fn echo_ok(echo: [f64; 2], cmd: [f64; 2]) -> bool {
    (0..2).all(|i| (echo[i] - cmd[i]).abs() <= ECHO_TOL_NM + ECHO_TOL_REL * cmd[i].abs())
}

fn pair(v: Option<[f64; 2]>) -> String {
    v.map_or_else(|| "none".into(), |v| format!("({:.3}, {:.3})", v[0], v[1]))
}

/// Every cycle since `mk` echoes zero.
fn expect_zero_echo(m: &Master<'_>, mk: &Mark, what: &str) -> Result<(), Stop> {
    for c in m.cycles_since(mk) {
        if !c.echo.is_some_and(|e| echo_ok(e, [0.0, 0.0])) {
            return Err(fail(
                format!("torque echo zero {what} (within {ECHO_TOL_NM} N m)"),
                format!("cycle {}: TorqueEcho {}", c.k, pair(c.echo)),
            ));
        }
    }
    Ok(())
}

/// A code other than `code`, for the wrong acknowledgements.
fn other_code(code: Code) -> Code {
    if code == Code::CommandTimeout {
        Code::ControllerStop
    } else {
        Code::CommandTimeout
    }
}

/// Wait until the ECU says the arm is at rest.
fn wait_rest(m: &mut Master<'_>) -> Result<Status, Stop> {
    if let Some(s) = m.latest().filter(|s| s.at_rest) {
        return Ok(s);
    }
    let mk = m.mark();
    let b = within(m, REST_WAIT_S);
    m.wait_status(&mk, b, |s| s.at_rest)?.ok_or_else(|| {
        skip(format!(
            "the arm did not come to rest within {REST_WAIT_S} s ({})",
            latest_desc(m)
        ))
    })
}

/// Bring the ECU to Ready with the arm at rest.
fn ensure_ready(m: &mut Master<'_>) -> Result<(), Stop> {
    m.set_plan(Plan::Zero);
    for _ in 0..6 {
        let s = status_now(m)?;
        match s.state {
            State::Ready if s.at_rest => return Ok(()),
            State::Ready => {
                wait_rest(m)?;
            }
            State::Enabled => {
                let mk = m.command(Cmd::Disable, Code::None)?;
                let b = within(m, CHANGE_WAIT_S);
                m.wait_status(&mk, b, |s| s.state != State::Enabled)?;
            }
            State::Fault | State::Estop => {
                let s = wait_rest(m)?;
                let mk = m.command(Cmd::ResetFaults, s.fault)?;
                let b = within(m, CHANGE_WAIT_S);
                m.wait_status(&mk, b, |s| s.state == State::Ready)?;
            }
            _ => {
                let mk = m.mark();
                let b = within(m, STOP_MAX_S + CHANGE_WAIT_S);
                m.wait_status(&mk, b, |x| x.state != s.state)?;
            }
        }
    }
    let hint = if let Some(s) = m.latest().filter(|s| s.counters.auth > 0) {
        format!(
            "; RejectedAuth {}: if it rose for these commands, {AUTH_HINT}",
            s.counters.auth
        )
    } else {
        String::new()
    };
    Err(skip(format!(
        "could not bring the ECU to Ready ({}){hint}",
        latest_desc(m)
    )))
}

/// Enable (Ready, at rest) with the command counter given or the next one.
fn enable(m: &mut Master<'_>, counter: Option<u32>) -> Result<Status, Stop> {
    let mk = match counter {
        Some(c) => m.command_with_counter(Cmd::Enable, Code::None, c)?,
        None => m.command(Cmd::Enable, Code::None)?,
    };
    expect_state(m, &mk, State::Enabled, "Enable in Ready with the arm at rest")
}

/// The last JointVelocity received.
fn last_qd(m: &Master<'_>) -> Option<[f64; 2]> {
    m.cycles.iter().rev().take(3).find_map(|c| c.qd)
}

fn speed(qd: Option<[f64; 2]>) -> f64 {
    qd.map_or(0.0, |v| v[0].abs().max(v[1].abs()))
}

/// Drive joint 1 with [`MOTION_TAU_NM`] towards q1 = 0 until it turns at
/// [`MOTION_SPEED_RAD_S`], for [`MOTION_MAX_S`] at most (on either clock:
/// the torque is never applied longer). Leaves the plan at that torque; the
/// caller sets what follows.
fn drive_to_speed(m: &mut Master<'_>) -> Result<f64, Stop> {
    let q1 = m.cycles.iter().rev().find_map(|c| c.q).map_or(0.0, |q| q[0]);
    let dir = if q1 > 0.0 { -1.0 } else { 1.0 };
    m.set_plan(Plan::Torque([dir * MOTION_TAU_NM, 0.0]));
    let mk = m.mark();
    let max_cycles = (MOTION_MAX_S / m.period_s()).ceil() as u64;
    loop {
        let v = last_qd(m).map_or(0.0, |v| v[0].abs());
        if v >= MOTION_SPEED_RAD_S {
            return Ok(v);
        }
        let left = m.statuses_since(&mk).find(|s| s.state != State::Enabled).copied();
        if let Some(s) = left {
            m.set_plan(Plan::Zero);
            return Err(fail("Enabled while the suite drives the arm", format!("EcuStatus {s}")));
        }
        if m.next_k() - mk.k >= max_cycles || mk.at.elapsed().as_secs_f64() >= MOTION_MAX_S {
            m.set_plan(Plan::Zero);
            return Err(skip(format!(
                "the arm reached only {v:.2} rad/s of {MOTION_SPEED_RAD_S} with {MOTION_TAU_NM} N m on joint 1 in {MOTION_MAX_S} s (clamped or braked?): the motion steps need a free arm or the simulator; --no-motion skips them"
            )));
        }
        m.cycle()?;
    }
}

/// The time between two statuses, on both clocks.
fn between(m: &Master<'_>, a: &Status, b: &Status) -> Elapsed {
    let syncs = match (a.after_sync, b.after_sync) {
        (Some(x), Some(y)) => y.saturating_sub(x),
        (None, Some(y)) => y + 1,
        _ => 0,
    };
    Elapsed {
        bus_s: crate::master::secs_between(a.t, b.t),
        cycle_s: syncs as f64 * m.period_s(),
    }
}

/// The cycles whose torque echo arrived after status `a` and before `b`.
fn cycles_between<'a>(m: &'a Master<'_>, a: &Status, b: &Status) -> Vec<&'a Cycle> {
    m.cycles
        .iter()
        .filter(|c| {
            c.samples
                .iter()
                .find(|s| s.index == 2)
                .is_some_and(|s| s.t.0 > a.t.0 && s.t.0 <= b.t.0)
        })
        .collect()
}

/// During a quick stop (from status `qs` to status `end`): the torque echo
/// against the motion on every moving joint, at least one cycle braking,
/// slower at the end, and over within [`STOP_MAX_S`] (+ 2 T + 50 ms).
fn judge_braking(m: &Master<'_>, qs: &Status, end: &Status) -> StepResult {
    let cs = cycles_between(m, qs, end);
    if cs.is_empty() {
        return Err(fail(
            "torque echo samples during the quick stop",
            format!("none between the QuickStop status and {end}"),
        ));
    }
    let mut braking = 0;
    let mut peak: f64 = 0.0;
    for c in &cs {
        let (Some(e), Some(qd)) = (c.echo, c.qd) else {
            return Err(fail(
                "the torque echo and JointVelocity in every cycle of the quick stop",
                format!("cycle {}: {}", c.k, c.describe()),
            ));
        };
        for i in 0..2 {
            if qd[i].abs() <= 2.0 * REST_QD_RAD_S {
                continue;
            }
            let along = e[i] * qd[i].signum();
            if along > ECHO_TOL_NM {
                return Err(fail(
                    "a braking torque during the quick stop: the torque echo against JointVelocity on every moving joint",
                    format!(
                        "cycle {}: joint {} echo {:.3} N m along its motion at {:.3} rad/s",
                        c.k,
                        i + 1,
                        e[i],
                        qd[i]
                    ),
                ));
            }
            if along < -ECHO_TOL_NM {
                braking += 1;
                peak = peak.max(-along);
            }
        }
    }
    if braking == 0 {
        return Err(fail(
            "a braking torque during the quick stop (the torque echo against the motion)",
            format!(
                "the torque echo within {ECHO_TOL_NM} N m of zero in all {} cycles: a coast, not a quick stop",
                cs.len()
            ),
        ));
    }
    let (v0, v1) = (speed(cs[0].qd), speed(cs[cs.len() - 1].qd));
    if v1 >= v0 {
        return Err(fail(
            "the arm slower at the end of the quick stop than at its start",
            format!("{v0:.3} rad/s -> {v1:.3} rad/s"),
        ));
    }
    let e = between(m, qs, end);
    let limit = STOP_MAX_S + 2.0 * m.period_s() + 0.05;
    if e.lo() > limit {
        return Err(fail(
            format!(
                "the quick stop over within stop_max_s = {STOP_MAX_S} s (+ 2 T + 50 ms = {})",
                ms(limit)
            ),
            format!("{e}"),
        ));
    }
    Ok(format!(
        "braking up to {peak:.2} N m against the motion in {braking} joint-cycles, {v0:.2} -> {v1:.2} rad/s, over after {e}"
    ))
}

// ------------------------------------------------------------------ steps

fn power_up_latch(m: &mut Master<'_>) -> StepResult {
    let mk = m.mark();
    let b = within(m, 0.3);
    m.run_until(&mk, b, |me| !me.statuses.is_empty())?;
    let Some(first) = m.statuses.first().copied() else {
        return Err(fail(
            "an EcuStatus within 300 ms of the first Sync (every 100 ms)",
            "none",
        ));
    };
    if !first.crc_ok {
        return Err(fail("the first EcuStatus with a right CRC", format!("{first}")));
    }
    if (first.state, first.fault) != (State::Fault, Code::PowerUp) {
        return Err(fail(
            "the first EcuStatus to say Fault/PowerUp (latched at power-up; power-cycle the ECU right before the suite)",
            format!("{first}"),
        ));
    }
    let b = within(m, 0.45);
    m.run_until(&mk, b, |me| me.statuses.len() >= first.index + 4)?;
    let got: Vec<Status> = m.statuses.get(first.index..).unwrap_or(&[]).to_vec();
    if got.len() < 4 {
        return Err(fail(
            "4 EcuStatus frames within 450 ms (every 100 ms)",
            format!("{}", got.len()),
        ));
    }
    for w in got.windows(2) {
        if !w[1].crc_ok {
            return Err(fail("every EcuStatus with a right CRC", format!("{}", w[1])));
        }
        if w[1].counter != (w[0].counter + 1) % 16 {
            return Err(fail(
                "the EcuStatus AliveCounter +1 (mod 16) per status",
                format!("{} after {}", w[1].counter, w[0].counter),
            ));
        }
        if (w[1].state, w[1].fault) != (State::Fault, Code::PowerUp) {
            return Err(fail("the power-up latch to hold", format!("{}", w[1])));
        }
    }
    let before = got[got.len() - 1].counters;
    let mk = m.command(Cmd::Enable, Code::None)?;
    let s = fresh(m, &mk)?;
    expect_unchanged(m, &mk, State::Fault, Code::PowerUp, "Enable refused at power-up")?;
    expect_delta(&before, &s, rise(STATE), "Enable refused at power-up")?;
    Ok(format!(
        "first EcuStatus Fault/PowerUp; {} statuses with right CRCs, AliveCounter {}..{} +1 each; Enable refused (RejectedState +1), still latched",
        got.len(),
        got[0].counter,
        got[got.len() - 1].counter
    ))
}

fn reset_ack(m: &mut Master<'_>) -> StepResult {
    let s = status_now(m)?;
    let mut how = String::new();
    if !matches!(s.state, State::Fault | State::Estop) {
        ensure_ready(m)?;
        let mk = m.command(Cmd::EmergencyStop, Code::None)?;
        expect_state(m, &mk, State::Estop, "EmergencyStop in Ready")?;
        how = "latched by an EmergencyStop in Ready; ".into();
    }
    let s = wait_rest(m)?;
    let (state, code) = (s.state, s.fault);
    let mut before = baseline(m)?;
    for ack in [Code::None, other_code(code)] {
        let what = format!(
            "ResetFaults acknowledging {} refused while the FaultCode is {}",
            fault_name(ack),
            fault_name(code)
        );
        let mk = m.command(Cmd::ResetFaults, ack)?;
        let st = fresh(m, &mk)?;
        expect_unchanged(m, &mk, state, code, &what)?;
        expect_delta(&before, &st, rise(STATE), &what)?;
        before = st.counters;
    }
    let mk = m.command(Cmd::ResetFaults, code)?;
    let st = expect_state(
        m,
        &mk,
        State::Ready,
        &format!("ResetFaults acknowledging {} at rest", fault_name(code)),
    )?;
    if st.fault != Code::None {
        return Err(fail("FaultCode None after the reset", format!("{st}")));
    }
    Ok(format!(
        "{how}{}/{}: ResetFaults acknowledging None and {} refused (RejectedState +1 each); acknowledging {}: Ready/None",
        state_name(state),
        fault_name(code),
        fault_name(other_code(code)),
        fault_name(code)
    ))
}

fn sync_samples(m: &mut Master<'_>) -> StepResult {
    const N: u64 = 50;
    let mk = m.mark();
    m.run_cycles(N)?;
    let cs = m.cycles_since(&mk);
    let expected = "Sync(k) answered by JointState, JointVelocity, ForceSensor, PsdCamera in that order, each with its length, a right CRC and AliveCounter k mod 16";
    let mut worst: f64 = 0.0;
    for c in cs {
        if !c.whole() {
            return Err(fail(expected, format!("cycle {}: {}", c.k, c.describe())));
        }
        if let Some(s) = c.strays.first() {
            return Err(fail(
                expected,
                format!(
                    "cycle {}: also {} with AliveCounter {}",
                    c.k,
                    s.name(),
                    s.counter.map_or_else(|| "none".into(), |v| v.to_string())
                ),
            ));
        }
        worst = worst.max(c.answer_s().unwrap_or(0.0));
    }
    let (a, b) = (cs.first().map_or(0, |c| c.k), cs.last().map_or(0, |c| c.k));
    Ok(format!(
        "{N} cycles (k = {a}..{b}) whole and in order; the last answer at most {} after its Sync (bus clock)",
        ms(worst)
    ))
}

fn sync_backwards(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    m.run_cycles(6)?;
    let k = m.next_k() - 1;
    let back = k.saturating_sub(5);
    let strays_before = m.cycles.last().map_or(0, |c| c.strays.len());
    let idx = m.cycles.len() - 1;
    let mk = m.mark();
    m.send_extra_sync(k)?;
    m.send_extra_sync(back)?;
    m.run_cycles(3)?;
    let window = &m.cycles[idx];
    let answers = window.strays.len().saturating_sub(strays_before);
    if answers > 0 {
        let first = window.strays.iter().nth(strays_before).map_or_else(String::new, |s| {
            format!(
                ", the first {} with AliveCounter {}",
                s.name(),
                s.counter.map_or_else(|| "none".into(), |v| v.to_string())
            )
        });
        return Err(fail(
            format!("no answer to Sync({k}) repeated nor to Sync({back}) after Sync({k})"),
            format!("{answers} sample frames after them{first}"),
        ));
    }
    for c in m.cycles_since(&mk) {
        if !c.whole() || !c.strays.is_empty() {
            return Err(fail(
                format!("Sync({}) answered as usual after the ignored ones", c.k),
                format!("cycle {}: {}", c.k, c.describe()),
            ));
        }
    }
    expect_unchanged(m, &mk, State::Ready, Code::None, "a repeated or backwards Sync ignored")?;
    Ok(format!(
        "Sync({k}) again and Sync({back}) after Sync({k}): no answer, no state change; Sync({}..{}) answered as usual",
        k + 1,
        k + 3
    ))
}

/// The status intervals on one clock, judged: their summary (median and
/// range, or "no interval") and whether they meet the contract.
struct Intervals {
    summary: String,
    within: bool,
}

impl Intervals {
    /// The summary, marked "(not judged)" when the other clock's intervals
    /// are the ones that count.
    fn shown(&self) -> String {
        if self.within {
            self.summary.clone()
        } else {
            format!("{} (not judged)", self.summary)
        }
    }
}

fn judge_intervals(iv: &[f64]) -> Intervals {
    if iv.is_empty() {
        return Intervals {
            summary: "no interval".into(),
            within: false,
        };
    }
    let mut sorted = iv.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let (lo, hi) = (sorted[0], sorted[sorted.len() - 1]);
    let summary = format!("median {}, {} .. {}", ms(median), ms(lo), ms(hi));
    let within = (median - STATUS_PERIOD_S).abs() <= STATUS_MEDIAN_TOL_S
        && lo >= STATUS_INTERVAL_S.0
        && hi <= STATUS_INTERVAL_S.1;
    Intervals { summary, within }
}

fn status_period(m: &mut Master<'_>) -> StepResult {
    const N: usize = 12;
    ensure_ready(m)?;
    let mk = m.mark();
    let b = within(m, 1.6);
    m.run_until(&mk, b, |me| me.statuses_since(&mk).count() >= N)?;
    let st: Vec<Status> = m.statuses_since(&mk).copied().collect();
    let expected = format!(
        "an EcuStatus every 100 ms: the median interval within 100 ms +/- {}, each between {} and {}, on the bus clock or on the cycle clock",
        ms(STATUS_MEDIAN_TOL_S),
        ms(STATUS_INTERVAL_S.0),
        ms(STATUS_INTERVAL_S.1)
    );
    if st.len() < N {
        return Err(fail(
            expected,
            format!("{} statuses in {:.2} s", st.len(), mk.at.elapsed().as_secs_f64()),
        ));
    }
    let bus: Vec<f64> = st.windows(2).map(|w| between(m, &w[0], &w[1]).bus_s).collect();
    let cyc: Vec<f64> = st.windows(2).map(|w| between(m, &w[0], &w[1]).cycle_s).collect();
    let (a, b) = (judge_intervals(&bus), judge_intervals(&cyc));
    if !a.within && !b.within {
        return Err(fail(
            expected,
            format!("bus clock: {}; cycle clock: {}", a.summary, b.summary),
        ));
    }
    Ok(format!(
        "{} intervals; bus clock: {}; cycle clock: {}",
        bus.len(),
        a.shown(),
        b.shown()
    ))
}

fn status_on_change(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    let limit = 2.0 * m.period_s() + CHANGE_SLACK_S;
    let mut worst: Option<Elapsed> = None;
    let changes = [
        (Cmd::Enable, Code::None, State::Enabled),
        (Cmd::Disable, Code::None, State::Ready),
        (Cmd::EmergencyStop, Code::None, State::Estop),
        (Cmd::ResetFaults, Code::EmergencyStop, State::Ready),
    ];
    for _ in 0..2 {
        for (cmd, ack, want) in changes {
            let mk = m.command(cmd, ack)?;
            let s = expect_state(m, &mk, want, &command_name(cmd))?;
            let e = m.elapsed_to(&mk, &s);
            if e.lo() > limit {
                return Err(fail(
                    format!(
                        "the EcuStatus saying {} within 2 T + 10 ms = {} of {} (at once; the periodic one comes only every 100 ms)",
                        state_name(want),
                        ms(limit),
                        command_name(cmd)
                    ),
                    format!("after {e}"),
                ));
            }
            if worst.is_none_or(|w| e.lo() > w.lo()) {
                worst = Some(e);
            }
            m.run_cycles(3)?;
        }
    }
    Ok(format!(
        "8 changes (Enable, Disable, EmergencyStop, ResetFaults, twice), each reported within {} (limit {})",
        worst.map_or_else(|| "-".into(), |e| e.to_string()),
        ms(limit)
    ))
}

fn controller_cmd_rejections(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    let keyed = m.authenticates();
    let mut before = baseline(m)?;
    let s1 = m.next_counter();
    let good = m.controller_frame(Cmd::Enable, Code::None, s1)?;
    let mut bad_crc = good;
    bad_crc.data_mut()[0] ^= 0x5A;
    let s2 = m.next_counter() as u8;
    let mut with_mac =
        ControllerCmd::new(Cmd::Enable, f64::from(s2), ControllerCmdAckFault::None).map_err(RunError::from)?;
    with_mac.set_mac_raw(1).map_err(RunError::from)?;
    let reserved = with_mac.sealed(u64::from(s2)).to_frame();
    let s3 = m.next_counter() as u8;
    let short = raw_frame(ControllerCmd::ID, &[Cmd::Enable.to_raw() as u8, s3])?;
    let s4 = m.next_counter();
    let mut counter = ControllerCmd::new(Cmd::Enable, f64::from(s4 as u8), ControllerCmdAckFault::None)
        .map_err(RunError::from)?
        .sealed(u64::from(s4 as u8) + 1)
        .to_frame();
    // With a key its MAC is right: only the AliveCounter is wrong.
    m.sign_controller(&mut counter, s4)?;
    // With a key, Mac = 1 is simply not the frame's MAC (section 2.2); without
    // one, Mac must be 0 (protocol 2.0's Reserved).
    let (mac_what, mac_want) = if keyed {
        ("Mac = 1, not its MAC (CRC right)", AUTH)
    } else {
        ("Mac = 1 at an ECU without a key (CRC right)", CRC)
    };
    let probes = [
        ("a wrong CRC", bad_crc, CRC),
        (mac_what, reserved, mac_want),
        ("2 bytes (the protocol 1.0 layout)", short, CRC),
        ("AliveCounter not Sequence mod 16", counter, COUNTER),
    ];
    for (what, f, want) in probes {
        let what = format!("an Enable with {what} rejected");
        let mk = m.send_frame(&f, Cmd::None)?;
        let st = fresh(m, &mk)?;
        expect_unchanged(m, &mk, State::Ready, Code::None, &what)?;
        expect_delta(&before, &st, rise(want), &what)?;
        before = st.counters;
    }
    let mk = m.send_frame(&good, Cmd::Enable)?;
    expect_state(
        m,
        &mk,
        State::Enabled,
        "a valid Enable with the Sequence of the one rejected for its CRC (a rejected frame is no command, so this is no repeat)",
    )?;
    Ok(if keyed {
        "Enable with a wrong CRC, 2 bytes: RejectedCrc +1 each; Mac = 1 (not its MAC): RejectedAuth +1; AliveCounter != Sequence mod 16 (MAC right): RejectedCounter +1; no state change; then a valid signed Enable with the first one's counter: Enabled"
    } else {
        "Enable with a wrong CRC, Reserved = 1, 2 bytes: RejectedCrc +1 each; AliveCounter != Sequence mod 16: RejectedCounter +1; no state change; then a valid Enable with the first one's Sequence: Enabled"
    }
    .into())
}

fn torque_probe(
    m: &mut Master<'_>,
    p: TorqueProbe,
    state: State,
    want: usize,
    what: &str,
    before: &mut Counters,
) -> Result<(), Stop> {
    let what = format!("a TorqueCmd with {what}");
    m.probe_next_cycle(p);
    let mk = m.mark();
    m.run_cycles(1)?;
    let st = fresh(m, &mk)?;
    expect_unchanged(m, &mk, state, Code::None, &format!("{what} rejected"))?;
    expect_delta(before, &st, rise(want), &what)?;
    if state == State::Enabled {
        // A rejected command changes nothing: the torque held (zero) stays.
        expect_zero_echo(m, &mk, &format!("after {what}: a rejected command is not applied"))?;
    }
    *before = st.counters;
    Ok(())
}

fn torque_cmd_rejections(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    // With a key a frame sealed for another cycle is signed for that cycle
    // (a coherent frame made for it, as a replay or a late frame is): its MAC
    // fails for this cycle, a check before the counter's (ecu-contract.md
    // 2.2); and a second frame for a cycle finds its freshness used up.
    let keyed = m.authenticates();
    let wrong_cycle = if keyed { AUTH } else { COUNTER };
    let mut before = baseline(m)?;
    let on0 = TorqueProbe::on([0.0, 0.0]);
    let ready = [
        ("Enable = On while Ready", on0, STATE),
        (
            "a bad CRC and a wrong AliveCounter (CRC first)",
            TorqueProbe {
                crc_xor: 0x5A,
                counter_offset: 3,
                ..on0
            },
            CRC,
        ),
        (
            "a wrong AliveCounter and Enable = On while Ready (counter before state)",
            TorqueProbe {
                counter_offset: 1,
                ..on0
            },
            wrong_cycle,
        ),
        (
            "Tau2 = 81.9 N m and Enable = On while Ready (state before limit)",
            TorqueProbe::on([0.0, OVER_LIMIT_NM]),
            STATE,
        ),
    ];
    for (what, p, want) in ready {
        torque_probe(m, p, State::Ready, want, what, &mut before)?;
    }
    enable(m, None)?;
    m.run_cycles(2)?;
    before = baseline(m)?;
    let enabled = [
        ("6 bytes", TorqueProbe { len: 6, ..on0 }, CRC),
        ("a bad CRC", TorqueProbe { crc_xor: 0x5A, ..on0 }, CRC),
        (
            "the AliveCounter of the previous cycle",
            TorqueProbe {
                counter_offset: -1,
                ..on0
            },
            wrong_cycle,
        ),
        (
            "a second command in the same cycle",
            TorqueProbe {
                after_regular: true,
                ..on0
            },
            wrong_cycle,
        ),
    ];
    for (what, p, want) in enabled {
        torque_probe(m, p, State::Enabled, want, what, &mut before)?;
    }
    // Over the limit while Enabled: refused, counted, and a stop (TorqueLimit).
    let what = "a TorqueCmd with Tau2 = 81.9 N m (over any command limit) while Enabled";
    m.probe_next_cycle(TorqueProbe::on([0.0, OVER_LIMIT_NM]));
    let mk = m.mark();
    m.run_cycles(1)?;
    let st = expect_state(m, &mk, State::Fault, what)?;
    if st.fault != Code::TorqueLimit || st.torque_active {
        return Err(fail(
            format!("Fault/TorqueLimit, TorqueActive off after {what}"),
            format!("{st}"),
        ));
    }
    expect_delta(&before, &st, rise(LIMIT), what)?;
    expect_zero_echo(m, &mk, &format!("after {what}: never applied"))?;
    let mk = m.command(Cmd::ResetFaults, Code::TorqueLimit)?;
    expect_state(m, &mk, State::Ready, "ResetFaults acknowledging TorqueLimit at rest")?;
    let w = if keyed {
        "RejectedAuth (signed for its own cycle)"
    } else {
        "RejectedCounter"
    };
    Ok(format!(
        "in Ready: Enable = On -> RejectedState; bad CRC + wrong counter -> RejectedCrc; wrong counter + Enable = On -> {w}; over the limit + Enable = On -> RejectedState; in Enabled: 6 bytes, bad CRC -> RejectedCrc; the previous cycle's counter, a second command in a cycle -> {w}; +1 each, no state change, none applied (4 E2E errors, within the ECU's tolerance); Tau2 = 81.9 N m -> RejectedLimit +1 and a stop: Fault/TorqueLimit, reset with its ack"
    ))
}

/// Why `auth-rejections` does not run without a key.
pub const AUTH_NEEDS_A_KEY: &str = "needs --key (the ECU's key): without it the suite cannot sign the genuine commands the step compares the forged ones with";

/// Every cycle since `mk` echoes `tau` (the genuine command held).
fn expect_echo(m: &Master<'_>, mk: &Mark, tau: [f64; 2], what: &str) -> Result<(), Stop> {
    for c in m.cycles_since(mk) {
        if !c.echo.is_some_and(|e| echo_ok(e, tau)) {
            return Err(fail(
                format!(
                    "{what}: the torque echo stays the genuine command's {} within {ECHO_TOL_NM} N m + {:.0} % (a rejected command is not applied)",
                    pair(Some(tau)),
                    ECHO_TOL_REL * 100.0
                ),
                format!("cycle {}: TorqueEcho {}", c.k, pair(c.echo)),
            ));
        }
    }
    Ok(())
}

/// One frame the ECU must refuse for its MAC or freshness while in `state`
/// (RejectedAuth +1, nothing else, no change), sent by `send` (a TorqueCmd
/// probe with the next cycle, or a ControllerCmd between cycles); with
/// `echo`, the torque echo keeps that value from the probe on.
fn auth_probe(
    m: &mut Master<'_>,
    send: impl FnOnce(&mut Master<'_>) -> Result<Mark, Stop>,
    state: State,
    echo: Option<[f64; 2]>,
    what: &str,
    before: &mut Counters,
) -> Result<(), Stop> {
    let what = format!("{what} rejected");
    let mk = send(m)?;
    m.run_cycles(1)?;
    let st = fresh(m, &mk)?;
    // The echo of the cycle after the probe's shows what it left applied.
    m.run_cycles(2)?;
    expect_unchanged(m, &mk, state, Code::None, &what)?;
    expect_delta(before, &st, rise(AUTH), &what)?;
    if let Some(tau) = echo {
        expect_echo(m, &mk, tau, &what)?;
    }
    *before = st.counters;
    Ok(())
}

fn auth_rejections(m: &mut Master<'_>) -> StepResult {
    if !m.authenticates() {
        return Err(skip(AUTH_NEEDS_A_KEY));
    }
    let auth_before = m.latest().map_or(0, |s| s.counters.auth);
    if let Err(e) = ensure_ready(m) {
        // Genuine commands refused for their MAC: the keys differ.
        return Err(match (e, m.latest()) {
            (Stop::Skip(_), Some(s)) if s.counters.auth > auth_before || s.counters.auth >= AUTH_SATURATED => fail(
                "the suite's signed ResetFaults and Disable accepted (to bring the ECU to Ready)",
                format!(
                    "{}: {AUTH_HINT}; {}",
                    if s.counters.auth >= AUTH_SATURATED {
                        format!("RejectedAuth at its maximum {AUTH_SATURATED}")
                    } else {
                        format!("RejectedAuth +{}", s.counters.auth - auth_before)
                    },
                    latest_desc(m)
                ),
            ),
            (e, _) => e,
        });
    }
    let mut before = baseline(m)?;
    // Two genuine commands to replay later: a Disable in Ready (no change
    // there) and the Enable.
    let counter = m.next_counter();
    let old_disable = m.controller_frame(Cmd::Disable, Code::None, counter)?;
    let mk = m.send_frame(&old_disable, Cmd::Disable)?;
    let st = fresh(m, &mk)?;
    expect_unchanged(m, &mk, State::Ready, Code::None, "a genuine Disable in Ready")?;
    expect_delta(&before, &st, NO_RISE, "a genuine signed Disable in Ready accepted")?;
    let counter = m.next_counter();
    let old_enable = m.controller_frame(Cmd::Enable, Code::None, counter)?;
    let mk = m.send_frame(&old_enable, Cmd::Enable)?;
    expect_state(
        m,
        &mk,
        State::Enabled,
        "a genuine signed Enable in Ready with the arm at rest",
    )?;
    // A genuine TorqueCmd to replay: Enable = On, zero torque.
    m.set_plan(Plan::Zero);
    m.run_cycles(2)?;
    let (old_k, old_torque) = m
        .cycles
        .last()
        .and_then(|c| c.torque.filter(|t| t.enable).map(|t| (c.k, t.frame)))
        .ok_or_else(|| skip("no TorqueCmd with Enable = On was sent to replay (the ECU left Enabled?)"))?;
    m.set_plan(Plan::Torque(SMALL_TAU_NM));
    m.run_cycles(3)?;
    before = baseline(m)?;
    let held = Some(SMALL_TAU_NM);
    let enabled = State::Enabled;
    let forged = TorqueProbe {
        mac: ProbeMac::Forged,
        ..TorqueProbe::on(FORGED_TAU_NM)
    };
    let keyless = TorqueProbe {
        mac: ProbeMac::Unsigned,
        ..TorqueProbe::on(FORGED_TAU_NM)
    };
    for (p, what) in [
        (forged, "a TorqueCmd with a wrong MAC (CRC and AliveCounter right)"),
        (keyless, "a TorqueCmd with Mac = 0 (a node without the key)"),
    ] {
        let probe = |m: &mut Master<'_>| {
            m.probe_next_cycle(p);
            Ok(m.mark())
        };
        auth_probe(m, probe, enabled, held, what, &mut before)?;
    }
    // The replay goes out in a cycle with the captured one's AliveCounter
    // (k = old_k mod 16): only its freshness tells it from a genuine frame.
    while m.next_k() % 16 != old_k % 16 {
        m.cycle()?;
    }
    let replay_k = m.next_k();
    let replay = |m: &mut Master<'_>| {
        m.probe_next_cycle(TorqueProbe {
            replay: Some(old_torque),
            ..TorqueProbe::on([0.0, 0.0])
        });
        Ok(m.mark())
    };
    let what = format!(
        "the genuine TorqueCmd of cycle {old_k} (Enable = On, zero torque) sent again in cycle {replay_k}, same AliveCounter"
    );
    auth_probe(m, replay, enabled, held, &what, &mut before)?;
    // ControllerCmds from a node without the key: right CRC, a fresh
    // Sequence, Mac = 0; sent as no command, so the suite goes on holding
    // its torque (if the ECU acts on one, its status shows it).
    for cmd in [Cmd::Disable, Cmd::EmergencyStop] {
        let f = controller_cmd(cmd, m.peek_counter() as u8, Code::None)?;
        let what = format!("a {} with Mac = 0 (a node without the key)", command_name(cmd));
        let send = |m: &mut Master<'_>| Ok(m.send_frame(&f, Cmd::None)?);
        auth_probe(m, send, enabled, held, &what, &mut before)?;
    }
    let send = |m: &mut Master<'_>| Ok(m.send_frame(&old_disable, Cmd::None)?);
    auth_probe(
        m,
        send,
        enabled,
        held,
        "the genuine Disable sent before the Enable, sent again",
        &mut before,
    )?;
    let mk = m.command(Cmd::Disable, Code::None)?;
    m.set_plan(Plan::Zero);
    let st = expect_state(m, &mk, State::Ready, "a genuine signed Disable")?;
    expect_delta(&before, &st, NO_RISE, "a genuine signed Disable")?;
    m.run_cycles(2)?;
    before = baseline(m)?;
    let send = |m: &mut Master<'_>| Ok(m.send_frame(&old_enable, Cmd::None)?);
    auth_probe(
        m,
        send,
        State::Ready,
        None,
        "the genuine Enable sent again in Ready, the arm at rest",
        &mut before,
    )?;
    Ok(format!(
        "in Enabled at ({:.2}, {:.2}) N m: a TorqueCmd with a wrong MAC, one with Mac = 0, the genuine one of cycle {old_k} again in cycle {replay_k}: RejectedAuth +1 each, the echo kept the genuine torque; Disable and EmergencyStop with Mac = 0, the earlier genuine Disable again: RejectedAuth +1 each, still Enabled/None; a genuine Disable: Ready; the earlier genuine Enable again: RejectedAuth +1, still Ready",
        SMALL_TAU_NM[0], SMALL_TAU_NM[1]
    ))
}

fn enable_echo(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    enable(m, None)?;
    m.run_cycles(3)?;
    let mk = m.mark();
    m.set_plan(Plan::Torque(SMALL_TAU_NM));
    m.run_cycles(12)?;
    m.set_plan(Plan::Zero);
    m.run_cycles(6)?;
    let cs = m.cycles_since(&mk);
    let mut checked = (0, 0);
    for w in cs.windows(3) {
        let (Some(a), Some(b)) = (w[0].torque, w[1].torque) else {
            continue;
        };
        if a.tau != b.tau || a.enable != b.enable {
            continue;
        }
        let want = if b.enable { b.tau } else { [0.0, 0.0] };
        let c = &w[2];
        if !c.echo.is_some_and(|e| echo_ok(e, want)) {
            return Err(fail(
                format!(
                    "the torque echo of k = the torque commanded for k-1 within {ECHO_TOL_NM} N m + {:.0} %",
                    ECHO_TOL_REL * 100.0
                ),
                format!("cycle {}: TorqueEcho {} for {}", c.k, pair(c.echo), pair(Some(want))),
            ));
        }
        if want == [0.0, 0.0] {
            checked.1 += 1;
        } else {
            checked.0 += 1;
        }
    }
    if checked.0 < 8 {
        return Err(fail(
            "the small torque applied while Enabled (TorqueCmd Enable = On)",
            format!("only {} cycles with it; {}", checked.0, latest_desc(m)),
        ));
    }
    Ok(format!(
        "Enabled; torque echo ({:.3}, {:.3}) N m for the command of the cycle before in {} cycles, zero for zero in {}; tolerance {ECHO_TOL_NM} N m + {:.0} %",
        SMALL_TAU_NM[0],
        SMALL_TAU_NM[1],
        checked.0,
        checked.1,
        ECHO_TOL_REL * 100.0
    ))
}

fn disable(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    enable(m, None)?;
    m.set_plan(Plan::Torque(SMALL_TAU_NM));
    m.run_cycles(6)?;
    let applied = m.cycles.last().and_then(|c| c.echo);
    let mk = m.command(Cmd::Disable, Code::None)?;
    m.set_plan(Plan::Zero);
    m.run_cycles(1)?;
    expect_zero_echo(m, &mk, "from the first cycle after Disable (torque off at once)")?;
    let st = expect_state(m, &mk, State::Ready, "Disable")?;
    if st.fault != Code::None || st.torque_active {
        return Err(fail("Ready/None, TorqueActive off after Disable", format!("{st}")));
    }
    m.run_cycles(5)?;
    expect_zero_echo(m, &mk, "after Disable")?;
    Ok(format!(
        "TorqueEcho {} before, zero from the first cycle after Disable; Ready/None, torque off, after {}",
        pair(applied),
        m.elapsed_to(&mk, &st)
    ))
}

fn watchdog(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    enable(m, None)?;
    m.set_plan(Plan::Torque(SMALL_TAU_NM));
    m.run_cycles(5)?;
    let before = m.latest().map(|s| s.counters).unwrap_or_default();
    let last = m.cycles.last().and_then(|c| c.torque);
    m.set_plan(Plan::Silent);
    let mut mk = m.mark();
    if let Some(t) = last {
        mk.t = t.t;
    }
    let b = within(m, CHANGE_WAIT_S);
    let first = m.wait_status(&mk, b, |s| s.state != State::Enabled)?.ok_or_else(|| {
        fail(
            "the watchdog to end Enabled after 3 periods without a TorqueCmd",
            format!("still Enabled after {}; {}", ms(CHANGE_WAIT_S), latest_desc(m)),
        )
    })?;
    if (first.state, first.fault) != (State::QuickStop, Code::CommandTimeout) {
        return Err(fail(
            "QuickStop/CommandTimeout first (a quick stop, then Fault)",
            format!("{first}"),
        ));
    }
    let e = m.elapsed_to(&mk, &first);
    let t = m.period_s();
    let (lo, hi) = (
        f64::from(WATCHDOG_PERIODS - 1) * t,
        f64::from(WATCHDOG_PERIODS) * t + (2.0 * t).max(0.010),
    );
    if e.hi() < lo || e.lo() > hi {
        return Err(fail(
            format!(
                "QuickStop/CommandTimeout {WATCHDOG_PERIODS} T = {} after the last TorqueCmd (accepted: {} .. {})",
                ms(f64::from(WATCHDOG_PERIODS) * t),
                ms(lo),
                ms(hi)
            ),
            format!("after {e}"),
        ));
    }
    let b = within(m, STOP_MAX_S + CHANGE_WAIT_S);
    let fin = m.wait_status(&mk, b, |s| s.state != State::QuickStop && s.state != State::Enabled)?;
    let Some(fin) = fin else {
        return Err(fail(
            format!("Fault/CommandTimeout after the quick stop (at most {STOP_MAX_S} s)"),
            latest_desc(m),
        ));
    };
    if (fin.state, fin.fault, fin.torque_active) != (State::Fault, Code::CommandTimeout, false) {
        return Err(fail(
            "Fault/CommandTimeout, TorqueActive off after the quick stop",
            format!("{fin}"),
        ));
    }
    expect_delta(&before, &fin, rise(TIMEOUTS), "the watchdog")?;
    let mk2 = m.mark();
    m.run_cycles(5)?;
    expect_zero_echo(m, &mk2, "once in Fault")?;
    m.set_plan(Plan::Zero);
    Ok(format!(
        "QuickStop/CommandTimeout {e} after the last TorqueCmd (3 T = {}), then Fault/CommandTimeout, CommandTimeouts +1, torque off, torque echo zero",
        ms(3.0 * t)
    ))
}

/// Why `estop-same-sequence` does not run with a key.
pub const SAME_SEQUENCE_UNDER_A_KEY: &str = "with --key a command with the Sequence (the counter) of one accepted before it is a replay, rejected by design (ecu-contract.md 2.2: EmergencyStop and QuickStop repeats are sent with new counters); auth-rejections checks that a replayed command is rejected";

fn estop_same_sequence(m: &mut Master<'_>) -> StepResult {
    if m.authenticates() {
        return Err(skip(SAME_SEQUENCE_UNDER_A_KEY));
    }
    ensure_ready(m)?;
    let s = m.next_counter();
    enable(m, Some(s))?;
    m.set_plan(Plan::Torque(SMALL_TAU_NM));
    m.run_cycles(4)?;
    let mk = m.command_with_counter(Cmd::EmergencyStop, Code::None, s)?;
    m.set_plan(Plan::Zero);
    let b = within(m, CHANGE_WAIT_S);
    let left = m.wait_status(&mk, b, |st| st.state != State::Enabled)?.ok_or_else(|| {
        fail(
            format!(
                "EmergencyStop acted on, though its Sequence ({}) is the Enable's before it (an EmergencyStop is never dropped)",
                s as u8
            ),
            format!("still Enabled after {}; {}", ms(CHANGE_WAIT_S), latest_desc(m)),
        )
    })?;
    if !matches!(left.state, State::QuickStop | State::Estop) {
        return Err(fail(
            "QuickStop (braking) or Estop after an EmergencyStop while Enabled",
            format!("{left}"),
        ));
    }
    let b = within(m, STOP_MAX_S + CHANGE_WAIT_S);
    let fin = m
        .wait_status(&mk, b, |st| st.state == State::Estop)?
        .ok_or_else(|| fail("Estop after the EmergencyStop's quick stop", latest_desc(m)))?;
    if fin.fault != Code::EmergencyStop || fin.torque_active {
        return Err(fail("Estop/EmergencyStop, TorqueActive off", format!("{fin}")));
    }
    let mk2 = m.mark();
    m.run_cycles(3)?;
    expect_zero_echo(m, &mk2, "in Estop")?;
    let before = fin.counters;
    let mk3 = m.command_with_counter(Cmd::EmergencyStop, Code::None, s)?;
    let st = fresh(m, &mk3)?;
    expect_unchanged(
        m,
        &mk3,
        State::Estop,
        Code::EmergencyStop,
        "the same EmergencyStop frame again",
    )?;
    expect_delta(&before, &st, NO_RISE, "the same EmergencyStop frame again")?;
    Ok(format!(
        "EmergencyStop with the Enable's Sequence {}: {} after {}, Estop/EmergencyStop, torque off, torque echo zero; the same frame again: no change",
        s as u8,
        state_name(left.state),
        m.elapsed_to(&mk, &left)
    ))
}

fn estop_latched(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    let mk = m.command(Cmd::EmergencyStop, Code::None)?;
    let st = expect_state(m, &mk, State::Estop, "EmergencyStop in Ready")?;
    if st.fault != Code::EmergencyStop {
        return Err(fail("Estop/EmergencyStop", format!("{st}")));
    }
    let mut before = baseline(m)?;
    for (cmd, ack, what) in [
        (Cmd::Enable, Code::None, "Enable refused in Estop"),
        (Cmd::ResetFaults, Code::None, "ResetFaults without an AckFault refused"),
        (
            Cmd::ResetFaults,
            Code::CommandTimeout,
            "ResetFaults acknowledging CommandTimeout refused",
        ),
    ] {
        let mk = m.command(cmd, ack)?;
        let s = fresh(m, &mk)?;
        expect_unchanged(m, &mk, State::Estop, Code::EmergencyStop, what)?;
        expect_delta(&before, &s, rise(STATE), what)?;
        before = s.counters;
    }
    let mk = m.command(Cmd::ResetFaults, Code::EmergencyStop)?;
    let s = expect_state(m, &mk, State::Ready, "ResetFaults acknowledging EmergencyStop at rest")?;
    if s.fault != Code::None {
        return Err(fail("FaultCode None after the reset", format!("{s}")));
    }
    Ok("Estop/EmergencyStop at once from Ready; Enable, ResetFaults without an AckFault, ResetFaults acknowledging CommandTimeout: refused (RejectedState +1 each); acknowledging EmergencyStop: Ready/None".into())
}

fn estop_first_cause(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    enable(m, None)?;
    m.set_plan(Plan::Silent);
    let mk = m.mark();
    let b = within(m, STOP_MAX_S + CHANGE_WAIT_S);
    let f = m.wait_status(&mk, b, |s| s.state == State::Fault)?;
    m.set_plan(Plan::Zero);
    let f = f.ok_or_else(|| fail("Fault/CommandTimeout after the watchdog", latest_desc(m)))?;
    if f.fault != Code::CommandTimeout {
        return Err(fail("Fault/CommandTimeout after the watchdog", format!("{f}")));
    }
    let mk = m.command(Cmd::EmergencyStop, Code::None)?;
    let st = expect_state(m, &mk, State::Estop, "EmergencyStop in Fault")?;
    if st.fault != Code::CommandTimeout {
        return Err(fail(
            "the FaultCode to keep the first cause: Estop/CommandTimeout",
            format!("{st}"),
        ));
    }
    let before = baseline(m)?;
    let what = "ResetFaults acknowledging EmergencyStop refused (the FaultCode is CommandTimeout)";
    let mk = m.command(Cmd::ResetFaults, Code::EmergencyStop)?;
    let s = fresh(m, &mk)?;
    expect_unchanged(m, &mk, State::Estop, Code::CommandTimeout, what)?;
    expect_delta(&before, &s, rise(STATE), what)?;
    let mk = m.command(Cmd::ResetFaults, Code::CommandTimeout)?;
    expect_state(m, &mk, State::Ready, "ResetFaults acknowledging CommandTimeout at rest")?;
    Ok("Fault/CommandTimeout, then EmergencyStop: Estop/CommandTimeout (first cause kept); ResetFaults acknowledging EmergencyStop refused, acknowledging CommandTimeout: Ready".into())
}

fn quick_stop(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    let before = baseline(m)?;
    let mk = m.command(Cmd::QuickStop, Code::None)?;
    let s = fresh(m, &mk)?;
    expect_unchanged(
        m,
        &mk,
        State::Ready,
        Code::None,
        "QuickStop outside Enabled does nothing",
    )?;
    expect_delta(&before, &s, NO_RISE, "QuickStop in Ready")?;
    let seq = m.next_counter();
    enable(m, Some(seq))?;
    m.set_plan(Plan::Torque(SMALL_TAU_NM));
    m.run_cycles(4)?;
    // With a key the Enable's counter is used up (a repeat is a replay): the
    // QuickStop takes a new one; without, it repeats the Enable's Sequence.
    let keyed = m.authenticates();
    let qs_counter = if keyed { m.next_counter() } else { seq };
    let mk = m.command_with_counter(Cmd::QuickStop, Code::None, qs_counter)?;
    m.set_plan(Plan::Zero);
    let b = within(m, CHANGE_WAIT_S);
    let left = m.wait_status(&mk, b, |st| st.state != State::Enabled)?.ok_or_else(|| {
        fail(
            if keyed {
                "QuickStop acted on".to_string()
            } else {
                format!(
                    "QuickStop acted on (its Sequence {} is the Enable's: a QuickStop is never dropped)",
                    seq as u8
                )
            },
            format!("still Enabled; {}", latest_desc(m)),
        )
    })?;
    if !matches!(left.state, State::QuickStop | State::Fault) || left.fault != Code::ControllerStop {
        return Err(fail(
            "QuickStop/ControllerStop (or, at rest, Fault/ControllerStop)",
            format!("{left}"),
        ));
    }
    let b = within(m, STOP_MAX_S + CHANGE_WAIT_S);
    let fin = m
        .wait_status(&mk, b, |st| st.state == State::Fault)?
        .ok_or_else(|| fail("Fault/ControllerStop after the quick stop", latest_desc(m)))?;
    if fin.fault != Code::ControllerStop || fin.torque_active {
        return Err(fail("Fault/ControllerStop, TorqueActive off", format!("{fin}")));
    }
    let mk2 = m.mark();
    m.run_cycles(3)?;
    expect_zero_echo(m, &mk2, "in Fault")?;
    let mk = m.command(Cmd::ResetFaults, Code::ControllerStop)?;
    expect_state(m, &mk, State::Ready, "ResetFaults acknowledging ControllerStop at rest")?;
    let how = if left.state == State::Fault {
        "Fault/ControllerStop at once (no QuickStop status: at rest there was no braking to report)"
    } else {
        "QuickStop/ControllerStop, then Fault/ControllerStop"
    };
    let with = if keyed {
        "with a new counter (--key: the Enable's is used up)"
    } else {
        "with the Enable's Sequence"
    };
    Ok(format!(
        "in Ready: no change, nothing counted; in Enabled, {with}: {how}, torque off, torque echo zero; ResetFaults acknowledging ControllerStop: Ready"
    ))
}

fn refused_while_moving(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    enable(m, None)?;
    let v = drive_to_speed(m)?;
    let mk = m.command(Cmd::Disable, Code::None)?;
    m.set_plan(Plan::Zero);
    let st = expect_state(m, &mk, State::Ready, "Disable")?;
    if st.at_rest {
        return Err(fail(
            format!("AtRest = Moving while the encoders say {v:.2} rad/s (rest: below {REST_QD_RAD_S} rad/s)"),
            format!("{st}"),
        ));
    }
    let before = st.counters;
    if speed(last_qd(m)) <= 2.0 * REST_QD_RAD_S {
        return Err(skip("the arm slowed to rest before the Enable could be sent"));
    }
    let mk = m.command(Cmd::Enable, Code::None)?;
    m.run_cycles(2)?;
    if let Some(s) = m.statuses_since(&mk).find(|s| s.state == State::Enabled) {
        return Err(fail(
            "Enable refused while the arm moves (AtRest = Moving)",
            format!("EcuStatus {s}"),
        ));
    }
    let mk = m.command(Cmd::EmergencyStop, Code::None)?;
    let est = expect_state(m, &mk, State::Estop, "EmergencyStop in Ready")?;
    let moving = speed(last_qd(m)) > 2.0 * REST_QD_RAD_S && !m.latest().is_some_and(|s| s.at_rest);
    let mut want = rise(STATE);
    let mut note = "";
    let s = if moving {
        let what = "ResetFaults acknowledging EmergencyStop refused while the arm moves";
        let mk = m.command(Cmd::ResetFaults, est.fault)?;
        let s = fresh(m, &mk)?;
        expect_unchanged(m, &mk, State::Estop, est.fault, what)?;
        want[STATE] = 2;
        s
    } else {
        note = " (the arm had come to rest before the reset: not checked)";
        let mk = m.mark();
        fresh(m, &mk)?
    };
    expect_delta(&before, &s, want, "Enable and ResetFaults while moving")?;
    Ok(format!(
        "at {v:.2} rad/s: Ready/Moving after Disable; Enable refused (RejectedState +1); Estop, ResetFaults acknowledging EmergencyStop refused (RejectedState +1){note}"
    ))
}

fn watchdog_braking(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    enable(m, None)?;
    let v = drive_to_speed(m)?;
    m.set_plan(Plan::Silent);
    let mk = m.mark();
    let b = within(m, CHANGE_WAIT_S);
    let qs = m.wait_status(&mk, b, |s| s.state != State::Enabled)?;
    let Some(qs) = qs else {
        m.set_plan(Plan::Zero);
        return Err(fail("the watchdog to end Enabled", latest_desc(m)));
    };
    let b = within(m, STOP_MAX_S + CHANGE_WAIT_S);
    let fin = m.wait_status(&mk, b, |s| s.state != State::QuickStop && s.state != State::Enabled)?;
    m.set_plan(Plan::Zero);
    if (qs.state, qs.fault, qs.at_rest) != (State::QuickStop, Code::CommandTimeout, false) {
        return Err(fail(
            "QuickStop/CommandTimeout, Moving: the watchdog brakes a moving arm",
            format!("{qs}"),
        ));
    }
    let fin = fin.ok_or_else(|| {
        fail(
            format!("Fault/CommandTimeout after the quick stop (at most {STOP_MAX_S} s)"),
            latest_desc(m),
        )
    })?;
    let braking = judge_braking(m, &qs, &fin)?;
    if (fin.state, fin.fault, fin.torque_active, fin.at_rest) != (State::Fault, Code::CommandTimeout, false, true) {
        return Err(fail(
            "Fault/CommandTimeout, AtRest, TorqueActive off at the end of the quick stop",
            format!("{fin}"),
        ));
    }
    let mk2 = m.mark();
    m.run_cycles(3)?;
    expect_zero_echo(m, &mk2, "once in Fault")?;
    Ok(format!(
        "from {v:.2} rad/s: QuickStop/CommandTimeout; {braking}; Fault/CommandTimeout at rest, torque off"
    ))
}

fn estop_braking(m: &mut Master<'_>) -> StepResult {
    ensure_ready(m)?;
    enable(m, None)?;
    let v = drive_to_speed(m)?;
    let mk = m.command(Cmd::EmergencyStop, Code::None)?;
    m.set_plan(Plan::Zero);
    let b = within(m, CHANGE_WAIT_S);
    let qs = m
        .wait_status(&mk, b, |s| s.state != State::Enabled)?
        .ok_or_else(|| fail("the EmergencyStop to end Enabled", latest_desc(m)))?;
    if (qs.state, qs.fault) != (State::QuickStop, Code::EmergencyStop) {
        return Err(fail(
            "QuickStop/EmergencyStop: an EmergencyStop while enabled and moving brakes first (a category-1 stop)",
            format!("{qs}"),
        ));
    }
    let mut note = "";
    let reset = if m.latest().is_some_and(|s| s.state == State::QuickStop) {
        Some(m.command(Cmd::ResetFaults, Code::EmergencyStop)?)
    } else {
        note = " (the stop was over before the reset could be sent: not checked)";
        None
    };
    let b = within(m, STOP_MAX_S + CHANGE_WAIT_S);
    let fin = m.wait_status(&mk, b, |s| s.state != State::QuickStop)?.ok_or_else(|| {
        fail(
            format!("Estop after the quick stop (at most {STOP_MAX_S} s)"),
            latest_desc(m),
        )
    })?;
    if fin.state == State::Ready {
        return Err(fail("ResetFaults refused during the quick stop", format!("{fin}")));
    }
    let braking = judge_braking(m, &qs, &fin)?;
    if (fin.state, fin.fault, fin.torque_active, fin.at_rest) != (State::Estop, Code::EmergencyStop, false, true) {
        return Err(fail(
            "Estop/EmergencyStop, AtRest, TorqueActive off at the end of the quick stop",
            format!("{fin}"),
        ));
    }
    if let Some(mk) = reset {
        // A status sent after the reset was handled, and not before the stop's end.
        let s = fresh(
            m,
            &Mark {
                status: fin.index,
                ..mk
            },
        )?;
        if s.state != State::Estop {
            return Err(fail("Estop kept after the refused reset", format!("{s}")));
        }
        expect_delta(&qs.counters, &s, rise(STATE), "ResetFaults during the quick stop")?;
    }
    Ok(format!(
        "from {v:.2} rad/s: QuickStop/EmergencyStop; ResetFaults during it refused (RejectedState +1){note}; {braking}; Estop/EmergencyStop at rest, torque off"
    ))
}

fn e2e_whole_run(m: &mut Master<'_>) -> StepResult {
    if m.malformed_statuses > 0 {
        return Err(fail(
            "every EcuStatus 8 bytes long",
            format!("{} of another length", m.malformed_statuses),
        ));
    }
    if let Some(s) = m.statuses.iter().find(|s| !s.crc_ok) {
        return Err(fail(
            "every EcuStatus with a right CRC",
            format!("status {} of the run: {s}", s.index + 1),
        ));
    }
    if let Some(w) = m.statuses.windows(2).find(|w| w[1].counter != (w[0].counter + 1) % 16) {
        return Err(fail(
            "the EcuStatus AliveCounter +1 (mod 16) per status, over the whole run",
            format!("status {}: {} after {}", w[1].index + 1, w[1].counter, w[0].counter),
        ));
    }
    let mut frames = 0;
    for c in &m.cycles {
        frames += c.samples.len() + c.strays.len();
        if c.samples.iter().any(|s| !s.valid()) {
            return Err(fail(
                "every sample frame with its length and a right CRC",
                format!("cycle {}: {}", c.k, c.describe()),
            ));
        }
        if let Some(s) = c.strays.first() {
            return Err(fail(
                "every sample frame sealed with the cycle of the Sync it answers",
                format!(
                    "cycle {}: {} with AliveCounter {}",
                    c.k,
                    s.name(),
                    s.counter.map_or_else(|| "none".into(), |v| v.to_string())
                ),
            ));
        }
    }
    if m.statuses.is_empty() || m.cycles.is_empty() {
        return Err(skip("nothing was received in this run"));
    }
    Ok(format!(
        "{} EcuStatus frames: right CRC, AliveCounter +1 mod 16 each; {frames} sample frames in {} cycles: right length and CRC, sealed with their cycle",
        m.statuses.len(),
        m.cycles.len()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_status_period_passes_on_either_clock_and_fails_only_on_both() {
        // A lockstep ECU behind a suite that fell behind: the bus clock says
        // 150..190 ms, the Syncs' clock exactly 100 ms.
        let bus = [0.15, 0.19, 0.16, 0.17, 0.18];
        let cycles = [0.1; 5];
        assert!(!judge_intervals(&bus).within);
        assert!(judge_intervals(&cycles).within);
        // An ECU sending every 200 ms fails on both.
        assert!(!judge_intervals(&[0.2; 5]).within);
        // A burst (one interval of 20 ms) fails even with a right median.
        assert!(!judge_intervals(&[0.1, 0.1, 0.02, 0.1, 0.1]).within);
        // A few ms of jitter is no failure.
        assert!(judge_intervals(&[0.097, 0.104, 0.1, 0.099, 0.102]).within);
    }

    #[test]
    fn elapsed_within_and_not_before_checks_use_the_lenient_clock() {
        let e = Elapsed {
            bus_s: 0.040,
            cycle_s: 0.006,
        };
        assert_eq!(e.lo(), 0.006, "a 'within' check takes the shorter");
        assert_eq!(e.hi(), 0.040, "a 'not before' check takes the longer");
    }
}
