//! End-to-end tests of ooze: one test binary, one module per concern.

mod audit;
mod bad_input;
mod claims;
mod formats;
mod fuzz_corpus;
mod mesh;
mod scenes;
mod stability;
mod util;
