//! Physical dimensions and the units that may be written after a number.
//!
//! Inside, everything is SI and angles are radians (dimensionless), so a
//! rotational stiffness in `N*m/rad` has the dimension of a torque. Units exist
//! only at the text boundary: `20 deg` is read as 0.349 rad.

use std::fmt;

/// Exponents of mass, length and time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Dims {
    /// kg exponent.
    pub mass: i8,
    /// m exponent.
    pub length: i8,
    /// s exponent.
    pub time: i8,
}

impl Dims {
    /// Dimensionless (numbers, angles).
    pub const NONE: Dims = Dims { mass: 0, length: 0, time: 0 };
    /// kg.
    pub const MASS: Dims = Dims { mass: 1, length: 0, time: 0 };
    /// m.
    pub const LENGTH: Dims = Dims { mass: 0, length: 1, time: 0 };
    /// s.
    pub const TIME: Dims = Dims { mass: 0, length: 0, time: 1 };
    /// 1/s (angular velocity, rates).
    pub const RATE: Dims = Dims { mass: 0, length: 0, time: -1 };
    /// m/s.
    pub const VELOCITY: Dims = Dims { mass: 0, length: 1, time: -1 };
    /// m/s².
    pub const ACCELERATION: Dims = Dims { mass: 0, length: 1, time: -2 };
    /// N.
    pub const FORCE: Dims = Dims { mass: 1, length: 1, time: -2 };
    /// N·m (also J).
    pub const TORQUE: Dims = Dims { mass: 1, length: 2, time: -2 };
    /// kg·m².
    pub const INERTIA: Dims = Dims { mass: 1, length: 2, time: 0 };

    /// Product of two quantities' dimensions.
    ///
    /// Exponents saturate at ±127 instead of overflowing (`m^100*m^100` is
    /// reachable from model text and must not panic); no physical quantity
    /// comes near, and a saturated exponent never equals one the checker
    /// expects, so such a unit is still reported as wrong.
    pub fn mul(self, o: Dims) -> Dims {
        Dims {
            mass: self.mass.saturating_add(o.mass),
            length: self.length.saturating_add(o.length),
            time: self.time.saturating_add(o.time),
        }
    }

    /// Quotient (saturating like [`Dims::mul`]).
    pub fn div(self, o: Dims) -> Dims {
        Dims {
            mass: self.mass.saturating_sub(o.mass),
            length: self.length.saturating_sub(o.length),
            time: self.time.saturating_sub(o.time),
        }
    }

    /// Integer power.
    pub fn powi(self, n: i32) -> Option<Dims> {
        let f = |x: i8| i8::try_from(i32::from(x).checked_mul(n)?).ok();
        Some(Dims { mass: f(self.mass)?, length: f(self.length)?, time: f(self.time)? })
    }

    /// Rational power `1/n` (square root is `n = 2`), if the exponents divide.
    pub fn root(self, n: i8) -> Option<Dims> {
        if self.mass % n != 0 || self.length % n != 0 || self.time % n != 0 {
            return None;
        }
        Some(Dims { mass: self.mass / n, length: self.length / n, time: self.time / n })
    }

    /// Whether dimensionless.
    pub fn is_none(self) -> bool {
        self == Dims::NONE
    }
}

impl fmt::Display for Dims {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Common derived units read better than base units.
        let named = [
            (Dims::FORCE, "N"),
            (Dims::TORQUE, "N*m"),
            (Dims::TORQUE.mul(Dims::TIME), "N*m*s"),
            (Dims::FORCE.div(Dims::LENGTH), "N/m"),
            (Dims::FORCE.mul(Dims::TIME).div(Dims::LENGTH), "N*s/m"),
        ];
        if let Some((_, n)) = named.iter().find(|(d, _)| d == self) {
            return f.write_str(n);
        }
        if self.is_none() {
            return f.write_str("1 (dimensionless)");
        }
        let mut num = Vec::new();
        let mut den = Vec::new();
        // Widened: `-e` of an exponent of -128 does not fit in an i8.
        for (e, s) in [(i16::from(self.mass), "kg"), (i16::from(self.length), "m"), (i16::from(self.time), "s")] {
            let part = |e: i16| if e == 1 { s.to_string() } else { format!("{s}^{e}") };
            if e > 0 {
                num.push(part(e));
            } else if e < 0 {
                den.push(part(-e));
            }
        }
        let num = if num.is_empty() { "1".to_string() } else { num.join("*") };
        if den.is_empty() { write!(f, "{num}") } else { write!(f, "{num}/{}", den.join("/")) }
    }
}

/// The SI factor and dimensions of one unit atom, or `None` if unknown.
pub fn unit_atom(atom: &str) -> Option<(f64, Dims)> {
    use std::f64::consts::PI;
    let d = |mass, length, time| Dims { mass, length, time };
    Some(match atom {
        "1" => (1.0, Dims::NONE),
        "kg" => (1.0, Dims::MASS),
        "g" => (1e-3, Dims::MASS),
        "m" => (1.0, Dims::LENGTH),
        "cm" => (1e-2, Dims::LENGTH),
        "mm" => (1e-3, Dims::LENGTH),
        "km" => (1e3, Dims::LENGTH),
        "s" => (1.0, Dims::TIME),
        "ms" => (1e-3, Dims::TIME),
        "min" => (60.0, Dims::TIME),
        "Hz" => (1.0, Dims::RATE),
        "N" => (1.0, Dims::FORCE),
        "J" => (1.0, Dims::TORQUE),
        "W" => (1.0, d(1, 2, -3)),
        "rad" => (1.0, Dims::NONE),
        "deg" => (PI / 180.0, Dims::NONE),
        "rev" => (2.0 * PI, Dims::NONE),
        _ => return None,
    })
}

/// SI factor and dimensions of a product of unit atoms with powers.
pub fn unit_value(factors: &[(String, i32)]) -> Result<(f64, Dims), String> {
    let mut scale = 1.0;
    let mut dims = Dims::NONE;
    for (atom, pow) in factors {
        let (s, d) = unit_atom(atom).ok_or_else(|| format!("unknown unit `{atom}`"))?;
        let d = d.powi(*pow).ok_or_else(|| "unit exponent too large".to_string())?;
        scale *= s.powi(*pow);
        dims = dims.mul(d);
    }
    Ok((scale, dims))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_units() {
        let f = |v: &[(&str, i32)]| unit_value(&v.iter().map(|(a, p)| (a.to_string(), *p)).collect::<Vec<_>>()).unwrap();
        assert_eq!(f(&[("N", 1), ("m", 1), ("rad", -1)]), (1.0, Dims::TORQUE));
        let (s, d) = f(&[("kg", 1), ("cm", 2)]);
        assert!((s - 1e-4).abs() < 1e-18);
        assert_eq!(d, Dims::INERTIA);
        assert_eq!(f(&[("deg", 1)]).0, std::f64::consts::PI / 180.0);
        assert_eq!(Dims::TORQUE.to_string(), "N*m");
        assert_eq!(Dims::ACCELERATION.to_string(), "m/s^2");
        assert_eq!(Dims::INERTIA.to_string(), "kg*m^2");
    }
}
