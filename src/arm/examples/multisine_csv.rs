//! Writes the reference open-loop run (hanging start, [`multisine_torque`] under
//! zero-order hold, 0.01 s grid, 10 s, default integrator) as CSV on stdout, for the
//! one-off comparison against the independent Python reference:
//!
//! ```text
//! cargo run -p twolink-arm --release --example multisine_csv > /tmp/rust.csv
//! python tests/reference_arm.py --compare /tmp/rust.csv
//! ```
//!
//! Optional arguments: communication step and end time in seconds.

use std::io::{self, BufWriter, Write};

use twolink_arm::reference_run::{multisine_torque, simulate_zoh};
use twolink_arm::{ArmParams, ArmState, Integrator};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let ts: f64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0.01);
    let t_end: f64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(10.0);
    let n = (t_end / ts).round() as usize;
    let p = ArmParams::default();
    let x = simulate_zoh(
        &Integrator::default(),
        &p,
        &ArmState::hanging(),
        ts,
        n,
        |t| multisine_torque(&p, t),
    )?;
    let mut out = BufWriter::new(io::stdout().lock());
    writeln!(out, "t,tau1,tau2,q1,q2,dq1,dq2")?;
    for (k, s) in x.iter().enumerate() {
        let t = k as f64 * ts;
        let tau = multisine_torque(&p, t);
        let [q1, q2, dq1, dq2] = s.to_array();
        // {:e} prints the shortest representation that round-trips.
        writeln!(
            out,
            "{t:e},{:e},{:e},{q1:e},{q2:e},{dq1:e},{dq2:e}",
            tau[0], tau[1]
        )?;
    }
    out.flush()?;
    Ok(())
}
