//! A BSDF tabulated on Klems bases: one value in 1/sr per (exit patch, incident patch).
//!
//! Storage is the order of `IncidentDataStructure = Columns` text: row = exit patch, column =
//! incident patch, the incident index running fastest (Radiance stores `bsdf[o * n_in + i]`).

use super::basis::{KlemsBasis, PatchIndex};

#[derive(Debug, Clone, PartialEq)]
pub struct KlemsMatrix {
    incident: KlemsBasis,
    exit: KlemsBasis,
    values_per_sr: Vec<f64>,
}

/// A value list that does not fill the matrix its bases call for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{found} values where {rows} x {cols} = {} are needed", rows * cols)]
pub struct ShapeError {
    pub rows: usize,
    pub cols: usize,
    pub found: usize,
}

impl KlemsMatrix {
    /// `values_per_sr` in Columns order (exit-major, incident fastest).
    pub fn new(
        incident: KlemsBasis,
        exit: KlemsBasis,
        values_per_sr: Vec<f64>,
    ) -> Result<Self, ShapeError> {
        if values_per_sr.len() != incident.len() * exit.len() {
            return Err(ShapeError {
                rows: exit.len(),
                cols: incident.len(),
                found: values_per_sr.len(),
            });
        }
        Ok(KlemsMatrix {
            incident,
            exit,
            values_per_sr,
        })
    }

    /// A matrix filled by a function of (exit patch, incident patch).
    pub fn from_fn(
        incident: KlemsBasis,
        exit: KlemsBasis,
        f: impl Fn(PatchIndex, PatchIndex) -> f64,
    ) -> Self {
        let mut v = Vec::with_capacity(incident.len() * exit.len());
        for o in 0..exit.len() {
            for i in 0..incident.len() {
                v.push(f(PatchIndex(o), PatchIndex(i)));
            }
        }
        KlemsMatrix {
            incident,
            exit,
            values_per_sr: v,
        }
    }

    pub fn incident_basis(&self) -> &KlemsBasis {
        &self.incident
    }
    pub fn exit_basis(&self) -> &KlemsBasis {
        &self.exit
    }
    pub fn values_per_sr(&self) -> &[f64] {
        &self.values_per_sr
    }

    pub fn get(&self, exit: PatchIndex, incident: PatchIndex) -> f64 {
        self.values_per_sr[exit.0 * self.incident.len() + incident.0]
    }

    /// Directional-hemispherical total for an incident patch: sum over exit patches of
    /// BSDF x projected solid angle.
    pub fn hemispherical_total(&self, incident: PatchIndex) -> f64 {
        let n_in = self.incident.len();
        (0..self.exit.len())
            .map(|o| self.values_per_sr[o * n_in + incident.0] * self.exit.lambda_sr(PatchIndex(o)))
            .sum()
    }

    /// Totals for every incident patch, in patch order.
    pub fn hemispherical_totals(&self) -> Vec<f64> {
        let lambdas = self.exit.lambdas_sr();
        let n_in = self.incident.len();
        let mut totals = vec![0.0; n_in];
        for (o, lambda) in lambdas.iter().enumerate() {
            let row = &self.values_per_sr[o * n_in..(o + 1) * n_in];
            for (t, v) in totals.iter_mut().zip(row) {
                *t += v * lambda;
            }
        }
        totals
    }

    /// The matrix of the reversed light paths: value (o, i) of the result is the value of this
    /// matrix at (P i, P o), P = same ring, phi + 180. For a reflection matrix that is what
    /// reciprocity says it equals; for a transmission matrix it is the other side's.
    pub fn reciprocal(&self) -> KlemsMatrix {
        KlemsMatrix::from_fn(self.exit.clone(), self.incident.clone(), |o, i| {
            self.get(self.exit.opposite_patch(i), self.incident.opposite_patch(o))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn a_lambertian_matrix_has_its_reflectance_as_total() {
        for b in [
            KlemsBasis::full(),
            KlemsBasis::half(),
            KlemsBasis::quarter(),
        ] {
            let m = KlemsMatrix::from_fn(b.clone(), b.clone(), |_, _| 0.4 / PI);
            for t in m.hemispherical_totals() {
                assert!((t - 0.4).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn a_diagonal_matrix_transmits_the_diagonal_times_lambda() {
        let b = KlemsBasis::full();
        let m = KlemsMatrix::from_fn(b.clone(), b.clone(), |o, i| {
            if o == i { 1.0 / b.lambda_sr(o) } else { 0.0 }
        });
        assert!((m.hemispherical_total(PatchIndex(137)) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn reciprocal_twice_is_the_identity_and_shapes_are_checked() {
        let b = KlemsBasis::quarter();
        let m = KlemsMatrix::from_fn(b.clone(), b.clone(), |o, i| (o.0 * 41 + i.0) as f64);
        assert_eq!(m.reciprocal().reciprocal(), m);
        assert_eq!(
            m.reciprocal().get(PatchIndex(3), PatchIndex(7)),
            m.get(
                b.opposite_patch(PatchIndex(7)),
                b.opposite_patch(PatchIndex(3))
            )
        );
        let e = KlemsMatrix::new(b.clone(), b, vec![0.0; 4]).unwrap_err();
        assert_eq!(e.to_string(), "4 values where 41 x 41 = 1681 are needed");
    }
}
