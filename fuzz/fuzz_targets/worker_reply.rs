//! libFuzzer target `worker_reply`: see crates/cli/tests/parsers/mod.rs.
#![no_main]

#[path = "../../crates/cli/tests/parsers/mod.rs"]
mod parsers;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    parsers::parse("worker_reply", data);
});
