//! Device models: state machines that read a byte stream the way the controllers do, report
//! protocol errors the way the documentation says the devices do, and track each output.
//! They are the test doubles for the encoders and the streaming code.
//!
//! Both models are sans-IO: feed bytes with `push`/`push_slice`, receive events through a
//! closure, query the state. Neither allocates (except the `push_collect` convenience).

pub mod maestro;
pub mod ssc;
