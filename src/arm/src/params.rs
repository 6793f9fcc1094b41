//! Physical parameters of the arm (paper Table 1) and their validation.

use serde::{Deserialize, Serialize};

use crate::ArmError;

/// Physical parameters of the two-link arm.
///
/// Names follow the paper (Table 1) and the plant FMU's variable table. Units: kg, m,
/// kg·m², m/s², N·m·s/rad. The defaults are Table 1 of the paper with the unit typo
/// fixed (inertia in kg·m², see `docs/paper.md`), `g = 9.81`, no damping and `l2 = 1 m`.
///
/// `l2` does not enter the dynamics (only the centre of mass `lc2` does); it is needed
/// for the tip position and inverse kinematics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmParams {
    /// Mass of link 1 (kg).
    pub m1: f64,
    /// Mass of link 2 (kg).
    pub m2: f64,
    /// Length of link 1, shoulder to elbow (m).
    pub l1: f64,
    /// Distance shoulder → centre of mass of link 1 (m).
    pub lc1: f64,
    /// Distance elbow → centre of mass of link 2 (m).
    pub lc2: f64,
    /// Moment of inertia of link 1 about its centre of mass (kg·m²).
    #[serde(rename = "I1")]
    pub i1: f64,
    /// Moment of inertia of link 2 about its centre of mass (kg·m²).
    #[serde(rename = "I2")]
    pub i2: f64,
    /// Gravitational acceleration, acting along −y (m/s²).
    pub g: f64,
    /// Viscous damping of joint 1 (N·m·s/rad).
    pub b1: f64,
    /// Viscous damping of joint 2 (N·m·s/rad).
    pub b2: f64,
    /// Length of link 2, elbow to tip (m); kinematics only.
    pub l2: f64,
}

impl Default for ArmParams {
    /// Table 1 of the paper: m1 = 50, m2 = 150, l1 = 1, lc1 = 0.5, lc2 = 0.8, I1 = 5,
    /// I2 = 50, plus g = 9.81, b1 = b2 = 0, l2 = 1.
    fn default() -> Self {
        Self {
            m1: 50.0,
            m2: 150.0,
            l1: 1.0,
            lc1: 0.5,
            lc2: 0.8,
            i1: 5.0,
            i2: 50.0,
            g: 9.81,
            b1: 0.0,
            b2: 0.0,
            l2: 1.0,
        }
    }
}

fn require(
    ok: bool,
    name: &'static str,
    value: f64,
    requirement: &'static str,
) -> Result<(), ArmError> {
    if ok {
        Ok(())
    } else {
        Err(ArmError::InvalidParameter {
            name,
            value,
            requirement,
        })
    }
}

impl ArmParams {
    /// Checks that the parameters describe a physical arm.
    ///
    /// These conditions make the mass matrix M(q) symmetric positive definite for every
    /// q (kinetic energy ½·q̇ᵀMq̇ vanishes only at q̇ = 0 when m1·lc1² > 0 and
    /// m2·lc2² > 0), so [`ArmParams::acceleration`] is always well defined.
    /// The first violated condition is reported, in the order: masses, inertias,
    /// lengths, centre-of-mass positions, g, damping.
    ///
    /// # Errors
    /// [`ArmError::InvalidParameter`] naming the parameter when a mass or length is
    /// not finite and > 0, an inertia is not finite and ≥ 0, `lc1 > l1`, `lc2 > l2`,
    /// `g` is not finite, or a damping coefficient is not finite and ≥ 0.
    ///
    /// ```
    /// use twolink_arm::{ArmError, ArmParams};
    /// assert!(ArmParams::default().validate().is_ok());
    /// let bad = ArmParams { lc2: 1.2, ..ArmParams::default() };
    /// assert!(matches!(bad.validate(), Err(ArmError::InvalidParameter { name: "lc2", .. })));
    /// ```
    pub fn validate(&self) -> Result<(), ArmError> {
        const POS: &str = "must be finite and > 0";
        const NONNEG: &str = "must be finite and >= 0";
        for (name, v) in [("m1", self.m1), ("m2", self.m2)] {
            require(v.is_finite() && v > 0.0, name, v, POS)?;
        }
        for (name, v) in [("I1", self.i1), ("I2", self.i2)] {
            require(v.is_finite() && v >= 0.0, name, v, NONNEG)?;
        }
        for (name, v) in [
            ("l1", self.l1),
            ("lc1", self.lc1),
            ("lc2", self.lc2),
            ("l2", self.l2),
        ] {
            require(v.is_finite() && v > 0.0, name, v, POS)?;
        }
        require(
            self.lc1 <= self.l1,
            "lc1",
            self.lc1,
            "must be <= l1 (centre of mass on link 1)",
        )?;
        require(
            self.lc2 <= self.l2,
            "lc2",
            self.lc2,
            "must be <= l2 (centre of mass on link 2)",
        )?;
        require(self.g.is_finite(), "g", self.g, "must be finite")?;
        for (name, v) in [("b1", self.b1), ("b2", self.b2)] {
            require(v.is_finite() && v >= 0.0, name, v, NONNEG)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rejected(p: ArmParams) -> (&'static str, f64) {
        match p.validate() {
            Err(ArmError::InvalidParameter { name, value, .. }) => (name, value),
            other => panic!("expected InvalidParameter, got {other:?}"),
        }
    }

    #[test]
    fn defaults_are_table_1_and_valid() {
        let p = ArmParams::default();
        assert_eq!(
            [p.m1, p.m2, p.l1, p.lc1, p.lc2, p.i1, p.i2, p.g, p.b1, p.b2, p.l2],
            [50.0, 150.0, 1.0, 0.5, 0.8, 5.0, 50.0, 9.81, 0.0, 0.0, 1.0]
        );
        assert_eq!(p.validate(), Ok(()));
    }

    #[test]
    fn each_violation_names_the_parameter_and_value() {
        let d = ArmParams::default();
        let cases: Vec<(ArmParams, &str, f64)> = vec![
            (ArmParams { m1: 0.0, ..d }, "m1", 0.0),
            (ArmParams { m2: -1.0, ..d }, "m2", -1.0),
            (ArmParams { i1: -0.5, ..d }, "I1", -0.5),
            (
                ArmParams {
                    i2: f64::INFINITY,
                    ..d
                },
                "I2",
                f64::INFINITY,
            ),
            (ArmParams { l1: 0.0, ..d }, "l1", 0.0),
            (ArmParams { lc1: -0.1, ..d }, "lc1", -0.1),
            (ArmParams { lc1: 1.5, ..d }, "lc1", 1.5),
            (ArmParams { lc2: 1.01, ..d }, "lc2", 1.01),
            (ArmParams { l2: 0.7, ..d }, "lc2", 0.8),
            (
                ArmParams {
                    g: f64::NEG_INFINITY,
                    ..d
                },
                "g",
                f64::NEG_INFINITY,
            ),
            (ArmParams { b1: -2.0, ..d }, "b1", -2.0),
            (
                ArmParams {
                    b2: f64::INFINITY,
                    ..d
                },
                "b2",
                f64::INFINITY,
            ),
        ];
        for (p, name, value) in cases {
            assert_eq!(rejected(p), (name, value), "case {name} = {value}");
        }
        let (name, value) = rejected(ArmParams { m1: f64::NAN, ..d });
        assert_eq!(name, "m1");
        assert!(value.is_nan());
    }

    #[test]
    fn zero_inertia_and_lc_equal_to_length_are_admissible() {
        // Point masses at the link ends are a legitimate idealisation.
        let p = ArmParams {
            i1: 0.0,
            i2: 0.0,
            lc1: 1.0,
            lc2: 1.0,
            g: -9.81,
            ..ArmParams::default()
        };
        assert_eq!(p.validate(), Ok(()));
    }

    #[test]
    fn error_message_is_readable() {
        let e = ArmParams {
            m2: -3.0,
            ..ArmParams::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid parameter m2 = -3: must be finite and > 0"
        );
    }
}
