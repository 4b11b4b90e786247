//! Normalised Gaussian basis functions over a phase z ∈ [0, 1] (thesis ch. 2.3.2):
//! bᵢ(z) = exp(−(z − cᵢ)²/(2h)), φᵢ = bᵢ/Σⱼbⱼ, the centres uniform on [−2h, 1 + 2h].

use serde::{Deserialize, Serialize};

/// Normalised Gaussian basis functions over the phase z ∈ [0, 1], evenly centred, of one
/// width (eq. 2.28).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussianBasis {
    centres: Vec<f64>,
    /// h: the variance of each Gaussian, in phase².
    h: f64,
}

/// φ(z) and its first two derivatives with respect to z.
#[derive(Clone, Debug, PartialEq)]
pub struct BasisValues {
    /// φ(z).
    pub phi: Vec<f64>,
    /// dφ/dz.
    pub dphi: Vec<f64>,
    /// d²φ/dz².
    pub ddphi: Vec<f64>,
}

impl BasisValues {
    /// Room for `count` basis functions' values.
    pub fn new(count: usize) -> Self {
        Self {
            phi: vec![0.0; count],
            dphi: vec![0.0; count],
            ddphi: vec![0.0; count],
        }
    }
}

impl GaussianBasis {
    /// `count` bases, each as wide as the spacing of their centres (h = spacing²), so
    /// neighbours overlap at about e^(−1/2).
    pub fn new(count: usize) -> Self {
        assert!(count >= 2, "at least two bases");
        // Solve spacing s = (1 + 4h)/(count − 1) with h = s².
        let n = (count - 1) as f64;
        let s = (n - (n * n - 16.0).max(0.0).sqrt()) / 8.0;
        let s = if s > 0.0 && 4.0 * s * s < 1.0 {
            s
        } else {
            1.0 / n
        };
        Self::with_width(count, s * s)
    }

    /// `count` bases of variance `h`.
    pub fn with_width(count: usize, h: f64) -> Self {
        assert!(count >= 2 && h > 0.0);
        let (lo, hi) = (-2.0 * h, 1.0 + 2.0 * h);
        let centres = (0..count)
            .map(|i| lo + (hi - lo) * i as f64 / (count - 1) as f64)
            .collect();
        Self { centres, h }
    }

    /// The number of basis functions.
    pub fn len(&self) -> usize {
        self.centres.len()
    }

    /// Checks what deserialisation does not: at least two finite, increasing centres and
    /// a width above zero.
    pub fn validate(&self) -> crate::check::Checked {
        use crate::check::{self, Invalid};
        if self.centres.len() < 2 {
            return Err(Invalid::new(
                "centres",
                self.centres.len(),
                "must hold at least 2 centres",
            ));
        }
        check::all_within("centres", &self.centres, -10.0..=11.0, "")?;
        if self.centres.windows(2).any(|w| w[1] <= w[0]) {
            return Err(Invalid::new("centres", "not increasing", "must increase"));
        }
        check::positive("h", self.h, 10.0, "")
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.centres.is_empty()
    }

    /// h, the variance of each Gaussian, phase².
    pub fn width(&self) -> f64 {
        self.h
    }

    /// φ(z), φ'(z), φ''(z) into `out` (no allocation).
    pub fn evaluate(&self, z: f64, out: &mut BasisValues) {
        let h = self.h;
        let (mut s, mut ds, mut dds) = (0.0, 0.0, 0.0);
        for (i, c) in self.centres.iter().enumerate() {
            let d = z - c;
            let b = (-d * d / (2.0 * h)).exp();
            let db = -d / h * b;
            let ddb = (d * d / (h * h) - 1.0 / h) * b;
            out.phi[i] = b;
            out.dphi[i] = db;
            out.ddphi[i] = ddb;
            s += b;
            ds += db;
            dds += ddb;
        }
        // Quotient rule for φ = b/S, twice.
        for i in 0..self.len() {
            let (b, db, ddb) = (out.phi[i], out.dphi[i], out.ddphi[i]);
            out.phi[i] = b / s;
            out.dphi[i] = db / s - b * ds / (s * s);
            out.ddphi[i] = ddb / s - 2.0 * db * ds / (s * s) - b * dds / (s * s)
                + 2.0 * b * ds * ds / (s * s * s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bases_sum_to_one_and_derivatives_match_finite_differences() {
        let basis = GaussianBasis::new(20);
        let (mut at, mut plus, mut minus) = (
            BasisValues::new(20),
            BasisValues::new(20),
            BasisValues::new(20),
        );
        let eps = 1e-6;
        for z in [0.0, 0.13, 0.5, 0.77, 1.0] {
            basis.evaluate(z, &mut at);
            basis.evaluate(z + eps, &mut plus);
            basis.evaluate(z - eps, &mut minus);
            assert!((at.phi.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            for i in 0..20 {
                let d = (plus.phi[i] - minus.phi[i]) / (2.0 * eps);
                let dd = (plus.dphi[i] - minus.dphi[i]) / (2.0 * eps);
                assert!(
                    (d - at.dphi[i]).abs() < 1e-5 * (1.0 + d.abs()),
                    "φ' {z} {i}"
                );
                assert!(
                    (dd - at.ddphi[i]).abs() < 1e-4 * (1.0 + dd.abs()),
                    "φ'' {z} {i}"
                );
            }
        }
    }

    #[test]
    fn centres_span_the_widened_phase() {
        let basis = GaussianBasis::with_width(5, 0.01);
        assert_eq!(basis.centres.first(), Some(&-0.02));
        assert!((basis.centres[4] - 1.02).abs() < 1e-12);
    }
}
