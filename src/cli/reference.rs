//! `twolink reference`: write a tracking task's reference table (fmpy's CSV, columns
//! `time,q1_ref,q2_ref`), the file the MPC FMU previews through `reference_file`.

use anyhow::{bail, Result};
use std::path::PathBuf;
use twolink_pipeline::design::{
    arm_params, CIRCLE_PERIOD, CIRCLE_RADIUS, LINE_END, LINE_SPEED, SWING_UP_SECONDS, TS,
};
use twolink_pipeline::trajectories::ReferenceTrajectory;

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum ReferenceKind {
    /// The tip on a circle through the tip of q* (radius, period)
    Circle,
    /// Minimum-jerk swing-up from the hanging pose to q* (duration)
    SwingUp,
    /// The tip along a straight line from the tip of q* to --to at --speed
    Line,
}

#[derive(clap::Args)]
pub struct Args {
    /// Which task
    #[arg(value_enum)]
    pub task: ReferenceKind,
    /// Output CSV
    #[arg(long)]
    pub out: PathBuf,
    /// Seconds covered by the table (rows every --ts from --start-time)
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Row spacing (s): the MPC's sample time, so its interpolation is exact at samples
    #[arg(long, default_value_t = TS)]
    pub ts: f64,
    /// Simulation time of the first row (s)
    #[arg(long, default_value_t = 0.0)]
    pub start_time: f64,
    /// Circle radius (m)
    #[arg(long, default_value_t = CIRCLE_RADIUS)]
    pub radius: f64,
    /// Circle period (s)
    #[arg(long, default_value_t = CIRCLE_PERIOD)]
    pub period: f64,
    /// Swing-up duration (s)
    #[arg(long, default_value_t = SWING_UP_SECONDS)]
    pub duration: f64,
    /// Line end point x,y (m)
    #[arg(long, value_delimiter = ',', num_args = 2, default_values_t = [LINE_END.0, LINE_END.1])]
    pub to: Vec<f64>,
    /// Line speed (m/s)
    #[arg(long, default_value_t = LINE_SPEED)]
    pub speed: f64,
}

pub fn run(args: Args) -> Result<()> {
    twolink_files::declare_output("--out", &args.out)?;
    let p = arm_params();
    for (name, value) in [
        ("--seconds", args.seconds),
        ("--ts", args.ts),
        ("--radius", args.radius),
        ("--period", args.period),
        ("--speed", args.speed),
    ] {
        if !(value.is_finite() && value > 0.0) {
            bail!(
                "{name} must be a positive number, not {}",
                twolink_files::short(value)
            );
        }
    }
    if !(args.duration.is_finite() && args.duration >= 0.0 && args.start_time.is_finite()) {
        bail!("--duration must be ≥ 0 and --start-time finite");
    }
    crate::cli::finite("--to", &args.to)?;
    let rows = (args.seconds / args.ts).round();
    if rows > twolink_mpc_rows_limit() {
        bail!(
            "--seconds / --ts = {} rows; at most {} are allowed",
            twolink_files::short(rows),
            twolink_mpc_rows_limit()
        );
    }
    let trajectory = match args.task {
        ReferenceKind::Circle => ReferenceTrajectory::Circle {
            radius: args.radius,
            period: args.period,
        },
        ReferenceKind::SwingUp => ReferenceTrajectory::swing_up(args.duration),
        ReferenceKind::Line => {
            let ReferenceTrajectory::Line { from, .. } = ReferenceTrajectory::paper_line(&p) else {
                unreachable!("paper_line is a line")
            };
            ReferenceTrajectory::Line {
                from,
                to: (args.to[0], args.to[1]),
                speed: args.speed,
            }
        }
    };
    trajectory.write_table(&args.out, &p, args.start_time, args.ts, rows as usize)?;
    eprintln!("wrote {} ({} rows)", args.out.display(), rows as usize + 1);
    Ok(())
}

fn twolink_mpc_rows_limit() -> f64 {
    (twolink_pipeline::trajectories::MAX_ROWS - 1) as f64
}
