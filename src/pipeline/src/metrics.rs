//! Metrics of one closed-loop run, per joint.

use anyhow::{Context, Result};
use twolink_cosim::Trajectory;

/// Per joint metrics of one closed-loop run.
#[derive(Debug, Clone, Copy, Default)]
pub struct JointMetrics {
    /// Time after which |e| stays within 2 % of the step (set-point task), s; NaN when
    /// it never settles.
    pub settling_time: f64,
    /// Overshoot beyond the reference in the direction of the step, % of the step.
    pub overshoot_percent: f64,
    /// |mean error| over the last second, rad.
    pub steady_state_error: f64,
    /// RMS of the tracking error over the run, rad.
    pub rms_error: f64,
    /// max |τ|, N·m.
    pub peak_torque: f64,
    /// max |τ − G(q*)|, N·m (the paper's torque peaks are deviations).
    pub peak_torque_deviation: f64,
}

/// The tracking metrics of one output against its reference (the fields of
/// [`JointMetrics`] that do not involve the input).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OutputMetrics {
    pub settling_time: f64,
    pub overshoot_percent: f64,
    pub steady_state_error: f64,
    pub rms_error: f64,
}

/// [`OutputMetrics`] of output `y` against reference `r`, both sampled at times `t`
/// (equally spaced, at least two samples): the step is `r[n−1] − y[0]`, the settling
/// band 2 % of it (at least 1e-3), the steady-state error the mean over the last second.
pub fn output_metrics(t: &[f64], y: &[f64], r: &[f64]) -> OutputMetrics {
    let n = y.len();
    let e: Vec<f64> = y.iter().zip(r).map(|(y, r)| r - y).collect();
    let step = r[n - 1] - y[0];
    let band = (0.02 * step.abs()).max(1e-3);
    let settling_time = match e.iter().rposition(|e| e.abs() > band) {
        None => 0.0,
        Some(i) if i + 1 < n => t[i + 1] - t[0],
        Some(_) => f64::NAN,
    };
    let overshoot_percent = if step.abs() > 1e-9 {
        let worst = y
            .iter()
            .zip(r)
            .map(|(y, r)| (y - r) * step.signum())
            .fold(0.0f64, f64::max);
        100.0 * worst / step.abs()
    } else {
        0.0
    };
    let last = ((1.0 / (t[1] - t[0])).round() as usize).clamp(1, n);
    let steady_state_error = (e[n - last..].iter().sum::<f64>() / last as f64).abs();
    let rms_error = (e.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
    OutputMetrics {
        settling_time,
        overshoot_percent,
        steady_state_error,
        rms_error,
    }
}

/// Metrics of joint `j` in a closed-loop trajectory (columns q<j>, q<j>_ref, tau<j>).
pub fn joint_metrics(tr: &Trajectory, j: usize, holding: f64) -> Result<JointMetrics> {
    let col = |n: String| {
        tr.column(&n)
            .map(<[f64]>::to_vec)
            .with_context(|| format!("closed-loop trajectory lacks column {n}"))
    };
    let q = col(format!("q{j}"))?;
    let r = col(format!("q{j}_ref"))?;
    let tau = col(format!("tau{j}"))?;
    let m = output_metrics(&tr.time, &q, &r);
    let peak_torque = tau.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let peak_torque_deviation = tau.iter().fold(0.0f64, |a, v| a.max((v - holding).abs()));
    Ok(JointMetrics {
        settling_time: m.settling_time,
        overshoot_percent: m.overshoot_percent,
        steady_state_error: m.steady_state_error,
        rms_error: m.rms_error,
        peak_torque,
        peak_torque_deviation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trajectory(q1: Vec<f64>, r1: f64, tau1: Vec<f64>) -> Trajectory {
        let n = q1.len();
        Trajectory {
            names: ["q1", "q1_ref", "tau1"].map(String::from).to_vec(),
            time: (0..n).map(|k| k as f64 * 0.05).collect(),
            columns: vec![q1, vec![r1; n], tau1],
        }
    }

    #[test]
    fn metrics_of_a_known_step_response() {
        // First-order approach q = 1 − e^{−t/τ}, τ = 0.5 s, to a unit step: settles into
        // the 2 % band at t = τ ln 50 = 1.956 s (first sample after: 2.0 s); no overshoot.
        let n = 200;
        let q: Vec<f64> = (0..n)
            .map(|k| 1.0 - (-(k as f64 * 0.05) / 0.5).exp())
            .collect();
        let tau: Vec<f64> = (0..n).map(|k| 1000.0 + (k as f64).sin() * 50.0).collect();
        let m = joint_metrics(&trajectory(q, 1.0, tau), 1, 1000.0).unwrap();
        assert!((m.settling_time - 2.0).abs() < 1e-12, "{}", m.settling_time);
        assert_eq!(m.overshoot_percent, 0.0);
        assert!(m.steady_state_error < 1e-7);
        assert!(m.peak_torque <= 1050.0 && m.peak_torque > 1049.0);
        // max |50 sin k| over k < 200 is within 0.1 % of 50 (k = 11: sin 11 = −0.99999).
        assert!(m.peak_torque_deviation <= 50.0 && m.peak_torque_deviation > 49.9);

        // 20 % overshoot, then on the reference.
        let q: Vec<f64> = (0..n)
            .map(|k| match k {
                0 => 0.0,
                1..=9 => 1.2,
                _ => 1.0,
            })
            .collect();
        let m = joint_metrics(&trajectory(q, 1.0, vec![0.0; n]), 1, 0.0).unwrap();
        assert!((m.overshoot_percent - 20.0).abs() < 1e-9);
        assert!((m.settling_time - 0.5).abs() < 1e-12);
        // RMS over 200 samples: one sample of error 1, nine of 0.2.
        let rms = ((1.0 + 9.0 * 0.04) / 200.0f64).sqrt();
        assert!((m.rms_error - rms).abs() < 1e-12);

        // Never settles: reported as NaN.
        let q: Vec<f64> = (0..n).map(|k| if k % 2 == 0 { 0.0 } else { 2.0 }).collect();
        assert!(joint_metrics(&trajectory(q, 1.0, vec![0.0; n]), 1, 0.0)
            .unwrap()
            .settling_time
            .is_nan());
    }
}
