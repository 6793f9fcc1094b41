//! Seeded, bit-for-bit reproducible excitation signals for identification experiments.
//!
//! Every signal is sampled on the communication grid (`N` samples, step `h`) and is
//! `offset + s[k]`, with `offset` the operating torque of the channel. Randomness comes
//! from [`Xoshiro256`] (xoshiro256**, seeded through SplitMix64 — the generator and
//! seeding of Blackman & Vigna, "Scrambled linear pseudorandom number generators", 2021),
//! written out here so that the sequence for a seed can never change under a dependency
//! upgrade. Each channel draws from its own stream, derived from `(seed, channel)`, so
//! adding a channel does not change the others.

use crate::error::CosimError;

/// SplitMix64 step (used to expand a 64-bit seed into generator state).
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// xoshiro256** 1.0.
#[derive(Debug, Clone)]
pub struct Xoshiro256 {
    s: [u64; 4],
}

impl Xoshiro256 {
    /// State from SplitMix64 of `seed` (never all-zero).
    pub fn seed_from_u64(seed: u64) -> Self {
        let mut sm = seed;
        let s = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        Xoshiro256 { s }
    }

    /// The stream for one channel of an experiment: an independent seed per channel.
    pub fn for_channel(seed: u64, channel: u64) -> Self {
        let mut sm = seed ^ channel.wrapping_mul(0xD1B5_4A32_D192_ED03);
        Self::seed_from_u64(splitmix64(&mut sm))
    }

    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// The shape of one channel's excitation (added to the channel's operating offset).
#[derive(Debug, Clone, PartialEq)]
pub enum Signal {
    /// No excitation: the offset alone.
    Zero,
    /// Random binary signal ±`amplitude`, a new fair coin flip every `clock` samples
    /// (a clocked PRBS: its spectrum is flat up to about `1 / (2·clock·h)`).
    Prbs { amplitude: f64, clock: usize },
    /// Sum of `lines` sinusoids with frequencies spread evenly over
    /// [`f_min`, `f_max`] Hz, each rounded to a multiple of `1 / (N·h)` (so the record
    /// holds whole periods; duplicates merged), random phases, scaled so that
    /// `max |s[k]| = amplitude` exactly.
    Multisine {
        amplitude: f64,
        f_min: f64,
        f_max: f64,
        lines: usize,
    },
    /// Random levels uniform in [−`amplitude`, `amplitude`], each held `hold` samples.
    Steps { amplitude: f64, hold: usize },
}

/// One input channel: operating offset plus excitation.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub offset: f64,
    pub signal: Signal,
}

fn bad(what: String) -> CosimError {
    CosimError::Excitation { what }
}

fn check_amplitude(amplitude: f64) -> Result<(), CosimError> {
    if amplitude.is_finite() && amplitude >= 0.0 {
        Ok(())
    } else {
        Err(bad(format!("amplitude {amplitude} must be finite and ≥ 0")))
    }
}

impl Signal {
    /// The `n` samples of this signal on the grid of step `h`, from `rng`.
    pub fn generate(&self, n: usize, h: f64, rng: &mut Xoshiro256) -> Result<Vec<f64>, CosimError> {
        match *self {
            Signal::Zero => Ok(vec![0.0; n]),
            Signal::Prbs { amplitude, clock } => {
                check_amplitude(amplitude)?;
                if clock == 0 {
                    return Err(bad("PRBS clock must be ≥ 1 sample".into()));
                }
                let mut out = Vec::with_capacity(n);
                let mut level = 0.0;
                for k in 0..n {
                    if k % clock == 0 {
                        level = if rng.next_u64() >> 63 == 1 {
                            amplitude
                        } else {
                            -amplitude
                        };
                    }
                    out.push(level);
                }
                Ok(out)
            }
            Signal::Steps { amplitude, hold } => {
                check_amplitude(amplitude)?;
                if hold == 0 {
                    return Err(bad("step hold must be ≥ 1 sample".into()));
                }
                let mut out = Vec::with_capacity(n);
                let mut level = 0.0;
                for k in 0..n {
                    if k % hold == 0 {
                        level = amplitude * (2.0 * rng.next_f64() - 1.0);
                    }
                    out.push(level);
                }
                Ok(out)
            }
            Signal::Multisine {
                amplitude,
                f_min,
                f_max,
                lines,
            } => {
                check_amplitude(amplitude)?;
                if !(h.is_finite() && h > 0.0) || n < 2 {
                    return Err(bad(format!(
                        "multisine needs h > 0 and ≥ 2 samples (h = {h}, n = {n})"
                    )));
                }
                let nyquist = 0.5 / h;
                if lines > MULTISINE_LINES_MAX {
                    return Err(bad(format!(
                        "multisine: {lines} lines; at most {MULTISINE_LINES_MAX} are generated \
                         (each costs one sine per sample)"
                    )));
                }
                if !(f_min > 0.0 && f_min <= f_max && f_max < nyquist) || lines == 0 {
                    return Err(bad(format!(
                        "multisine band [{f_min}, {f_max}] Hz must satisfy 0 < f_min ≤ f_max < Nyquist = {nyquist} Hz, with ≥ 1 line"
                    )));
                }
                let f0 = 1.0 / (n as f64 * h);
                let mut harmonics: Vec<u64> = (0..lines)
                    .map(|i| {
                        let f = if lines == 1 {
                            f_min
                        } else {
                            f_min + (f_max - f_min) * i as f64 / (lines - 1) as f64
                        };
                        ((f / f0).round() as u64).max(1)
                    })
                    .collect();
                harmonics.dedup();
                let sines = harmonics.len() as f64 * n as f64;
                if sines > MULTISINE_SINES_MAX {
                    let short = twolink_files::short;
                    return Err(bad(format!(
                        "multisine: {} lines × {n} samples = {} sines per channel, about {} s \
                         of computing before the run starts; at most {} ({} s): fewer lines \
                         or a shorter run",
                        harmonics.len(),
                        short(sines),
                        short(sines * SECONDS_PER_SINE),
                        short(MULTISINE_SINES_MAX),
                        short(MULTISINE_SINES_MAX * SECONDS_PER_SINE)
                    )));
                }
                let phases: Vec<f64> = harmonics
                    .iter()
                    .map(|_| 2.0 * std::f64::consts::PI * rng.next_f64())
                    .collect();
                let mut out: Vec<f64> = (0..n)
                    .map(|k| {
                        let t = k as f64 * h;
                        harmonics
                            .iter()
                            .zip(&phases)
                            .map(|(&m, &p)| {
                                (2.0 * std::f64::consts::PI * m as f64 * f0 * t + p).sin()
                            })
                            .sum()
                    })
                    .collect();
                let peak = out.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                if peak > 0.0 {
                    for v in &mut out {
                        *v *= amplitude / peak;
                    }
                }
                Ok(out)
            }
        }
    }
}

/// Most lines a multisine may have: 10 000. Each line costs a sine per sample (10⁴ lines
/// over 10⁶ samples is already 10¹⁰ sines), and lines closer than the frequency
/// resolution 1/(N·h) merge anyway.
pub const MULTISINE_LINES_MAX: usize = 10_000;

/// Most sines a multisine channel may cost (lines × samples): 10⁹, about
/// [`SECONDS_PER_SINE`] · 10⁹ s of computing before a run starts.
pub const MULTISINE_SINES_MAX: f64 = 1e9;

/// Time of one sine of the multisine sum, for the cost a refusal states: measured on the
/// shared 2-core development machine under load, `twolink simulate --excitation
/// multisine --lines 10000 --steps 99999` (2·10⁹ sines, two channels) took 117 s.
pub const SECONDS_PER_SINE: f64 = 5.5e-8;

/// The samples of every channel: `result[c][k] = channels[c].offset + s_c[k]`, with
/// channel `c` drawing from `Xoshiro256::for_channel(seed, c)`.
pub fn generate(
    channels: &[Channel],
    n: usize,
    h: f64,
    seed: u64,
) -> Result<Vec<Vec<f64>>, CosimError> {
    channels
        .iter()
        .enumerate()
        .map(|(c, ch)| {
            if !ch.offset.is_finite() {
                return Err(bad(format!(
                    "channel {c}: offset {} is not finite",
                    ch.offset
                )));
            }
            let mut rng = Xoshiro256::for_channel(seed, c as u64);
            let s = ch.signal.generate(n, h, &mut rng)?;
            Ok(s.into_iter().map(|v| ch.offset + v).collect())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro_matches_the_reference_implementation() {
        // First outputs of the C reference (xoshiro256starstar.c) seeded through
        // splitmix64 from 0, as in the authors' recommended seeding.
        let mut sm = 0u64;
        assert_eq!(splitmix64(&mut sm), 0xE220_A839_7B1D_CDAF);
        assert_eq!(splitmix64(&mut sm), 0x6E78_9E6A_A1B9_65F4);
        // xoshiro256** from the state s = [1, 2, 3, 4]: 11520, 0, 1509978240, ...
        let mut g = Xoshiro256 { s: [1, 2, 3, 4] };
        assert_eq!(g.next_u64(), 11520);
        assert_eq!(g.next_u64(), 0);
        assert_eq!(g.next_u64(), 1_509_978_240);
        assert_eq!(g.next_u64(), 1_215_971_899_390_074_240);
    }

    #[test]
    fn same_seed_same_bits_other_seed_other_signal() {
        let ch = [
            Channel {
                offset: 1177.2,
                signal: Signal::Prbs {
                    amplitude: 40.0,
                    clock: 10,
                },
            },
            Channel {
                offset: -3.0,
                signal: Signal::Multisine {
                    amplitude: 5.0,
                    f_min: 0.05,
                    f_max: 2.0,
                    lines: 25,
                },
            },
            Channel {
                offset: 0.0,
                signal: Signal::Steps {
                    amplitude: 2.0,
                    hold: 7,
                },
            },
        ];
        let a = generate(&ch, 5000, 0.05, 42).unwrap();
        let b = generate(&ch, 5000, 0.05, 42).unwrap();
        let bits =
            |v: &Vec<Vec<f64>>| -> Vec<u64> { v.iter().flatten().map(|x| x.to_bits()).collect() };
        assert_eq!(bits(&a), bits(&b));
        let c = generate(&ch, 5000, 0.05, 43).unwrap();
        assert_ne!(bits(&a), bits(&c));
        // Channel streams are independent of the other channels.
        let only_third = generate(&ch[2..], 5000, 0.05, 42).unwrap();
        let first_stream_of_third = generate(
            &[ch[2].clone(), ch[2].clone(), ch[2].clone()],
            5000,
            0.05,
            42,
        )
        .unwrap();
        assert_eq!(a[2], first_stream_of_third[2]);
        assert_ne!(only_third[0], a[2]); // same signal, other channel index: other stream
    }

    #[test]
    fn prbs_levels_clock_and_balance() {
        let mut rng = Xoshiro256::seed_from_u64(7);
        let s = Signal::Prbs {
            amplitude: 3.0,
            clock: 4,
        }
        .generate(40_000, 0.01, &mut rng)
        .unwrap();
        assert!(s.iter().all(|&v| v == 3.0 || v == -3.0));
        for block in s.chunks(4) {
            assert!(
                block.iter().all(|&v| v == block[0]),
                "level changes only on the clock"
            );
        }
        // 10,000 fair coin flips: the mean is within 4 standard deviations of 0
        // (σ of the mean = 3 / √10000 = 0.03).
        let mean = s.iter().sum::<f64>() / s.len() as f64;
        assert!(mean.abs() < 0.12, "mean {mean}");
    }

    #[test]
    fn multisine_peak_and_spectrum() {
        let n = 2000;
        let h = 0.05;
        let mut rng = Xoshiro256::seed_from_u64(1);
        let sig = Signal::Multisine {
            amplitude: 2.5,
            f_min: 0.1,
            f_max: 1.0,
            lines: 10,
        };
        let s = sig.generate(n, h, &mut rng).unwrap();
        let peak = s.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!((peak - 2.5).abs() < 1e-12);
        // Whole periods: the DFT at a line is large, between lines it vanishes.
        let dft = |m: usize| {
            let (mut re, mut im) = (0.0, 0.0);
            for (k, v) in s.iter().enumerate() {
                let w = 2.0 * std::f64::consts::PI * (m * k) as f64 / n as f64;
                re += v * w.cos();
                im -= v * w.sin();
            }
            (re * re + im * im).sqrt() / n as f64
        };
        // f0 = 1/(N h) = 0.01 Hz: lines at harmonics 10, 20, ..., 100.
        assert!(dft(10) > 0.05 && dft(100) > 0.05);
        assert!(
            dft(15) < 1e-9 && dft(150) < 1e-9,
            "{} {}",
            dft(15),
            dft(150)
        );
    }

    #[test]
    fn bad_parameters_are_rejected() {
        let mut rng = Xoshiro256::seed_from_u64(0);
        assert!(Signal::Prbs {
            amplitude: 1.0,
            clock: 0
        }
        .generate(10, 0.1, &mut rng)
        .is_err());
        assert!(Signal::Steps {
            amplitude: f64::NAN,
            hold: 1
        }
        .generate(10, 0.1, &mut rng)
        .is_err());
        let e = Signal::Multisine {
            amplitude: 1.0,
            f_min: 0.1,
            f_max: 20.0,
            lines: 3,
        }
        .generate(100, 0.05, &mut rng)
        .unwrap_err()
        .to_string();
        assert!(e.contains("Nyquist"), "{e}");
        // `--lines 1000000000` would allocate 8 GB: refused by the cost limit.
        let e = Signal::Multisine {
            amplitude: 1.0,
            f_min: 0.1,
            f_max: 2.0,
            lines: 1_000_000_000,
        }
        .generate(100, 0.05, &mut rng)
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("1000000000 lines") && e.contains("at most 10000"),
            "{e}"
        );
        let ch = [Channel {
            offset: f64::INFINITY,
            signal: Signal::Zero,
        }];
        assert!(generate(&ch, 10, 0.1, 0).is_err());
    }
}
