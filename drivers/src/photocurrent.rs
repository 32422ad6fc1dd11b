//! What the two photocurrent meters share: decade ranges that together span 1:10^7 and more, and
//! readings tagged with the range they were taken on (reference/instruments.md 3.7: a sample taken
//! right after a range change is unreliable, so the range travels with the value).

/// A current and the range it was read on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentReading {
    pub current_a: f64,
    /// Full scale of the range used, in amperes (`None` when the meter does not say).
    pub range_full_scale_a: Option<f64>,
    /// The smallest step the meter reports on that range, in amperes (`None` when unknown): a
    /// reading of nothing is uncertain by at least this, however quiet the detector.
    pub resolution_a: Option<f64>,
}

/// `+1.2345E-07` style: sign, mantissa with `decimals` decimals, `E`, signed two-digit exponent.
pub fn format_scientific(v: f64, decimals: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("+{:.decimals$}E+00", 0.0);
    }
    let mut exp = v.abs().log10().floor() as i32;
    let mut mant = v.abs() / 10f64.powi(exp);
    // Rounding may carry into a new digit (9.99995 -> 10.0000).
    if format!("{mant:.decimals$}").starts_with("10") {
        exp += 1;
        mant /= 10.0;
    }
    let sign = if v < 0.0 { '-' } else { '+' };
    let esign = if exp < 0 { '-' } else { '+' };
    format!("{sign}{mant:.decimals$}E{esign}{:02}", exp.abs())
}

/// Parses a finite decimal or scientific number (`+1.2345E-07`, `-3.1e2`, `12`).
pub fn parse_number(s: &str) -> Option<f64> {
    let s = s.trim();
    if s.is_empty()
        || !s
            .bytes()
            .all(|b| b.is_ascii_digit() || b"+-.eE".contains(&b))
    {
        return None;
    }
    s.parse::<f64>().ok().filter(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scientific_format_matches_the_manuals() {
        assert_eq!(format_scientific(1.2345e-7, 4), "+1.2345E-07");
        assert_eq!(format_scientific(456.0, 4), "+4.5600E+02");
        assert_eq!(format_scientific(1.234567e-9, 6), "+1.234567E-09");
        assert_eq!(format_scientific(-9.999_999e-3, 4), "-1.0000E-02");
        for v in [3.3e-13, 1.0, 7.77e-5] {
            let back = parse_number(&format_scientific(v, 6)).unwrap();
            assert!((back - v).abs() <= v * 1e-6);
        }
        assert_eq!(parse_number("+9.9E37"), Some(9.9e37));
        assert_eq!(parse_number("1.2#E-07"), None);
        assert_eq!(parse_number(""), None);
    }
}
