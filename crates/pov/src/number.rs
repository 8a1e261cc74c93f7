//! Compact number formatting for POV-Ray scene files.
//!
//! Parse time dominates for big meshes, and POV-Ray's tokenizer reads every character, so
//! numbers are written with a fixed number of decimals, trailing zeros dropped, no leading
//! zero (`.5`, `-.25`), and `0` for values that round to zero (never `-0`).

/// Appends `value` rounded to `decimals` digits after the point (0..=9), compactly.
///
/// Panics in debug builds if `value` is not finite or `|value| * 10^decimals >= 2^62`;
/// callers check with [`fits`] first.
pub(crate) fn push_fixed(out: &mut Vec<u8>, value: f64, decimals: u8) {
    debug_assert!(
        fits(value, decimals),
        "{value} does not fit {decimals} decimals"
    );
    push_scaled(out, scaled(value, decimals), decimals);
}

/// `value * 10^decimals`, rounded half away from zero.
pub(crate) fn scaled(value: f64, decimals: u8) -> i64 {
    (value * POW10[decimals as usize]).round() as i64
}

/// Whether `value` is finite and small enough to format with `decimals` digits.
pub(crate) fn fits(value: f64, decimals: u8) -> bool {
    value.is_finite() && (value * POW10[decimals as usize]).abs() < 4.0e18
}

/// Appends the integer `q`, read as `q / 10^decimals`, compactly.
pub(crate) fn push_scaled(out: &mut Vec<u8>, q: i64, decimals: u8) {
    if q == 0 {
        out.push(b'0');
        return;
    }
    if q < 0 {
        out.push(b'-');
    }
    let mut digits = [0u8; 20];
    let mut n = q.unsigned_abs();
    let mut len = 0;
    while n > 0 {
        digits[len] = b'0' + (n % 10) as u8;
        n /= 10;
        len += 1;
    }
    // digits[..len] is little-endian; the fraction is the lowest `decimals` of them.
    let d = decimals as usize;
    let mut low = 0; // trailing zeros of the fraction to drop
    while low < d && low < len && digits[low] == b'0' {
        low += 1;
    }
    if len > d {
        for i in (d..len).rev() {
            out.push(digits[i]);
        }
    }
    if low < d {
        out.push(b'.');
        for i in (low..d).rev() {
            out.push(if i < len { digits[i] } else { b'0' });
        }
    }
}

const POW10: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];

#[cfg(test)]
mod tests {
    use super::*;

    fn f(v: f64, d: u8) -> String {
        let mut out = Vec::new();
        push_fixed(&mut out, v, d);
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn examples() {
        assert_eq!(f(0.0, 4), "0");
        assert_eq!(f(-0.0, 4), "0");
        assert_eq!(f(-0.00004, 4), "0");
        assert_eq!(f(0.5, 4), ".5");
        assert_eq!(f(-0.25, 4), "-.25");
        assert_eq!(f(1.0, 4), "1");
        assert_eq!(f(-12.0, 4), "-12");
        assert_eq!(f(1.23456, 4), "1.2346");
        assert_eq!(f(0.0001, 4), ".0001");
        assert_eq!(f(-0.0105, 3), "-.011");
        assert_eq!(f(100.5, 1), "100.5");
        assert_eq!(f(7.0, 0), "7");
        assert_eq!(f(2.5, 0), "3");
    }

    #[test]
    fn reads_back_within_half_a_unit_against_std_parse() {
        // Independent reference: Rust's own float parser.
        let mut x = 0.123_456_789_f64;
        for i in 0..20_000 {
            x = (x * 1103.515245 + 0.12345).fract() * 200.0 - 100.0;
            for d in [1u8, 3, 4, 7] {
                let s = f(x, d);
                let back: f64 = s.parse().unwrap_or_else(|_| panic!("{s}"));
                let tol = 0.5 / 10f64.powi(d as i32) + 1e-9 * x.abs();
                assert!((back - x).abs() <= tol, "{i}: {x} -> {s}");
                assert!(
                    !(s.ends_with('.') || s.contains('.') && s.ends_with('0')),
                    "{s}"
                );
                assert!(
                    !s.starts_with("0.") && !s.starts_with("-0") && s != "-0",
                    "{s}"
                );
            }
        }
    }
}
