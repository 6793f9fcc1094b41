//! The draws: every parameter's value for every sample id, a pure function of
//! (seed, parameter name, sample id) whatever the order, the thread or the machine that
//! asks.
//!
//! Each (seed, parameter) pair keys a ChaCha8 stream cipher (the key: SHA-256 of the
//! seed and the parameter's `instance.name`) and the sample id selects its stream
//! (`set_stream`): a counter-based generator, so sample 9 817 is drawn without drawing
//! the 9 816 before it, and adding a parameter or samples changes no other draw. Grid
//! parameters take no random numbers: sample `i` is point `i mod G` of their full
//! factorial design (G points, the last grid parameter varying fastest).

use crate::spec::{Distribution, Parameter, Spec, Value};
use anyhow::{bail, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};

/// Most draws a truncated normal may take for one value (the spec refuses bounds that
/// keep less than 1e-4 of the mass, so this is never reached in practice).
pub const MAX_REDRAWS: usize = 1_000_000;

/// The generator of one parameter's value for one sample.
pub fn generator(seed: u64, parameter: &str, sample: u64) -> ChaCha8Rng {
    let mut hash = Sha256::new();
    hash.update(b"twolink-sweep\0");
    hash.update(seed.to_le_bytes());
    hash.update(parameter.as_bytes());
    let mut rng = ChaCha8Rng::from_seed(hash.finalize().into());
    rng.set_stream(sample);
    rng
}

/// The design of a spec: the values of its parameters for any sample id.
#[derive(Debug)]
pub struct Design {
    seed: u64,
    parameters: Vec<Parameter>,
    /// Per parameter: for a grid, (stride, points) of its index in the grid point.
    grid: Vec<Option<(u64, u64)>>,
    points: u64,
}

impl Design {
    pub fn new(spec: &Spec) -> Self {
        let mut grid = vec![None; spec.parameters.len()];
        let mut stride = 1u64;
        for (i, p) in spec.parameters.iter().enumerate().rev() {
            if let Distribution::Grid { values } = &p.distribution {
                let n = values.len() as u64;
                grid[i] = Some((stride, n));
                stride = stride.saturating_mul(n);
            }
        }
        Design {
            seed: spec.seed,
            parameters: spec.parameters.clone(),
            grid,
            points: stride,
        }
    }

    /// Points of the grid design (1 without grid parameters).
    pub fn grid_points(&self) -> u64 {
        self.points
    }

    /// The value of every parameter for sample `id`, in the spec's order.
    pub fn values(&self, id: u64) -> Result<Vec<Value>> {
        self.parameters
            .iter()
            .zip(&self.grid)
            .map(|(p, grid)| {
                let point = id % self.points;
                match (&p.distribution, grid) {
                    (Distribution::Grid { values }, Some((stride, n))) => {
                        Ok(values[((point / stride) % n) as usize].clone())
                    }
                    (d, _) => draw(d, &mut generator(self.seed, &p.column(), id), &p.column()),
                }
            })
            .collect()
    }
}

fn draw(d: &Distribution, rng: &mut ChaCha8Rng, column: &str) -> Result<Value> {
    Ok(match d {
        Distribution::Uniform { low, high } => {
            let u: f64 = rng.random(); // [0, 1), 53 random bits
            let v = low + (high - low) * u;
            // Rounding may give `high` for u close to 1: keep the interval half-open.
            Value::Real(if v < *high { v } else { *low })
        }
        Distribution::UniformInteger { low, high } => {
            Value::Integer(rng.random_range(*low..=*high))
        }
        Distribution::Normal {
            mean,
            std,
            min,
            max,
        } => {
            let normal = rand_distr::Normal::new(*mean, *std)?;
            for _ in 0..MAX_REDRAWS {
                let v: f64 = rng.sample(normal);
                if min.is_none_or(|lo| v >= lo) && max.is_none_or(|hi| v <= hi) {
                    return Ok(Value::Real(v));
                }
            }
            bail!("{column}: no draw within [min, max] in {MAX_REDRAWS} tries")
        }
        Distribution::List { values, weights } => {
            let i = match weights {
                None => rng.random_range(0..values.len()),
                Some(w) => rng.sample(rand::distr::weighted::WeightedIndex::new(w)?),
            };
            values[i].clone()
        }
        Distribution::Grid { values } => values[0].clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn spec(text: &str) -> Spec {
        Spec::parse(text, Path::new("s.toml"), Path::new("/d")).unwrap()
    }

    #[test]
    fn draws_depend_on_seed_parameter_and_id_only() {
        let a = spec(
            "samples = 1000\n[parameters]\n\"plant.m2\" = { uniform = [100.0, 200.0] }\n\"mpc.Nu\" = { uniform = [1, 3] }",
        );
        // The same parameter in a spec with one more parameter before it and more samples.
        let b = spec(
            "samples = 5000\nseed = 1\n[parameters]\n\"plant.b1\" = { normal = [1, 1] }\n\"plant.m2\" = { uniform = [100.0, 200.0] }",
        );
        let (da, db) = (Design::new(&a), Design::new(&b));
        for id in [0, 1, 17, 999] {
            assert_eq!(da.values(id).unwrap()[0], db.values(id).unwrap()[1]);
        }
        // Asked in any order, the same values.
        let forward: Vec<_> = (0..1000).map(|i| da.values(i).unwrap()).collect();
        for i in (0..1000).rev() {
            assert_eq!(da.values(i).unwrap(), forward[i as usize]);
        }
        let other_seed = spec(
            "samples = 1000\nseed = 2\n[parameters]\n\"plant.m2\" = { uniform = [100.0, 200.0] }",
        );
        assert_ne!(
            Design::new(&other_seed).values(0).unwrap()[0],
            forward[0][0]
        );
    }

    #[test]
    fn distributions_have_their_moments_and_supports() {
        let s = spec(
            "samples = 20000\n[parameters]\n\
             \"plant.a\" = { uniform = [1.0, 3.0] }\n\
             \"plant.b\" = { normal = [10.0, 2.0] }\n\
             \"plant.c\" = { normal = [0.0, 1.0], min = 0.0 }\n\
             \"plant.d\" = { uniform = [-2, 2] }\n\
             \"plant.e\" = { list = [\"x\", \"y\"], weights = [3, 1] }",
        );
        let d = Design::new(&s);
        let n = 20000;
        let rows: Vec<Vec<Value>> = (0..n).map(|i| d.values(i).unwrap()).collect();
        let real = |v: &Value| match v {
            Value::Real(x) => *x,
            Value::Integer(i) => *i as f64,
            _ => f64::NAN,
        };
        let col = |j: usize| -> Vec<f64> { rows.iter().map(|r| real(&r[j])).collect() };
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let var = |v: &[f64]| {
            let m = mean(v);
            v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64
        };
        // Uniform(1, 3): mean 2, variance 1/3; standard errors 0.004 and 0.002.
        let a = col(0);
        assert!(a.iter().all(|x| (1.0..3.0).contains(x)));
        assert!((mean(&a) - 2.0).abs() < 0.02 && (var(&a) - 1.0 / 3.0).abs() < 0.01);
        // Normal(10, 2): mean 10 (s.e. 0.014), variance 4 (s.e. 0.04).
        let b = col(1);
        assert!((mean(&b) - 10.0).abs() < 0.06 && (var(&b) - 4.0).abs() < 0.16);
        // Half-normal: mean sqrt(2/π) = 0.7979, all ≥ 0.
        let c = col(2);
        assert!(c.iter().all(|x| *x >= 0.0));
        assert!((mean(&c) - 0.797_884_56).abs() < 0.02);
        // Integers −2..=2 each with probability 1/5 (s.e. 0.0028).
        let dv = col(3);
        for k in -2..=2 {
            let share = dv.iter().filter(|x| **x == k as f64).count() as f64 / n as f64;
            assert!((share - 0.2).abs() < 0.012, "{k}: {share}");
        }
        // Weights 3:1 (s.e. 0.003).
        let xs = rows
            .iter()
            .filter(|r| r[4] == Value::Text("x".into()))
            .count() as f64;
        assert!((xs / n as f64 - 0.75).abs() < 0.012);
    }

    #[test]
    fn grids_form_a_full_factorial_design_cycled_over_the_ids() {
        let s = spec(
            "samples = 12\n[parameters]\n\"plant.a\" = { grid = [1, 2] }\n\
             \"plant.r\" = { uniform = [0.0, 1.0] }\n\"plant.b\" = { grid = [\"x\", \"y\", \"z\"] }",
        );
        let d = Design::new(&s);
        assert_eq!(d.grid_points(), 6);
        let pairs: Vec<(String, String)> = (0..12)
            .map(|i| {
                let v = d.values(i).unwrap();
                (v[0].table_text(), v[2].table_text())
            })
            .collect();
        let expected = [
            ("1", "x"),
            ("1", "y"),
            ("1", "z"),
            ("2", "x"),
            ("2", "y"),
            ("2", "z"),
        ];
        for (i, p) in pairs.iter().enumerate() {
            assert_eq!((p.0.as_str(), p.1.as_str()), expected[i % 6]);
        }
        // The random parameter still differs between repeats of a grid point.
        assert_ne!(d.values(0).unwrap()[1], d.values(6).unwrap()[1]);
    }
}
