//! How totals change with incident theta: a monotone piecewise-cubic (PCHIP; Fritsch and
//! Carlson, SIAM J. Numer. Anal. 17, 1980) through the per-incidence values. Blending scans
//! linearly between incidences 15 degrees apart misses the curvature of, say, Fresnel
//! reflection; this curve keeps it without overshooting, and sets the slope for extrapolation
//! towards grazing.

/// A monotone cubic through (x, y) points with strictly increasing x.
#[derive(Debug, Clone, PartialEq)]
pub struct Pchip {
    x: Vec<f64>,
    y: Vec<f64>,
    slope: Vec<f64>,
}

impl Pchip {
    /// Points must be sorted by x; equal x are averaged.
    pub fn new(points: &[(f64, f64)]) -> Pchip {
        let mut x: Vec<f64> = Vec::new();
        let mut y: Vec<f64> = Vec::new();
        let mut n: Vec<f64> = Vec::new();
        for &(px, py) in points {
            if x.last().is_some_and(|&lx| (px - lx).abs() < 1e-12) {
                let k = x.len() - 1;
                y[k] += py;
                n[k] += 1.0;
            } else {
                x.push(px);
                y.push(py);
                n.push(1.0);
            }
        }
        for (v, c) in y.iter_mut().zip(&n) {
            *v /= c;
        }
        let m = x.len();
        let mut slope = vec![0.0; m];
        if m >= 2 {
            let h: Vec<f64> = (0..m - 1).map(|k| x[k + 1] - x[k]).collect();
            let d: Vec<f64> = (0..m - 1).map(|k| (y[k + 1] - y[k]) / h[k]).collect();
            if m == 2 {
                slope = vec![d[0], d[0]];
            } else {
                for k in 1..m - 1 {
                    slope[k] = if d[k - 1] * d[k] <= 0.0 {
                        0.0
                    } else {
                        let (w1, w2) = (2.0 * h[k] + h[k - 1], h[k] + 2.0 * h[k - 1]);
                        (w1 + w2) / (w1 / d[k - 1] + w2 / d[k])
                    };
                }
                let end = |h0: f64, h1: f64, d0: f64, d1: f64| {
                    let s = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
                    if s * d0 <= 0.0 {
                        0.0
                    } else if d0 * d1 <= 0.0 && s.abs() > 3.0 * d0.abs() {
                        3.0 * d0
                    } else {
                        s
                    }
                };
                slope[0] = end(h[0], h[1], d[0], d[1]);
                slope[m - 1] = end(h[m - 2], h[m - 3], d[m - 2], d[m - 3]);
            }
        }
        Pchip { x, y, slope }
    }

    /// The curve at `t`; beyond the ends, the end value plus the end slope times the distance.
    pub fn eval(&self, t: f64) -> f64 {
        let m = self.x.len();
        match m {
            0 => return 0.0,
            1 => return self.y[0],
            _ => {}
        }
        if t <= self.x[0] {
            return self.y[0] + self.slope[0] * (t - self.x[0]);
        }
        if t >= self.x[m - 1] {
            return self.y[m - 1] + self.slope[m - 1] * (t - self.x[m - 1]);
        }
        let k = self.x.partition_point(|&v| v <= t) - 1;
        let h = self.x[k + 1] - self.x[k];
        let s = (t - self.x[k]) / h;
        let (h00, h10, h01, h11) = (
            (1.0 + 2.0 * s) * (1.0 - s) * (1.0 - s),
            s * (1.0 - s) * (1.0 - s),
            s * s * (3.0 - 2.0 * s),
            s * s * (s - 1.0),
        );
        h00 * self.y[k]
            + h10 * h * self.slope[k]
            + h01 * self.y[k + 1]
            + h11 * h * self.slope[k + 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_through_its_points_and_stays_monotone() {
        let pts: Vec<(f64, f64)> = (0..6)
            .map(|k| {
                (
                    15.0 * k as f64,
                    (15.0 * k as f64).to_radians().cos().powi(2),
                )
            })
            .collect();
        let c = Pchip::new(&pts);
        for &(x, y) in &pts {
            assert!((c.eval(x) - y).abs() < 1e-12);
        }
        let mut prev = f64::INFINITY;
        for k in 0..=750 {
            let v = c.eval(k as f64 * 0.1);
            assert!(v <= prev + 1e-12);
            prev = v;
        }
        // Better than straight lines on a curved law.
        let truth = 67.5f64.to_radians().cos().powi(2);
        let linear = 0.5 * (pts[4].1 + pts[5].1);
        assert!((c.eval(67.5) - truth).abs() < 0.5 * (linear - truth).abs());
    }

    #[test]
    fn degenerate_inputs() {
        assert_eq!(Pchip::new(&[]).eval(3.0), 0.0);
        assert_eq!(Pchip::new(&[(1.0, 2.0)]).eval(5.0), 2.0);
        assert_eq!(Pchip::new(&[(0.0, 1.0), (0.0, 3.0)]).eval(1.0), 2.0);
        let two = Pchip::new(&[(0.0, 0.0), (1.0, 2.0)]);
        assert!((two.eval(0.5) - 1.0).abs() < 1e-12 && (two.eval(2.0) - 4.0).abs() < 1e-12);
    }
}
