//! `twolink plot`: a PNG of columns of an fmpy-format CSV (e.g. the closed loop written by
//! `twolink simulate`) against time, one panel per `--panel`.
//!
//! ```text
//! twolink plot --data loop.csv --panel temperature,temperature_ref --panel heater -o loop.png
//! ```
//!
//! The CSV is read by the identification's bounded reader (`twolink_sysid::Dataset`:
//! uniform sampling, a regular file, values within ±1e100) and drawn by `twolink-plot`,
//! the project's one plotting library.

use crate::cli::say;
use std::path::PathBuf;
use twolink_plot::{Figure, Panel};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// CSV with a `time` column (fmpy result format, uniform sampling)
    #[arg(long)]
    pub data: PathBuf,
    /// Columns of one panel, comma separated (a comma inside (), [], '…' or "…", or
    /// written \\, is part of a name); repeat for more panels (stacked)
    #[arg(long, required = true)]
    pub panel: Vec<String>,
    /// Title of the figure
    #[arg(long)]
    pub title: Option<String>,
    /// PNG to write
    #[arg(short, long)]
    pub out: PathBuf,
    /// Image width and height (pixels)
    #[arg(long, value_delimiter = ',', default_value = "1000,700")]
    pub size: Vec<u32>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let panels: Vec<Vec<String>> = args
        .panel
        .iter()
        .map(|p| crate::cli::name_list(std::slice::from_ref(p)))
        .collect();
    if let Some(p) = args
        .panel
        .iter()
        .zip(&panels)
        .find(|(_, cols)| cols.iter().any(|c| c.is_empty()))
    {
        anyhow::bail!("--panel `{}`: empty column name", p.0);
    }
    let [width, height] = args.size[..] else {
        anyhow::bail!("--size: expected WIDTH,HEIGHT");
    };
    twolink_plot::check_size(width, height).map_err(|e| anyhow::anyhow!("--size: {e}"))?;
    twolink_files::declare_input("--data", &args.data)?;
    twolink_files::declare_output("--out", &args.out)?;
    let mut columns: Vec<&str> = Vec::new();
    for c in panels.iter().flatten() {
        if !columns.contains(&c.as_str()) {
            columns.push(c);
        }
    }
    let data = twolink_sysid::Dataset::from_csv(&args.data, &[], &columns)?;
    let time: Vec<f64> = (0..data.len())
        .map(|k| data.t0 + k as f64 * data.ts)
        .collect();
    let mut figure = Figure::new(width, height);
    if let Some(t) = &args.title {
        figure = figure.with_title(t);
    }
    for cols in &panels {
        let mut panel = Panel::new(&cols.join(", "), "time (s)", "");
        for c in cols {
            let j = columns
                .iter()
                .position(|x| x == c)
                .expect("collected above");
            panel = panel.line(c, &time, data.y.column(j).as_slice());
        }
        figure.push(panel);
    }
    figure.save_png(&args.out)?;
    say!("wrote {}", args.out.display())?;
    Ok(())
}
