//! Bookkeeping between the runs the heading drift elimination pulls: the
//! motion-bias refinement weighs each pull by the moving time since the
//! previous pulled run and by how far the robot turned in between.

/// Moving time and heading since the previous pulled run.
#[derive(Clone, Debug, Default)]
pub struct PulledRuns {
    moving_s: f64,
    vibration_s: f64,
    last_end_deg: Option<f64>,
}

/// What a pulled run tells the motion-bias refinement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PulledRun {
    /// Seconds of motion since the previous pulled run.
    pub moving_s: f64,
    /// Heading change since the previous pulled run less this run's own
    /// pull, deg (0 for the first run).
    pub turned_deg: f64,
    /// The motion bias's relative-vibration regressor integrated over that
    /// motion, s.
    pub vibration_s: f64,
    /// The first pulled run: its pull measures only the drift since drift
    /// elimination's reference was learnt (what came before is in the
    /// reference), not the error since the start.
    pub first: bool,
}

impl PulledRuns {
    /// A moving sample of `dt` seconds at a relative-vibration regressor.
    pub fn moving(&mut self, dt: f64, vibration_regressor: f64) {
        self.moving_s += dt;
        self.vibration_s += vibration_regressor * dt;
    }

    /// A pulled run ended with the heading at `heading_deg`, its own pull
    /// `total_deg`; the count starts again.
    pub fn run_ended(&mut self, total_deg: f64, heading_deg: f64) -> PulledRun {
        let now = heading_deg;
        let turned_deg = now - total_deg - self.last_end_deg.unwrap_or(now - total_deg);
        let run = PulledRun {
            moving_s: self.moving_s,
            turned_deg,
            vibration_s: self.vibration_s,
            first: self.last_end_deg.is_none(),
        };
        self.moving_s = 0.0;
        self.vibration_s = 0.0;
        self.last_end_deg = Some(now);
        run
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_turn_between_runs_excludes_the_runs_own_pull() {
        let mut r = PulledRuns::default();
        r.moving(1.0, 0.5);
        let first = r.run_ended(0.5, 10.0);
        assert_eq!(
            first,
            PulledRun {
                moving_s: 1.0,
                turned_deg: 0.0,
                vibration_s: 0.5,
                first: true,
            }
        );
        r.moving(2.0, 0.0);
        r.moving(0.5, -1.0);
        let second = r.run_ended(-1.0, 100.0);
        assert!(!second.first);
        assert_eq!(second.moving_s, 2.5);
        assert_eq!(second.vibration_s, -0.5);
        assert_eq!(second.turned_deg, 100.0 - -1.0 - 10.0);
    }
}
