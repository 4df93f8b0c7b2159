#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| srx_fuzz_checks::typed_decode(data));
