#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| ooze_fuzz_entry::points(data));
