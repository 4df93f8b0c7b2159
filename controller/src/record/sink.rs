//! The loop's [`RecordSink`] over the recorder's queue ([`super`]):
//! each cycle's [`CycleRecord`] becomes a [`StateRecord`], the run statistics
//! a [`StatsRecord`]. Every call is a `try_send` of a `Copy` value: no
//! allocation, no lock, never blocks (unless the recorder is lossless).

use super::{RecordHandle, StateRecord, StatsRecord};
use crate::cycle::{CycleRecord, FrameDir, Outcome, RecordSink};
use crate::stats::RunStats;
use srx_driver::frame::{Frame, Timestamp};

/// A [`RecordSink`] that feeds a [`super::Recorder`].
#[derive(Clone)]
pub struct RecorderSink {
    handle: RecordHandle,
}

impl RecorderSink {
    /// Wrap a recorder's handle.
    pub fn new(handle: RecordHandle) -> Self {
        RecorderSink { handle }
    }
}

/// The recorder's state snapshot of one cycle. `tau` is what the law
/// computed (also in dry run and while not enabled); `safety` says whether it
/// was applied.
pub fn state_record(rec: &CycleRecord) -> StateRecord {
    let i = &rec.inputs;
    let d = &rec.output.diag;
    StateRecord {
        t: rec.bus_t,
        cycle: rec.cycle,
        q: i.q,
        qd: i.qd,
        x: d.x,
        x_valid: d.x_measured && (!d.image_space || i.fresh[crate::wire::SensorId::PsdCamera.index()]),
        x_d: d.x_d,
        f: d.f,
        region_error: d.d_eps,
        s: d.s,
        tau: rec.output.tau,
        theta_hat: d.theta_hat,
        v: d.lyapunov,
        force: i.force,
        region: d.region,
        safety: rec.state,
        fault: rec.fault,
    }
}

/// The recorder's statistics snapshot.
pub fn stats_record(t: Timestamp, s: &RunStats) -> StatsRecord {
    StatsRecord {
        t,
        cycles: s.cycles,
        frames_rx: s.frames_rx,
        frames_tx: s.frames_tx,
        late: s.late,
        missed: s.missed,
        e2e_errors: s.e2e.iter().map(|e| e.total()).sum(),
        compute_max_ns: s.compute.max_ns(),
        jitter_max_ns: s.jitter.max_ns(),
    }
}

impl RecordSink for RecorderSink {
    fn frame(&mut self, dir: FrameDir, t: Timestamp, frame: &Frame) {
        self.handle.frame(t, frame, dir);
    }
    fn state(&mut self, rec: &CycleRecord) {
        self.handle.state(&state_record(rec));
    }
    fn security(&mut self, event: &crate::cycle::SecurityEvent) {
        self.handle.record(super::Record::Security(*event));
    }
    fn stats(&mut self, t: Timestamp, stats: &RunStats) {
        self.handle.stats(&stats_record(t, stats));
    }
    fn finish(&mut self, _stats: &RunStats, _outcome: &Outcome) {}
    fn dropped(&self) -> u64 {
        self.handle.dropped()
    }
}
