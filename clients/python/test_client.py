"""Layout tests: iceoryx2 checks only the type name, size and alignment of a
payload, so every field offset is pinned here against docs/architecture.md section 4.

Run with the project's venv:  .venv/bin/python -m unittest discover clients/python
"""

import ctypes
import json
import math
import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import l3gd20d_client as c  # noqa: E402


class HeadingLayout(unittest.TestCase):
    def test_size_and_alignment(self):
        self.assertEqual(ctypes.sizeof(c.HeadingV1), 64)
        self.assertEqual(ctypes.alignment(c.HeadingV1), 8)

    def test_every_field_offset_matches_design(self):
        expected = [
            ("timestamp_ns", 0, ctypes.c_uint64),
            ("sequence", 8, ctypes.c_uint64),
            ("heading_rad", 16, ctypes.c_double),
            ("heading_unwrapped_rad", 24, ctypes.c_double),
            ("yaw_rate_rad_s", 32, ctypes.c_double),
            ("heading_std_rad", 40, ctypes.c_double),
            ("bias_rad_s", 48, ctypes.c_float),
            ("temperature_c", 52, ctypes.c_float),
            ("motion_state", 56, ctypes.c_uint32),
            ("flags", 60, ctypes.c_uint32),
        ]
        self.assertEqual([f[0] for f in c.HeadingV1._fields_], [e[0] for e in expected])
        for name, offset, ctype in expected:
            self.assertEqual(getattr(c.HeadingV1, name).offset, offset, name)
            self.assertEqual(getattr(c.HeadingV1, name).size, ctypes.sizeof(ctype), name)

    def test_type_name(self):
        self.assertEqual(c.HeadingV1.type_name(), "l3gd20d::HeadingV1")


class StatusLayout(unittest.TestCase):
    def test_size_and_every_field_offset(self):
        self.assertEqual(ctypes.sizeof(c.StatusV2), 544)
        self.assertEqual(ctypes.alignment(c.StatusV2), 8)
        expected = [
            ("state", 0), ("calibration", 4), ("timestamp_ns", 8), ("uptime_ns", 16),
            ("sample_rate_hz", 24), ("nominal_rate_hz", 32), ("samples", 40),
            ("heading_sequence", 48), ("overruns", 56), ("bus_errors", 64), ("dropped", 72),
            ("sequence_gaps", 80), ("calibration_restarts", 88), ("flags", 92),
            ("published", 96), ("lost_overrun", 104), ("lost_bus", 112), ("lost_stall", 120),
            ("publish_failed", 128), ("rejected_outputs", 136), ("stalled_transfers", 144),
            ("degraded_reasons", 152), ("reserved", 156), ("last_error", 160),
            ("degraded_text", 288),
        ]
        self.assertEqual([f[0] for f in c.StatusV2._fields_], [e[0] for e in expected])
        for name, offset in expected:
            self.assertEqual(getattr(c.StatusV2, name).offset, offset, name)
        self.assertEqual(c.StatusV2.last_error.size, 128)
        self.assertEqual(c.StatusV2.degraded_text.size, 256)
        self.assertEqual(c.StatusV2.type_name(), "l3gd20d::StatusV2")

    def test_last_error_is_cut_at_the_first_nul(self):
        s = c.StatusV2()
        text = b"spi: bus error"
        ctypes.memmove(ctypes.addressof(s) + c.StatusV2.last_error.offset, text, len(text))
        s.state = 3
        d = c.status_dict(s)
        self.assertEqual(d["last_error"], "spi: bus error")
        self.assertEqual(d["state_name"], "degraded")

    def test_degraded_reasons_and_lost_counts(self):
        s = c.StatusV2()
        s.degraded_reasons = (1 << 0) | (1 << 5)
        text = b"start-up window never completed, bias from the table; sensor fault"
        ctypes.memmove(ctypes.addressof(s) + c.StatusV2.degraded_text.offset, text, len(text))
        s.lost_overrun, s.lost_bus, s.lost_stall, s.dropped, s.publish_failed = 1, 20, 300, 4000, 5
        d = c.status_dict(s)
        self.assertEqual(d["degraded"], ["fallback-start", "sensor-fault"])
        self.assertEqual(d["degraded_text"], text.decode())
        self.assertEqual(d["lost"], 4326)
        self.assertNotIn("reserved", d)


class Formatting(unittest.TestCase):
    def sample(self):
        h = c.HeadingV1()
        h.timestamp_ns = 12_000_000_345
        h.sequence = 4
        h.heading_rad = math.radians(40.0)
        h.heading_unwrapped_rad = math.radians(400.0)
        h.yaw_rate_rad_s = math.radians(5.0)
        h.heading_std_rad = math.radians(0.25)
        h.bias_rad_s = -0.5
        h.temperature_c = 1.5
        h.motion_state = 3
        h.flags = (1 << 3) | (1 << 4)
        return h

    def test_json_has_every_field(self):
        d = json.loads(json.dumps(c.heading_dict(self.sample())))
        self.assertEqual(set(d), {f[0] for f in c.HeadingV1._fields_} | {"motion"})
        self.assertEqual(d["sequence"], 4)
        self.assertEqual(d["motion"], "turning")
        self.assertEqual(d["bias_rad_s"], -0.5)

    def test_non_finite_numbers_become_null(self):
        h = self.sample()
        h.heading_std_rad = float("inf")
        self.assertIsNone(c.heading_dict(h)["heading_std_rad"])

    def test_text_line_matches_echo(self):
        line = c.heading_line(self.sample())
        self.assertTrue(line.startswith("t=12.000000345 seq=4 heading=40.000deg"), line)
        self.assertIn("state=turning flags=0x18(gap,hde)", line)


if __name__ == "__main__":
    unittest.main()
