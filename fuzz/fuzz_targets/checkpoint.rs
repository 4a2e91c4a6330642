//! Fuzz target `checkpoint`: see [`biofilm_fuzz::checkpoint`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = biofilm_fuzz::checkpoint(data);
});
