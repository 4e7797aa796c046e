//! A short fixed-capacity delay line: samples held back until enough
//! later samples confirm them (no allocation, at most [`MAX_DELAY`]).

/// The longest delay a [`DelayLine`] holds, samples.
pub const MAX_DELAY: usize = 64;

/// The delay, in samples, that `seconds` make at `period_s` (at most
/// [`MAX_DELAY`]).
pub fn delay_samples(seconds: f64, period_s: f64) -> usize {
    ((seconds / period_s.max(1e-6)).round() as usize).min(MAX_DELAY)
}

/// A FIFO that holds `delay` values: each push past that lets the oldest out.
#[derive(Clone, Debug)]
pub struct DelayLine<T> {
    buf: [T; MAX_DELAY],
    head: usize,
    len: usize,
    delay: usize,
}

impl<T: Copy + Default> DelayLine<T> {
    /// A line holding `delay` values (at most [`MAX_DELAY`]); 0 holds none.
    pub fn new(delay: usize) -> Self {
        DelayLine {
            buf: [T::default(); MAX_DELAY],
            head: 0,
            len: 0,
            delay: delay.min(MAX_DELAY),
        }
    }

    /// Holds `v` back and returns the value it confirms: the one pushed
    /// `delay` pushes ago (`v` itself when the delay is 0), if any.
    pub fn push(&mut self, v: T) -> Option<T> {
        if self.delay == 0 {
            return Some(v);
        }
        let out = if self.len == self.delay {
            self.pop()
        } else {
            None
        };
        self.buf[(self.head + self.len) % MAX_DELAY] = v;
        self.len += 1;
        out
    }

    /// Takes the oldest value held (for draining the unconfirmed ones).
    pub fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        let v = self.buf[self.head];
        self.len -= 1;
        self.head = (self.head + 1) % MAX_DELAY;
        Some(v)
    }

    /// Drops every value held.
    pub fn clear(&mut self) {
        self.len = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_comes_out_after_delay_later_pushes() {
        let mut d = DelayLine::new(3);
        let out: Vec<_> = (1..=6).map(|i| d.push(i)).collect();
        assert_eq!(out, [None, None, None, Some(1), Some(2), Some(3)]);
        let held: Vec<_> = std::iter::from_fn(|| d.pop()).collect();
        assert_eq!(held, [4, 5, 6]);
    }

    #[test]
    fn a_zero_delay_passes_each_value_straight_through() {
        let mut d = DelayLine::new(0);
        assert_eq!(d.push(7), Some(7));
        assert_eq!(d.pop(), None);
    }

    #[test]
    fn draining_gives_the_held_values_oldest_first() {
        let mut d = DelayLine::new(4);
        for i in 1..=6 {
            d.push(i);
        }
        let rest: Vec<_> = std::iter::from_fn(|| d.pop()).collect();
        assert_eq!(rest, [3, 4, 5, 6]);
    }

    #[test]
    fn clearing_drops_the_unconfirmed_values() {
        let mut d = DelayLine::new(2);
        d.push(1);
        d.push(2);
        d.clear();
        assert_eq!(d.push(3), None);
        assert_eq!(d.push(4), None);
        assert_eq!(d.push(5), Some(3));
    }

    #[test]
    fn the_delay_is_capped_and_wraps_the_ring() {
        assert_eq!(delay_samples(0.05, 0.01), 5);
        assert_eq!(delay_samples(10.0, 0.01), MAX_DELAY);
        let mut d = DelayLine::new(1000);
        let out: Vec<_> = (0..200).filter_map(|i| d.push(i)).collect();
        assert_eq!(out, (0..200 - MAX_DELAY).collect::<Vec<_>>());
    }
}
