//! Helpers shared by the stages' unit tests.

/// Deterministic, cheap pseudo-Gaussian noise with unit variance: the sum of
/// four uniforms from a 64-bit LCG, scaled. The same seed gives the same
/// sequence on every platform, which the stages' tests rely on.
pub struct Noise(pub u64);

impl Noise {
    pub fn next(&mut self) -> f64 {
        let mut s = 0.0;
        for _ in 0..4 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            s += (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        }
        s * 3.0f64.sqrt()
    }

    /// Noise with standard deviation `sigma`.
    pub fn counts(&mut self, sigma: f64) -> f64 {
        self.next() * sigma
    }
}
