//! The live state as the page sees it: the plant's side ([`PlantView`]),
//! published by the simulated ECU, and the controller's ([`ControlView`]),
//! published by the control loop or estimated by the ECU, each held in a
//! [`SeqCell`] that one thread writes and any reads without a lock (the
//! physics and the control loop never wait on a reader).

use std::sync::atomic::{AtomicU64, Ordering};

/// A fixed number of `f64` values written by one thread and read by any,
/// without a lock: a sequence lock over atomics (a reader retries while the
/// writer is mid-write, and never sees a torn set).
#[derive(Debug)]
pub struct SeqCell<const N: usize> {
    seq: AtomicU64,
    vals: [AtomicU64; N],
}

impl<const N: usize> Default for SeqCell<N> {
    fn default() -> Self {
        SeqCell {
            seq: AtomicU64::new(0),
            vals: std::array::from_fn(|_| AtomicU64::new(0)),
        }
    }
}

impl<const N: usize> SeqCell<N> {
    /// Publishes `v`. One writer at a time (the owner of the cell).
    #[inline]
    pub fn write(&self, v: &[f64; N]) {
        self.seq.fetch_add(1, Ordering::AcqRel);
        for (a, x) in self.vals.iter().zip(v) {
            a.store(x.to_bits(), Ordering::Release);
        }
        self.seq.fetch_add(1, Ordering::AcqRel);
    }

    /// The last published values, and how many writes there were.
    pub fn read(&self) -> ([f64; N], u64) {
        loop {
            let s1 = self.seq.load(Ordering::Acquire);
            if s1 % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let v = std::array::from_fn(|i| f64::from_bits(self.vals[i].load(Ordering::Acquire)));
            if self.seq.load(Ordering::Acquire) == s1 {
                return (v, s1 / 2);
            }
        }
    }
}

/// The plant's side of the state, as the simulated ECU publishes it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlantView {
    /// Experiment time \[s\].
    pub t: f64,
    /// Last cycle number seen in a Sync.
    pub cycle: u64,
    /// Joint angles \[rad\].
    pub q: [f64; 2],
    /// Joint rates \[rad/s\].
    pub qd: [f64; 2],
    /// End effector \[m\].
    pub r: [f64; 2],
    /// The spot in image space \[V\] (true, noiseless).
    pub x_image: [f64; 2],
    /// Whether the camera sees the spot.
    pub x_valid: bool,
    /// The person's force on the end effector \[N\].
    pub f_e: [f64; 2],
    /// The torque the ECU applies \[N m\].
    pub tau: [f64; 2],
    /// Whether the ECU is enabled.
    pub enabled: bool,
    /// Whether the ECU is in a fault or emergency-stop state.
    pub faulted: bool,
    /// The ECU's state, EcuStatus.State's raw value (0 Init, 1 Ready, 2
    /// Enabled, 3 Fault, 4 Estop, 5 QuickStop).
    pub ecu_state: u8,
    /// The ECU's fault code, EcuStatus.FaultCode's raw value (6 EmergencyStop).
    pub ecu_fault: u8,
}

impl PlantView {
    pub(super) fn pack(&self) -> [f64; 19] {
        [
            self.t,
            self.cycle as f64,
            self.q[0],
            self.q[1],
            self.qd[0],
            self.qd[1],
            self.r[0],
            self.r[1],
            self.x_image[0],
            self.x_image[1],
            f64::from(u8::from(self.x_valid)),
            self.f_e[0],
            self.f_e[1],
            self.tau[0],
            self.tau[1],
            f64::from(u8::from(self.enabled)),
            f64::from(u8::from(self.faulted)),
            f64::from(self.ecu_state),
            f64::from(self.ecu_fault),
        ]
    }
    pub(super) fn unpack(v: &[f64; 19]) -> Self {
        PlantView {
            t: v[0],
            cycle: v[1] as u64,
            q: [v[2], v[3]],
            qd: [v[4], v[5]],
            r: [v[6], v[7]],
            x_image: [v[8], v[9]],
            x_valid: v[10] != 0.0,
            f_e: [v[11], v[12]],
            tau: [v[13], v[14]],
            enabled: v[15] != 0.0,
            faulted: v[16] != 0.0,
            ecu_state: v[17] as u8,
            ecu_fault: v[18] as u8,
        }
    }
}

/// Where the law is, as the page names it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LiveRegion {
    /// The human region: the robot yields.
    Human,
    /// The robot region: the robot drives.
    Robot,
    /// Image space and the camera does not see the end effector.
    #[default]
    NoView,
}

impl LiveRegion {
    /// `"human"`, `"robot"`, `"no_view"`.
    pub fn name(self) -> &'static str {
        match self {
            LiveRegion::Human => "human",
            LiveRegion::Robot => "robot",
            LiveRegion::NoView => "no_view",
        }
    }
}

/// Where the run is, as the page names it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RunPhase {
    /// Waiting for the person to press Start: nothing of the experiment runs.
    Waiting,
    /// The experiment runs.
    #[default]
    Running,
    /// The run is over (completed, or stopped by a fault); the `end` message says how.
    Ended,
}

impl RunPhase {
    /// `"waiting"`, `"running"`, `"ended"`.
    pub fn name(self) -> &'static str {
        match self {
            RunPhase::Waiting => "waiting",
            RunPhase::Running => "running",
            RunPhase::Ended => "ended",
        }
    }

    pub(super) fn to_u8(self) -> u8 {
        match self {
            RunPhase::Waiting => 0,
            RunPhase::Running => 1,
            RunPhase::Ended => 2,
        }
    }

    pub(super) fn from_u8(v: u8) -> RunPhase {
        match v {
            0 => RunPhase::Waiting,
            2 => RunPhase::Ended,
            _ => RunPhase::Running,
        }
    }
}

/// The controller's safety state, as the page names it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LiveSafety {
    /// Not driving the arm.
    #[default]
    Disabled,
    /// Enable sent, waiting for the ECU.
    Arming,
    /// Torque applied.
    Enabled,
    /// Faulted: zero torque.
    Faulted,
}

impl LiveSafety {
    /// `"disabled"`, `"arming"`, `"enabled"`, `"faulted"`.
    pub fn name(self) -> &'static str {
        match self {
            LiveSafety::Disabled => "disabled",
            LiveSafety::Arming => "arming",
            LiveSafety::Enabled => "enabled",
            LiveSafety::Faulted => "faulted",
        }
    }
}

/// The controller's side of the state: published by the control loop's
/// record sink where the controller runs in this process, else estimated by
/// the simulated ECU from the experiment file ([`LiveSetup::region_of`](super::LiveSetup::region_of)).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlView {
    /// Desired position x_d (task space).
    pub x_d: [f64; 2],
    /// Where the law is.
    pub region: LiveRegion,
    /// The safety state.
    pub safety: LiveSafety,
    /// Commanded torque \[N m\].
    pub tau: [f64; 2],
    /// x - x_d (task space).
    pub error: [f64; 2],
}

impl ControlView {
    pub(super) fn pack(&self) -> [f64; 8] {
        let region = match self.region {
            LiveRegion::Human => 0.0,
            LiveRegion::Robot => 1.0,
            LiveRegion::NoView => 2.0,
        };
        let safety = match self.safety {
            LiveSafety::Disabled => 0.0,
            LiveSafety::Arming => 1.0,
            LiveSafety::Enabled => 2.0,
            LiveSafety::Faulted => 3.0,
        };
        [
            self.x_d[0],
            self.x_d[1],
            region,
            safety,
            self.tau[0],
            self.tau[1],
            self.error[0],
            self.error[1],
        ]
    }
    pub(super) fn unpack(v: &[f64; 8]) -> Self {
        ControlView {
            x_d: [v[0], v[1]],
            region: match v[2] as u8 {
                0 => LiveRegion::Human,
                1 => LiveRegion::Robot,
                _ => LiveRegion::NoView,
            },
            safety: match v[3] as u8 {
                1 => LiveSafety::Arming,
                2 => LiveSafety::Enabled,
                3 => LiveSafety::Faulted,
                _ => LiveSafety::Disabled,
            },
            tau: [v[4], v[5]],
            error: [v[6], v[7]],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn a_seq_cell_reads_what_was_written_whole() {
        let c = Arc::new(SeqCell::<4>::default());
        let w = c.clone();
        let writer = std::thread::spawn(move || {
            for i in 0..100_000u32 {
                let v = f64::from(i);
                w.write(&[v, v, v, v]);
            }
        });
        for _ in 0..100_000 {
            let (v, _) = c.read();
            assert!(v.iter().all(|x| *x == v[0]), "torn read {v:?}");
        }
        writer.join().expect("writer");
        assert_eq!(c.read(), ([99_999.0; 4], 100_000));
    }

    #[test]
    fn the_views_come_back_as_they_were_packed() {
        let p = PlantView {
            t: 1.5,
            cycle: 750,
            q: [0.1, -0.2],
            qd: [0.3, 0.4],
            r: [0.5, 0.6],
            x_image: [-1.0, 2.0],
            x_valid: true,
            f_e: [3.0, -4.0],
            tau: [5.0, 6.0],
            enabled: true,
            faulted: false,
            ecu_state: 4,
            ecu_fault: 6,
        };
        assert_eq!(PlantView::unpack(&p.pack()), p);
        for (region, safety) in [
            (LiveRegion::Human, LiveSafety::Arming),
            (LiveRegion::Robot, LiveSafety::Enabled),
            (LiveRegion::NoView, LiveSafety::Faulted),
            (LiveRegion::Human, LiveSafety::Disabled),
        ] {
            let c = ControlView {
                x_d: [1.0, 2.0],
                region,
                safety,
                tau: [3.0, 4.0],
                error: [5.0, 6.0],
            };
            assert_eq!(ControlView::unpack(&c.pack()), c);
        }
    }
}
