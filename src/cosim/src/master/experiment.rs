//! The experiment: start time, fixed step and number of steps, checked before anything
//! is loaded.

use crate::error::CosimError;

/// Start time, fixed communication step and number of steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Experiment {
    pub start_time: f64,
    pub step_size: f64,
    pub n_steps: usize,
    /// Passed to `fmi2SetupExperiment` when given.
    pub tolerance: Option<f64>,
}

impl Experiment {
    /// The communication point `t_k = t0 + k·h`.
    pub fn time(&self, k: usize) -> f64 {
        self.start_time + k as f64 * self.step_size
    }

    pub fn stop_time(&self) -> f64 {
        self.time(self.n_steps)
    }

    /// Whether the experiment can run as meant, checked before anything is loaded: a
    /// finite start time, a finite positive step, at most [`MAX_STEPS`] steps, and
    /// every communication point exact to a ten-thousandth of a step (a step of
    /// 0.05 s after t0 = 1e17 s, where consecutive doubles are 16 s apart, would make
    /// every time equal to t0).
    pub fn check(&self) -> Result<(), CosimError> {
        let short = twolink_files::short;
        let bad = |what: String| Err(CosimError::Experiment { what });
        if !(self.step_size.is_finite() && self.step_size > 0.0) {
            return bad(format!(
                "step size h = {} must be finite and > 0",
                short(self.step_size)
            ));
        }
        if !self.start_time.is_finite() {
            return bad(format!(
                "start time {} is not finite",
                short(self.start_time)
            ));
        }
        // N + 1 communication points must be countable (N = usize::MAX wrapped to 0
        // points and then indexed out of bounds).
        if self.n_steps == usize::MAX {
            return bad(format!(
                "{} steps: the number of communication points (steps + 1) overflows",
                self.n_steps
            ));
        }
        if !self.stop_time().is_finite() {
            return bad(format!(
                "the stop time t0 + N·h = {} + {}·{} is not finite",
                short(self.start_time),
                self.n_steps,
                short(self.step_size)
            ));
        }
        if self.n_steps > MAX_STEPS {
            return bad(format!(
                "{} steps: at most {MAX_STEPS} communication steps per run (split a longer \
                 experiment into runs, or take a longer step)",
                short(self.n_steps as f64)
            ));
        }
        let latest = self.start_time.abs().max(self.stop_time().abs());
        let spacing = next_up(latest) - latest;
        if spacing > self.step_size * 1e-4 {
            // Doubles near t are at most t·2⁻⁵² apart: 1e-4·h holds for |t| ≤ 4.5e11·h.
            let limit = self.step_size * 1e-4 * 2f64.powi(52);
            return bad(format!(
                "at t = {} s consecutive times are {} s apart, so a step of {} s cannot be \
                 told apart (times within ±{} s can, for this step)",
                short(latest),
                short(spacing),
                short(self.step_size),
                short(limit)
            ));
        }
        Ok(())
    }
}

/// Most communication steps one run may have: 10⁷ (at h = 0.01 s, 28 hours of simulated
/// time). What a run allocates up front grows with the steps (sources, recorded
/// trajectories): 8 bytes per value and step, within memory at this limit.
pub const MAX_STEPS: usize = 10_000_000;

/// The next double above a finite non-negative `x`.
fn next_up(x: f64) -> f64 {
    f64::from_bits(x.to_bits() + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn communication_points_do_not_drift() {
        let e = Experiment {
            start_time: 0.3,
            step_size: 0.1,
            n_steps: 1_000_000,
            tolerance: None,
        };
        // Accumulating t += h drifts away from t0 + k h.
        let mut t = e.start_time;
        for _ in 0..e.n_steps {
            t += e.step_size;
        }
        assert!(
            (t - 100_000.3).abs() > 1e-9,
            "accumulation drift {}",
            t - 100_000.3
        );
        assert!((e.stop_time() - 100_000.3).abs() <= 1.5e-11);
        assert_eq!(e.time(0), 0.3);
        assert!(Experiment {
            step_size: 0.0,
            ..e
        }
        .check()
        .is_err());
        assert!(Experiment {
            step_size: f64::NAN,
            ..e
        }
        .check()
        .is_err());
        // N = usize::MAX (N + 1 points wrap to 0) and an infinite stop
        // time are refused by name instead of indexing out of bounds later.
        let e_max = Experiment {
            n_steps: usize::MAX,
            ..e
        };
        let msg = e_max.check().unwrap_err().to_string();
        assert!(
            msg.contains("18446744073709551615 steps") && msg.contains("overflows"),
            "{msg}"
        );
        let far = Experiment {
            step_size: 1e300,
            n_steps: usize::MAX - 1,
            ..e
        };
        assert!(far.check().unwrap_err().to_string().contains("not finite"));
    }
}
