//! Exact fast path for the plain decimals of a CSV (`313.111598371`,
//! `-0.000913490996108`, `-5.68498684652e-05`): Clinger's fast path, with the digits
//! read in 8-byte words.
//!
//! A decimal `m·10^e` with an integer mantissa m ≤ 2^53 and |e| ≤ 22 has both factors
//! exact in f64 (10^22 is the largest power of ten that is), so the value is ONE IEEE
//! multiplication or division of two exact doubles, correctly rounded: the same f64 as
//! `str::parse::<f64>`, bit for bit (tested on millions of random strings). Anything
//! else — more digits, a larger mantissa or exponent, no digit, `inf`/`nan`, a dangling
//! `e`, the last few bytes of a buffer — returns `None`, and the caller uses
//! `fast-float2`, so values and error behaviour are those of `fast-float2` for every
//! input.
//!
//! Why, when `fast-float2` has a Clinger fast path of its own: its general digit loop
//! and checks cost it ~210 instructions per field of the identification CSV, this path
//! ~155 (callgrind, one call per field of `benches/sysid` data); in `twolink identify`'s
//! row loop the parsing costs ~10 % fewer instructions than with `fast-float2` alone.

/// 10^0 … 10^22, every one exact in f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Largest mantissa the fast path takes: every integer up to 2^53 is exact in f64.
const MANTISSA_MAX: u64 = 1 << 53;

/// Most digits accumulated in the u64 mantissa (10^19 − 1 < 2^64: no overflow).
const DIGITS_MAX: usize = 19;

/// Exponent digits read at most (more, e.g. `1e0005`, goes to the general parser):
/// 3 digits hold every exponent the fast path takes.
const EXPONENT_DIGITS_MAX: usize = 3;

/// Bytes readable from the first digit on, for the three 8-byte loads and the byte
/// after the mantissa (7 integer digits, `.`, 15 fraction digits, 8 bytes of the last
/// load): within a CSV buffer only the file's last few numbers lack them.
const READABLE_MIN: usize = 25;

/// The decimal number at the start of `s` and its length in bytes, when it is one the
/// fast path computes exactly; `None` hands it to the general parser.
///
/// Taken: `[+-]? d{0,7} ('.' d{0,15})? ([eE] [+-]? d{1,3})?` with at least one digit
/// before the exponent, at most 19 digits and a mantissa ≤ 2^53. The number ends at the
/// first byte that does not continue it: the prefix `fast_float2::parse_partial` takes
/// (tested).
#[inline(always)]
pub(crate) fn parse_decimal_prefix(s: &[u8]) -> Option<(f64, usize)> {
    let (negative, start) = match s.first() {
        Some(b'-') => (true, 1),
        Some(b'+') => (false, 1),
        _ => (false, 0),
    };
    if s.len() < start + READABLE_MIN {
        return None;
    }
    let word = load(s, start);
    let int_digits = leading_digits(word);
    if int_digits == 8 {
        return None; // a long integer part: the general parser
    }
    let mut mantissa = leading_digits_value(word, int_digits);
    let mut end = start + int_digits;
    let mut frac_digits = 0;
    if s[end] == b'.' {
        end += 1;
        for _ in 0..2 {
            let word = load(s, end);
            let n = leading_digits(word);
            mantissa = mantissa
                .wrapping_mul(POW10_U64[n])
                .wrapping_add(leading_digits_value(word, n));
            end += n;
            frac_digits += n;
            if n < 8 {
                break;
            }
        }
        if frac_digits == 16 {
            return None; // more fraction digits than two words: the general parser
        }
    }
    let digits = int_digits + frac_digits;
    // Past 19 digits the u64 may have wrapped: the general parser decides.
    if digits == 0 || digits > DIGITS_MAX || mantissa > MANTISSA_MAX {
        return None;
    }
    let mut exponent = -(frac_digits as i64);
    if let b'e' | b'E' = s[end] {
        let (exp_negative, exp_start) = match s.get(end + 1) {
            Some(b'-') => (true, end + 2),
            Some(b'+') => (false, end + 2),
            _ => (false, end + 1),
        };
        let mut e = 0i64;
        let mut k = exp_start;
        while let Some(d) = s.get(k).map(|b| b.wrapping_sub(b'0')).filter(|&d| d <= 9) {
            if k - exp_start == EXPONENT_DIGITS_MAX {
                return None;
            }
            e = e * 10 + i64::from(d);
            k += 1;
        }
        if k == exp_start {
            return None; // `1e`, `1e+`: the general parser takes the prefix `1`
        }
        exponent += if exp_negative { -e } else { e };
        end = k;
    }
    let m = mantissa as f64; // exact: mantissa ≤ 2^53
    let magnitude = match exponent {
        0..=22 => m * POW10[exponent as usize],
        -22..=-1 => m / POW10[(-exponent) as usize],
        _ => return None,
    };
    Some((if negative { -magnitude } else { magnitude }, end))
}

/// The 8 bytes of `s` from `i`, little-endian (the caller checked that they exist).
#[inline(always)]
fn load(s: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(s[i..i + 8].try_into().expect("8 bytes"))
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
#[inline(always)]
fn leading_digits(word: u64) -> usize {
    const HIGH: u64 = 0xF0F0_F0F0_F0F0_F0F0;
    const THREES: u64 = 0x3030_3030_3030_3030;
    let not_digit =
        ((word & HIGH) ^ THREES) | ((word.wrapping_add(0x0606_0606_0606_0606) & HIGH) ^ THREES);
    (not_digit.trailing_zeros() / 8) as usize
}

/// The value of the first `n` (0 ≤ n ≤ 8) bytes of `word`, all ASCII digits: the digits
/// are moved to the top bytes (zeros, i.e. leading `0` digits, below them), then
/// combined in pairs, quads and the whole by three multiply-and-shift steps.
#[inline(always)]
fn leading_digits_value(word: u64, n: usize) -> u64 {
    const MASK: u64 = 0x0000_00FF_0000_00FF;
    const MUL1: u64 = 0x000F_4240_0000_0064; // 100 + (1_000_000 << 32)
    const MUL2: u64 = 0x0000_2710_0000_0001; // 1 + (10_000 << 32)
                                             // Subtracting '0' from each byte borrows only out of non-digit bytes, which lie
                                             // above the n digits and are shifted out.
    if n == 0 {
        return 0; // (and a shift by 64 bits would overflow)
    }
    let mut v = word.wrapping_sub(0x3030_3030_3030_3030) << (8 * (8 - n));
    v = v.wrapping_mul(10).wrapping_add(v >> 8);
    let low = (v & MASK).wrapping_mul(MUL1);
    let high = ((v >> 16) & MASK).wrapping_mul(MUL2);
    low.wrapping_add(high) >> 32
}

#[cfg(test)]
mod tests {
    use super::*;
    use twolink_testkit::Rng;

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
    fn random_decimal(rng: &mut Rng) -> String {
        let mut s = String::new();
        match rng.below(4) {
            0 => s.push('-'),
            1 if rng.chance(0.2) => s.push('+'),
            _ => {}
        }
        let mut digits = String::new();
        for _ in 0..rng.below(4) {
            digits.push('0');
        }
        let significant = 1 + rng.below(20);
        for k in 0..significant {
            let d = if k == 0 {
                1 + rng.below(9) as u8
            } else {
                rng.below(10) as u8
            };
            digits.push(char::from(b'0' + d));
        }
        for _ in 0..rng.below(4) {
            digits.push('0');
        }
        match rng.below(5) {
            0 => s.push_str(&digits), // an integer
            _ => {
                let point = rng.below(digits.len() + 1);
                s.push_str(&digits[..point]);
                s.push('.');
                s.push_str(&digits[point..]);
            }
        }
        if rng.chance(0.3) {
            s.push(if rng.chance(0.5) { 'e' } else { 'E' });
            let e = rng.below(61) as i32 - 30;
            match rng.below(3) {
                0 if e >= 0 => s.push('+'),
                _ => {}
            }
            s.push_str(&e.to_string());
        }
        s
    }

    /// `text` followed by a separator and filler, as a field is within a CSV buffer
    /// (the fast path needs [`READABLE_MIN`] bytes after the number's start).
    fn in_buffer(text: &str, separator: &str) -> Vec<u8> {
        format!("{text}{separator}0.12345678901234567890123456789").into_bytes()
    }

    #[test]
    fn random_decimals_parse_bit_for_bit_as_std() {
        let mut rng = Rng::new(11);
        let mut fast = 0;
        let cases = 2_000_000;
        for k in 0..cases {
            let text = random_decimal(&mut rng);
            let std = text.parse::<f64>().unwrap();
            let buffer = in_buffer(&text, [",", "\n", "\r\n", "\""][k % 4]);
            for bytes in [&buffer[..], text.as_bytes()] {
                if let Some((v, len)) = parse_decimal_prefix(bytes) {
                    assert_eq!(len, text.len(), "{text}");
                    assert_eq!(v.to_bits(), std.to_bits(), "{text}: {v:e} vs {std:e}");
                    fast += 1;
                }
            }
        }
        // Most of them take the fast path (≤ 7 integer and ≤ 15 fraction digits, at
        // most 19 in all, mantissa ≤ 2^53, |e| ≤ 22).
        assert!(fast > cases / 3, "{fast} of {cases} on the fast path");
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
        let mut taken = 0;
        for t in texts {
            let bytes = in_buffer(t, ",");
            let ours = parse_decimal_prefix(&bytes);
            let general = fast_float2::parse_partial::<f64, _>(&bytes).ok();
            if let Some((v, len)) = ours {
                let (g, glen) = general.unwrap_or_else(|| panic!("{t:?}: general fails"));
                assert_eq!((v.to_bits(), len), (g.to_bits(), glen), "{t:?}");
                taken += 1;
            }
        }
        assert_eq!(taken, 13); // every text above with a digit where the grammar wants one
                               // The cases the fast path must take, and the ones it must leave.
        let largest = in_buffer("9007199.254740992", ","); // mantissa 2^53
        let expected = "9007199.254740992".parse::<f64>().unwrap();
        assert_eq!(parse_decimal_prefix(&largest), Some((expected, 17)));
        assert_eq!(
            parse_decimal_prefix(&in_buffer("-0", ",")).map(|(v, _)| v.to_bits()),
            Some((-0.0f64).to_bits())
        );
        for leave in [
            "9007199.254740993",
            "12345678.5",
            "0.1234567890123456",
            "1e23",
            "1e",
            "inf",
            "nan",
            ".",
            "00000000000000000001",
        ] {
            assert_eq!(
                parse_decimal_prefix(&in_buffer(leave, ",")),
                None,
                "{leave}"
            );
        }
    }
}
