//! Stage 5: temperature (paper III.D.1). The zero-rate offset as a function
//! of the chip's temperature, in a table binned by degC that grows from every
//! still period the pipeline sees and that the daemon persists between runs
//! (serde). It is keyed by the uncalibrated absolute reading (`-temp_raw`),
//! which is stable for one unit across runs. Its slope carries the bias
//! through motion while the temperature changes; without a slope yet, the
//! calibration's `bias_tempco_dps_per_c`.

use serde::{Deserialize, Serialize};

/// `[pipeline.temperature]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TemperatureConfig {
    /// Grow the bias table and use its slope in motion. Default true.
    pub enabled: bool,
    /// A bin's weight stops growing at this many seconds of still data, so
    /// new data keeps moving it (ageing). Default 600.
    pub max_weight_s: f64,
    /// Still periods shorter than this do not enter the table, seconds. Default 2.
    pub min_still_s: f64,
}

impl Default for TemperatureConfig {
    fn default() -> Self {
        TemperatureConfig {
            enabled: true,
            max_weight_s: 600.0,
            min_still_s: 2.0,
        }
    }
}

/// One degC bin of the bias table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasBin {
    /// Bin centre, degC on the chip's uncalibrated scale (`-temp_raw`).
    pub temp_c: f64,
    /// Zero-rate offset per axis, deg/s.
    pub bias_dps: [f64; 3],
    /// Seconds of still data behind it (capped).
    pub weight_s: f64,
}

/// The persisted, temperature-binned zero-rate table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BiasTable {
    /// Bins sorted by temperature.
    pub bins: Vec<BiasBin>,
}

impl BiasTable {
    /// Room for every OUT_TEMP value, so adding bins never allocates later.
    pub fn reserve_all(&mut self) {
        self.bins.reserve(256usize.saturating_sub(self.bins.len()));
        self.bins.sort_by(|a, b| a.temp_c.total_cmp(&b.temp_c));
    }

    /// Adds a still period's mean bias at `temp_c`, weighted by its length.
    pub fn add(&mut self, temp_c: f64, bias: [f64; 3], duration_s: f64, max_weight_s: f64) {
        if !(temp_c.is_finite() && duration_s > 0.0 && bias.iter().all(|b| b.is_finite())) {
            return;
        }
        let key = temp_c.round();
        let i = self.bins.partition_point(|b| b.temp_c < key);
        if i < self.bins.len() && self.bins[i].temp_c == key {
            let bin = &mut self.bins[i];
            let w = bin.weight_s.min(max_weight_s);
            let f = duration_s / (w + duration_s);
            for k in 0..3 {
                bin.bias_dps[k] += f * (bias[k] - bin.bias_dps[k]);
            }
            bin.weight_s = (w + duration_s).min(max_weight_s);
        } else {
            self.bins.insert(
                i,
                BiasBin {
                    temp_c: key,
                    bias_dps: bias,
                    weight_s: duration_s.min(max_weight_s),
                },
            );
        }
    }

    /// The bias at `temp_c`: interpolated between the bins around it, the
    /// nearest bin outside their range, none for an empty table.
    pub fn lookup(&self, temp_c: f64) -> Option<[f64; 3]> {
        let b = &self.bins;
        if b.is_empty() {
            return None;
        }
        let i = b.partition_point(|x| x.temp_c <= temp_c);
        if i == 0 {
            return Some(b[0].bias_dps);
        }
        if i == b.len() {
            return Some(b[b.len() - 1].bias_dps);
        }
        let (lo, hi) = (&b[i - 1], &b[i]);
        let f = (temp_c - lo.temp_c) / (hi.temp_c - lo.temp_c);
        Some(std::array::from_fn(|k| {
            lo.bias_dps[k] + f * (hi.bias_dps[k] - lo.bias_dps[k])
        }))
    }

    /// The z bias slope around `temp_c`, deg/s per degC, where two bins
    /// bracket it (or the two nearest, within 3 degC of it).
    pub fn slope_z(&self, temp_c: f64) -> Option<f64> {
        let b = &self.bins;
        if b.len() < 2 {
            return None;
        }
        let i = b
            .partition_point(|x| x.temp_c <= temp_c)
            .clamp(1, b.len() - 1);
        let (lo, hi) = (&b[i - 1], &b[i]);
        let outside = (temp_c - lo.temp_c).min(hi.temp_c - temp_c);
        if outside < -3.0 {
            return None;
        }
        Some((hi.bias_dps[2] - lo.bias_dps[2]) / (hi.temp_c - lo.temp_c))
    }
}

/// Largest temperature step between two samples that is a real change, degC
/// (OUT_TEMP moves by a digit at a time as the die warms).
const MAX_TEMP_STEP_C: f64 = 3.0;
/// Largest z bias slope applied, deg/s per degC: ten times the datasheet's
/// typical zero-rate change (a table bin pair can imply anything).
const MAX_SLOPE_DPS_PER_C: f64 = 0.3;

/// The temperature model the pipeline uses: table slope, else the calibration's.
#[derive(Clone, Debug)]
pub struct Temperature {
    cfg: TemperatureConfig,
    tempco: Option<f64>,
    table: BiasTable,
    last_temp: Option<f64>,
}

impl Temperature {
    pub fn new(cfg: TemperatureConfig, mut table: BiasTable, tempco: Option<f64>) -> Self {
        table.reserve_all();
        Temperature {
            cfg,
            tempco,
            table,
            last_temp: None,
        }
    }

    pub fn table(&self) -> &BiasTable {
        &self.table
    }

    /// The table's bias at this temperature (for the start-up fallback).
    pub fn lookup(&self, temp_c: f64) -> Option<[f64; 3]> {
        self.table.lookup(temp_c)
    }

    /// Records a still period's bias.
    pub fn add_still(&mut self, temp_c: f64, bias: [f64; 3], duration_s: f64) {
        if self.cfg.enabled && duration_s >= self.cfg.min_still_s {
            self.table
                .add(temp_c, bias, duration_s, self.cfg.max_weight_s);
        }
    }

    /// The z bias change since the last call, deg/s (0 while the reading is
    /// unchanged; the lookup happens only when it changes).
    pub fn bias_change(&mut self, temp_c: f64) -> f64 {
        let Some(last) = self.last_temp else {
            self.last_temp = Some(temp_c);
            return 0.0;
        };
        if temp_c == last || !self.cfg.enabled {
            return 0.0;
        }
        self.last_temp = Some(temp_c);
        // A die does not change by degrees between two samples: such a
        // step is a bad reading, and following it through a table whose
        // slope differs from bin to bin would walk the bias away.
        if (temp_c - last).abs() > MAX_TEMP_STEP_C {
            return 0.0;
        }
        let mid = 0.5 * (temp_c + last);
        let slope = self.table.slope_z(mid).or(self.tempco).unwrap_or(0.0);
        slope.clamp(-MAX_SLOPE_DPS_PER_C, MAX_SLOPE_DPS_PER_C) * (temp_c - last)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jump_of_degrees_between_samples_moves_no_bias() {
        let mut t = Temperature::new(
            TemperatureConfig::default(),
            BiasTable::default(),
            Some(0.03),
        );
        assert_eq!(t.bias_change(20.0), 0.0);
        assert!((t.bias_change(21.0) - 0.03).abs() < 1e-12);
        assert_eq!(t.bias_change(60.0), 0.0);
        assert!((t.bias_change(59.0) + 0.03).abs() < 1e-12);
    }

    #[test]
    fn bins_grow_from_still_periods_and_average_within_a_bin() {
        let mut t = BiasTable::default();
        t.add(25.2, [1.0, 2.0, 3.0], 10.0, 600.0);
        t.add(24.8, [1.0, 2.0, 5.0], 10.0, 600.0);
        assert_eq!(t.bins.len(), 1);
        assert_eq!(t.bins[0].temp_c, 25.0);
        assert!((t.bins[0].bias_dps[2] - 4.0).abs() < 1e-12);
        t.add(20.0, [0.0; 3], 5.0, 600.0);
        assert_eq!(t.bins[0].temp_c, 20.0);
    }

    #[test]
    fn lookup_interpolates_and_clamps() {
        let mut t = BiasTable::default();
        t.add(20.0, [0.0, 0.0, 1.0], 10.0, 600.0);
        t.add(30.0, [0.0, 0.0, 2.0], 10.0, 600.0);
        assert!((t.lookup(25.0).unwrap()[2] - 1.5).abs() < 1e-12);
        assert_eq!(t.lookup(10.0).unwrap()[2], 1.0);
        assert_eq!(t.lookup(40.0).unwrap()[2], 2.0);
        assert!((t.slope_z(22.0).unwrap() - 0.1).abs() < 1e-12);
        assert!(BiasTable::default().lookup(0.0).is_none());
    }

    #[test]
    fn capped_weight_lets_new_data_move_an_old_bin() {
        let mut t = BiasTable::default();
        t.add(25.0, [0.0; 3], 10_000.0, 100.0);
        t.add(25.0, [0.0, 0.0, 1.0], 100.0, 100.0);
        assert!((t.bins[0].bias_dps[2] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn the_table_round_trips_through_toml() {
        let mut t = BiasTable::default();
        t.add(-25.0, [0.1, -0.2, 0.3], 12.0, 600.0);
        let s = toml::to_string(&t).unwrap();
        let back: BiasTable = toml::from_str(&s).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn bias_change_follows_the_table_slope_else_the_tempco() {
        let mut m = Temperature::new(
            TemperatureConfig::default(),
            BiasTable::default(),
            Some(0.03),
        );
        assert_eq!(m.bias_change(20.0), 0.0);
        assert!((m.bias_change(22.0) - 0.06).abs() < 1e-12);
        let mut t = BiasTable::default();
        t.add(20.0, [0.0, 0.0, 1.0], 10.0, 600.0);
        t.add(30.0, [0.0, 0.0, 2.0], 10.0, 600.0);
        let mut m = Temperature::new(TemperatureConfig::default(), t, Some(0.03));
        m.bias_change(21.0);
        assert!((m.bias_change(23.0) - 0.2).abs() < 1e-12);
    }
}
