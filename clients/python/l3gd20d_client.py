#!/usr/bin/env python3
"""Subscribe to the l3gd20d heading over iceoryx2 and print it.

Needs only the iceoryx2 Python package of the daemon's release
(``pip install iceoryx2==0.10.0``). The payload layouts are those of
docs/architecture.md section 4; README.md in this directory lists every offset.

    python l3gd20d_client.py [--service-prefix P] [--count N] [--json]
    python l3gd20d_client.py --status

Samples go to stdout, notes (waiting, gaps, restarts) to stderr. Ctrl-C or SIGTERM
ends it with status 0.
"""

import argparse
import ctypes
import json
import math
import signal
import sys
import time

import iceoryx2 as iox2

# Set by SIGTERM: the loops end at their next turn and main returns 0. An
# exception raised from the handler instead (sys.exit) would surface inside
# iceoryx2's native wait, which reports the interrupted call as its own error
# (a traceback and status 1).
_stop = False


def _on_sigterm(*_):
    global _stop
    _stop = True


class HeadingV1(ctypes.Structure):
    """``l3gd20d::HeadingV1``: one corrected heading sample, 64 bytes."""

    _fields_ = [
        ("timestamp_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC, ns
        ("sequence", ctypes.c_uint64),  # +1 per sample, from 0 at start
        ("heading_rad", ctypes.c_double),  # wrapped to [-pi, pi), CCW positive
        ("heading_unwrapped_rad", ctypes.c_double),  # cumulative, 0 at start
        ("yaw_rate_rad_s", ctypes.c_double),
        ("heading_std_rad", ctypes.c_double),
        ("bias_rad_s", ctypes.c_float),
        ("temperature_c", ctypes.c_float),  # relative to the start-up reading
        ("motion_state", ctypes.c_uint32),  # 0 calibrating 1 still 2 straight 3 turning
        ("flags", ctypes.c_uint32),  # see FLAGS
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name; it must match the daemon's exactly."""
        return "l3gd20d::HeadingV1"


LAST_ERROR_LEN = 128
DEGRADED_TEXT_LEN = 256


class StatusV2(ctypes.Structure):
    """``l3gd20d::StatusV2``: the daemon's health, 544 bytes, 1 Hz.

    Every sample the chip produced is published or lost by cause:
    ``published + lost_overrun + lost_bus + lost_stall + dropped +
    publish_failed`` is the count produced (see README.md).
    """

    _fields_ = [
        ("state", ctypes.c_uint32),  # see DAEMON_STATES
        ("calibration", ctypes.c_uint32),  # see CALIBRATION_STATES
        ("timestamp_ns", ctypes.c_uint64),
        ("uptime_ns", ctypes.c_uint64),
        ("sample_rate_hz", ctypes.c_double),  # measured
        ("nominal_rate_hz", ctypes.c_double),
        ("samples", ctypes.c_uint64),
        ("heading_sequence", ctypes.c_uint64),
        ("overruns", ctypes.c_uint64),
        ("bus_errors", ctypes.c_uint64),
        ("dropped", ctypes.c_uint64),
        ("sequence_gaps", ctypes.c_uint64),
        ("calibration_restarts", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("published", ctypes.c_uint64),
        ("lost_overrun", ctypes.c_uint64),
        ("lost_bus", ctypes.c_uint64),
        ("lost_stall", ctypes.c_uint64),
        ("publish_failed", ctypes.c_uint64),
        ("rejected_outputs", ctypes.c_uint64),  # published (last good heading held)
        ("stalled_transfers", ctypes.c_uint64),
        ("degraded_reasons", ctypes.c_uint32),  # see DEGRADED_REASONS
        ("reserved", ctypes.c_uint32),
        ("last_error", ctypes.c_uint8 * LAST_ERROR_LEN),  # UTF-8, NUL-padded
        ("degraded_text", ctypes.c_uint8 * DEGRADED_TEXT_LEN),  # UTF-8, NUL-padded
    ]

    @staticmethod
    def type_name() -> str:
        return "l3gd20d::StatusV2"


MOTION_STATES = {0: "calibrating", 1: "still", 2: "straight", 3: "turning"}
DAEMON_STATES = {
    0: "starting",
    1: "calibrating",
    2: "running",
    3: "degraded",
    4: "sensor-fault",
    5: "stopping",
}
CALIBRATION_STATES = {0: "pending", 1: "running", 2: "done", 3: "fallback"}
FLAGS = [
    (1 << 0, "calibrating"),
    (1 << 1, "degraded"),
    (1 << 2, "saturated"),
    (1 << 3, "gap"),
    (1 << 4, "hde"),
    (1 << 5, "sensor-fault"),
]
DEGRADED_REASONS = [
    (1 << 0, "fallback-start"),
    (1 << 1, "long-gap"),
    (1 << 2, "std-above-bound"),
    (1 << 3, "provisional-start"),
    (1 << 4, "rejected-output"),
    (1 << 5, "sensor-fault"),
]

POLL = iox2.Duration.from_millis(100)


def note(text: str) -> None:
    print(f"l3gd20d client: {text}", file=sys.stderr, flush=True)


def heading_dict(h: HeadingV1) -> dict:
    """Every field under its own name, plus ``motion`` (the state's name)."""
    d = {name: getattr(h, name) for name, _ in HeadingV1._fields_}
    d["motion"] = MOTION_STATES.get(h.motion_state, "unknown")
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            d[k] = None
    return d


def heading_line(h: HeadingV1) -> str:
    names = [n for bit, n in FLAGS if h.flags & bit]
    flags = f"0x{h.flags:02x}" + (f"({','.join(names)})" if names else "")
    return (
        f"t={h.timestamp_ns // 1_000_000_000}.{h.timestamp_ns % 1_000_000_000:09d} "
        f"seq={h.sequence} heading={math.degrees(h.heading_rad):.3f}deg "
        f"unwrapped={math.degrees(h.heading_unwrapped_rad):.3f}deg "
        f"rate={math.degrees(h.yaw_rate_rad_s):.3f}dps "
        f"std={math.degrees(h.heading_std_rad):.3f}deg "
        f"state={MOTION_STATES.get(h.motion_state, 'unknown')} flags={flags}"
    )


def _text(buf) -> str:
    return bytes(buf).split(b"\0", 1)[0].decode("utf-8", errors="replace")


def status_dict(s: StatusV2) -> dict:
    """Every field under its own name (the texts decoded), plus the state's
    and calibration's names, the reasons' names and ``lost`` (by cause, summed)."""
    text = ("last_error", "degraded_text", "reserved")
    d = {name: getattr(s, name) for name, _ in StatusV2._fields_ if name not in text}
    d["last_error"] = _text(s.last_error)
    d["degraded_text"] = _text(s.degraded_text)
    d["state_name"] = DAEMON_STATES.get(s.state, "unknown")
    d["calibration_name"] = CALIBRATION_STATES.get(s.calibration, "unknown")
    d["degraded"] = [n for bit, n in DEGRADED_REASONS if s.degraded_reasons & bit]
    d["lost"] = s.lost_overrun + s.lost_bus + s.lost_stall + s.dropped + s.publish_failed
    return d


def make_node(args: argparse.Namespace):
    # iceoryx2's defaults, changed only where the daemon's config changes them;
    # never an iceoryx2.toml found in the working directory.
    cfg = iox2.config.default()
    if args.iceoryx2_root:
        cfg.global_cfg.root_path = iox2.Path.new(args.iceoryx2_root)
    if args.iceoryx2_prefix:
        cfg.global_cfg.prefix = iox2.FileName.new(args.iceoryx2_prefix)
    return (
        iox2.NodeBuilder.new()
        .config(cfg)
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def is_interrupt(e: Exception) -> bool:
    return bool(e.args) and e.args[0] == "InterruptSignal"


def is_missing(e: Exception) -> bool:
    return bool(e.args) and e.args[0] in ("DoesNotExist", "IsMarkedForDestruction")


def open_heading(node, prefix: str):
    """(service, subscriber, listener) once the daemon's services exist, or None when
    SIGTERM came first; never creates them."""
    name = iox2.ServiceName.new(f"{prefix}/heading")
    said = False
    while True:
        try:
            service = node.service_builder(name).publish_subscribe(HeadingV1).open()
            event = node.service_builder(name).event().open()
            return service, service.subscriber_builder().create(), event.listener_builder().create()
        except (iox2.PublishSubscribeOpenError, iox2.EventOpenError) as e:
            if not is_missing(e):
                raise SystemExit(f"l3gd20d client: cannot open {prefix}/heading: {e!r}")
            if not said:
                note(f"no daemon publishes {prefix}/heading yet; waiting")
                said = True
            if _stop:
                return None
            time.sleep(0.1)


def run_heading(args: argparse.Namespace) -> int:
    if args.count == 0:
        return 0
    node = make_node(args)
    opened = open_heading(node, args.service_prefix)
    if opened is None:
        return 0
    _service, subscriber, listener = opened
    printed = 0
    last_seq = None
    gaps = 0
    while (args.count is None or printed < args.count) and not _stop:
        while True:
            sample = subscriber.receive()
            if sample is None:
                break
            # Copy out of shared memory before the sample is released.
            h = HeadingV1.from_buffer_copy(sample.payload().contents)
            del sample
            if last_seq is not None:
                if h.sequence <= last_seq:
                    note(f"daemon restarted (sequence {h.sequence} after {last_seq})")
                elif h.sequence != last_seq + 1:
                    gaps += 1
                    note(f"{h.sequence - last_seq - 1} samples missed before sequence {h.sequence}")
            last_seq = h.sequence
            if args.json:
                print(json.dumps(heading_dict(h)), flush=True)
            else:
                print(heading_line(h), flush=True)
            printed += 1
            if args.count is not None and printed >= args.count:
                return 0
        try:
            listener.timed_wait(POLL)
        except iox2.ListenerWaitError as e:
            # A signal cut the wait short; iceoryx2 reports it before the
            # Python handler has run, so look at _stop on the next turn.
            if not is_interrupt(e):
                raise
    return 0


def run_status(args: argparse.Namespace) -> int:
    node = make_node(args)
    name = iox2.ServiceName.new(f"{args.service_prefix}/status")
    try:
        service = node.service_builder(name).publish_subscribe(StatusV2).open()
    except iox2.PublishSubscribeOpenError as e:
        print(f"l3gd20d client: cannot open {args.service_prefix}/status: {e!r}", file=sys.stderr)
        return 1
    subscriber = service.subscriber_builder().create()
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        if _stop:
            return 0
        sample = subscriber.receive()
        if sample is not None:
            s = StatusV2.from_buffer_copy(sample.payload().contents)
            print(json.dumps(status_dict(s)), flush=True)
            return 0
        time.sleep(0.05)
    print("l3gd20d client: no status within 3 s", file=sys.stderr)
    return 1


def parse_args(argv):
    p = argparse.ArgumentParser(description="Print the l3gd20d heading published over iceoryx2.")
    p.add_argument("--service-prefix", default="l3gd20d", help="service name prefix (default: l3gd20d)")
    p.add_argument("--count", type=int, default=None, help="stop after N samples")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--status", action="store_true", help="print the latest status (JSON) and exit")
    p.add_argument("--iceoryx2-root", default=None, help="iceoryx2 root path, if the daemon sets one")
    p.add_argument("--iceoryx2-prefix", default=None, help="iceoryx2 file prefix, if the daemon sets one")
    args = p.parse_args(argv)
    if args.count is not None and args.count < 0:
        p.error("--count must be >= 0")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    # SIGTERM ends the client as cleanly as Ctrl-C (status 0).
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return run_status(args) if args.status else run_heading(args)
    except KeyboardInterrupt:
        return 0
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
