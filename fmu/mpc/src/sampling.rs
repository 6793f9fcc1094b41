//! When the controller samples: at `t0 + k·Ts`, counted as integers from the start
//! time, with the glue's instant tolerance.

use crate::ControllerFmu;
use twolink_fmi2::FmuError;

impl ControllerFmu {
    /// Simulation time of sample `index` (for the reference table).
    pub(crate) fn sample_time(&self, index: u64) -> f64 {
        self.start_time + self.sample_offset(index)
    }

    /// Offset of sample `index` from the start time: samples are counted from t0 as
    /// integers, so only this one product is rounded, whatever t0 is.
    pub(crate) fn sample_offset(&self, index: u64) -> f64 {
        index as f64 * self.values.ts
    }

    /// `time` as an offset from the start time, and how close two offsets must be to
    /// be the same instant ([`twolink_fmi2::instant_tolerance`]: relative to the time
    /// elapsed, not to |t|, so t0 = 1.7e9 s samples exactly as t0 = 0 does).
    pub(crate) fn offset_and_tolerance(&self, time: f64) -> (f64, f64) {
        (
            time - self.start_time,
            twolink_fmi2::instant_tolerance(self.start_time, time),
        )
    }

    /// True when `time` is the next (not yet committed) sample instant.
    pub(crate) fn at_sample(&self, time: f64) -> bool {
        let (offset, tolerance) = self.offset_and_tolerance(time);
        (offset - self.sample_offset(self.samples_done)).abs() <= tolerance
    }

    /// Index (from t0) of the first sample instant at or after `time`, within the
    /// tolerance. An error beyond 2^53 samples, where indices stop being exact.
    pub(crate) fn sample_index_from(&self, time: f64) -> Result<u64, FmuError> {
        const EXACT: f64 = (1u64 << 53) as f64;
        let (offset, tolerance) = self.offset_and_tolerance(time);
        let from = offset - tolerance;
        if from <= 0.0 {
            return Ok(0);
        }
        let estimate = (from / self.values.ts).ceil();
        if estimate.is_nan() || estimate >= EXACT {
            return Err(FmuError::error(format!(
                "t = {time} s is {estimate:e} samples of Ts = {} s after the start: more \
                 than 2^53, beyond exact counting",
                self.values.ts
            )));
        }
        // Correct the division's rounding so that exactly the products index·Ts decide.
        let mut index = estimate as u64;
        while index > 0 && self.sample_offset(index - 1) >= from {
            index -= 1;
        }
        while self.sample_offset(index) < from {
            index += 1;
        }
        Ok(index)
    }

    /// Index of the first sample instant at or after `time` not yet committed.
    pub(crate) fn first_sample_from(&self, time: f64) -> Result<u64, FmuError> {
        Ok(self.sample_index_from(time)?.max(self.samples_done))
    }
}
