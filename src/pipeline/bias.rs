//! Stage 6: the zero-rate offset removed before the filters. x and y are
//! tracked while still (an exponential average, `xy_bias_tau_s`); z is the
//! start-up value, and the Kalman filter tracks its residual. This type is
//! the one source of "the current z bias": the start-up value plus the
//! filter's residual, and in motion the motion-bias offset on top.

/// The per-axis zero-rate offset, deg/s.
#[derive(Clone, Debug)]
pub struct GyroBias {
    bias: [f64; 3],
    tau_s: f64,
}

impl GyroBias {
    /// `startup`: the start-up calibration's offsets; `tau_s`: the time
    /// constant of the x/y tracking.
    pub fn new(startup: [f64; 3], tau_s: f64) -> Self {
        GyroBias {
            bias: startup,
            tau_s,
        }
    }

    /// The rates with the offset removed.
    pub fn remove(&self, w: &[f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| w[i] - self.bias[i])
    }

    /// A still sample of rates `w` over `dt` pulls x and y towards it.
    pub fn track_still(&mut self, w: &[f64; 3], dt: f64) {
        let f = (dt / self.tau_s.max(1e-3)).min(1.0);
        self.bias[0] += f * (w[0] - self.bias[0]);
        self.bias[1] += f * (w[1] - self.bias[1]);
    }

    /// The z bias as start-up measured it (before the filter has run).
    pub fn z_startup_dps(&self) -> f64 {
        self.bias[2]
    }

    /// The z bias while still: the start-up value plus the Kalman filter's
    /// residual `residual_dps`.
    pub fn z_still_dps(&self, residual_dps: f64) -> f64 {
        self.bias[2] + residual_dps
    }

    /// The z bias the output reports: the still bias plus the motion-bias
    /// offset (0 while still).
    pub fn z_dps(&self, residual_dps: f64, motion_offset_dps: f64) -> f64 {
        self.z_still_dps(residual_dps) + motion_offset_dps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stillness_moves_x_and_y_towards_the_still_rate_but_not_z() {
        let mut b = GyroBias::new([1.0, -1.0, 0.5], 20.0);
        for _ in 0..100_000 {
            b.track_still(&[2.0, 0.0, 9.0], 0.01);
        }
        let u = b.remove(&[2.0, 0.0, 9.0]);
        assert!(u[0].abs() < 1e-9 && u[1].abs() < 1e-9, "{u:?}");
        assert_eq!(u[2], 8.5);
        assert_eq!(b.z_startup_dps(), 0.5);
    }

    #[test]
    fn one_time_constant_removes_most_of_the_difference() {
        let mut b = GyroBias::new([0.0; 3], 1.0);
        for _ in 0..100 {
            b.track_still(&[1.0, 1.0, 0.0], 0.01);
        }
        let left = 1.0 - b.remove(&[0.0; 3])[0].abs();
        assert!((left - (-1.0f64).exp()).abs() < 0.01, "{left}");
    }

    #[test]
    fn a_step_longer_than_the_time_constant_takes_the_rate_itself() {
        let mut b = GyroBias::new([0.0; 3], 0.0);
        b.track_still(&[3.0, 4.0, 5.0], 0.01);
        assert_eq!(b.remove(&[3.0, 4.0, 5.0]), [0.0, 0.0, 5.0]);
    }

    #[test]
    fn the_z_bias_is_start_up_plus_residual_plus_motion_offset() {
        let b = GyroBias::new([0.0, 0.0, 1.0], 20.0);
        assert_eq!(b.z_still_dps(0.25), 1.25);
        assert_eq!(b.z_dps(0.25, -0.5), 0.75);
    }
}
