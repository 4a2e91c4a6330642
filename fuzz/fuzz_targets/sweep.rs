//! Fuzz target `sweep`: see [`biofilm_fuzz::sweep`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = biofilm_fuzz::sweep(data);
});
