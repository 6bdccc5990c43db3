//! Arbitrary bytes into the binary reader (half the time behind valid magic and version,
//! so the fuzzer reaches the header and the blocks): never a panic, and whatever decodes
//! writes back and reads back to the same recording.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinscal::recording::{read_binary_from, write_binary_to, BINARY_MAGIC, BINARY_VERSION};

fuzz_target!(|data: &[u8]| {
    let mut prefixed = BINARY_MAGIC.to_vec();
    prefixed.extend_from_slice(&BINARY_VERSION.to_le_bytes());
    prefixed.extend_from_slice(data);
    for input in [data, &prefixed[..]] {
        if let Ok(recording) = read_binary_from(input, "fuzz") {
            let mut out = Vec::new();
            write_binary_to(&mut out, "fuzz", &recording).expect("a recording that was read can be written");
            let again = read_binary_from(&out[..], "fuzz").expect("a written recording reads back");
            assert_eq!(again, recording);
        }
    }
});
