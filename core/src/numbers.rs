//! Number text as BSDF files carry it: lists separated by any mix of whitespace and commas
//! (WINDOW writes trailing commas, Radiance spaces, LBNL's parser fixtures tabs and blank
//! lines), and the shortest text that reads back to the same f64.

use std::fmt::Write;

/// A token that is not a number, at a byte offset of the text it was found in.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("byte {offset}: expected a number, found {found:?}")]
pub struct NumberError {
    pub offset: usize,
    pub found: String,
}

pub(crate) fn is_separator(b: u8) -> bool {
    b == b',' || b.is_ascii_whitespace()
}

/// Parses every number in `text`. NaN and infinities are accepted here (QA counts them).
pub fn parse_number_list(text: &str) -> Result<Vec<f64>, NumberError> {
    let mut out = Vec::with_capacity(text.len() / 8);
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if is_separator(bytes[i]) {
            i += 1;
            continue;
        }
        let start = i;
        while i < bytes.len() && !is_separator(bytes[i]) {
            i += 1;
        }
        let token = &text[start..i];
        match token.parse::<f64>() {
            Ok(v) => out.push(v),
            Err(_) => {
                return Err(NumberError {
                    offset: start,
                    found: token.chars().take(40).collect(),
                });
            }
        }
    }
    Ok(out)
}

/// Appends the shortest decimal text that parses back to exactly `v`; exponent form for very
/// small or large magnitudes so no value needs more than ~24 characters.
pub fn push_number(out: &mut String, v: f64) {
    push_shortest(out, v);
}

/// As [`push_number`], for a single-precision value: its shortest text that reads back as the
/// same f32 (what a tree holds), not the nine or more digits of its f64 widening.
pub fn push_number_f32(out: &mut String, v: f32) {
    push_shortest(out, v);
}

/// The shortest text of `v` in its own precision (what `Display` and `LowerExp` write).
fn push_shortest<T>(out: &mut String, v: T)
where
    T: Copy + Into<f64> + std::fmt::Display + std::fmt::LowerExp,
{
    let x: f64 = v.into();
    if x == 0.0 {
        out.push('0');
    } else if (1e-4..1e15).contains(&x.abs()) || !x.is_finite() {
        let _ = write!(out, "{v}");
    } else {
        let _ = write!(out, "{v:e}");
    }
}

pub fn format_number(v: f64) -> String {
    let mut s = String::new();
    push_number(&mut s, v);
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn any_mix_of_separators_is_accepted() {
        let v =
            parse_number_list("2.063833,\t0.014938,\n\n 0.014954,,2.027935 ,\r\n1e-5 -3").unwrap();
        assert_eq!(v, vec![2.063833, 0.014938, 0.014954, 2.027935, 1e-5, -3.0]);
        assert!(parse_number_list(" \n,, ").unwrap().is_empty());
    }

    #[test]
    fn a_bad_token_is_reported_with_its_offset() {
        let e = parse_number_list("1.0 2.0 x3 4").unwrap_err();
        assert_eq!(
            e,
            NumberError {
                offset: 8,
                found: "x3".into()
            }
        );
    }

    #[test]
    fn nan_and_infinity_parse_so_qa_can_count_them() {
        let v = parse_number_list("NaN inf -inf").unwrap();
        assert!(v[0].is_nan() && v[1] == f64::INFINITY && v[2] == f64::NEG_INFINITY);
    }

    #[test]
    fn formatting_is_short() {
        assert_eq!(format_number(0.0), "0");
        assert_eq!(format_number(0.0178), "0.0178");
        assert_eq!(format_number(3.6e-5), "3.6e-5");
        assert_eq!(format_number(1e20), "1e20");
        assert_eq!(format_number(57.022), "57.022");
    }

    proptest! {
        #[test]
        fn formatted_numbers_read_back_exactly(v in proptest::num::f64::NORMAL | proptest::num::f64::SUBNORMAL | proptest::num::f64::ZERO) {
            let s = format_number(v);
            prop_assert_eq!(s.parse::<f64>().unwrap().to_bits(), if v == 0.0 { 0.0f64.to_bits() } else { v.to_bits() });
        }
    }
}
