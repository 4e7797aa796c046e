//! The chip's 32-level FIFO of x/y/z sample sets and its FIFO_SRC_REG view.

use std::collections::VecDeque;

use super::regs::fifo_src;

/// Depth of the L3GD20 FIFO, in x/y/z sample sets.
pub const FIFO_DEPTH: usize = 32;

/// FM\[2:0\] of FIFO_CTRL_REG.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FifoMode {
    Bypass,
    Fifo,
    Stream,
    StreamToFifo,
    BypassToStream,
}

impl FifoMode {
    /// Decodes FM\[2:0\]. Codes 101..111 are not defined by the datasheet; the
    /// mock treats them as bypass.
    pub fn from_bits(fm: u8) -> FifoMode {
        match fm & 0x07 {
            0b001 => FifoMode::Fifo,
            0b010 => FifoMode::Stream,
            0b011 => FifoMode::StreamToFifo,
            0b100 => FifoMode::BypassToStream,
            _ => FifoMode::Bypass,
        }
    }

    /// How the FIFO collects samples. The trigger modes switch on an event of
    /// the interrupt generator, which the mock does not emulate, so the
    /// trigger never fires: stream-to-FIFO stays in stream, bypass-to-stream
    /// stays in bypass.
    pub fn effective(self) -> FifoMode {
        match self {
            FifoMode::StreamToFifo => FifoMode::Stream,
            FifoMode::BypassToStream => FifoMode::Bypass,
            m => m,
        }
    }
}

/// What happened to a sample pushed into the FIFO.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Push {
    Stored,
    /// Stream mode, full: the oldest level was overwritten.
    OverwroteOldest,
    /// FIFO mode, full: the FIFO stopped collecting; the new sample is lost.
    Discarded,
}

#[derive(Clone, Debug, Default)]
pub struct Fifo {
    levels: VecDeque<[i16; 3]>,
    /// FIFO mode filled up: collecting stops until the FIFO is reset
    /// (bypass), even if the host reads levels out in the meantime.
    stopped: bool,
}

impl Fifo {
    pub fn len(&self) -> usize {
        self.levels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.levels.is_empty()
    }

    pub fn clear(&mut self) {
        self.levels.clear();
        self.stopped = false;
    }

    pub fn front(&self) -> Option<[i16; 3]> {
        self.levels.front().copied()
    }

    pub fn pop(&mut self) -> Option<[i16; 3]> {
        self.levels.pop_front()
    }

    /// Pushes in FIFO mode (stop when full) or stream mode (overwrite the
    /// oldest when full). Other modes do not collect; the caller decides.
    ///
    /// FIFO mode: "when the FIFO is full it stops collecting data and the
    /// content remains unchanged" until bypass is selected; so it stays
    /// stopped after the host reads some levels out.
    pub fn push(&mut self, mode: FifoMode, s: [i16; 3]) -> Push {
        if mode == FifoMode::Fifo && self.stopped {
            return Push::Discarded;
        }
        if self.levels.len() < FIFO_DEPTH {
            self.levels.push_back(s);
            if mode == FifoMode::Fifo && self.levels.len() == FIFO_DEPTH {
                self.stopped = true;
            }
            return Push::Stored;
        }
        match mode {
            FifoMode::Fifo => {
                self.stopped = true;
                Push::Discarded
            }
            _ => {
                self.levels.pop_front();
                self.levels.push_back(s);
                Push::OverwroteOldest
            }
        }
    }

    /// FIFO_SRC_REG for a watermark WTM\[4:0\].
    ///
    /// - FSS is the number of unread levels (AN4505: "the current number of
    ///   unread samples"). Five bits cannot hold 32: a full FIFO reads FSS =
    ///   31 with OVRN set, so a reader counts `if OVRN { 32 } else { FSS }`.
    /// - OVRN: "FIFO is completely filled" (32 unread levels); it clears when
    ///   the first level is read. It does not say how many were lost.
    /// - WTM: the register table says "FIFO filling is equal or higher than
    ///   WTM level" (AN4505's prose says "exceeds"); we follow the table:
    ///   level >= WTM. An empty FIFO never reports a watermark (the mock's
    ///   reading of the degenerate WTM = 0 case), so FIFO_SRC after reset
    ///   is 0x20.
    /// - EMPTY: no unread level.
    pub fn src_reg(&self, wtm: u8) -> u8 {
        let level = self.levels.len();
        let mut v = (level.min(fifo_src::FSS_MASK as usize)) as u8;
        if level > 0 && level >= (wtm & 0x1F) as usize {
            v |= fifo_src::WTM;
        }
        if level == FIFO_DEPTH {
            v |= fifo_src::OVRN;
        }
        if level == 0 {
            v |= fifo_src::EMPTY;
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(i: i16) -> [i16; 3] {
        [i, 0, 0]
    }

    #[test]
    fn stream_mode_overwrites_the_oldest_when_full() {
        let mut f = Fifo::default();
        for i in 0..32 {
            assert_eq!(f.push(FifoMode::Stream, s(i)), Push::Stored);
        }
        assert_eq!(f.push(FifoMode::Stream, s(32)), Push::OverwroteOldest);
        assert_eq!(f.len(), 32);
        assert_eq!(f.front(), Some(s(1)));
    }

    #[test]
    fn fifo_mode_stops_collecting_when_full() {
        let mut f = Fifo::default();
        for i in 0..32 {
            f.push(FifoMode::Fifo, s(i));
        }
        assert_eq!(f.push(FifoMode::Fifo, s(99)), Push::Discarded);
        assert_eq!(f.front(), Some(s(0)));
        assert_eq!(f.len(), 32);
        f.pop();
        assert_eq!(
            f.push(FifoMode::Fifo, s(100)),
            Push::Discarded,
            "stays stopped"
        );
        assert_eq!(f.len(), 31);
        f.clear();
        assert_eq!(f.push(FifoMode::Fifo, s(101)), Push::Stored);
    }

    #[test]
    fn empty_fifo_reports_no_watermark_even_at_wtm_zero() {
        let mut f = Fifo::default();
        assert_eq!(f.src_reg(0), fifo_src::EMPTY);
        f.push(FifoMode::Stream, s(1));
        assert_eq!(f.src_reg(0), fifo_src::WTM | 1);
    }

    #[test]
    fn src_reg_reports_level_watermark_overrun_and_empty() {
        let mut f = Fifo::default();
        assert_eq!(f.src_reg(4), fifo_src::EMPTY);
        for i in 0..3 {
            f.push(FifoMode::Stream, s(i));
        }
        assert_eq!(f.src_reg(4), 3);
        f.push(FifoMode::Stream, s(3));
        assert_eq!(f.src_reg(4), fifo_src::WTM | 4);
        for i in 4..32 {
            f.push(FifoMode::Stream, s(i));
        }
        assert_eq!(f.src_reg(4), fifo_src::WTM | fifo_src::OVRN | 31);
        f.pop();
        assert_eq!(f.src_reg(4), fifo_src::WTM | 31);
    }

    #[test]
    fn trigger_modes_behave_as_their_untriggered_half() {
        assert_eq!(FifoMode::from_bits(0b011).effective(), FifoMode::Stream);
        assert_eq!(FifoMode::from_bits(0b100).effective(), FifoMode::Bypass);
        assert_eq!(FifoMode::from_bits(0b111), FifoMode::Bypass);
        assert_eq!(FifoMode::from_bits(0b001), FifoMode::Fifo);
    }
}
