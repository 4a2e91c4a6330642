//! Fuzz target `fit_table`: see [`biofilm_fuzz::fit_table`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = biofilm_fuzz::fit_table(data);
});
