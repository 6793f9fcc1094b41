//! `twolink campaign`: the identification campaign of the scheduled MPC (the one
//! `twolink paper` runs in §5b, `twolink_pipeline::campaign` with its default grid) on
//! its own, writing the model-set file the MPC FMU loads through `model_path`:
//!
//! ```text
//! twolink campaign --out model_set.json
//! ```
//!
//! The arm runs in process (the plant FMU's integrator with the pipeline's damping), so
//! no FMU is needed; same seed, same file, byte for byte.

use crate::cli::say;
use anyhow::Result;
use std::path::PathBuf;
use twolink_pipeline::campaign::{self, CampaignOptions};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Model-set file to write (JSON, `"format": "twolink-model-set"`)
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the PRBS excitation (pose i uses seed + i)
    #[arg(long, default_value_t = CampaignOptions::default().seed)]
    pub seed: u64,
}

pub fn run(args: Args) -> Result<()> {
    twolink_files::declare_output("--out", &args.out)?;
    let options = CampaignOptions {
        seed: args.seed,
        ..CampaignOptions::default()
    };
    let mut result = campaign::run(&options, &campaign::damped_arm())?;
    // The campaign's provenance, naming the command that wrote this file.
    if let Some(serde_json::Value::Object(map)) = result.set.provenance.as_mut() {
        map.insert("tool".into(), "twolink campaign".into());
    }
    result.set.save(&args.out)?;
    say!(
        "wrote {} ({} local models; experiments {:.2} s, identifications {:.2} s)",
        args.out.display(),
        result.set.models.len(),
        result.experiment_seconds,
        result.identification_seconds
    )?;
    for pose in &result.poses {
        let fit: Vec<String> = pose.fit_percent.iter().map(|f| format!("{f:.1}")).collect();
        say!(
            "  q = ({:+.4}, {:+.4}) rad: holding torque ({:+.1}, {:+.1}) N.m, validation fit {} %",
            pose.q[0],
            pose.q[1],
            pose.holding[0],
            pose.holding[1],
            fit.join(" / ")
        )?;
    }
    Ok(())
}
