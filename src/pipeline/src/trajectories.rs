//! The tracking tasks, as joint-space reference trajectories: the tip circle, the
//! swing-up from the hanging pose, and a straight tip line at constant speed. One
//! definition each, used by the pipeline, `twolink reference` and the tests; each is
//! sampled into the reference table the MPC FMU previews (`reference_file`).

use crate::design::{
    CIRCLE_PERIOD, CIRCLE_RADIUS, LINE_END, LINE_SPEED, Q_HANGING, Q_SET, SWING_UP_SECONDS,
};
use anyhow::{bail, Result};
use std::f64::consts::PI;
use std::path::Path;
use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmParams, Elbow};
use twolink_controller::ReferenceTable;

/// The reference columns of the MPC FMU's `reference_file`.
pub const REFERENCE_COLUMNS: [&str; 2] = ["q1_ref", "q2_ref"];

/// Most rows of a written table: what the MPC FMU accepts.
pub const MAX_ROWS: usize = twolink_controller::reference::MAX_REFERENCE_ROWS;

/// Largest change of a joint reference between two rows (rad): π/2. The paper's tasks
/// move at most 0.15 rad per row at Ts = 0.05 s (the 2 s swing-up's peak speed).
pub const MAX_JOINT_STEP: f64 = std::f64::consts::FRAC_PI_2;

/// A reference trajectory for the two joints, a function of the time since its start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReferenceTrajectory {
    /// The tip on a circle of `radius` (m) through the tip of q*, centred `radius` to its
    /// left, one turn per `period` (s), counter-clockwise from q*; inverse kinematics
    /// with the elbow of q* (q2 > 0).
    Circle { radius: f64, period: f64 },
    /// From `from` to `to` (joint angles, rad) along a minimum-jerk path
    /// `q = from + (to − from)(10s³ − 15s⁴ + 6s⁵)`, `s = t/duration`: zero velocity and
    /// acceleration at both ends; then `to`, held.
    MinimumJerk {
        from: [f64; 2],
        to: [f64; 2],
        duration: f64,
    },
    /// The tip along the straight segment from `from` to `to` (m) at constant `speed`
    /// (m/s), then held at `to` — a welding or cutting pass; inverse kinematics with the
    /// elbow q2 > 0.
    Line {
        from: (f64, f64),
        to: (f64, f64),
        speed: f64,
    },
    /// The tip on a figure-eight (a Lissajous curve 1:2) through the tip of q*:
    /// `x = x* + half_width·sin φ`, `y = y* + half_height·sin 2φ`, `φ = 2πt/period`;
    /// inverse kinematics with the elbow q2 > 0.
    FigureEight {
        half_width: f64,
        half_height: f64,
        period: f64,
    },
}

impl ReferenceTrajectory {
    /// The pipeline's circle: radius 0.15 m, period 10 s, from q*.
    pub fn circle() -> Self {
        ReferenceTrajectory::Circle {
            radius: CIRCLE_RADIUS,
            period: CIRCLE_PERIOD,
        }
    }

    /// The swing-up from the hanging pose (−π/2, 0) to q* in `duration` seconds.
    pub fn swing_up(duration: f64) -> Self {
        ReferenceTrajectory::MinimumJerk {
            from: Q_HANGING,
            to: Q_SET,
            duration,
        }
    }

    /// The pipeline's swing-up ([`SWING_UP_SECONDS`]).
    pub fn paper_swing_up() -> Self {
        Self::swing_up(SWING_UP_SECONDS)
    }

    /// The pipeline's line: from the tip of q* to [`LINE_END`] at [`LINE_SPEED`].
    pub fn paper_line(p: &ArmParams) -> Self {
        ReferenceTrajectory::Line {
            from: p.tip_position(&Vector2::new(Q_SET[0], Q_SET[1])),
            to: LINE_END,
            speed: LINE_SPEED,
        }
    }

    /// Joint angles at the start (where the plant starts at rest).
    pub fn start(&self, p: &ArmParams) -> Result<[f64; 2]> {
        self.joints(p, 0.0)
    }

    /// Joint references (rad) at `t` seconds after the start (`t < 0`: the start).
    pub fn joints(&self, p: &ArmParams, t: f64) -> Result<[f64; 2]> {
        let t = t.max(0.0);
        match *self {
            ReferenceTrajectory::MinimumJerk { from, to, duration } => {
                let s = if duration > 0.0 {
                    (t / duration).min(1.0)
                } else {
                    1.0
                };
                let blend = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
                Ok([
                    from[0] + (to[0] - from[0]) * blend,
                    from[1] + (to[1] - from[1]) * blend,
                ])
            }
            ReferenceTrajectory::Circle { .. }
            | ReferenceTrajectory::Line { .. }
            | ReferenceTrajectory::FigureEight { .. } => {
                let (x, y) = self.tip(p, t)?;
                let (q1, q2) = p.inverse_kinematics(x, y, Elbow::Positive)?;
                Ok([q1, q2])
            }
        }
    }

    /// The tip position (m) the references put the tip at, `t` seconds after the start.
    pub fn tip(&self, p: &ArmParams, t: f64) -> Result<(f64, f64)> {
        let t = t.max(0.0);
        match *self {
            ReferenceTrajectory::Circle { radius, period } => {
                let (x0, y0) = p.tip_position(&Vector2::new(Q_SET[0], Q_SET[1]));
                let phi = 2.0 * PI * t / period;
                Ok((x0 - radius + radius * phi.cos(), y0 + radius * phi.sin()))
            }
            ReferenceTrajectory::FigureEight {
                half_width,
                half_height,
                period,
            } => {
                let (x0, y0) = p.tip_position(&Vector2::new(Q_SET[0], Q_SET[1]));
                let phi = 2.0 * PI * t / period;
                Ok((
                    x0 + half_width * phi.sin(),
                    y0 + half_height * (2.0 * phi).sin(),
                ))
            }
            ReferenceTrajectory::Line { from, to, speed } => {
                let length = (to.0 - from.0).hypot(to.1 - from.1);
                let s = if length > 0.0 {
                    (speed * t / length).min(1.0)
                } else {
                    1.0
                };
                Ok((from.0 + (to.0 - from.0) * s, from.1 + (to.1 - from.1) * s))
            }
            ReferenceTrajectory::MinimumJerk { .. } => {
                let [q1, q2] = self.joints(p, t)?;
                Ok(p.tip_position(&Vector2::new(q1, q2)))
            }
        }
    }

    /// Joint references `k·step` seconds after the start, `k = 0..=n_steps`, per joint
    /// ([`ReferenceTrajectory::continuous_joints`]).
    pub fn sample(&self, p: &ArmParams, step: f64, n_steps: usize) -> Result<[Vec<f64>; 2]> {
        let mut out = [
            Vec::with_capacity(n_steps + 1),
            Vec::with_capacity(n_steps + 1),
        ];
        let mut previous = None;
        for k in 0..=n_steps {
            let q = self.continuous_joints(p, k as f64 * step, step, previous)?;
            out[0].push(q[0]);
            out[1].push(q[1]);
            previous = Some(q);
        }
        Ok(out)
    }

    /// [`ReferenceTrajectory::joints`] at `t`, continuous with `previous` (the sample
    /// `step` seconds before): each angle is taken modulo 2π nearest the previous one
    /// (inverse kinematics returns q1 in (−π, π], so a path across the negative x axis
    /// would otherwise jump by 2π), and a change still larger than [`MAX_JOINT_STEP`] is
    /// refused, naming where: such a path passes the shoulder, where the inverse
    /// kinematics is undetermined, and its table would ask the arm to jump.
    pub fn continuous_joints(
        &self,
        p: &ArmParams,
        t: f64,
        step: f64,
        previous: Option<[f64; 2]>,
    ) -> Result<[f64; 2]> {
        let mut q = self.joints(p, t)?;
        let Some(before) = previous else {
            return Ok(q);
        };
        for (i, (angle, last)) in q.iter_mut().zip(before).enumerate() {
            *angle += 2.0 * PI * ((last - *angle) / (2.0 * PI)).round();
            if (*angle - last).abs() > MAX_JOINT_STEP {
                let short = twolink_files::short;
                let (x, y) = self.tip(p, t)?;
                bail!(
                    "the reference jumps: q{} goes from {} to {} rad between t = {} and {} s \
                     (more than {} rad in one row; the tip is at ({}, {}) m, near the \
                     shoulder, where the arm's inverse kinematics is undetermined): choose \
                     a path that stays away from the shoulder",
                    i + 1,
                    short(last),
                    short(*angle),
                    short(t - step),
                    short(t),
                    short(MAX_JOINT_STEP),
                    short(x),
                    short(y)
                );
            }
        }
        Ok(q)
    }

    /// The reference table the MPC FMU previews: rows at `start_time + k·ts` for
    /// `k = 0..=n_rows` (one sample every Ts, so that the FMU's linear interpolation is
    /// exact at every sample instant it previews).
    pub fn table(
        &self,
        p: &ArmParams,
        start_time: f64,
        ts: f64,
        n_rows: usize,
    ) -> Result<ReferenceTable> {
        if !(ts > 0.0 && ts.is_finite()) {
            bail!("reference table: sample time {ts} s must be positive");
        }
        let mut times = Vec::with_capacity(n_rows + 1);
        let mut rows = Vec::with_capacity(n_rows + 1);
        let mut previous = None;
        for k in 0..=n_rows {
            times.push(start_time + k as f64 * ts);
            let q = self.continuous_joints(p, k as f64 * ts, ts, previous)?;
            rows.push(q.to_vec());
            previous = Some(q);
        }
        Ok(ReferenceTable::new(
            REFERENCE_COLUMNS.iter().map(|c| c.to_string()).collect(),
            times,
            &rows,
        )?)
    }

    /// Write [`ReferenceTrajectory::table`] as fmpy's CSV.
    pub fn write_table(
        &self,
        path: &Path,
        p: &ArmParams,
        start_time: f64,
        ts: f64,
        n_rows: usize,
    ) -> Result<()> {
        let csv = self.table(p, start_time, ts, n_rows)?.to_csv();
        Ok(twolink_files::write_atomic(path, csv.as_bytes())?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::TS;

    fn tip_of(p: &ArmParams, q: [f64; 2]) -> (f64, f64) {
        p.tip_position(&Vector2::new(q[0], q[1]))
    }

    #[test]
    fn circle_puts_the_tip_on_the_circle_from_q_star() {
        let p = ArmParams::default();
        let c = ReferenceTrajectory::circle();
        let q0 = c.start(&p).unwrap();
        assert!((q0[0] - Q_SET[0]).abs() < 1e-12 && (q0[1] - Q_SET[1]).abs() < 1e-12);
        let (x0, y0) = tip_of(&p, Q_SET);
        for k in 0..=400 {
            let t = k as f64 * TS;
            let q = c.joints(&p, t).unwrap();
            let (x, y) = tip_of(&p, q);
            let radius = (x - (x0 - CIRCLE_RADIUS)).hypot(y - y0);
            assert!((radius - CIRCLE_RADIUS).abs() < 1e-12, "t {t}: {radius}");
            let (tx, ty) = c.tip(&p, t).unwrap();
            assert!((tx - x).abs() < 1e-12 && (ty - y).abs() < 1e-12);
            assert!(q[1] > 0.0, "elbow q2 > 0 kept");
        }
    }

    #[test]
    fn swing_up_is_minimum_jerk_from_hanging_to_q_star() {
        let p = ArmParams::default();
        let s = ReferenceTrajectory::swing_up(4.0);
        assert_eq!(s.start(&p).unwrap(), Q_HANGING);
        assert_eq!(s.joints(&p, 4.0).unwrap(), Q_SET);
        assert_eq!(s.joints(&p, 99.0).unwrap(), Q_SET);
        // Half-way by symmetry; velocity 15/8·Δ/T at the midpoint, zero at both ends.
        let mid = s.joints(&p, 2.0).unwrap();
        assert!((mid[1] - (Q_HANGING[1] + Q_SET[1]) / 2.0).abs() < 1e-15);
        let h = 1e-6;
        let speed = |t: f64| {
            (s.joints(&p, t + h).unwrap()[1] - s.joints(&p, t - h).unwrap()[1]) / (2.0 * h)
        };
        let delta = Q_SET[1] - Q_HANGING[1];
        assert!((speed(2.0) - 15.0 / 8.0 * delta / 4.0).abs() < 1e-6);
        assert!(speed(h).abs() < 1e-6 && speed(4.0 - h).abs() < 1e-6);
    }

    #[test]
    fn line_moves_the_tip_straight_at_constant_speed_then_holds() {
        let p = ArmParams::default();
        let l = ReferenceTrajectory::paper_line(&p);
        let ReferenceTrajectory::Line { from, to, speed } = l else {
            unreachable!()
        };
        let length = (to.0 - from.0).hypot(to.1 - from.1);
        let arrival = length / speed;
        let mut last = tip_of(&p, l.start(&p).unwrap());
        assert!((last.0 - from.0).abs() < 1e-12 && (last.1 - from.1).abs() < 1e-12);
        for k in 1..=((arrival + 2.0) / TS) as usize {
            let t = k as f64 * TS;
            let here = tip_of(&p, l.joints(&p, t).unwrap());
            // On the segment: the cross product with the direction vanishes.
            let cross = (here.0 - from.0) * (to.1 - from.1) - (here.1 - from.1) * (to.0 - from.0);
            assert!(cross.abs() < 1e-12, "t {t}: off the line by {cross}");
            let moved = (here.0 - last.0).hypot(here.1 - last.1);
            let expected = if t <= arrival {
                speed * TS
            } else if t - TS < arrival {
                speed * (arrival - (t - TS))
            } else {
                0.0
            };
            assert!((moved - expected).abs() < 1e-9, "t {t}: moved {moved}");
            last = here;
        }
        assert!((last.0 - to.0).abs() < 1e-12 && (last.1 - to.1).abs() < 1e-12);
    }

    #[test]
    fn the_table_is_exact_at_every_sample_and_round_trips() {
        let p = ArmParams::default();
        let c = ReferenceTrajectory::circle();
        let table = c.table(&p, 2.0, TS, 100).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.csv");
        c.write_table(&path, &p, 2.0, TS, 100).unwrap();
        let back = ReferenceTable::from_csv_str(
            &std::fs::read_to_string(&path).unwrap(),
            &REFERENCE_COLUMNS,
        )
        .unwrap();
        assert_eq!(back, table);
        for k in 0..=100 {
            let q = c.joints(&p, k as f64 * TS).unwrap();
            assert_eq!(table.sample(2.0 + k as f64 * TS), q, "row {k}");
        }
    }

    #[test]
    fn unreachable_paths_are_errors() {
        let p = ArmParams::default();
        let far = ReferenceTrajectory::Line {
            from: (1.0, -1.0),
            to: (3.0, 0.0),
            speed: 1.0,
        };
        assert!(far.joints(&p, 10.0).is_err());
    }
}
