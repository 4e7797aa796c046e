//! Persisted state: the bias/temperature table and learned calibration, written atomically.
