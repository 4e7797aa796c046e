//! libl3gd20d: the C API of l3gd20d heading subscribers, over the
//! `l3gd20d-client` crate (the one definition of the wire contract).
//!
//! The header, include/l3gd20d.h, is generated from this file by cbindgen
//! (cbindgen.toml; tests/header.rs fails when the checked-in header is not
//! what cbindgen makes of this code). Every doc comment here is a comment in
//! the header, so it is written for C readers.

// The C names are the types' own (`l3gd20d_client`), not renamed ones.
#![allow(non_camel_case_types)]

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::thread::ThreadId;
use std::time::Duration;

// `::`: the crate, not the C handle type of the same name below.
use ::l3gd20d_client::{
    ControlClient, ControlCode, ControlRequest, DegradedReasons, Error, Flags, HeadingV1,
    PublishSettings, StatusV2, Subscriber,
};

/// What a call returns (as an int): L3GD20D_OK, L3GD20D_TIMEOUT, or one of
/// the negative L3GD20D_ERR_* failures.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum l3gd20d_code {
    /// Success.
    L3GD20D_OK = 0,
    /// Nothing arrived within the timeout (not a failure: call again).
    L3GD20D_TIMEOUT = 1,
    /// A NULL pointer, a string that is not UTF-8, a service prefix or
    /// iceoryx2 setting that cannot work, or a heading that is not finite.
    L3GD20D_ERR_INVALID_ARGUMENT = -1,
    /// No l3gd20d services under the prefix: the daemon is not running
    /// (yet), or runs with another prefix or iceoryx2 root path.
    L3GD20D_ERR_NO_DAEMON = -2,
    /// iceoryx2 refused an operation (l3gd20d_last_error() says which and why).
    L3GD20D_ERR_IPC = -3,
    /// A control request got no answer within the timeout.
    L3GD20D_ERR_NO_RESPONSE = -4,
    /// The daemon answered a control request with a refusal (unknown
    /// request, rejected now, or failed while doing it; l3gd20d_last_error()
    /// names it).
    L3GD20D_ERR_REFUSED = -5,
    /// The handle was used by a thread other than the one that opened it.
    L3GD20D_ERR_WRONG_THREAD = -6,
    /// A bug in libl3gd20d (a Rust panic, caught at the API boundary).
    L3GD20D_ERR_INTERNAL = -7,
}

use l3gd20d_code::*;

/// HeadingV1 flags bit: start-up calibration still running.
pub const L3GD20D_FLAG_CALIBRATING: u32 = 1 << 0;
/// HeadingV1 flags bit: usable, but worse than normal.
pub const L3GD20D_FLAG_DEGRADED: u32 = 1 << 1;
/// HeadingV1 flags bit: an axis was at full scale.
pub const L3GD20D_FLAG_SATURATED: u32 = 1 << 2;
/// HeadingV1 flags bit: samples were lost before this one in the daemon.
pub const L3GD20D_FLAG_GAP: u32 = 1 << 3;
/// HeadingV1 flags bit: heading drift elimination pulled this heading.
pub const L3GD20D_FLAG_HDE_APPLIED: u32 = 1 << 4;
/// HeadingV1 flags bit: the sensor is faulty or absent.
pub const L3GD20D_FLAG_SENSOR_FAULT: u32 = 1 << 5;
/// Every flags bit this version knows.
pub const L3GD20D_FLAGS_KNOWN: u32 = 0x3f;

/// Bytes of l3gd20d_status_v2.last_error: UTF-8 text, NUL-padded (at most
/// 127 bytes of text, always NUL-terminated).
pub const L3GD20D_LAST_ERROR_LEN: usize = 128;

/// Bytes of l3gd20d_status_v2.degraded_text: UTF-8 text, NUL-padded (at most
/// 255 bytes, always NUL-terminated).
pub const L3GD20D_DEGRADED_TEXT_LEN: usize = 256;

/// l3gd20d_status_v2.degraded_reasons bit: the start-up window never
/// completed; the bias came from the persisted table (or 0).
pub const L3GD20D_DEGRADED_FALLBACK_START: u32 = 1 << 0;
/// degraded_reasons bit: a long input gap was integrated blind.
pub const L3GD20D_DEGRADED_LONG_GAP: u32 = 1 << 1;
/// degraded_reasons bit: the heading's std exceeds the configured bound.
pub const L3GD20D_DEGRADED_STD_ABOVE_BOUND: u32 = 1 << 2;
/// degraded_reasons bit: moving since start-up, the heading is provisional.
pub const L3GD20D_DEGRADED_PROVISIONAL_START: u32 = 1 << 3;
/// degraded_reasons bit: the output guard rejected a non-finite or absurd
/// value recently; the last good heading is held.
pub const L3GD20D_DEGRADED_REJECTED_OUTPUT: u32 = 1 << 4;
/// degraded_reasons bit: the sensor is failing or a bus transfer stalled.
pub const L3GD20D_DEGRADED_SENSOR_FAULT: u32 = 1 << 5;

// The C constants are a copy of the client crate's (cbindgen cannot evaluate
// `Flags::X.bits()` nor export a dependency's constant); the compiler keeps
// them equal.
const _: () = {
    assert!(L3GD20D_LAST_ERROR_LEN == ::l3gd20d_client::message::LAST_ERROR_LEN);
    assert!(L3GD20D_DEGRADED_TEXT_LEN == ::l3gd20d_client::message::DEGRADED_TEXT_LEN);
    assert!(L3GD20D_DEGRADED_FALLBACK_START == DegradedReasons::FALLBACK_START.bits());
    assert!(L3GD20D_DEGRADED_LONG_GAP == DegradedReasons::LONG_GAP.bits());
    assert!(L3GD20D_DEGRADED_STD_ABOVE_BOUND == DegradedReasons::STD_ABOVE_BOUND.bits());
    assert!(L3GD20D_DEGRADED_PROVISIONAL_START == DegradedReasons::PROVISIONAL_START.bits());
    assert!(L3GD20D_DEGRADED_REJECTED_OUTPUT == DegradedReasons::REJECTED_OUTPUT.bits());
    assert!(L3GD20D_DEGRADED_SENSOR_FAULT == DegradedReasons::SENSOR_FAULT.bits());
    assert!(L3GD20D_FLAG_CALIBRATING == Flags::CALIBRATING.bits());
    assert!(L3GD20D_FLAG_DEGRADED == Flags::DEGRADED.bits());
    assert!(L3GD20D_FLAG_SATURATED == Flags::SATURATED.bits());
    assert!(L3GD20D_FLAG_GAP == Flags::GAP.bits());
    assert!(L3GD20D_FLAG_HDE_APPLIED == Flags::HDE_APPLIED.bits());
    assert!(L3GD20D_FLAG_SENSOR_FAULT == Flags::SENSOR_FAULT.bits());
    assert!(L3GD20D_FLAGS_KNOWN == Flags::all().bits());
};

/// Sequence bookkeeping of one handle since it was opened.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct l3gd20d_sequence_stats {
    /// Headings received.
    pub received: u64,
    /// Gaps in the sequence numbers (a slow reader whose buffer of 128
    /// samples overflowed loses the oldest).
    pub gaps: u64,
    /// Headings lost in all gaps together.
    pub missed: u64,
    /// Publisher restarts seen (the daemon restarted, sequence from 0 again).
    pub restarts: u64,
}

/// An open connection to the daemon's services (opaque).
pub struct l3gd20d_client {
    owner: ThreadId,
    settings: PublishSettings,
    subscriber: Subscriber,
    control: Option<ControlClient>,
    received: u64,
}

/// What a call failed with: the code it returns and the text that
/// l3gd20d_last_error() gives.
struct Failure {
    code: l3gd20d_code,
    text: String,
}

impl Failure {
    fn new(code: l3gd20d_code, text: impl Into<String>) -> Self {
        Failure {
            code,
            text: text.into(),
        }
    }
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        let code = match &e {
            Error::Setting(_) => L3GD20D_ERR_INVALID_ARGUMENT,
            Error::NoDaemon(_) => L3GD20D_ERR_NO_DAEMON,
            Error::NoResponse(_) => L3GD20D_ERR_NO_RESPONSE,
            Error::Ipc { .. } => L3GD20D_ERR_IPC,
        };
        Failure::new(code, e.report())
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(text: &str) {
    let text = CString::new(text.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = text);
}

/// Runs `f`, turns a failure or a panic into its code and keeps the text.
fn guard(f: impl FnOnce() -> Result<l3gd20d_code, Failure>) -> c_int {
    let code = match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(code)) => code,
        Ok(Err(failure)) => {
            set_last_error(&failure.text);
            failure.code
        }
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            set_last_error(&format!("libl3gd20d internal error: {what}"));
            L3GD20D_ERR_INTERNAL
        }
    };
    code as c_int
}

fn duration_ms(ms: u32) -> Duration {
    Duration::from_millis(u64::from(ms))
}

/// # Safety
/// `s` is NULL or a NUL-terminated string.
unsafe fn opt_str(s: *const c_char, what: &str) -> Result<Option<String>, Failure> {
    if s.is_null() {
        return Ok(None);
    }
    // SAFETY: the caller's contract.
    let c = unsafe { CStr::from_ptr(s) };
    c.to_str().map(|s| Some(s.to_string())).map_err(|_| {
        Failure::new(
            L3GD20D_ERR_INVALID_ARGUMENT,
            format!("{what} {:?} is not UTF-8", c.to_string_lossy()),
        )
    })
}

/// # Safety
/// `client` is NULL or a handle from l3gd20d_open*.
unsafe fn client_mut<'a>(
    client: *mut l3gd20d_client,
    function: &str,
) -> Result<&'a mut l3gd20d_client, Failure> {
    if client.is_null() {
        return Err(Failure::new(
            L3GD20D_ERR_INVALID_ARGUMENT,
            format!("{function}: the client handle is NULL"),
        ));
    }
    // SAFETY: the caller's contract.
    let c = unsafe { &mut *client };
    if c.owner != std::thread::current().id() {
        return Err(Failure::new(
            L3GD20D_ERR_WRONG_THREAD,
            format!(
                "{function}: the handle of {:?} was opened by another thread (iceoryx2 ports stay in their thread)",
                c.settings.service_prefix
            ),
        ));
    }
    Ok(c)
}

fn out_ptr<'a, T>(p: *mut T, function: &str, what: &str) -> Result<&'a mut T, Failure> {
    // SAFETY: a non-NULL out-pointer is the caller's writable T.
    unsafe { p.as_mut() }.ok_or_else(|| {
        Failure::new(
            L3GD20D_ERR_INVALID_ARGUMENT,
            format!("{function}: {what} is NULL"),
        )
    })
}

/// Opens the daemon's services under `service_prefix` (NULL: "l3gd20d")
/// with iceoryx2's default root path and file prefix, as the daemon uses by
/// default. Same as l3gd20d_open_with(service_prefix, NULL, NULL, out).
///
/// Returns L3GD20D_OK and sets `*out`, or an error code and sets `*out` to
/// NULL; L3GD20D_ERR_NO_DAEMON while the daemon is not running (retry).
/// Does not block.
///
/// # Safety
/// `service_prefix` is NULL or a NUL-terminated string; `out` is writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn l3gd20d_open(
    service_prefix: *const c_char,
    out: *mut *mut l3gd20d_client,
) -> c_int {
    // SAFETY: forwarded contract.
    unsafe { l3gd20d_open_with(service_prefix, std::ptr::null(), std::ptr::null(), out) }
}

/// Opens the daemon's services under `service_prefix` (NULL: "l3gd20d"),
/// with iceoryx2's root path `iceoryx2_root_path` (NULL: iceoryx2's default,
/// /tmp/iceoryx2/) and file prefix `iceoryx2_prefix` (NULL: "iox2_"): the
/// values of the daemon's `[publish]` config when it changes them.
///
/// The first open in a process sets iceoryx2's log level to "error" unless
/// the environment variable IOX2_LOG_LEVEL says otherwise.
///
/// Returns L3GD20D_OK and sets `*out`, or an error code and sets `*out` to
/// NULL. Does not block.
///
/// # Safety
/// The strings are NULL or NUL-terminated; `out` is writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn l3gd20d_open_with(
    service_prefix: *const c_char,
    iceoryx2_root_path: *const c_char,
    iceoryx2_prefix: *const c_char,
    out: *mut *mut l3gd20d_client,
) -> c_int {
    guard(|| {
        let out = out_ptr(out, "l3gd20d_open", "out")?;
        *out = std::ptr::null_mut();
        static LOG_LEVEL: std::sync::Once = std::sync::Once::new();
        LOG_LEVEL.call_once(|| {
            iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error)
        });
        // SAFETY: the caller's contract on the three strings.
        let (prefix, root, iox_prefix) = unsafe {
            (
                opt_str(service_prefix, "service prefix")?,
                opt_str(iceoryx2_root_path, "iceoryx2 root path")?,
                opt_str(iceoryx2_prefix, "iceoryx2 prefix")?,
            )
        };
        let mut settings = PublishSettings::default();
        if let Some(p) = prefix {
            settings.service_prefix = p;
        }
        settings.root_path = root.map(PathBuf::from);
        settings.iceoryx2_prefix = iox_prefix;
        let subscriber = Subscriber::open(&settings)?;
        let client = Box::new(l3gd20d_client {
            owner: std::thread::current().id(),
            settings,
            subscriber,
            control: None,
            received: 0,
        });
        *out = Box::into_raw(client);
        Ok(L3GD20D_OK)
    })
}

/// Closes the handle (NULL: nothing to do). Must be called by the thread
/// that opened it; from another thread the handle is leaked, not freed, and
/// l3gd20d_last_error() says so. Does not block.
///
/// # Safety
/// `client` is NULL or a handle from l3gd20d_open* not closed yet.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn l3gd20d_close(client: *mut l3gd20d_client) {
    if client.is_null() {
        return;
    }
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { client_mut(client, "l3gd20d_close") }?;
        // SAFETY: from Box::into_raw in l3gd20d_open_with, on its thread.
        drop(unsafe { Box::from_raw(client) });
        Ok(L3GD20D_OK)
    });
}

/// Receives the next heading into `*out`, waiting for it up to `timeout_ms`
/// milliseconds (0: do not wait). Headings come in order; the daemon keeps
/// 128 of them for each reader, a reader slower than that loses the oldest
/// (a gap in `sequence`; see l3gd20d_sequence_stats). The first receive gets
/// the newest heading published before the open.
///
/// Blocks the calling thread up to `timeout_ms` (a signal does not end the
/// wait early). Returns L3GD20D_OK, L3GD20D_TIMEOUT (nothing arrived, `*out`
/// untouched) or an error code.
///
/// # Safety
/// `client` is a handle of this thread; `out` is writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn l3gd20d_receive(
    client: *mut l3gd20d_client,
    timeout_ms: u32,
    out: *mut HeadingV1,
) -> c_int {
    guard(|| {
        // SAFETY: the caller's contract.
        let c = unsafe { client_mut(client, "l3gd20d_receive") }?;
        let out = out_ptr(out, "l3gd20d_receive", "out")?;
        let received = if timeout_ms == 0 {
            c.subscriber.try_receive()?
        } else {
            c.subscriber.receive_timeout(duration_ms(timeout_ms))?
        };
        Ok(match received {
            Some(r) => {
                *out = r.heading;
                c.received += 1;
                L3GD20D_OK
            }
            None => L3GD20D_TIMEOUT,
        })
    })
}

/// Copies the handle's sequence bookkeeping into `*out`. Does not block.
///
/// # Safety
/// `client` is a handle of this thread; `out` is writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn l3gd20d_sequence_stats_get(
    client: *mut l3gd20d_client,
    out: *mut l3gd20d_sequence_stats,
) -> c_int {
    guard(|| {
        // SAFETY: the caller's contract.
        let c = unsafe { client_mut(client, "l3gd20d_sequence_stats_get") }?;
        let out = out_ptr(out, "l3gd20d_sequence_stats_get", "out")?;
        let t = c.subscriber.tracker();
        *out = l3gd20d_sequence_stats {
            received: c.received,
            gaps: t.gaps(),
            missed: t.missed(),
            restarts: t.restarts(),
        };
        Ok(L3GD20D_OK)
    })
}

/// The daemon's newest status (published at 1 Hz by default) into `*out`,
/// waiting up to `timeout_ms` for one; the first call gets the last one
/// published at once. Blocks up to `timeout_ms`. Returns L3GD20D_OK,
/// L3GD20D_TIMEOUT or an error code.
///
/// # Safety
/// `client` is a handle of this thread; `out` is writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn l3gd20d_latest_status(
    client: *mut l3gd20d_client,
    timeout_ms: u32,
    out: *mut StatusV2,
) -> c_int {
    guard(|| {
        // SAFETY: the caller's contract.
        let c = unsafe { client_mut(client, "l3gd20d_latest_status") }?;
        let out = out_ptr(out, "l3gd20d_latest_status", "out")?;
        Ok(match c.subscriber.latest_status(duration_ms(timeout_ms))? {
            Some(s) => {
                *out = s;
                L3GD20D_OK
            }
            None => L3GD20D_TIMEOUT,
        })
    })
}

fn control(
    c: &mut l3gd20d_client,
    function: &str,
    request: ControlRequest,
    timeout_ms: u32,
    status_out: *mut StatusV2,
) -> Result<l3gd20d_code, Failure> {
    if c.control.is_none() {
        c.control = Some(ControlClient::open(&c.settings)?);
    }
    let client = c.control.as_ref().expect("opened above");
    let response = client.request(request, duration_ms(timeout_ms))?;
    // SAFETY: a non-NULL status_out is the caller's writable StatusV2.
    if let Some(s) = unsafe { status_out.as_mut() } {
        *s = response.status;
    }
    match response.code {
        ControlCode::Ok => Ok(L3GD20D_OK),
        ControlCode::InvalidArgument => Err(Failure::new(
            L3GD20D_ERR_INVALID_ARGUMENT,
            format!("{function}: the daemon refused the argument"),
        )),
        other => Err(Failure::new(
            L3GD20D_ERR_REFUSED,
            format!("{function}: the daemon answered: {}", other.as_str()),
        )),
    }
}

/// Asks the daemon to set the current heading to `heading_rad` (radians,
/// counter-clockwise positive; the unwrapped heading jumps with it). Headings
/// published after the answer carry the new value. Waits up to `timeout_ms`
/// for the answer (the daemon answers once per correction-loop cycle); on
/// L3GD20D_OK and on L3GD20D_ERR_REFUSED the daemon's status is copied to
/// `*status_out` unless it is NULL (its heading_sequence is the last heading
/// published before the request took effect).
///
/// The first control request of a handle opens the control service.
/// Returns L3GD20D_OK or an error code (L3GD20D_ERR_NO_RESPONSE on timeout).
///
/// # Safety
/// `client` is a handle of this thread; `status_out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn l3gd20d_set_heading(
    client: *mut l3gd20d_client,
    heading_rad: f64,
    timeout_ms: u32,
    status_out: *mut StatusV2,
) -> c_int {
    guard(|| {
        // SAFETY: the caller's contract.
        let c = unsafe { client_mut(client, "l3gd20d_set_heading") }?;
        if !heading_rad.is_finite() {
            return Err(Failure::new(
                L3GD20D_ERR_INVALID_ARGUMENT,
                format!("l3gd20d_set_heading: heading {heading_rad} rad is not finite"),
            ));
        }
        control(
            c,
            "l3gd20d_set_heading",
            ControlRequest::SetHeading { heading_rad },
            timeout_ms,
            status_out,
        )
    })
}

/// Asks the daemon to restart its start-up calibration (the robot must
/// stand still; headings carry L3GD20D_FLAG_CALIBRATING until it is done,
/// and keep their value). Waits up to `timeout_ms` for the answer, like
/// l3gd20d_set_heading, and copies the status the same way.
///
/// # Safety
/// `client` is a handle of this thread; `status_out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn l3gd20d_recalibrate(
    client: *mut l3gd20d_client,
    timeout_ms: u32,
    status_out: *mut StatusV2,
) -> c_int {
    guard(|| {
        // SAFETY: the caller's contract.
        let c = unsafe { client_mut(client, "l3gd20d_recalibrate") }?;
        control(
            c,
            "l3gd20d_recalibrate",
            ControlRequest::Recalibrate,
            timeout_ms,
            status_out,
        )
    })
}

/// A short, static description of a code ("timeout", "no daemon", ...);
/// "unknown code" for a value not listed here. Never NULL; thread-safe.
#[unsafe(no_mangle)]
pub extern "C" fn l3gd20d_strerror(code: c_int) -> *const c_char {
    const fn c(code: l3gd20d_code) -> c_int {
        code as c_int
    }
    const OK: c_int = c(L3GD20D_OK);
    const TIMEOUT: c_int = c(L3GD20D_TIMEOUT);
    const INVALID_ARGUMENT: c_int = c(L3GD20D_ERR_INVALID_ARGUMENT);
    const NO_DAEMON: c_int = c(L3GD20D_ERR_NO_DAEMON);
    const IPC: c_int = c(L3GD20D_ERR_IPC);
    const NO_RESPONSE: c_int = c(L3GD20D_ERR_NO_RESPONSE);
    const REFUSED: c_int = c(L3GD20D_ERR_REFUSED);
    const WRONG_THREAD: c_int = c(L3GD20D_ERR_WRONG_THREAD);
    const INTERNAL: c_int = c(L3GD20D_ERR_INTERNAL);
    let text: &'static CStr = match code {
        OK => c"ok",
        TIMEOUT => c"timeout",
        INVALID_ARGUMENT => c"invalid argument",
        NO_DAEMON => c"no daemon (no l3gd20d services under the prefix)",
        IPC => c"iceoryx2 error",
        NO_RESPONSE => c"no response from the daemon",
        REFUSED => c"refused by the daemon",
        WRONG_THREAD => c"handle used by another thread than its own",
        INTERNAL => c"internal error in libl3gd20d",
        _ => c"unknown code",
    };
    text.as_ptr()
}

/// The detailed message of the last failure on the calling thread (what
/// failed, on which service, and why), "" if none. The text stays valid
/// until the next failing call on this thread. Never NULL; each thread has
/// its own.
#[unsafe(no_mangle)]
pub extern "C" fn l3gd20d_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn last_error() -> String {
        // SAFETY: l3gd20d_last_error never returns NULL.
        unsafe { CStr::from_ptr(l3gd20d_last_error()) }
            .to_string_lossy()
            .into_owned()
    }

    #[test]
    fn every_code_has_its_own_text() {
        let codes = [
            L3GD20D_OK,
            L3GD20D_TIMEOUT,
            L3GD20D_ERR_INVALID_ARGUMENT,
            L3GD20D_ERR_NO_DAEMON,
            L3GD20D_ERR_IPC,
            L3GD20D_ERR_NO_RESPONSE,
            L3GD20D_ERR_REFUSED,
            L3GD20D_ERR_WRONG_THREAD,
            L3GD20D_ERR_INTERNAL,
        ];
        let texts: std::collections::BTreeSet<String> = codes
            .iter()
            .map(|&c| {
                // SAFETY: never NULL, static.
                unsafe { CStr::from_ptr(l3gd20d_strerror(c as c_int)) }
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        assert_eq!(texts.len(), codes.len());
        assert!(!texts.contains("unknown code"));
        // SAFETY: as above.
        let unknown = unsafe { CStr::from_ptr(l3gd20d_strerror(42)) };
        assert_eq!(unknown.to_str().unwrap(), "unknown code");
    }

    #[test]
    fn open_without_a_daemon_says_so_and_names_the_prefix() {
        let mut h: *mut l3gd20d_client = std::ptr::dangling_mut();
        let prefix = CString::new(format!("l3gd20d-c-none-{}", std::process::id())).unwrap();
        // SAFETY: valid strings and out-pointer.
        let rc = unsafe { l3gd20d_open(prefix.as_ptr(), &mut h) };
        assert_eq!(rc, L3GD20D_ERR_NO_DAEMON as c_int, "{}", last_error());
        assert!(h.is_null());
        assert!(
            last_error().contains(prefix.to_str().unwrap()),
            "{}",
            last_error()
        );
    }

    #[test]
    fn a_bad_prefix_and_null_pointers_are_invalid_arguments() {
        let mut h: *mut l3gd20d_client = std::ptr::null_mut();
        // SAFETY: valid strings and out-pointer.
        let rc = unsafe { l3gd20d_open(c"/bad/".as_ptr(), &mut h) };
        assert_eq!(rc, L3GD20D_ERR_INVALID_ARGUMENT as c_int);
        assert!(
            last_error().contains("service prefix \"/bad/\""),
            "{}",
            last_error()
        );
        // SAFETY: NULL out-pointer is checked.
        let rc = unsafe { l3gd20d_open(std::ptr::null(), std::ptr::null_mut()) };
        assert_eq!(rc, L3GD20D_ERR_INVALID_ARGUMENT as c_int);
        assert!(last_error().contains("out is NULL"), "{}", last_error());
        let mut heading = HeadingV1::default();
        // SAFETY: NULL handle is checked.
        let rc = unsafe { l3gd20d_receive(std::ptr::null_mut(), 0, &mut heading) };
        assert_eq!(rc, L3GD20D_ERR_INVALID_ARGUMENT as c_int);
        assert!(last_error().contains("l3gd20d_receive"), "{}", last_error());
        // SAFETY: NULL is allowed.
        unsafe { l3gd20d_close(std::ptr::null_mut()) };
    }

    #[test]
    fn a_relative_root_path_is_refused_by_name() {
        let mut h: *mut l3gd20d_client = std::ptr::null_mut();
        // SAFETY: valid strings and out-pointer.
        let rc =
            unsafe { l3gd20d_open_with(c"x".as_ptr(), c"iox".as_ptr(), std::ptr::null(), &mut h) };
        assert_eq!(rc, L3GD20D_ERR_INVALID_ARGUMENT as c_int);
        assert!(last_error().contains("root path"), "{}", last_error());
    }

    #[test]
    fn the_last_error_is_per_thread() {
        let mut h: *mut l3gd20d_client = std::ptr::null_mut();
        // SAFETY: valid strings and out-pointer.
        let rc = unsafe { l3gd20d_open(c"".as_ptr(), &mut h) };
        assert_eq!(rc, L3GD20D_ERR_INVALID_ARGUMENT as c_int);
        let other = std::thread::spawn(last_error).join().unwrap();
        assert_eq!(other, "");
        assert!(last_error().contains("empty"), "{}", last_error());
    }

    #[test]
    fn panics_do_not_cross_the_boundary() {
        let rc = guard(|| panic!("boom"));
        assert_eq!(rc, L3GD20D_ERR_INTERNAL as c_int);
        assert!(last_error().contains("boom"), "{}", last_error());
    }
}
