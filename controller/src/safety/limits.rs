//! The limits the safety state machine enforces ([`SafetyLimits`]), with
//! defaults for the 500 Hz cycle and the SRX-4CH arm; `config.rs` fills them
//! from the experiment file and checks them against the arm's own limits.

/// The limits the state machine enforces, in periods where time matters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyLimits {
    /// Largest |tau_i| the controller will command \[N m\]; more is a fault.
    pub torque_max: [f64; 2],
    /// Largest change of the command per cycle \[N m\] (the slew limit; the
    /// command is bounded, not faulted).
    pub torque_slew_max: [f64; 2],
    /// Joint lower limits \[rad\].
    pub q_min: [f64; 2],
    /// Joint upper limits \[rad\].
    pub q_max: [f64; 2],
    /// Largest |qdot_i| \[rad/s\].
    pub qd_max: [f64; 2],
    /// Largest |F| from the force sensor \[N\].
    pub force_max: f64,
    /// Largest tip speed in the human region \[m/s\].
    pub tip_speed_max: f64,
    /// How far the tip speed may exceed `tip_speed_max` before the run stops \[m/s\].
    pub tip_speed_tolerance: f64,
    /// The speed limiter's damping at `tip_speed_max` \[N s/m\] (0: no limiter, only the fault).
    pub tip_speed_damping: f64,
    /// The controller's link lengths l1, l2 for the tip speed \[m\].
    pub link_lengths: [f64; 2],
    /// Largest |F| while the law is in the robot region and no hand is on
    /// the handle \[N\].
    pub contact_force_max: f64,
    /// After the handle's enabling switch leaves its middle position, the
    /// force at the tip still counts as the guiding hand's (not as contact)
    /// for this many periods, and the tip-speed limit stays on in the robot
    /// region this long after the last sign of a person (the grace).
    pub enabling_grace_periods: u32,
    /// A force |F| at least this large means somebody touches the arm: the
    /// tip-speed limit then applies in the robot region too \[N\].
    pub touch_force: f64,
    /// A sensor id with no valid frame for this many consecutive periods is a fault.
    pub missing_frame_periods: u32,
    /// The window for counting missing frames per id \[periods\], 1..=128.
    pub missing_window_periods: u32,
    /// More than this many missing frames of one id inside the window is a fault.
    pub missing_max_in_window: u32,
    /// The value of a sensor id that the law uses may be at most this many
    /// periods old (counted in cycle numbers, so skipped periods count).
    pub sample_age_max_periods: u32,
    /// The encoder consistency window \[samples\], 2..=127.
    pub encoder_window_periods: u32,
    /// Largest |(q_k - q_{k-W}) - integral of qdot| over the window \[rad\].
    pub encoder_tolerance: f64,
    /// Largest motion one signal implies while the other stays frozen \[rad\].
    pub encoder_frozen: f64,
    /// The control period T \[s\] (for the integral of qdot).
    pub period_s: f64,
    /// Window for counting E2E errors per id \[periods\], 1..=128.
    pub e2e_window_periods: u32,
    /// More than this many E2E errors of one id inside the window is a fault.
    pub e2e_max_errors: u32,
    /// No EcuStatus for this many periods while arming or enabled is a fault
    /// (the ECU sends it at 10 Hz).
    pub status_timeout_periods: u32,
    /// Waiting for the ECU to report Ready longer than this is a fault.
    pub ready_timeout_periods: u32,
    /// Waiting for the ECU to report Enabled after Enable longer than this is a fault.
    pub enable_timeout_periods: u32,
    /// Enable only while every |qdot_i| is below this \[rad/s\] (the ECU's own
    /// `rest_qd` judgement, EcuStatus AtRest, is required too).
    pub rest_qd: f64,
    /// Enable only while the force sensor says Ok and |F| is below this \[N\]:
    /// nobody pushes or pulls the arm when it is enabled.
    pub enable_force_max: f64,
    /// Enable only on an EcuStatus at most this many periods old.
    pub status_fresh_periods: u32,
    /// After Enabled, the law's torque is scaled by min(1, n / ramp_periods)
    /// in the n-th enabled period (0: no ramp).
    pub ramp_periods: u32,
    /// Torque echo tolerance: |echo - commanded| above `echo_tolerance_nm +
    /// echo_tolerance_rel |commanded|` is a mismatch \[N m\], \[1\].
    pub echo_tolerance_nm: f64,
    /// See [`echo_tolerance_nm`](Self::echo_tolerance_nm).
    pub echo_tolerance_rel: f64,
    /// This many mismatching cycles in a row are `Fault::TorqueEcho`.
    pub echo_mismatch_cycles: u32,
    /// The window for counting commands the ECU rejected as damaged or out
    /// of their cycle (EcuStatus RejectedCrc and RejectedCounter) \[periods\].
    pub rejected_window_periods: u32,
    /// More such rejections than this inside the window is
    /// [`Fault::EcuRejectedRate`](super::Fault::EcuRejectedRate); 0 faults on the first one.
    pub rejected_max_in_window: u32,
}

impl Default for SafetyLimits {
    /// Limits for the default 500 Hz cycle and the SRX-4CH estimates
    /// ([`srx_arm::experiment::ArmLimits::default`]): joint limits 0.1 rad
    /// inside the end stops, torque limits a third of the saturation, the
    /// force limit 80 % of the sensor's range (see `config.rs` for why).
    fn default() -> Self {
        SafetyLimits {
            torque_max: [20.0, 10.0],
            torque_slew_max: [2.0, 1.0],
            q_min: [-2.5, -2.4],
            q_max: [2.5, 2.4],
            qd_max: [6.0, 6.0],
            force_max: 80.0,
            tip_speed_max: 0.25,
            tip_speed_tolerance: 0.02,
            tip_speed_damping: 200.0,
            link_lengths: [0.35, 0.25],
            contact_force_max: 10.0,
            enabling_grace_periods: 150,
            touch_force: 2.0,
            missing_frame_periods: 3,
            missing_window_periods: 100,
            missing_max_in_window: 10,
            sample_age_max_periods: 10,
            encoder_window_periods: 50,
            encoder_tolerance: 0.02,
            encoder_frozen: 0.01,
            period_s: 0.002,
            e2e_window_periods: 100,
            e2e_max_errors: 5,
            status_timeout_periods: 250,
            ready_timeout_periods: 2500,
            enable_timeout_periods: 500,
            rest_qd: 0.05,
            enable_force_max: 5.0,
            status_fresh_periods: 75,
            ramp_periods: 100,
            echo_tolerance_nm: 0.05,
            echo_tolerance_rel: 0.02,
            echo_mismatch_cycles: 3,
            rejected_window_periods: 500,
            rejected_max_in_window: 5,
        }
    }
}
