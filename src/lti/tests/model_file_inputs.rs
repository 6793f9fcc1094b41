//! Hostile model files (and the fuzz of the model loader):
//! what `StateSpaceModel::load` (also the MPC FMU's `model_path`) is given must give a
//! model or an error — never a hang, a panic, unbounded memory or an unbounded message.

use std::path::Path;
use std::time::{Duration, Instant};
use twolink_lti::{StateSpaceModel, MODEL_FILE_MAX_BYTES};

fn valid_json() -> String {
    use nalgebra::DMatrix;
    let m = StateSpaceModel::new(
        0.01,
        DMatrix::from_row_slice(2, 2, &[0.9, 0.1, 0.0, 0.7]),
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.5, 1.0]),
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]),
        DMatrix::zeros(2, 2),
    )
    .unwrap();
    m.to_json()
}

fn load_err(path: &Path) -> String {
    StateSpaceModel::load(path).unwrap_err().to_string()
}

#[test]
fn a_fifo_is_refused_without_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("model.fifo");
    let status = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(status.success());
    // No writer ever opens the FIFO: opening it for reading would block for ever.
    let t = Instant::now();
    let e = load_err(&fifo);
    assert!(t.elapsed() < Duration::from_secs(5));
    assert!(e.contains("model.fifo") && e.contains("FIFO"), "{e}");
}

#[test]
fn devices_are_refused() {
    for dev in ["/dev/zero", "/dev/urandom", "/dev/full"] {
        let e = load_err(Path::new(dev));
        assert!(e.contains(dev) && e.contains("character device"), "{e}");
    }
    let e = load_err(Path::new("/"));
    assert!(e.contains("directory"), "{e}");
}

#[test]
fn a_huge_sparse_file_is_refused_from_its_size() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("sparse.json");
    let f = std::fs::File::create(&p).unwrap();
    f.set_len(1 << 30).unwrap(); // 1 GiB of holes: takes no disk, would take 1 GiB of RAM
    let t = Instant::now();
    let e = load_err(&p);
    assert!(t.elapsed() < Duration::from_secs(2));
    assert!(
        e.contains("1 GiB, more than the limit of 16 MiB") && MODEL_FILE_MAX_BYTES == 16 << 20,
        "{e}"
    );
    // Just at the limit it is read (and rejected as JSON, with a short message).
    f.set_len(MODEL_FILE_MAX_BYTES).unwrap();
    let e = load_err(&p);
    assert!(e.contains("not valid model JSON") && e.len() < 500, "{e}");
}

#[test]
fn a_long_string_is_not_quoted_in_full() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.json");
    let text = valid_json().replacen("0.01", &format!("\"{}\"", "A".repeat(1 << 20)), 1);
    std::fs::write(&p, text).unwrap();
    let e = load_err(&p);
    assert!(
        e.contains("invalid type: string") && e.len() < 500,
        "{}",
        e.len()
    );
    assert!(e.contains("line"), "{e}"); // the position is kept
}

/// xorshift64*: deterministic mutations without a dependency.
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

/// Tokens that make JSON (and the model schema) interesting.
const TOKENS: &[&str] = &[
    "[",
    "]",
    "{",
    "}",
    ",",
    ":",
    "\"",
    "\\",
    "1e308",
    "-1e309",
    "NaN",
    "null",
    "true",
    "0",
    "-0",
    "1e-400",
    "18446744073709551616",
    "\"a\"",
    "[[",
    "]]",
    "\u{0}",
    "é",
    "\"ts\"",
    "\"a\":[[1]]",
    "[1,2,3]",
];

#[test]
fn fuzz_the_model_loader_with_mutated_and_random_bytes() {
    // 20 000 mutants of a valid model file and 2 000 random byte strings: each gives a
    // model or an error, with a bounded message (a panic fails the test).
    let base = valid_json().into_bytes();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let t = Instant::now();
    let (mut ok, mut err) = (0usize, 0usize);
    let check = |bytes: &[u8], ok: &mut usize, err: &mut usize| {
        let text = String::from_utf8_lossy(bytes);
        match StateSpaceModel::from_json_str(&text, "fuzz") {
            Ok(m) => {
                // Anything accepted is a consistent, finite model.
                assert_eq!(m.a.nrows(), m.a.ncols());
                assert!(m.a.iter().chain(m.b.iter()).all(|v| v.is_finite()));
                assert!(m.ts.is_finite() && m.ts > 0.0);
                *ok += 1;
            }
            Err(e) => {
                assert!(e.to_string().len() < 1000, "{e}");
                *err += 1;
            }
        }
    };
    for _ in 0..20_000 {
        let mut m = base.clone();
        for _ in 0..1 + rng.below(4) {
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
                    let end = (at + rng.below(16)).min(m.len());
                    m.drain(at..end);
                }
                3 => m.truncate(at),
                _ => {
                    let depth = rng.below(300);
                    let nest: Vec<u8> = std::iter::repeat_n(b'[', depth).collect();
                    m.splice(at..at, nest);
                }
            }
        }
        check(&m, &mut ok, &mut err);
    }
    for _ in 0..2_000 {
        let len = rng.below(512);
        let bytes: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
        check(&bytes, &mut ok, &mut err);
    }
    assert!(ok > 100 && err > 10_000, "ok {ok}, err {err}");
    assert!(t.elapsed() < Duration::from_secs(30), "{:?}", t.elapsed());
}
