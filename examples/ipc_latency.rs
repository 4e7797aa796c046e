//! Sample-to-subscriber latency over the real services: this process runs a
//! `Publisher` at a steady rate (stamping each sample with CLOCK_MONOTONIC
//! and notifying after each one) and starts itself again as a separate
//! subscriber process, which waits on the event, receives, and measures
//! `now - timestamp_ns`. Prints the percentiles; asserts nothing.
//!
//! ```sh
//! cargo run --release --example ipc_latency -- [SAMPLES] [RATE_HZ]
//! ```
//! Defaults: 5000 samples at 760 Hz (the first 100 are warm-up).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use l3gd20d::HeadingOutput;
use l3gd20d::clock::MonotonicClock;
use l3gd20d::publish::{PublishSettings, Publisher, SequenceEvent, Subscriber};

const WARMUP: usize = 100;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--subscriber") {
        return subscriber(&args[2], args[3].parse()?);
    }
    let samples: usize = args.get(1).map_or(Ok(5000), |s| s.parse())?;
    let rate_hz: f64 = args.get(2).map_or(Ok(760.0), |s| s.parse())?;
    let prefix = format!("l3gd20d-latency-{}", std::process::id());
    let settings = PublishSettings::with_prefix(prefix.clone());
    let mut publisher = Publisher::new(&settings)?;

    let mut child = Command::new(std::env::current_exe()?)
        .args(["--subscriber", &prefix, &samples.to_string()])
        .stdout(Stdio::piped())
        .spawn()?;
    let mut lines = BufReader::new(child.stdout.take().expect("piped")).lines();
    anyhow::ensure!(
        lines.next().transpose()?.as_deref() == Some("ready"),
        "subscriber did not start"
    );

    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let start = Instant::now();
    let out = HeadingOutput::default();
    for i in 0..samples + 1 {
        let due = start + period * i as u32;
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        publisher.publish(&out, MonotonicClock::now())?;
        publisher.notify()?;
        publisher.poll_control(|_| unreachable!("no control requests here"))?;
    }
    for line in lines {
        println!("{}", line?);
    }
    child.wait()?;
    Ok(())
}

fn subscriber(prefix: &str, samples: usize) -> anyhow::Result<()> {
    let settings = PublishSettings::with_prefix(prefix);
    let mut sub = loop {
        if let Some(s) = Subscriber::try_open(&settings)? {
            break s;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    println!("ready");
    let mut latencies_ns = Vec::with_capacity(samples);
    let mut gaps = 0;
    let mut last = Instant::now();
    // Stops early when the publisher has gone quiet (samples lost in gaps).
    while latencies_ns.len() < samples && last.elapsed() < Duration::from_secs(2) {
        sub.wait(Duration::from_millis(100))?;
        while let Some(r) = sub.try_receive()? {
            last = Instant::now();
            let now = MonotonicClock::now();
            if matches!(r.event, SequenceEvent::Gap { .. }) {
                gaps += 1;
            }
            latencies_ns.push(now.saturating_sub(r.heading.timestamp_ns));
        }
    }
    let mut l: Vec<u64> = latencies_ns.into_iter().skip(WARMUP).collect();
    l.sort_unstable();
    let pct = |p: f64| l[((l.len() - 1) as f64 * p).round() as usize] as f64 / 1000.0;
    println!(
        "sample-to-subscriber latency over {} samples (after {WARMUP} warm-up), us: \
         p50 {:.1}  p90 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}  (gaps: {gaps})",
        l.len(),
        pct(0.5),
        pct(0.9),
        pct(0.99),
        pct(0.999),
        pct(1.0),
    );
    Ok(())
}
