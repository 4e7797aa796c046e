//! A still period's sums: when it ends, its mean rates and temperature are
//! a point of the bias table, and its length tells the motion-bias
//! refinement how well the bias was measured.

/// The still period's mean, once it has samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StillMean {
    /// Mean absolute temperature, degC.
    pub temp_abs_c: f64,
    /// Mean rate of x and y, deg/s, and the z bias given to [`StillPeriod::mean`].
    pub bias: [f64; 3],
    pub duration_s: f64,
}

/// Sums over the samples of one still period.
#[derive(Clone, Debug, Default)]
pub struct StillPeriod {
    n: f64,
    duration_s: f64,
    sum: [f64; 3],
    temp: f64,
}

impl StillPeriod {
    /// A new still period begins.
    pub fn start(&mut self) {
        *self = StillPeriod::default();
    }

    /// One still sample: its rates (bias included), dt and absolute temperature.
    pub fn add(&mut self, w: &[f64; 3], dt: f64, temp_abs_c: f64) {
        self.n += 1.0;
        self.duration_s += dt;
        for i in 0..3 {
            self.sum[i] += w[i];
        }
        self.temp += temp_abs_c;
    }

    /// Seconds of stillness so far.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The mean rates and temperature; z is `z_bias` (the filter measures it
    /// better than the mean of the raw rate). None before the first sample.
    pub fn mean(&self, z_bias: f64) -> Option<StillMean> {
        if self.n <= 0.0 {
            return None;
        }
        let n = self.n;
        let mut bias = self.sum.map(|v| v / n);
        bias[2] = z_bias;
        Some(StillMean {
            temp_abs_c: self.temp / n,
            bias,
            duration_s: self.duration_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mean_covers_the_samples_since_the_start() {
        let mut p = StillPeriod::default();
        p.add(&[9.0, 9.0, 9.0], 0.01, 40.0);
        p.start();
        assert_eq!(p.mean(0.0), None);
        p.add(&[1.0, 2.0, 3.0], 0.01, 20.0);
        p.add(&[3.0, 4.0, 5.0], 0.02, 22.0);
        let m = p.mean(0.5).unwrap();
        assert_eq!(m.bias, [2.0, 3.0, 0.5]);
        assert_eq!(m.temp_abs_c, 21.0);
        assert_eq!(m.duration_s, 0.01 + 0.02);
        assert_eq!(p.duration_s(), m.duration_s);
    }
}
