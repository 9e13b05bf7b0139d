//! Serde helpers for whole-number budgets written the way researchers write them:
//! `100000`, `1e5`, `5e5`, `500_000` (YAML 1.2 reads `5e5` as a float and `500_000` as a string).

use serde::de::{self, Deserializer, Visitor};
use std::fmt;

/// Largest whole number an f64 represents exactly.
const MAX_EXACT: f64 = 9_007_199_254_740_992.0;

pub(crate) struct CountVisitor;

fn from_f64<E: de::Error>(v: f64) -> Result<u64, E> {
    if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= MAX_EXACT {
        Ok(v as u64)
    } else {
        Err(E::custom(format!(
            "expected a non-negative whole number (like 500000, 5e5 or 500_000), got {v}"
        )))
    }
}

impl Visitor<'_> for CountVisitor {
    type Value = u64;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a non-negative whole number (like 500000, 5e5 or 500_000)")
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<u64, E> {
        Ok(v)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<u64, E> {
        u64::try_from(v).map_err(|_| E::custom(format!("expected a non-negative number, got {v}")))
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<u64, E> {
        from_f64(v)
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<u64, E> {
        let cleaned: String = v.trim().chars().filter(|&c| c != '_').collect();
        if let Ok(n) = cleaned.parse::<u64>() {
            return Ok(n);
        }
        match cleaned.parse::<f64>() {
            Ok(f) => from_f64(f),
            Err(_) => Err(E::custom(format!(
                "expected a non-negative whole number (like 500000, 5e5 or 500_000), got `{v}`"
            ))),
        }
    }
}

/// `#[serde(deserialize_with = "count::u64")]`
pub fn u64<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
    d.deserialize_any(CountVisitor)
}

/// `#[serde(deserialize_with = "count::usize")]`
pub fn usize<'de, D: Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
    let v = d.deserialize_any(CountVisitor)?;
    ::core::primitive::usize::try_from(v)
        .map_err(|_| de::Error::custom(format!("{v} is too large for this machine")))
}

/// `#[serde(deserialize_with = "count::opt_u64")]` (with `default`): `null` or a count.
pub fn opt_u64<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u64>, D::Error> {
    struct OptVisitor;
    impl<'de> Visitor<'de> for OptVisitor {
        type Value = Option<u64>;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("null or a non-negative whole number")
        }
        fn visit_none<E: de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }
        fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }
        fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
            u64(d).map(Some)
        }
        fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
            Ok(Some(v))
        }
        fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
            CountVisitor.visit_i64(v).map(Some)
        }
        fn visit_f64<E: de::Error>(self, v: f64) -> Result<Self::Value, E> {
            from_f64(v).map(Some)
        }
        fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
            CountVisitor.visit_str(v).map(Some)
        }
    }
    d.deserialize_any(OptVisitor)
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct T {
        #[serde(deserialize_with = "super::u64")]
        n: u64,
    }

    fn parse(s: &str) -> Result<u64, String> {
        serde_norway::from_str::<T>(s)
            .map(|t| t.n)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn accepts_research_notation() {
        assert_eq!(parse("n: 500000").unwrap(), 500_000);
        assert_eq!(parse("n: 5e5").unwrap(), 500_000);
        assert_eq!(parse("n: 1.5e3").unwrap(), 1500);
        assert_eq!(parse("n: 500_000").unwrap(), 500_000);
        assert_eq!(parse("n: '1e5'").unwrap(), 100_000);
        assert_eq!(parse("n: 0").unwrap(), 0);
    }

    #[test]
    fn rejects_fractions_negatives_and_words() {
        for bad in [
            "n: 2.5", "n: -3", "n: 1e-3", "n: lots", "n: .inf", "n: 1e300",
        ] {
            let e = parse(bad).unwrap_err();
            assert!(
                e.contains("whole number") || e.contains("non-negative"),
                "{bad}: {e}"
            );
        }
    }
}
