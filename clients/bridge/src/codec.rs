//! The messages on the network: each iceoryx2 payload in postcard (serde's compact
//! binary encoding: little-endian, variable-length integers, f64 bit for bit), so a
//! NaN crosses as a NaN and a peer of another architecture reads the same values.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// A payload from the network that is not its service's message.
#[derive(Debug, thiserror::Error)]
#[error("a {what} that does not decode: {reason}")]
pub struct Malformed {
    pub what: &'static str,
    pub reason: String,
}

pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    // The messages are fixed-size structs of numbers: nothing in them can fail to encode.
    postcard::to_stdvec(message).unwrap_or_default()
}

/// `bytes` as one `T`, and nothing after it.
pub fn decode<T: DeserializeOwned>(bytes: &[u8], what: &'static str) -> Result<T, Malformed> {
    let malformed = |reason: String| Malformed { what, reason };
    let (message, rest) = postcard::take_from_bytes(bytes).map_err(|e| malformed(e.to_string()))?;
    if !rest.is_empty() {
        return Err(malformed(format!("{} bytes after the message", rest.len())));
    }
    Ok(message)
}

#[cfg(test)]
mod tests {
    use rally_ipc::messages::{PolicyAnswer, TargetRequest, Telemetry};

    use super::*;

    #[test]
    fn a_message_crosses_bit_for_bit_and_a_cut_or_padded_one_is_refused() {
        let answer = PolicyAnswer::rejected(7, "σ must be positive");
        let bytes = encode(&answer);
        let back: PolicyAnswer = decode(&bytes, "policy answer").unwrap();
        assert_eq!(back, answer);
        assert!(decode::<PolicyAnswer>(&bytes[..bytes.len() - 1], "policy answer").is_err());
        let mut longer = bytes.clone();
        longer.push(0);
        let error = decode::<PolicyAnswer>(&longer, "policy answer").unwrap_err();
        assert!(error.to_string().contains("1 bytes after"), "{error}");
        let request = TargetRequest {
            target: [f64::NAN, -0.0],
        };
        let back: TargetRequest = decode(&encode(&request), "target").unwrap();
        assert!(back.target[0].is_nan() && back.target[1].to_bits() == (-0.0f64).to_bits());
        assert!(decode::<Telemetry>(&[1, 2, 3], "telemetry").is_err());
    }
}
