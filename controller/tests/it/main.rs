//! The integration tests of srx-controller, one module per concern, in one test
//! binary: the crate and its dependencies are linked once, not once per
//! test file. All of them: `cargo test -p srx-controller --test it`; one module:
//! `cargo test -p srx-controller --test it MODULE::`.
//!
//! `cycle_noalloc` and `law_alloc` stay binaries of their own: each installs
//! a counting `#[global_allocator]`, which in this binary would count the
//! allocations of every other module's tests running beside it.

mod cycle_fake_bus;
mod cycle_membus;
mod jitter_stats;
mod last_gasp;
mod law_camera_adapt;
mod law_closed_loop;
mod law_gradients;
mod law_handover;
mod law_regions;
mod law_speed_limit;
mod paper_law;
mod record_layout;
mod record_live;
mod record_peer;
mod record_queue;
mod wire;
