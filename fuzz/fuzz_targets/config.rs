//! Fuzz target `config`: see [`biofilm_fuzz::config`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = biofilm_fuzz::config(data);
});
