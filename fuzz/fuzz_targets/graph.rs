#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    sm_fuzz_targets::graph(data);
});
