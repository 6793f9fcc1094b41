//! Fuzz of the identification CSV reader: mutated fmpy CSVs and random bytes
//! give a data set or a typed error — never a panic or a hang — and every message is
//! short whatever the input. Deterministic (seeded), a few seconds.

use std::time::{Duration, Instant};
use twolink_sysid::{Dataset, SysidError, VALUE_MAX_ABS};

fn base_csv() -> Vec<u8> {
    let mut s = String::from("\"time\",\"u\",\"y\",\"z\"\n");
    for k in 0..60 {
        s += &format!(
            "{},{},{},{}\n",
            k as f64 * 0.05,
            if (k / 3) % 2 == 0 { 1.0 } else { -1.0 },
            (0.3 * k as f64).sin(),
            (0.1 * k as f64).cos()
        );
    }
    s.into_bytes()
}

/// xorshift64*.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

const TOKENS: &[&str] = &[
    ",",
    "\n",
    "\r\n",
    "\"",
    "\"\"",
    " ",
    "\t",
    "\0",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "1e101",
    "-1e400",
    "0x1p3",
    "time",
    "u",
    "\u{FEFF}",
    "é",
    "1,2,3,4\n",
    "\n\n\n",
    ",,,",
    "0.05",
];

fn check(bytes: &[u8], ok: &mut usize, err: &mut usize) {
    match Dataset::from_csv_reader(bytes, "fuzz.csv", &["u"], &["y", "z"], bytes.len() as u64) {
        Ok(d) => {
            // Anything accepted is a consistent, finite, in-range data set.
            assert!(d.len() >= 2 && d.ts.is_finite() && d.ts > 0.0);
            assert_eq!(
                (d.u.nrows(), d.y.nrows(), d.u.ncols(), d.y.ncols()),
                (d.len(), d.len(), 1, 2)
            );
            assert!(d
                .u
                .iter()
                .chain(d.y.iter())
                .all(|v| v.abs() <= VALUE_MAX_ABS));
            *ok += 1;
        }
        Err(e) => {
            let msg = e.to_string();
            // Quotes are cut at 80–400 characters (up to 4 bytes each).
            assert!(msg.len() < 2000, "{} bytes: {msg:.300}", msg.len());
            assert!(!matches!(e, SysidError::InvalidOption(_)), "{msg}");
            *err += 1;
        }
    }
}

#[test]
fn fuzz_the_csv_reader_with_mutated_and_random_bytes() {
    let base = base_csv();
    let mut rng = Rng(0xD1B5_4A32_D192_ED03);
    let t = Instant::now();
    let (mut ok, mut err) = (0usize, 0usize);
    for _ in 0..30_000 {
        let mut m = base.clone();
        for _ in 0..1 + rng.below(3) {
            let at = rng.below(m.len() + 1);
            match rng.below(5) {
                0 if !m.is_empty() => {
                    let i = at.min(m.len() - 1);
                    m[i] ^= 1 << rng.below(8);
                }
                1 => {
                    let tok = TOKENS[rng.below(TOKENS.len())];
                    m.splice(at..at, tok.bytes());
                }
                2 => {
                    let end = (at + rng.below(40)).min(m.len());
                    m.drain(at..end);
                }
                3 => m.truncate(at),
                _ => {
                    let byte = rng.next() as u8;
                    let run = std::iter::repeat_n(byte, rng.below(2000));
                    m.splice(at..at, run);
                }
            }
        }
        check(&m, &mut ok, &mut err);
    }
    for _ in 0..3_000 {
        let len = rng.below(2048);
        let bytes: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
        check(&bytes, &mut ok, &mut err);
    }
    // Long lines around the limit.
    for len in [
        twolink_sysid::CSV_LINE_MAX_BYTES,
        twolink_sysid::CSV_LINE_MAX_BYTES + 1,
    ] {
        let mut m = b"time,u,y,z\n0,1,".to_vec();
        m.resize(m.len() + len, b'7');
        m.extend_from_slice(b",1\n");
        check(&m, &mut ok, &mut err);
    }
    assert!(ok > 1000 && err > 10_000, "ok {ok}, err {err}");
    assert!(t.elapsed() < Duration::from_secs(30), "{:?}", t.elapsed());
}
