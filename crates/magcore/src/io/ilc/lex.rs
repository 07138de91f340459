//! The byte lexer of ILC trace files: the next field separator, and exact fast parsers of
//! the decimals and integers the rows hold.
//!
//! Hand-rolled rather than a lexer crate: a row is a handful of TAB-separated short decimals;
//! the exact short-decimal path (Clinger's: mantissa below 2^53, at most 22 decimals, one
//! correctly rounded division) handles them without the general parser, and
//! `str::parse::<f64>` takes everything else (the readers' speed: benches/readers).

/// Position of the next `needle` byte in `hay` from `from`.
#[inline]
pub(super) fn find_byte(hay: &[u8], from: usize, needle: u8) -> Option<usize> {
    hay.get(from..)?
        .iter()
        .position(|&b| b == needle)
        .map(|i| i + from)
}

pub(super) const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Parses a decimal number. `[+-]digits[.digits]` with a mantissa below 2^53 and at most 22
/// decimals takes an exact path (both operands exact, one correctly rounded division);
/// everything else goes through `str::parse::<f64>`. Non-finite results are rejected.
#[inline]
pub(super) fn parse_f64(b: &[u8]) -> Option<f64> {
    let (neg, digits) = match b.first() {
        Some(b'-') => (true, &b[1..]),
        Some(b'+') => (false, &b[1..]),
        _ => (false, b),
    };
    let mut mant: u64 = 0;
    let mut n_digits = 0u32;
    let mut frac = 0usize;
    let mut dot = false;
    let mut fast = !digits.is_empty() && digits.len() <= 19;
    if fast {
        for &c in digits {
            if c.is_ascii_digit() {
                mant = mant * 10 + u64::from(c - b'0');
                n_digits += 1;
                if dot {
                    frac += 1;
                }
            } else if c == b'.' && !dot {
                dot = true;
            } else {
                fast = false;
                break;
            }
        }
    }
    if fast && n_digits > 0 && mant < (1u64 << 53) && frac < POW10.len() {
        let v = mant as f64 / POW10[frac];
        return Some(if neg { -v } else { v });
    }
    let v: f64 = std::str::from_utf8(b).ok()?.parse().ok()?;
    v.is_finite().then_some(v)
}

/// Parses a decimal integer (optional sign), rejecting overflow.
#[inline]
pub(super) fn parse_i64(b: &[u8]) -> Option<i64> {
    let (neg, digits) = match b.first() {
        Some(b'-') => (true, &b[1..]),
        _ => (false, b),
    };
    if digits.is_empty() || digits.len() > 18 {
        return None;
    }
    let mut v: i64 = 0;
    for &c in digits {
        if !c.is_ascii_digit() {
            return None;
        }
        v = v * 10 + i64::from(c - b'0');
    }
    Some(if neg { -v } else { v })
}
