//! The recording reader on arbitrary bytes: it must return rows or an error,
//! never panic, and never accept rows whose time goes backwards.
#![no_main]

use l3gd20d::recording::RecordingReader;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(reader) = RecordingReader::new(data, "fuzz.csv") else {
        return;
    };
    let mut prev = f64::NEG_INFINITY;
    for row in reader {
        let Ok(r) = row else { break };
        assert!(r.t_s.is_finite() && r.t_s >= prev, "t_s {} after {prev}", r.t_s);
        prev = r.t_s;
    }
});
