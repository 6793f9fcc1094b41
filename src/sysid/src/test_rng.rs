//! The tests' deterministic pseudo-random numbers: one xorshift64 generator, so that the
//! kernel tests of several modules draw their data the same way (and reproducibly,
//! without a dependency on a generator crate's stream staying the same).

/// Uniform values in [low, low + 1), from xorshift64 with state `seed` (non-zero).
pub(crate) fn uniform(seed: u64, low: f64) -> impl FnMut() -> f64 {
    let mut x = seed;
    move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64 + low
    }
}
