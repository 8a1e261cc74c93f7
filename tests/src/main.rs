//! End-to-end tests of ooze: one test binary, one module per concern.

mod bad_input;
mod claims;
mod formats;
mod mesh;
mod scenes;
mod stability;
mod util;
