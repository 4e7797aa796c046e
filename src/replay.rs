//! A recording through exactly the daemon's pipeline.
//!
//! [`replay_records`] is the core that `replay`, `evaluate`, the tests and
//! the benchmark share: rows in, one [`HeadingOutput`] per row out to a sink.

use std::io::{self, BufRead};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::{Scope, ScopedJoinHandle};

use crate::clock::Clock;
use crate::daemon::BiasTableState;
use crate::pipeline::{Calibration, DeviceInfo, Pipeline, PipelineConfig};
use crate::recording::{Record, RecordingError, RecordingReader};
use crate::sample::{Flags, HeadingOutput, Sample};

/// Why a replay stopped early.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording is malformed (or could not be read) at some row.
    #[error(transparent)]
    Input(#[from] RecordingError),
    /// The sink failed.
    #[error("writing the output: {0}")]
    Output(#[source] io::Error),
}

impl ReplayError {
    /// True when the recording was at fault, not the machine.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, ReplayError::Input(e) if e.is_bad_input())
    }
}

/// A recording row as the pipeline's input sample (no flags: a recording
/// carries none).
pub fn record_to_sample(r: &Record) -> Sample {
    Sample {
        t_s: r.t_s,
        raw: r.raw,
        temp_raw: r.temp_raw,
        flags: Flags::empty(),
    }
}

/// The device a recording describes, from its `odr_hz` and `fs_dps`.
pub fn device_info<R: BufRead>(reader: &RecordingReader<R>) -> DeviceInfo {
    DeviceInfo {
        sensitivity_dps: reader.sensitivity_dps(),
        odr_hz: reader.odr_hz(),
    }
}

/// The daemon's pipeline, set up for a recording.
pub fn pipeline_for<R: BufRead>(
    reader: &RecordingReader<R>,
    config: &PipelineConfig,
    calibration: Option<&Calibration>,
) -> Pipeline {
    pipeline_with_state(reader, config, calibration, &BiasTableState::default())
}

/// [`pipeline_for`] starting from a persisted bias table and bias in
/// motion (`--state FILE`), as the daemon starts from the ones in its state
/// directory.
pub fn pipeline_with_state<R: BufRead>(
    reader: &RecordingReader<R>,
    config: &PipelineConfig,
    calibration: Option<&Calibration>,
    state: &BiasTableState,
) -> Pipeline {
    let init = state.init(calibration.cloned().unwrap_or_default());
    Pipeline::new(config.clone(), device_info(reader), init)
}

/// Feeds every row of `reader` through `pipeline` and hands each row with
/// its output to `sink`, in order. Returns the number of rows. On a
/// malformed row, the rows before it have all been given to the sink.
pub fn replay_records<R, F>(
    reader: &mut RecordingReader<R>,
    pipeline: &mut Pipeline,
    mut sink: F,
) -> Result<u64, ReplayError>
where
    R: BufRead,
    F: FnMut(&Record, &HeadingOutput) -> io::Result<()>,
{
    let mut n = 0;
    while let Some(rec) = reader.next_record()? {
        let out = pipeline.push(&record_to_sample(&rec));
        sink(&rec, &out).map_err(ReplayError::Output)?;
        n += 1;
    }
    Ok(n)
}

/// How [`replay_threaded`] spreads a replay over threads. The rows go
/// through in chunks of `chunk_rows`, over bounded channels (at most
/// `channel_chunks` chunks in flight per hand-over, and as many emptied ones
/// kept for reuse), so the memory held is a few chunks whatever the file's
/// size: with the default, six chunks of rows (32 bytes a row) and six of
/// rows with their outputs (96 bytes) at most, 3 MiB.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Threads {
    /// Read and parse the recording on a thread of its own, ahead of the
    /// pipeline.
    pub read_ahead: bool,
    /// Hand each row with its output to the sink (formatting, writing) on a
    /// thread of its own, behind the pipeline.
    pub write_behind: bool,
    /// Rows per chunk handed between threads.
    pub chunk_rows: usize,
    /// Chunks in flight per hand-over (the bound of each channel).
    pub channel_chunks: usize,
}

impl Threads {
    /// Everything on the caller's thread: [`replay_records`].
    pub const ONE: Threads = Threads {
        read_ahead: false,
        write_behind: false,
        chunk_rows: 0,
        channel_chunks: 0,
    };
    /// What `l3gd20d replay` does unless told otherwise.
    pub const DEFAULT: Threads = Threads {
        read_ahead: true,
        write_behind: true,
        chunk_rows: 4096,
        channel_chunks: 2,
    };

    /// True when nothing runs on another thread.
    pub fn is_one(&self) -> bool {
        !self.read_ahead && !self.write_behind
    }
}

impl Default for Threads {
    fn default() -> Self {
        Threads::DEFAULT
    }
}

/// [`replay_records`] with the reading and/or the sink on threads of their
/// own (`threads`), the pipeline on the caller's thread. Same rows, same
/// order, same outputs, and the same result: on a malformed row, every row
/// before it has reached the sink and the reader's error is returned; when
/// the sink fails, its error is returned and the other threads stop (no row
/// after the failing one reaches the sink). Returns the number of rows.
pub fn replay_threaded<R, F>(
    reader: &mut RecordingReader<R>,
    pipeline: &mut Pipeline,
    threads: Threads,
    mut sink: F,
) -> Result<u64, ReplayError>
where
    R: BufRead + Send,
    F: FnMut(&Record, &HeadingOutput) -> io::Result<()> + Send,
{
    if threads.is_one() {
        return replay_records(reader, pipeline, sink);
    }
    let chunk_rows = threads.chunk_rows.max(1);
    let depth = threads.channel_chunks.max(1);
    std::thread::scope(|s| {
        let mut rows = if threads.read_ahead {
            Rows::ahead(s, reader, chunk_rows, depth)
        } else {
            Rows::Here { reader, chunk_rows }
        };
        let mut out = if threads.write_behind {
            Out::behind(s, &mut sink, chunk_rows, depth)
        } else {
            Out::Here {
                sink: &mut sink,
                error: None,
            }
        };
        let mut chunk = Vec::with_capacity(chunk_rows);
        let mut n = 0;
        let input = loop {
            let more = rows.next_chunk(&mut chunk);
            for rec in &chunk {
                let h = pipeline.push(&record_to_sample(rec));
                if out.push(rec, h).is_err() {
                    // The sink failed: its error is the result, whatever
                    // the reader has found since.
                    rows.stop();
                    let e = out.finish().err().unwrap_or_else(|| {
                        io::Error::other("the output's thread stopped without an error")
                    });
                    return Err(ReplayError::Output(e));
                }
                n += 1;
            }
            match more {
                Ok(true) => continue,
                Ok(false) => break Ok(()),
                Err(e) => break Err(e),
            }
        };
        rows.stop();
        // The rows before the end (or a malformed row) reach the sink first.
        out.finish().map_err(ReplayError::Output)?;
        input?;
        Ok(n)
    })
}

/// Where the pipeline's rows come from.
enum Rows<'s, R: BufRead> {
    Here {
        reader: &'s mut RecordingReader<R>,
        chunk_rows: usize,
    },
    Ahead {
        chunks: Receiver<Vec<Record>>,
        /// Emptied chunks back to the reader (fewer allocations).
        free: SyncSender<Vec<Record>>,
        thread: Option<ScopedJoinHandle<'s, Result<(), RecordingError>>>,
    },
}

/// Reads up to `chunk_rows` rows into `chunk` (emptied first). `Ok(false)` at
/// the end of the recording; on a malformed row `chunk` holds the rows
/// before it.
fn fill<R: BufRead>(
    reader: &mut RecordingReader<R>,
    chunk: &mut Vec<Record>,
    chunk_rows: usize,
) -> Result<bool, RecordingError> {
    chunk.clear();
    while chunk.len() < chunk_rows {
        match reader.next_record()? {
            Some(r) => chunk.push(r),
            None => return Ok(false),
        }
    }
    Ok(true)
}

impl<'s, R: BufRead + Send> Rows<'s, R> {
    fn ahead<'e>(
        s: &'s Scope<'s, 'e>,
        reader: &'s mut RecordingReader<R>,
        chunk_rows: usize,
        depth: usize,
    ) -> Self {
        let (tx, chunks) = sync_channel::<Vec<Record>>(depth);
        let (free, free_rx) = sync_channel::<Vec<Record>>(depth);
        // Named for `top -H` and profiles; std's `s.spawn` panics the same
        // way when a thread cannot be made.
        let thread = std::thread::Builder::new()
            .name("replay-read".into())
            .spawn_scoped(s, move || {
                loop {
                    let mut chunk = free_rx
                        .try_recv()
                        .unwrap_or_else(|_| Vec::with_capacity(chunk_rows));
                    let more = fill(reader, &mut chunk, chunk_rows);
                    // A closed channel: the pipeline stopped (the sink failed).
                    if !chunk.is_empty() && tx.send(chunk).is_err() {
                        return Ok(());
                    }
                    if !more? {
                        return Ok(());
                    }
                }
            })
            .expect("spawning the replay's reading thread");
        Rows::Ahead {
            chunks,
            free,
            thread: Some(thread),
        }
    }

    /// The next chunk into `chunk`, as [`fill`].
    fn next_chunk(&mut self, chunk: &mut Vec<Record>) -> Result<bool, RecordingError> {
        match self {
            Rows::Here { reader, chunk_rows } => fill(reader, chunk, *chunk_rows),
            Rows::Ahead {
                chunks,
                free,
                thread,
            } => {
                let done = std::mem::take(chunk);
                let _ = free.try_send(done);
                match chunks.recv() {
                    Ok(c) => {
                        *chunk = c;
                        Ok(true)
                    }
                    // The reader has ended: at the end of the file or at a
                    // malformed row, after sending the rows before it.
                    Err(_) => match thread.take().map(|t| t.join()) {
                        Some(Ok(result)) => result.map(|()| false),
                        Some(Err(panic)) => std::panic::resume_unwind(panic),
                        None => Ok(false),
                    },
                }
            }
        }
    }

    /// Stops the reader (it sees the closed channel at its next send) and
    /// waits for it; its result no longer matters.
    fn stop(self) {
        if let Rows::Ahead {
            chunks,
            free,
            thread,
        } = self
        {
            drop(chunks);
            drop(free);
            if let Some(Err(panic)) = thread.map(|t| t.join()) {
                std::panic::resume_unwind(panic);
            }
        }
    }
}
/// Where the pipeline's outputs go.
enum Out<'s, F> {
    Here {
        sink: &'s mut F,
        /// The sink's first error (nothing reaches it after that).
        error: Option<io::Error>,
    },
    Behind {
        /// `None` once finished.
        tx: Option<SyncSender<Vec<(Record, HeadingOutput)>>>,
        /// Chunks the writer has emptied.
        free: Receiver<Vec<(Record, HeadingOutput)>>,
        chunk: Vec<(Record, HeadingOutput)>,
        chunk_rows: usize,
        thread: Option<ScopedJoinHandle<'s, io::Result<()>>>,
    },
}

impl<'s, F> Out<'s, F>
where
    F: FnMut(&Record, &HeadingOutput) -> io::Result<()> + Send,
{
    fn behind<'e>(s: &'s Scope<'s, 'e>, sink: &'s mut F, chunk_rows: usize, depth: usize) -> Self {
        let (tx, rx) = sync_channel::<Vec<(Record, HeadingOutput)>>(depth);
        let (back, free) = sync_channel(depth);
        let thread = std::thread::Builder::new()
            .name("replay-write".into())
            .spawn_scoped(s, move || {
                for mut chunk in rx {
                    for (rec, h) in &chunk {
                        sink(rec, h)?;
                    }
                    chunk.clear();
                    let _ = back.try_send(chunk);
                }
                Ok(())
            })
            .expect("spawning the replay's writing thread");
        Out::Behind {
            tx: Some(tx),
            free,
            chunk: Vec::with_capacity(chunk_rows),
            chunk_rows,
            thread: Some(thread),
        }
    }

    /// Hands on one row; `Err` when the sink has failed ([`Out::finish`]
    /// gives its error).
    fn push(&mut self, rec: &Record, h: HeadingOutput) -> Result<(), ()> {
        match self {
            Out::Here { sink, error } => sink(rec, &h).map_err(|e| *error = Some(e)),
            Out::Behind {
                tx,
                free,
                chunk,
                chunk_rows,
                ..
            } => {
                chunk.push((*rec, h));
                if chunk.len() < *chunk_rows {
                    return Ok(());
                }
                let next = free
                    .try_recv()
                    .unwrap_or_else(|_| Vec::with_capacity(*chunk_rows));
                let full = std::mem::replace(chunk, next);
                // A closed channel: the writer stopped at an error.
                match tx.as_ref().map(|tx| tx.send(full)) {
                    Some(Ok(())) => Ok(()),
                    _ => Err(()),
                }
            }
        }
    }

    /// Hands on the last rows, waits for the sink and returns its first
    /// error, if any.
    fn finish(&mut self) -> io::Result<()> {
        match self {
            Out::Here { error, .. } => error.take().map_or(Ok(()), Err),
            Out::Behind {
                tx, chunk, thread, ..
            } => {
                if let Some(tx) = tx.take()
                    && !chunk.is_empty()
                {
                    // If this fails the writer has an error to give.
                    let _ = tx.send(std::mem::take(chunk));
                }
                match thread.take().map(|t| t.join()) {
                    Some(Ok(result)) => result,
                    Some(Err(panic)) => std::panic::resume_unwind(panic),
                    None => Ok(()),
                }
            }
        }
    }
}

/// Paces a replay by the recording's `t_s`: sample `t_s` is released at
/// `start + (t_s - t_first)` on the clock.
pub struct Pacer<C: Clock> {
    clock: C,
    start: Option<(u64, f64)>,
}

impl<C: Clock> Pacer<C> {
    pub fn new(clock: C) -> Self {
        Pacer { clock, start: None }
    }

    /// Waits until sample `t_s` is due.
    pub fn wait(&mut self, t_s: f64) {
        let (start_ns, t0) = *self.start.get_or_insert((self.clock.now_ns(), t_s));
        let offset_ns = ((t_s - t0).max(0.0) * 1e9) as u64;
        self.clock.sleep_until_ns(start_ns + offset_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;
    use crate::pipeline::PipelineInit;

    const FILE: &str = "# l3gd20 recording v1\n# odr_hz=100 fs_dps=250\n\
        t_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
        0,0,0,100,5\n0.01,0,0,100,5\n0.02,0,0,1100,5\n0.03,0,0,1100,4\n";

    fn reader(text: &str) -> RecordingReader<&[u8]> {
        RecordingReader::new(text.as_bytes(), "mem.csv").unwrap()
    }

    #[test]
    fn replay_gives_one_output_per_row_through_the_pipeline() {
        let mut r = reader(FILE);
        let mut p = Pipeline::new(
            PipelineConfig {
                startup_s: 0.015,
                ..Default::default()
            },
            device_info(&r),
            PipelineInit::default(),
        );
        let mut outs = Vec::new();
        let n = replay_records(&mut r, &mut p, |rec, h| {
            outs.push((rec.t_s, *h));
            Ok(())
        })
        .unwrap();
        assert_eq!(n, 4);
        assert_eq!(outs.len(), 4);
        assert!(outs.iter().all(|(t, h)| *t == h.t_s));
        assert_eq!(outs[3].1.temperature_c, 1.0);
    }

    #[test]
    fn rows_before_a_malformed_row_reach_the_sink() {
        let text = FILE.replace("0.02,0,0,1100,5", "0.02,0,0,x,5");
        let mut r = reader(&text);
        let mut p = Pipeline::new(
            PipelineConfig::default(),
            device_info(&r),
            PipelineInit::default(),
        );
        let mut n = 0;
        let e = replay_records(&mut r, &mut p, |_, _| {
            n += 1;
            Ok(())
        })
        .unwrap_err();
        assert_eq!(n, 2);
        assert_eq!(
            e.to_string(),
            "mem.csv:6: column gz_raw: expected an integer in -32768..=32767, found \"x\""
        );
    }

    #[test]
    fn sink_errors_stop_the_replay() {
        let mut r = reader(FILE);
        let mut p = Pipeline::new(
            PipelineConfig::default(),
            device_info(&r),
            PipelineInit::default(),
        );
        let e = replay_records(&mut r, &mut p, |_, _| {
            Err(io::Error::from(io::ErrorKind::BrokenPipe))
        })
        .unwrap_err();
        assert!(matches!(e, ReplayError::Output(_)));
    }

    /// A realistic recording in memory: the simulator's noisy seed test at
    /// 760 Hz, `cycles` left/right cycles (about 7 000 rows a cycle).
    fn seed_test(cycles: u32) -> Vec<u8> {
        use crate::sim::{ProfileKind, SimSpec, default_bandwidth, write_recording};
        let mut spec = SimSpec::new(ProfileKind::SeedTest, 1);
        spec.odr_hz = 760.0;
        spec.bandwidth_hz = default_bandwidth(760);
        spec.options.cycles = cycles;
        let mut text = Vec::new();
        write_recording(&spec, &mut text, |_, _| {}).unwrap();
        text
    }

    /// Every way to spread a replay, with chunks that do not divide the
    /// file's rows (and 1-row chunks).
    fn all_threads() -> Vec<Threads> {
        let mut v = vec![Threads::ONE];
        for (read_ahead, write_behind) in [(true, false), (false, true), (true, true)] {
            for (chunk_rows, channel_chunks) in [(1, 1), (7, 3), (1000, 2), (4096, 1)] {
                v.push(Threads {
                    read_ahead,
                    write_behind,
                    chunk_rows,
                    channel_chunks,
                });
            }
            v.push(Threads {
                read_ahead,
                write_behind,
                ..Threads::DEFAULT
            });
        }
        v
    }

    /// Replays `text` as `threads` says into a heading CSV; the CSV's bytes
    /// (whatever reached the sink) and the result.
    fn replay_csv(text: &[u8], threads: Threads) -> (Vec<u8>, Result<u64, String>) {
        let mut r = RecordingReader::new(text, "seed.csv").unwrap();
        let mut p = pipeline_for(&r, &PipelineConfig::default(), None);
        let mut csv = crate::recording::HeadingCsvWriter::new(Vec::new()).unwrap();
        let mut rows_seen = 0u64;
        let result = replay_threaded(&mut r, &mut p, threads, |rec, h| {
            assert_eq!(rec.t_s, h.t_s);
            rows_seen += 1;
            csv.write(h)
        });
        let bytes = csv.finish().unwrap();
        if let Ok(n) = result {
            assert_eq!(n, rows_seen);
        }
        (bytes, result.map_err(|e| e.to_string()))
    }

    #[test]
    fn every_thread_split_gives_the_one_thread_bytes() {
        let text = seed_test(2);
        let (want, n) = replay_csv(&text, Threads::ONE);
        let n = n.unwrap();
        assert!(n > 10_000, "{n} rows");
        for t in all_threads() {
            let (got, m) = replay_csv(&text, t);
            assert_eq!(m, Ok(n), "{t:?}");
            assert!(got == want, "{t:?}: the heading CSV differs");
        }
    }

    #[test]
    fn a_bad_row_in_the_middle_stops_every_split_after_the_rows_before_it() {
        let text = String::from_utf8(seed_test(2)).unwrap();
        // Row 9 001 of the data (not on a chunk's edge): its gz_raw column
        // replaced by text.
        let lines: Vec<&str> = text.lines().collect();
        let header = lines.iter().position(|l| l.starts_with("t_s,")).unwrap();
        let bad = header + 9_001;
        let mut fields: Vec<&str> = lines[bad].split(',').collect();
        fields[3] = "1x";
        let bad_line = fields.join(",");
        let edited: String = lines
            .iter()
            .enumerate()
            .map(|(i, l)| if i == bad { bad_line.as_str() } else { l })
            .flat_map(|l| [l, "\n"])
            .collect();
        let (want, e) = replay_csv(edited.as_bytes(), Threads::ONE);
        let e = e.unwrap_err();
        assert_eq!(
            e,
            format!(
                "seed.csv:{}: column gz_raw: expected an integer in -32768..=32767, found \"1x\"",
                bad + 1
            )
        );
        // The metadata line, the header and the 9 000 rows before it.
        assert_eq!(want.iter().filter(|&&b| b == b'\n').count(), 2 + 9_000);
        for t in all_threads() {
            let (got, m) = replay_csv(edited.as_bytes(), t);
            assert_eq!(m.as_ref(), Err(&e), "{t:?}");
            assert!(got == want, "{t:?}: the rows before the bad one differ");
        }
    }

    #[test]
    fn a_failing_sink_stops_every_split_with_its_error() {
        // A sink that fails at its 5th row (early, while the reader is far
        // ahead) and one that fails at row 12 345, in the file and in the
        // file with a bad row after that (row 15 001): the sink's error every
        // time, no row after the failing one reaches the sink, and the
        // replay returns (no deadlock).
        let text = String::from_utf8(seed_test(2)).unwrap();
        let header_end = text.find("\nt_s,").unwrap() + 1;
        let body = &text[header_end..];
        let row_15000 = body.match_indices('\n').nth(15_000).unwrap().0 + 1;
        let mut edited = text.clone();
        edited.insert_str(header_end + row_15000, "oops\n");
        for input in [text.as_bytes(), edited.as_bytes()] {
            for fail_at in [5u64, 12_345] {
                for t in all_threads() {
                    let mut r = RecordingReader::new(input, "seed.csv").unwrap();
                    let mut p = pipeline_for(&r, &PipelineConfig::default(), None);
                    let mut calls = 0u64;
                    let e = replay_threaded(&mut r, &mut p, t, |_, _| {
                        calls += 1;
                        if calls == fail_at {
                            Err(io::Error::new(io::ErrorKind::StorageFull, "disk full"))
                        } else {
                            Ok(())
                        }
                    })
                    .unwrap_err();
                    assert_eq!(calls, fail_at, "{t:?}");
                    assert!(
                        matches!(&e, ReplayError::Output(io) if io.kind() == io::ErrorKind::StorageFull),
                        "{t:?}: {e}"
                    );
                    assert_eq!(e.to_string(), "writing the output: disk full");
                }
            }
        }
    }

    #[test]
    fn pacer_releases_samples_at_their_recorded_offsets() {
        let clock = VirtualClock::new(1_000);
        let mut pacer = Pacer::new(clock.clone());
        pacer.wait(5.0);
        assert_eq!(clock.now_ns(), 1_000);
        pacer.wait(5.25);
        assert_eq!(clock.now_ns(), 1_000 + 250_000_000);
        pacer.wait(7.0);
        assert_eq!(clock.now_ns(), 1_000 + 2_000_000_000);
    }
}
