//! Exact fast path for the plain decimals of a CSV (`313.111598371`,
//! `-0.000913490996108`, `1e-7`): Clinger's fast path, with the digits read 8 at a time.
//!
//! A decimal `m·10^e` with an integer mantissa m ≤ 2^53 and |e| ≤ 22 has both factors
//! exact in f64 (10^22 < 2^53·2^22 is the largest power of ten that is), so the value is
//! ONE IEEE multiplication or division of two exact doubles, correctly rounded: the
//! same f64 as `str::parse::<f64>`, bit for bit (tested on millions of random strings).
//! Anything else — more than 19 digits, a larger mantissa or exponent, no digit,
//! `inf`/`nan`, a dangling `e` — returns `None`, and the caller uses `fast-float2`, so
//! values and error behaviour are those of `fast-float2` for every input.
//!
//! Why: `fast-float2` takes ~35–47 ns per field of the identification CSVs (its general
//! algorithm handles any digit count and exponent); this path takes a fraction of that
//! on the ≤ 17-digit, exponent-free fields fmpy and `twolink simulate` write.

/// 10^0 … 10^22, every one exact in f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Largest mantissa the fast path takes: every integer up to 2^53 is exact in f64.
const MANTISSA_MAX: u64 = 1 << 53;

/// Most digits accumulated in the u64 mantissa (10^19 − 1 < 2^64: no overflow).
const DIGITS_MAX: usize = 19;

/// Exponent digits read at most (more, e.g. `1e00000000000000000001`, goes to the
/// general parser): 4 digits cannot overflow the i64 exponent arithmetic.
const EXPONENT_DIGITS_MAX: usize = 4;

/// The decimal number at the start of `s` and its length in bytes, when it is one the
/// fast path computes exactly; `None` hands it to the general parser.
///
/// Grammar read: `[+-]? digits* ('.' digits*)? ([eE] [+-]? digits+)?` with at least one
/// mantissa digit; the number ends at the first byte that does not continue it (the
/// same prefix `fast_float2::parse_partial` takes).
#[inline]
pub(crate) fn parse_decimal_prefix(s: &[u8]) -> Option<(f64, usize)> {
    let mut i = 0;
    let negative = match s.first() {
        Some(b'-') => {
            i = 1;
            true
        }
        Some(b'+') => {
            i = 1;
            false
        }
        _ => false,
    };
    let mut mantissa = 0u64;
    let int_start = i;
    i = read_digits(s, i, &mut mantissa);
    let mut digits = i - int_start;
    let mut frac_digits = 0;
    if s.get(i) == Some(&b'.') {
        let frac_start = i + 1;
        i = read_digits(s, frac_start, &mut mantissa);
        frac_digits = i - frac_start;
        digits += frac_digits;
    }
    // Past 19 digits the u64 may have wrapped: the general parser decides.
    if digits == 0 || digits > DIGITS_MAX || mantissa > MANTISSA_MAX {
        return None;
    }
    let mut exponent = -(frac_digits as i64);
    if let Some(b'e' | b'E') = s.get(i) {
        let mut j = i + 1;
        let exp_negative = match s.get(j) {
            Some(b'-') => {
                j += 1;
                true
            }
            Some(b'+') => {
                j += 1;
                false
            }
            _ => false,
        };
        let exp_start = j;
        let mut e = 0i64;
        while let Some(&b) = s.get(j) {
            let d = b.wrapping_sub(b'0');
            if d > 9 {
                break;
            }
            e = e * 10 + i64::from(d);
            j += 1;
            if j - exp_start > EXPONENT_DIGITS_MAX {
                return None;
            }
        }
        if j == exp_start {
            return None; // `1e`, `1e+`: the general parser takes the prefix `1`
        }
        exponent += if exp_negative { -e } else { e };
        i = j;
    }
    let m = mantissa as f64; // exact: mantissa ≤ 2^53
    let magnitude = match exponent {
        0..=22 => m * POW10[exponent as usize],
        -22..=-1 => m / POW10[(-exponent) as usize],
        _ => return None,
    };
    Some((if negative { -magnitude } else { magnitude }, i))
}

/// Accumulate the decimal digits of `s` from `i` into `mantissa` (wrapping: the caller
/// refuses more than [`DIGITS_MAX`] digits), up to 8 per step while 8 bytes remain;
/// returns the index of the first byte that is not a digit.
#[inline]
fn read_digits(s: &[u8], mut i: usize, mantissa: &mut u64) -> usize {
    while let Some(chunk) = s.get(i..i + 8) {
        let word = u64::from_le_bytes(chunk.try_into().expect("8 bytes"));
        let n = leading_digits(word);
        if n > 0 {
            *mantissa = mantissa
                .wrapping_mul(POW10_U64[n])
                .wrapping_add(leading_digits_value(word, n));
            i += n;
        }
        if n < 8 {
            return i;
        }
    }
    // The last bytes of the buffer: one at a time.
    while let Some(&b) = s.get(i) {
        let d = b.wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        *mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(d));
        i += 1;
    }
    i
}

/// 10^0 … 10^8 as integers (the scale of a step of n digits).
const POW10_U64: [u64; 9] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
];

/// How many of the 8 bytes of `word` (read little-endian: first byte lowest) are ASCII
/// digits before the first byte that is not. A byte is a digit when its high nibble is
/// 3 and adding 6 does not carry into it (its low nibble ≤ 9). Adding 6 to a byte
/// ≥ 0xFA carries into the next byte, but such a byte is itself not a digit, so only
/// bytes after the first non-digit are disturbed, and they are not counted.
#[inline]
fn leading_digits(word: u64) -> usize {
    const HIGH: u64 = 0xF0F0_F0F0_F0F0_F0F0;
    const THREES: u64 = 0x3030_3030_3030_3030;
    let not_digit =
        ((word & HIGH) ^ THREES) | ((word.wrapping_add(0x0606_0606_0606_0606) & HIGH) ^ THREES);
    (not_digit.trailing_zeros() / 8) as usize
}

/// The value of the first `n` (1 ≤ n ≤ 8) bytes of `word`, all ASCII digits: the digits
/// are moved to the top bytes (zeros, i.e. leading `0` digits, below them), then
/// combined in pairs, quads and the whole by three multiply-and-shift steps.
#[inline]
fn leading_digits_value(word: u64, n: usize) -> u64 {
    const MASK: u64 = 0x0000_00FF_0000_00FF;
    const MUL1: u64 = 0x000F_4240_0000_0064; // 100 + (1_000_000 << 32)
    const MUL2: u64 = 0x0000_2710_0000_0001; // 1 + (10_000 << 32)
                                             // Subtracting '0' from each byte borrows only out of non-digit bytes, which lie
                                             // above the n digits and are shifted out.
    let mut v = word.wrapping_sub(0x3030_3030_3030_3030) << (8 * (8 - n));
    v = v.wrapping_mul(10).wrapping_add(v >> 8);
    let low = (v & MASK).wrapping_mul(MUL1);
    let high = ((v >> 16) & MASK).wrapping_mul(MUL2);
    low.wrapping_add(high) >> 32
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_leading_digits_of_a_word_are_counted_and_read() {
        let words: [&[u8; 8]; 15] = [
            b"00000000",
            b"12345678",
            b"99999999",
            b"31311159",
            b"00000001",
            b"1234567.",
            b"313.1115",
            b"0,0.01\n3",
            b"/2345678",
            b":2345678",
            b"-1234567",
            b"12\xFA45678",
            b"1\xFF\xFF45678",
            b"7\0\0\0\0\0\0\0",
            b"98765\xF9\xFA\xFF",
        ];
        for bytes in words {
            let word = u64::from_le_bytes(*bytes);
            let n = bytes.iter().take_while(|b| b.is_ascii_digit()).count();
            assert_eq!(leading_digits(word), n, "{bytes:?}");
            if n > 0 {
                let value: u64 = std::str::from_utf8(&bytes[..n]).unwrap().parse().unwrap();
                assert_eq!(leading_digits_value(word, n), value, "{bytes:?}");
            }
        }
    }

    /// A random decimal: sign, 1–20 significant digits with leading and trailing zeros,
    /// a point anywhere (`.5`, `5.`) or none, and an exponent from −30 to 30 or none.
    fn random_decimal(rng: &mut impl Rng) -> String {
        let mut s = String::new();
        match rng.random_range(0..4) {
            0 => s.push('-'),
            1 if rng.random_bool(0.2) => s.push('+'),
            _ => {}
        }
        let mut digits = String::new();
        for _ in 0..rng.random_range(0..4) {
            digits.push('0');
        }
        let significant = rng.random_range(1..=20);
        for k in 0..significant {
            let d = if k == 0 {
                rng.random_range(1..=9)
            } else {
                rng.random_range(0..=9)
            };
            digits.push(char::from(b'0' + d));
        }
        for _ in 0..rng.random_range(0..4) {
            digits.push('0');
        }
        match rng.random_range(0..5) {
            0 => s.push_str(&digits), // an integer
            _ => {
                let point = rng.random_range(0..=digits.len());
                s.push_str(&digits[..point]);
                s.push('.');
                s.push_str(&digits[point..]);
            }
        }
        if rng.random_bool(0.3) {
            s.push(if rng.random_bool(0.5) { 'e' } else { 'E' });
            let e: i32 = rng.random_range(-30..=30);
            match rng.random_range(0..3) {
                0 if e >= 0 => s.push('+'),
                _ => {}
            }
            s.push_str(&e.to_string());
        }
        s
    }

    #[test]
    fn random_decimals_parse_bit_for_bit_as_std() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut fast = 0;
        let cases = 2_000_000;
        for _ in 0..cases {
            let text = random_decimal(&mut rng);
            let std = text.parse::<f64>().unwrap();
            if let Some((v, len)) = parse_decimal_prefix(text.as_bytes()) {
                assert_eq!(len, text.len(), "{text}");
                assert_eq!(v.to_bits(), std.to_bits(), "{text}: {v:e} vs {std:e}");
                fast += 1;
            }
        }
        // Most of them take the fast path (≤ 19 digits, mantissa ≤ 2^53, |e| ≤ 22).
        assert!(fast > cases / 2, "{fast} of {cases} on the fast path");
    }

    #[test]
    fn the_prefix_is_the_one_fast_float2_takes_or_none() {
        let texts = [
            "1,2",
            "0.01,",
            "-0",
            "+.5",
            "5.",
            ".5e3x",
            "1e5,",
            "1.5.3",
            "12345678901234567",
            "9007199254740993",
            "9007199254740992",
            "0.000913490996108",
            "1e22",
            "1e23",
            "1e-22",
            "1e-23",
            "0e30",
            "1e",
            "1e+",
            "1E-",
            ".",
            "-",
            "+",
            "",
            "e5",
            "inf",
            "nan",
            "-.e1",
            "00000000000000000001",
            "1e00005",
            "123abc",
            "7\"",
        ];
        for t in texts {
            let ours = parse_decimal_prefix(t.as_bytes());
            let general = fast_float2::parse_partial::<f64, _>(t.as_bytes()).ok();
            if let Some((v, len)) = ours {
                let (g, glen) = general.unwrap_or_else(|| panic!("{t:?}: general fails"));
                assert_eq!((v.to_bits(), len), (g.to_bits(), glen), "{t:?}");
            }
        }
        // The cases the fast path must take, and the ones it must leave.
        assert_eq!(
            parse_decimal_prefix(b"9007199254740992"),
            Some((9007199254740992.0, 16))
        );
        assert_eq!(
            parse_decimal_prefix(b"-0").map(|(v, _)| v.to_bits()),
            Some((-0.0f64).to_bits())
        );
        for leave in [
            "9007199254740993",
            "1e23",
            "1e",
            "inf",
            "nan",
            ".",
            "00000000000000000001",
        ] {
            assert_eq!(parse_decimal_prefix(leave.as_bytes()), None, "{leave}");
        }
    }
}
