//! A Rust subscriber of the l3gd20d daemon, and a check of it (the Rust twin
//! of crates/l3gd20d-c/examples/subscribe.c; tests/c_client.rs runs both).
//!
//!     cargo run -p l3gd20d-client --example subscribe -- [SERVICE_PREFIX [COUNT]]
//!
//! Waits for the daemon (30 s), receives COUNT headings (default 200)
//! checking that the sequence numbers follow each other and the flags are
//! known, waits for the start-up calibration to end, sets the heading a
//! quarter turn away and checks the next heading carries it. Exit status 0
//! when every check passed, 1 when one failed, 2 on bad usage.

use std::f64::consts::PI;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use l3gd20d_client::message::wrap_rad;
use l3gd20d_client::{
    ControlClient, ControlCode, ControlRequest, Flags, HeadingV1, PublishSettings, SequenceEvent,
    Subscriber,
};

const TIMEOUT: Duration = Duration::from_secs(5);

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let prefix = args.first().map_or("l3gd20d", String::as_str);
    let count: u64 = match args.get(1).map(|c| c.parse()) {
        None => 200,
        Some(Ok(n)) if n > 0 => n,
        _ => {
            eprintln!("usage: subscribe [SERVICE_PREFIX [COUNT]]");
            return ExitCode::from(2);
        }
    };
    match check(prefix, count) {
        Ok(0) => {
            println!("subscribe-rs: PASS");
            ExitCode::SUCCESS
        }
        Ok(failures) => {
            println!("subscribe-rs: FAIL: {failures} failed checks");
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("subscribe-rs: FAIL: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Receives headings and counts the checks that failed.
struct Stream {
    sub: Subscriber,
    failures: u32,
}

impl Stream {
    fn fail(&mut self, what: String) {
        eprintln!("subscribe-rs: FAIL: {what}");
        self.failures += 1;
    }

    fn next(&mut self) -> Result<HeadingV1, String> {
        let r = self
            .sub
            .receive_timeout(TIMEOUT)
            .map_err(|e| e.report())?
            .ok_or("no heading within 5 s")?;
        let h = r.heading;
        if !matches!(r.event, SequenceEvent::First | SequenceEvent::Next) {
            self.fail(format!("seq {}: {:?}", h.sequence, r.event));
        }
        if !Flags::all().contains(h.flags()) || h.motion().is_none() {
            self.fail(format!(
                "seq {}: flags {:#x}, motion {}",
                h.sequence, h.flags, h.motion_state
            ));
        }
        Ok(h)
    }
}

fn check(prefix: &str, count: u64) -> Result<u32, String> {
    let settings = PublishSettings::with_prefix(prefix);
    let until = Instant::now() + Duration::from_secs(30);
    let sub = loop {
        match Subscriber::try_open(&settings).map_err(|e| e.report())? {
            Some(sub) => break sub,
            None if Instant::now() < until => std::thread::sleep(Duration::from_millis(100)),
            None => return Err(format!("no daemon under {prefix:?} within 30 s")),
        }
    };
    let mut s = Stream { sub, failures: 0 };
    let mut h = s.next()?;
    for _ in 1..count {
        h = s.next()?;
    }
    let calibration_until = Instant::now() + Duration::from_secs(30);
    while h.flags().contains(Flags::CALIBRATING) && Instant::now() < calibration_until {
        h = s.next()?;
    }

    let control = ControlClient::open(&settings).map_err(|e| e.report())?;
    let heading_rad = wrap_rad(h.heading_rad + PI / 2.0);
    let request = ControlRequest::SetHeading { heading_rad };
    let answer = control.request(request, TIMEOUT).map_err(|e| e.report())?;
    if answer.code != ControlCode::Ok {
        s.fail(format!("set heading: {}", answer.code.as_str()));
    }
    // Headings after the one the answer names carry the new value.
    while h.sequence <= answer.status.heading_sequence {
        h = s.next()?;
    }
    let off = wrap_rad(h.heading_rad - heading_rad).abs();
    if off >= 0.1 {
        s.fail(format!(
            "seq {}: heading {} rad, {off} rad from the one set",
            h.sequence, h.heading_rad
        ));
    }
    println!(
        "subscribe-rs: set heading {heading_rad:.4} rad, seq {} reads {:.4} rad",
        h.sequence, h.heading_rad
    );
    // The status accounts for every sample: published or lost by cause.
    let st = answer.status;
    if st.published == 0 {
        s.fail("the status counts no published heading".to_string());
    }
    println!(
        "subscribe-rs: status {}: published {}, lost {} (overrun {}, bus {}, stall {}, dropped {}), \
         degraded reasons {:#x} {:?}",
        st.daemon_state().map_or("unknown", |d| d.as_str()),
        st.published,
        st.lost(),
        st.lost_overrun,
        st.lost_bus,
        st.lost_stall,
        st.dropped,
        st.degraded_reasons,
        st.degraded_text()
    );
    Ok(s.failures)
}
