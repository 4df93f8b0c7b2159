//! srx-ecu-core's integration tests, one binary: the model checker over the
//! state machine (`model`), the golden vectors (`golden`) and the firmware
//! skeleton run against its mock HAL (`firmware`). `bus` builds the
//! controller's frames for all of them.

mod bus;
mod firmware;
mod golden;
mod model;
