//! Fuzz target `gsd`: see [`biofilm_fuzz::gsd`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = biofilm_fuzz::gsd(data);
});
