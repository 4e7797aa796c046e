//! A fixed-capacity sliding window with running sums: O(1) mean and
//! variance per sample, allocation only at construction.

/// Sliding mean and variance of the last `len` values of `N` channels.
#[derive(Clone, Debug)]
pub struct Window<const N: usize> {
    buf: Box<[[f64; N]]>,
    len: usize,
    head: usize,
    count: usize,
    sum: [f64; N],
    sum2: [f64; N],
    pushes_since_refresh: usize,
}

impl<const N: usize> Window<N> {
    /// A window over the last `len` values (at least 1).
    pub fn new(len: usize) -> Self {
        let len = len.max(1);
        Window {
            buf: vec![[0.0; N]; len].into_boxed_slice(),
            len,
            head: 0,
            count: 0,
            sum: [0.0; N],
            sum2: [0.0; N],
            pushes_since_refresh: 0,
        }
    }

    pub fn push(&mut self, v: [f64; N]) {
        // One bounds check for the slot read and written.
        let slot = &mut self.buf[self.head];
        if self.count == self.len {
            let old = *slot;
            for i in 0..N {
                self.sum[i] -= old[i];
                self.sum2[i] -= old[i] * old[i];
            }
        } else {
            self.count += 1;
        }
        *slot = v;
        for i in 0..N {
            self.sum[i] += v[i];
            self.sum2[i] += v[i] * v[i];
        }
        self.head += 1;
        if self.head == self.len {
            self.head = 0;
        }
        // Running sums lose precision by subtraction; re-add once per turn
        // of the ring (amortised O(1)).
        self.pushes_since_refresh += 1;
        if self.pushes_since_refresh >= self.len {
            self.refresh();
        }
    }

    fn refresh(&mut self) {
        self.pushes_since_refresh = 0;
        self.sum = [0.0; N];
        self.sum2 = [0.0; N];
        for v in &self.buf[..self.count] {
            for i in 0..N {
                self.sum[i] += v[i];
                self.sum2[i] += v[i] * v[i];
            }
        }
    }

    pub fn is_full(&self) -> bool {
        self.count == self.len
    }

    pub fn count(&self) -> usize {
        self.count
    }

    pub fn capacity(&self) -> usize {
        self.len
    }

    pub fn mean(&self, i: usize) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum[i] / self.count as f64
        }
    }

    /// Population variance of channel `i` (0 when empty).
    pub fn var(&self, i: usize) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let n = self.count as f64;
        let m = self.sum[i] / n;
        (self.sum2[i] / n - m * m).max(0.0)
    }

    #[cfg(test)]
    /// The value pushed `back` pushes ago (0 = the newest), if still held.
    pub fn get_back(&self, back: usize) -> Option<[f64; N]> {
        if back >= self.count {
            return None;
        }
        let idx = (self.head + self.len - 1 - back) % self.len;
        Some(self.buf[idx])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_variance_cover_only_the_last_len_values() {
        let mut w = Window::<1>::new(3);
        for v in [100.0, 1.0, 2.0, 3.0] {
            w.push([v]);
        }
        assert!((w.mean(0) - 2.0).abs() < 1e-12);
        assert!((w.var(0) - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(w.get_back(0), Some([3.0]));
        assert_eq!(w.get_back(2), Some([1.0]));
        assert_eq!(w.get_back(3), None);
    }

    #[test]
    fn running_sums_stay_exact_after_many_turns_of_the_ring() {
        let mut w = Window::<2>::new(7);
        for i in 0..100_000 {
            let v = 1e6 + (i % 5) as f64;
            w.push([v, -v]);
        }
        // The last 7 values of i % 5 end with i = 99_999 (4): 0,1,2,3,4,0,1 -> shifted
        let last: Vec<f64> = (99_993..100_000).map(|i| 1e6 + (i % 5) as f64).collect();
        let m = last.iter().sum::<f64>() / 7.0;
        let v = last.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / 7.0;
        assert!((w.mean(0) - m).abs() < 1e-6);
        assert!((w.var(1) - v).abs() < 1e-3, "{} vs {v}", w.var(1));
    }
}
