//! A refusal's reason as a fixed field: UTF-8, zero-padded, cut on a character boundary.

/// The bytes a reason field holds.
pub const REASON_BYTES: usize = 256;

/// `reason` as a field (cut at 255 bytes, on a character boundary, so that it always
/// ends in a zero).
pub(crate) fn encode(reason: &str) -> [u8; REASON_BYTES] {
    let mut bytes = [0u8; REASON_BYTES];
    let mut end = reason.len().min(REASON_BYTES - 1);
    while !reason.is_char_boundary(end) {
        end -= 1;
    }
    bytes[..end].copy_from_slice(&reason.as_bytes()[..end]);
    bytes
}

/// The reason a field holds: up to its first zero.
pub(crate) fn decode(field: &[u8; REASON_BYTES]) -> &str {
    let end = field.iter().position(|b| *b == 0).unwrap_or(field.len());
    std::str::from_utf8(&field[..end]).unwrap_or("(not UTF-8)")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_reason_is_cut_on_a_character_boundary() {
        let long = "τ".repeat(200); // 400 bytes, 2 each
        let cut = decode(&encode(&long)).to_owned();
        assert_eq!(cut.len(), 254, "the last whole character within 255 bytes");
        assert!(long.starts_with(&cut));
        assert_eq!(decode(&encode("no")), "no");
    }
}
