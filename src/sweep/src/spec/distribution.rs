//! How a parameter is drawn (uniform, normal, list, grid), read from TOML and checked:
//! a truncated normal keeps a usable share of its mass, the grids stay within
//! [`MAX_GRID_POINTS`].

use super::values::{as_real, values_of, Value};
use super::MAX_GRID_POINTS;
use anyhow::{bail, Context, Result};
use std::path::Path;

/// How a parameter is drawn for each sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Distribution {
    /// Uniform on [low, high) (reals) …
    Uniform { low: f64, high: f64 },
    /// … or on the integers low..=high (both bounds written as integers).
    UniformInteger { low: i64, high: i64 },
    /// Normal(mean, std), redrawn until within [min, max] when given.
    Normal {
        mean: f64,
        std: f64,
        min: Option<f64>,
        max: Option<f64>,
    },
    /// One of the values at random (weights optional, default equal).
    List {
        values: Vec<Value>,
        weights: Option<Vec<f64>>,
    },
    /// Every value in turn: all grid parameters form a full factorial design.
    Grid { values: Vec<Value> },
}

/// A parameter the sweep varies: `instance.name` and its distribution.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub instance: String,
    pub name: String,
    pub distribution: Distribution,
}

impl Parameter {
    /// `instance.name`, the table's column.
    pub fn column(&self) -> String {
        format!("{}.{}", self.instance, self.name)
    }
}

const DISTRIBUTIONS: &str = "{ uniform = [low, high] }, { normal = [mean, std] } (min, max optional), \
     { list = [values] } (weights optional) or { grid = [values] } / { grid = { from, to, points } }";

pub(super) fn distribution_of(key: &str, v: &toml::Value, dir: &Path) -> Result<Distribution> {
    let t = v
        .as_table()
        .with_context(|| format!("{key}: expected {DISTRIBUTIONS}"))?;
    let kinds: Vec<&str> = ["uniform", "normal", "list", "grid"]
        .into_iter()
        .filter(|k| t.contains_key(*k))
        .collect();
    let [kind] = kinds.as_slice() else {
        bail!("{key}: expected exactly one of uniform, normal, list, grid: {DISTRIBUTIONS}");
    };
    let allowed: &[&str] = match *kind {
        "normal" => &["normal", "min", "max"],
        "list" => &["list", "weights"],
        other => std::slice::from_ref(match other {
            "uniform" => &"uniform",
            _ => &"grid",
        }),
    };
    if let Some(extra) = t.keys().find(|k| !allowed.contains(&k.as_str())) {
        bail!(
            "{key}: unknown key `{extra}` for a {kind} distribution (allowed: {})",
            allowed.join(", ")
        );
    }
    let pair = |name: &str| -> Result<(toml::Value, toml::Value)> {
        match t[name].as_array().map(Vec::as_slice) {
            Some([a, b]) => Ok((a.clone(), b.clone())),
            _ => bail!("{key}: {name} = [a, b] (two numbers)"),
        }
    };
    let real = |v: &toml::Value, what: &str| -> Result<f64> {
        as_real(v)
            .filter(|x| x.is_finite())
            .with_context(|| format!("{key}: {what} must be a finite number"))
    };
    Ok(match *kind {
        "uniform" => match pair("uniform")? {
            (toml::Value::Integer(low), toml::Value::Integer(high)) => {
                if low > high {
                    bail!("{key}: uniform = [{low}, {high}]: low must be at most high");
                }
                Distribution::UniformInteger { low, high }
            }
            (a, b) => {
                let (low, high) = (real(&a, "low")?, real(&b, "high")?);
                if low >= high {
                    bail!(
                        "{key}: uniform = [{}, {}]: low must be below high",
                        twolink_files::short(low),
                        twolink_files::short(high)
                    );
                }
                Distribution::Uniform { low, high }
            }
        },
        "normal" => {
            let (a, b) = pair("normal")?;
            let (mean, std) = (real(&a, "mean")?, real(&b, "std")?);
            if std < 0.0 {
                bail!(
                    "{key}: normal std {} must be ≥ 0",
                    twolink_files::short(std)
                );
            }
            let bound = |name: &str| t.get(name).map(|v| real(v, name)).transpose();
            let (min, max) = (bound("min")?, bound("max")?);
            if let (Some(lo), Some(hi)) = (min, max) {
                if lo > hi {
                    bail!("{key}: min must be at most max");
                }
            }
            // Redrawing needs a reasonable chance to land inside: ≥ 1e-4 of the mass.
            let inside = normal_mass(mean, std, min, max);
            if inside < 1e-4 {
                bail!(
                    "{key}: only {} of normal({}, {}) lies within [min, max]; widen the bounds",
                    twolink_files::short(inside),
                    twolink_files::short(mean),
                    twolink_files::short(std)
                );
            }
            Distribution::Normal {
                mean,
                std,
                min,
                max,
            }
        }
        "list" => {
            let values = values_of(&format!("{key}: list"), &t["list"], dir)?;
            let weights = match t.get("weights") {
                None => None,
                Some(w) => {
                    let w: Vec<f64> = w
                        .as_array()
                        .context("weights: expected a list of numbers")?
                        .iter()
                        .map(|x| real(x, "each weight"))
                        .collect::<Result<_>>()?;
                    if w.len() != values.len() {
                        bail!("{key}: {} weights for {} values", w.len(), values.len());
                    }
                    if w.iter().any(|x| *x < 0.0) || w.iter().sum::<f64>() <= 0.0 {
                        bail!("{key}: weights must be ≥ 0 with a positive sum");
                    }
                    Some(w)
                }
            };
            Distribution::List { values, weights }
        }
        _ => {
            let values = match &t["grid"] {
                toml::Value::Table(g) => {
                    for k in g.keys() {
                        if !["from", "to", "points"].contains(&k.as_str()) {
                            bail!("{key}: grid = {{ from, to, points }}: unknown key `{k}`");
                        }
                    }
                    let get = |name: &str| {
                        g.get(name)
                            .with_context(|| format!("{key}: grid needs `{name}`"))
                    };
                    let (from, to) = (real(get("from")?, "from")?, real(get("to")?, "to")?);
                    let points = match get("points")? {
                        toml::Value::Integer(n) if *n >= 2 && (*n as u64) <= MAX_GRID_POINTS => {
                            *n as usize
                        }
                        _ => {
                            bail!("{key}: grid points must be an integer in 2..={MAX_GRID_POINTS}")
                        }
                    };
                    // Each point from its index (no accumulated rounding); the ends exact.
                    (0..points)
                        .map(|i| {
                            let v = if i + 1 == points {
                                to
                            } else {
                                from + (to - from) * (i as f64 / (points - 1) as f64)
                            };
                            Value::Real(v)
                        })
                        .collect()
                }
                other => values_of(&format!("{key}: grid"), other, dir)?,
            };
            Distribution::Grid { values }
        }
    })
}

pub(super) fn grid_points(parameters: &[Parameter]) -> Result<u64> {
    let mut points: u64 = 1;
    for p in parameters {
        if let Distribution::Grid { values } = &p.distribution {
            points = points
                .checked_mul(values.len() as u64)
                .filter(|n| *n <= MAX_GRID_POINTS)
                .with_context(|| {
                    format!("the grids have more than {MAX_GRID_POINTS} points together")
                })?;
        }
    }
    Ok(points)
}

/// P(min ≤ X ≤ max) for X ~ normal(mean, std) (std 0: 1 or 0).
fn normal_mass(mean: f64, std: f64, min: Option<f64>, max: Option<f64>) -> f64 {
    let cdf = |x: f64| {
        if std == 0.0 {
            if x >= mean {
                1.0
            } else {
                0.0
            }
        } else {
            0.5 * erfc(-(x - mean) / (std * std::f64::consts::SQRT_2))
        }
    };
    let hi = max.map_or(1.0, cdf);
    let lo = min.map_or(0.0, cdf);
    hi - lo
}

/// The complementary error function to ~1e-7 (Numerical Recipes' erfcc: Chebyshev fit),
/// enough to tell whether a truncation leaves a usable share of the mass.
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erfc_matches_known_values() {
        // erfc(0) = 1, erfc(1) = 0.157299207, erfc(−1) = 1.842700793, erfc(2) = 0.004677735.
        for (x, v) in [
            (0.0, 1.0),
            (1.0, 0.157_299_207),
            (-1.0, 1.842_700_793),
            (2.0, 0.004_677_735),
        ] {
            assert!((erfc(x) - v).abs() < 2e-7, "erfc({x}) = {}", erfc(x));
        }
        assert!((normal_mass(0.0, 1.0, Some(-1.0), Some(1.0)) - 0.682_689_49).abs() < 1e-6);
    }
}
