//! Any bytes given to the trace reader: no panic, and the record iterator ends after a
//! number of steps bounded by the input length.
#![no_main]

use libfuzzer_sys::fuzz_target;
use rollover_core::trace::TraceReader;

fuzz_target!(|data: &[u8]| {
    if let Ok((_, reader)) = TraceReader::new(data) {
        let mut steps = 0usize;
        for _ in reader {
            steps += 1;
            // Every step consumes at least one byte or ends the iteration.
            assert!(steps <= data.len() + 1, "reader did not terminate");
        }
    }
});
