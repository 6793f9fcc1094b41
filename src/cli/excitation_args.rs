//! The excitation options `twolink simulate` (plant alone) and `twolink experiment`
//! share: one clap group, one mapping to `twolink_cosim::Signal`.

use twolink_cosim::Signal;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExcitationKind {
    Zero,
    Prbs,
    Multisine,
    Steps,
}

#[derive(clap::Args, Debug, Clone)]
pub struct ExcitationArgs {
    /// Excitation shape (`simulate`: plant alone only)
    #[arg(long, value_enum, default_value_t = ExcitationKind::Prbs)]
    pub excitation: ExcitationKind,
    /// PRBS clock (samples per bit)
    #[arg(long, default_value_t = 10)]
    pub clock: usize,
    /// Random steps: samples per level
    #[arg(long, default_value_t = 40)]
    pub hold: usize,
    /// Multisine: lowest frequency (Hz)
    #[arg(long, default_value_t = 0.02)]
    pub f_min: f64,
    /// Multisine: highest frequency (Hz), below Nyquist
    #[arg(long, default_value_t = 2.0)]
    pub f_max: f64,
    /// Multisine: number of lines (rounded to whole periods of the run, merged if equal),
    /// at most 10000
    #[arg(long, default_value_t = 40)]
    pub lines: usize,
    /// Seed of the excitation (same seed ⇒ byte-identical CSV)
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

impl ExcitationArgs {
    /// The signal of one channel with this shape and `amplitude`.
    pub fn signal(&self, amplitude: f64) -> Signal {
        match self.excitation {
            ExcitationKind::Zero => Signal::Zero,
            ExcitationKind::Prbs => Signal::Prbs {
                amplitude,
                clock: self.clock,
            },
            ExcitationKind::Steps => Signal::Steps {
                amplitude,
                hold: self.hold,
            },
            ExcitationKind::Multisine => Signal::Multisine {
                amplitude,
                f_min: self.f_min,
                f_max: self.f_max,
                lines: self.lines,
            },
        }
    }
}
