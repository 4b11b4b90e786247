//! JSON has no NaN: serde_json writes it as null, and cannot read null back into an
//! f64. The fields of a message that may hold "not measured" (NaN) go through these, so
//! a recording reads back what was written.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// An f64 that may be NaN, as a number or null.
pub(crate) mod scalar {
    use super::*;

    pub(crate) fn serialize<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
        value.is_finite().then_some(*value).serialize(serializer)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
    }
}

/// An array of f64 that may hold NaN, as numbers or nulls.
pub(crate) mod array {
    use super::*;

    pub(crate) fn serialize<S: Serializer, const N: usize>(
        values: &[f64; N],
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        let values: Vec<Option<f64>> = values.iter().map(|v| v.is_finite().then_some(*v)).collect();
        values.serialize(serializer)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        deserializer: D,
    ) -> Result<[f64; N], D::Error> {
        let values = Vec::<Option<f64>>::deserialize(deserializer)?;
        let count = values.len();
        let values: Vec<f64> = values.into_iter().map(|v| v.unwrap_or(f64::NAN)).collect();
        values
            .try_into()
            .map_err(|_| serde::de::Error::invalid_length(count, &format!("{N} numbers").as_str()))
    }
}
