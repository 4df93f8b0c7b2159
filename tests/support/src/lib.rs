//! Test support for the srx-hil workspace: one home for what the tests and
//! benches of several crates need, so that no test file pastes its own copy.
//!
//! - [`experiments`]: the shipped `experiments/*.toml` as fixtures. A test that
//!   needs the law of experiment 1 loads `experiments/visual-tracking.toml`
//!   ([`Experiment::VisualTracking`]); a test that needs a variant loads the
//!   file and changes what it names ([`LawToml::set`], [`LawToml::remove`]), so
//!   the variant says what it changes and why.
//! - [`closed_loop`]: the true two-link model (3) with the continuous-time
//!   law (13) and its update law, integrated by RK4 with the law evaluated in
//!   every stage (the law_* closed-loop tests).
//! - [`fake`]: a fake law ([`FakeLaw`]), a scripted fake ECU ([`FakeEcu`]) and
//!   the fake bus it answers on ([`FakeBus`]); neither allocates per cycle.
//! - [`motion`]: qddot_r (11) against Richardson differences in time along
//!   sampled motions of the arm and of x_d (the law_* derivative tests).
//! - [`peers`], [`alloc`], [`fed_inputs`]: srx-testkit-io's (the Python
//!   peers, the largest-allocation allocator, fuzz inputs fed to a binary),
//!   re-exported here; the CAN crates' tests use srx-testkit-io directly.
//! - [`sim_ecu`]: the real simulated ECU on its own thread ([`EcuThread`]),
//!   and the unforced plant's energy step by step.
//! - [`foxglove`]: Foxglove's JSON-schema rules as checks, and an MCAP
//!   reader that applies them to every channel and message.
//! - [`frames`]: the frames an ECU sends (sensor frames sealed for a cycle,
//!   `EcuStatus`) and decoders of what the controller sends, for test doubles.
//!
//! Use it as a dev-dependency. A crate this one depends on (srx-controller)
//! may use it from its integration tests and benches only: its unit tests in
//! `src/` would see a second copy of the crate's types.

pub mod closed_loop;
pub mod experiments;
pub mod fake;
pub mod foxglove;
pub mod frames;
pub mod motion;
pub mod sim_ecu;

pub use closed_loop::ClosedLoop;
pub use experiments::{Experiment, LawToml, experiment_path};
pub use fake::{EcuScript, FakeBus, FakeEcu, FakeLaw, Readings};
pub use sim_ecu::EcuThread;
pub use srx_testkit_io::{alloc, fed_inputs, peers};
