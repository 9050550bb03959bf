//! Lossless serde encoding of `f64` values, used for every float that goes
//! into a checkpoint.
//!
//! A resumed run must end with bit-for-bit the result of an uninterrupted
//! one, so the checkpointed state must round-trip exactly. serde_json writes
//! floats with the shortest round-trip digits, but its default parser (without
//! the `float_roundtrip` feature, which this workspace enables but a crate
//! reusing this one need not) is not correctly rounded: about one random `f64`
//! in ten in `[0, 1)` comes back one ulp off. It also writes non-finite values as `null`, which it cannot read
//! back into an `f64`. This codec therefore writes each float as a JSON
//! *string* holding Rust's shortest round-trip representation (`"0.25"`,
//! `"0.11954258300911547"`, `"1e-7"`, `"inf"`, `"-inf"`, `"NaN"`), which Rust's
//! correctly rounded `str::parse` reads back exactly. On input a plain JSON
//! number is also accepted (convenient for hand-written files), with whatever
//! rounding the JSON parser applies. NaN payloads are not preserved (the
//! optimisers never store NaN).
//!
//! Use it as `#[serde(with = "crate::optimize::exact")]` on fields of type
//! `f64`, `Vec<_>`, `Option<_>` or `[_; N]` of those, nested freely.

use serde::de::{self, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// A type whose floats are encoded exactly by this module.
pub(crate) trait Exact: Sized {
    /// Serialises `self` with floats as exact strings.
    fn ser<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error>;
    /// Deserialises what [`Exact::ser`] wrote.
    fn de<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error>;
}

/// `serialize` half of `#[serde(with = "exact")]`.
pub(crate) fn serialize<T: Exact, S: Serializer>(value: &T, s: S) -> Result<S::Ok, S::Error> {
    value.ser(s)
}

/// `deserialize` half of `#[serde(with = "exact")]`.
pub(crate) fn deserialize<'de, T: Exact, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
    T::de(d)
}

struct Ser<'a, T>(&'a T);

impl<T: Exact> Serialize for Ser<'_, T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.ser(s)
    }
}

struct De<T>(T);

impl<'de, T: Exact> Deserialize<'de> for De<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        T::de(d).map(De)
    }
}

struct F64Visitor;

impl Visitor<'_> for F64Visitor {
    type Value = f64;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a float written as a string (\"0.25\", \"inf\") or a number")
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<f64, E> {
        v.parse::<f64>()
            .map_err(|_| E::invalid_value(de::Unexpected::Str(v), &self))
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
        Ok(v)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
        Ok(v as f64)
    }
}

impl Exact for f64 {
    fn ser<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        // `{:?}` is the shortest representation that parses back to the same
        // value ("0.1", "1e-7", "inf", "-0.0").
        s.serialize_str(&format!("{self:?}"))
    }

    fn de<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(F64Visitor)
    }
}

impl<T: Exact> Exact for Vec<T> {
    fn ser<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter().map(Ser))
    }

    fn de<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<De<T>>::deserialize(d)?;
        Ok(v.into_iter().map(|x| x.0).collect())
    }
}

impl<T: Exact> Exact for Option<T> {
    fn ser<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Some(v) => s.serialize_some(&Ser(v)),
            None => s.serialize_none(),
        }
    }

    fn de<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Option::<De<T>>::deserialize(d)?.map(|x| x.0))
    }
}

impl<T: Exact, const N: usize> Exact for [T; N] {
    fn ser<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter().map(Ser))
    }

    fn de<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<T>::de(d)?;
        let len = v.len();
        v.try_into()
            .map_err(|_| de::Error::invalid_length(len, &format!("{N} floats").as_str()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Holder {
        #[serde(with = "super")]
        x: f64,
        #[serde(with = "super")]
        v: Vec<f64>,
        #[serde(with = "super")]
        vv: Vec<Vec<f64>>,
        #[serde(with = "super")]
        o: Option<f64>,
        #[serde(with = "super")]
        a: [f64; 3],
    }

    fn round_trip(x: f64) -> f64 {
        let h = Holder {
            x,
            v: vec![x],
            vv: vec![vec![x, -x]],
            o: Some(x),
            a: [x, 0.5, x],
        };
        let s = serde_json::to_string(&h).unwrap();
        let back: Holder = serde_json::from_str(&s).unwrap();
        if x.is_nan() {
            return back.x;
        }
        for y in [
            back.v[0],
            back.vv[0][0],
            -back.vv[0][1],
            back.o.unwrap(),
            back.a[0],
        ] {
            assert_eq!(y.to_bits(), back.x.to_bits());
        }
        back.x
    }

    /// The reason this module exists: many uniform `[0, 1)` values do not
    /// survive serde_json's default number parsing. Our encoding keeps all.
    #[test]
    fn uniform_values_round_trip_bit_for_bit() {
        let mut z = 0x1234_5678_u64;
        for _ in 0..200_000 {
            z = crate::optimize::random::splitmix64(z);
            let x = (z >> 11) as f64 / (1u64 << 53) as f64;
            assert_eq!(round_trip(x).to_bits(), x.to_bits(), "{x:?}");
        }
    }

    #[test]
    fn special_values_round_trip() {
        for x in [
            0.0,
            -0.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            f64::MIN_POSITIVE / 3.0,
            5e-324,
            f64::MAX,
            f64::MIN,
            f64::EPSILON,
            1e-7,
            1e22,
            1e23,
            0.1 + 0.2,
        ] {
            assert_eq!(round_trip(x).to_bits(), x.to_bits(), "{x:?}");
        }
        assert!(round_trip(f64::NAN).is_nan());
    }

    #[test]
    fn numbers_are_accepted_on_input() {
        let h: Holder =
            serde_json::from_str(r#"{"x":1,"v":[0.5,"2"],"vv":[],"o":null,"a":[1,2.5,"-inf"]}"#)
                .unwrap();
        assert_eq!(h.x, 1.0);
        assert_eq!(h.v, vec![0.5, 2.0]);
        assert_eq!(h.o, None);
        assert_eq!(h.a[2], f64::NEG_INFINITY);
        assert!(
            serde_json::from_str::<Holder>(r#"{"x":"abc","v":[],"vv":[],"o":null,"a":[1,2,3]}"#)
                .is_err()
        );
        assert!(
            serde_json::from_str::<Holder>(r#"{"x":1,"v":[],"vv":[],"o":null,"a":[1,2]}"#).is_err()
        );
    }

    proptest! {
        #[test]
        fn any_bit_pattern_round_trips(bits in any::<u64>()) {
            let x = f64::from_bits(bits);
            let y = round_trip(x);
            if x.is_nan() {
                prop_assert!(y.is_nan());
            } else {
                prop_assert_eq!(y.to_bits(), bits);
            }
        }
    }
}
