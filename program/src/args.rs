//! Argument parsers the commands share.

/// `N` finite numbers separated by commas ("1.5,-0.2") as one argument: a clap
/// `value_parser`, so a wrong count, a non-number or a non-finite value is a usage error
/// that names the argument.
pub fn finite_numbers<const N: usize>(text: &str) -> Result<[f64; N], String> {
    let values = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|e| format!("{:?} is not a number: {e}", v.trim()))
        })
        .collect::<Result<Vec<f64>, _>>()?;
    let count = values.len();
    let numbers: [f64; N] = values
        .try_into()
        .map_err(|_| format!("want {N} numbers separated by commas, got {count}"))?;
    if numbers.iter().any(|v| !v.is_finite()) {
        return Err(format!("want finite numbers, got {text}"));
    }
    Ok(numbers)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_and_finiteness_are_checked() {
        assert_eq!(finite_numbers::<2>("1.5,-0.25"), Ok([1.5, -0.25]));
        assert_eq!(finite_numbers::<3>(" 0.5, 0 ,0"), Ok([0.5, 0.0, 0.0]));
        assert!(finite_numbers::<2>("1").unwrap_err().contains("want 2"));
        assert!(finite_numbers::<2>("1,x").unwrap_err().contains("\"x\""));
        assert!(finite_numbers::<2>("1,nan").unwrap_err().contains("finite"));
    }
}
