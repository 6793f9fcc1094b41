//! The reliability property test ([`random_sequences`]) and the checks of serialized
//! states and foreign pointers, over the host's calls.

// As the host (see its module): every block is one FMI call on arguments built here.
#![allow(
    clippy::undocumented_unsafe_blocks,
    clippy::multiple_unsafe_ops_per_block,
    clippy::not_unsafe_ptr_arg_deref,
    dead_code
)]

use super::*;

/// The FMI 2.0 co-simulation states the shadow tracks.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Instantiated,
    Init,
    StepComplete,
    StepFailed,
    Terminated,
    Error,
}

/// A value a Real variable may be set to in a random call.
fn random_real(rng: &mut Rng, var: Option<&Variable>) -> f64 {
    let typical = match var.map(|v| v.kind) {
        Some(VarKind::Real { start: Some(s), .. }) if s.is_finite() => s,
        _ => 1.0,
    };
    *rng.pick(&[
        typical,
        typical,
        typical * 1.5,
        typical * 0.5,
        0.0,
        -1.0,
        1e-3,
        1e6,
        1e300,
        -1e300,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::MIN_POSITIVE,
    ])
}

/// What a set of `value` to `var` must return in `phase` (FMI 2.0 section 2.2.7, the
/// table's declarations).
fn expected_set_real(var: &Variable, value: f64, phase: Phase) -> fmi2Status {
    use twolink_fmi2::Causality;
    let settable_now = match phase {
        Phase::Instantiated | Phase::Init => true,
        Phase::StepComplete => {
            var.causality == Causality::Input || var.variability == Variability::Tunable
        }
        _ => false,
    };
    let settable = matches!(var.causality, Causality::Input | Causality::Parameter)
        && var.variability != Variability::Constant;
    let VarKind::Real {
        min,
        max,
        accepts_infinity,
        ..
    } = var.kind
    else {
        unreachable!()
    };
    let value_ok = !value.is_nan()
        && (value.is_finite() || accepts_infinity)
        && !min.is_some_and(|m| value < m)
        && !max.is_some_and(|m| value > m);
    if settable && settable_now && value_ok {
        OK
    } else {
        ERROR
    }
}

/// Counts of what the random sequences did, for the report.
#[derive(Debug, Default, Clone)]
pub struct Tally {
    pub sequences: usize,
    pub calls: usize,
    pub steps_ok: usize,
    pub refused: usize,
    pub discarded: usize,
    pub states_refused: usize,
    pub states_restored: usize,
}

/// Run `sequences` random call sequences of `calls` calls each on `info`'s FMU. Every
/// call must return a status the shadow state machine allows (and exactly the one it
/// predicts where the standard fixes it), every Error, Discard or Warning must come with
/// a message, outputs must be finite whenever they can be read, and every corrupted
/// serialized state must be refused. `integers` are (vr, typical values) of Integer
/// parameters to vary; `resources` is the resource URI; `prepare` runs right after each
/// instantiation (e.g. to pick small horizons so that many sequences run quickly).
pub fn random_sequences(
    info: &'static ModelInfo,
    resources: Option<&str>,
    integers: &[(u32, &[i32])],
    prepare: &dyn Fn(&Instance, &mut Rng),
    seed: u64,
    sequences: usize,
    calls: usize,
) -> Tally {
    let reals: Vec<&Variable> = info
        .variables
        .iter()
        .filter(|v| v.var_type() == VarType::Real)
        .collect();
    let outputs: Vec<u32> = reals
        .iter()
        .filter(|v| v.causality == twolink_fmi2::Causality::Output)
        .map(|v| v.vr)
        .collect();
    let mut tally = Tally::default();
    let mut rng = Rng::new(seed);
    for sequence in 0..sequences {
        let context = |what: &str| {
            let said = MESSAGES.with(|m| text(&m.borrow()));
            format!("seed {seed}, sequence {sequence}: {what}; the FMU said: {said}")
        };
        let mut fmu = Instance::new(info, &format!("prop-{seed}-{sequence}"), resources);
        prepare(&fmu, &mut rng);
        take_messages();
        let mut phase = Phase::Instantiated;
        let mut t0 = 0.0;
        let mut time = 0.0;
        // Saved states with the shadow (phase, time) they restore.
        let mut saved: Vec<(fmi2FMUstate, Phase, f64)> = Vec::new();
        let mut serialized: Option<(Vec<u8>, Phase, f64)> = None;
        for _ in 0..calls {
            tally.calls += 1;
            // Mostly random; biased so that sequences get initialised, recover and step
            // often enough to exercise the stepping states too.
            let action = match phase {
                Phase::Error if rng.chance(0.4) => 13,
                Phase::Instantiated if rng.chance(0.5) => 100,
                Phase::StepComplete if rng.chance(0.4) => 4,
                _ => rng.below(20),
            };
            let (status, what): (fmi2Status, String) = match action {
                0 => {
                    let start =
                        *rng.pick(&[0.0, 0.0, 1.5, 1e7, 1.7e9, -3.0, f64::NAN, f64::INFINITY]);
                    let s = fmu.setup(start);
                    let expect = if phase == Phase::Instantiated && start.is_finite() {
                        OK
                    } else {
                        ERROR
                    };
                    assert_eq!(
                        s,
                        expect,
                        "{}",
                        context(&format!("setup({start}) in {phase:?}"))
                    );
                    if s == OK {
                        t0 = start;
                        time = start;
                    }
                    (s, format!("setup {start}"))
                }
                100 => {
                    let start = *rng.pick(&[0.0, 0.0, 0.0, 1e7, 1.7e9]);
                    assert_eq!(fmu.setup(start), OK, "{}", context("setup"));
                    (t0, time) = (start, start);
                    assert_eq!(fmu.enter(), OK, "{}", context("enter"));
                    let s = fmu.exit();
                    assert!(matches!(s, OK | WARNING | ERROR), "{}", context("exit"));
                    if s != ERROR {
                        phase = Phase::StepComplete;
                    }
                    (s, format!("initialise at {start}"))
                }
                1 => {
                    let s = fmu.enter();
                    let expect = if phase == Phase::Instantiated {
                        OK
                    } else {
                        ERROR
                    };
                    assert_eq!(s, expect, "{}", context(&format!("enter in {phase:?}")));
                    if s == OK {
                        phase = Phase::Init;
                    }
                    (s, "enter".into())
                }
                2 | 3 => {
                    let s = fmu.exit();
                    if phase == Phase::Init {
                        // The model may refuse its parameters (then Error).
                        assert!(matches!(s, OK | WARNING | ERROR), "{}", context("exit"));
                        phase = if s == ERROR {
                            Phase::Error
                        } else {
                            Phase::StepComplete
                        };
                    } else {
                        assert_eq!(s, ERROR, "{}", context(&format!("exit in {phase:?}")));
                    }
                    (s, "exit".into())
                }
                4..=7 => {
                    let h = *rng.pick(&[
                        0.01,
                        0.05,
                        0.02,
                        0.1,
                        0.07,
                        1e-6,
                        0.0,
                        -0.01,
                        1e5,
                        1e300,
                        f64::NAN,
                        f64::INFINITY,
                    ]);
                    let t = if rng.chance(0.9) {
                        time
                    } else {
                        time + *rng.pick(&[1.0, -0.5, 1e-3, 1e9])
                    };
                    let s = fmu.step(t, h);
                    let legal =
                        phase == Phase::StepComplete && h.is_finite() && h > 0.0 && t == time;
                    if legal {
                        assert!(
                            matches!(s, OK | WARNING | DISCARD | ERROR),
                            "{}",
                            context("step")
                        );
                    } else {
                        assert_eq!(
                            s,
                            ERROR,
                            "{}",
                            context(&format!("step({t}, {h}) in {phase:?} at {time}"))
                        );
                    }
                    match s {
                        OK | WARNING => {
                            tally.steps_ok += 1;
                            time += h;
                            let (ts, now) = fmu.time();
                            assert_eq!(ts, OK);
                            assert!(
                                (now - time).abs() <= twolink_fmi2::instant_tolerance(t0, time),
                                "{}",
                                context(&format!("clock {now} vs {time}"))
                            );
                            time = now;
                        }
                        DISCARD => {
                            tally.discarded += 1;
                            phase = Phase::StepFailed;
                        }
                        _ => phase = Phase::Error,
                    }
                    (s, format!("step {t} {h}"))
                }
                8 | 9 => {
                    // A random Real variable (or a value reference that is none).
                    let var = if rng.chance(0.9) {
                        Some(*rng.pick(&reals))
                    } else {
                        None
                    };
                    let vr = var.map_or(*rng.pick(&[999u32, 0, u32::MAX]), |v| v.vr);
                    let value = random_real(&mut rng, var);
                    let s = fmu.set_real(vr, value);
                    let expect = match var {
                        Some(v) => expected_set_real(v, value, phase),
                        None => ERROR,
                    };
                    assert_eq!(
                        s,
                        expect,
                        "{}",
                        context(&format!("set {vr} = {value} in {phase:?}"))
                    );
                    if s == ERROR {
                        phase = Phase::Error;
                    } else if matches!(phase, Phase::Init | Phase::StepComplete) && rng.chance(0.5)
                    {
                        // What was set reads back (parameters and inputs are fields).
                        let (g, back) = fmu.get_real(vr);
                        assert!(matches!(g, OK | WARNING), "{}", context("read back"));
                        assert_eq!(back.to_bits(), value.to_bits(), "{}", context("read back"));
                    }
                    (s, format!("set {vr} {value}"))
                }
                10 => {
                    if integers.is_empty() {
                        continue;
                    }
                    let (vr, typical) = *rng.pick(integers);
                    let value = if rng.chance(0.8) {
                        *rng.pick(typical)
                    } else {
                        *rng.pick(&[0, -1, 10_000, 10_001, i32::MAX, i32::MIN])
                    };
                    let s = fmu.set_integer(vr, value);
                    let in_range = match info.variable(vr, VarType::Integer).map(|v| v.kind) {
                        Some(VarKind::Integer { min, max, .. }) => {
                            min.is_none_or(|m| value >= m) && max.is_none_or(|m| value <= m)
                        }
                        _ => false,
                    };
                    let expect = if in_range && matches!(phase, Phase::Instantiated | Phase::Init) {
                        OK
                    } else {
                        ERROR
                    };
                    assert_eq!(
                        s,
                        expect,
                        "{}",
                        context(&format!("set integer {vr} = {value} in {phase:?}"))
                    );
                    if s == ERROR {
                        phase = Phase::Error;
                    }
                    (s, format!("set integer {vr} {value}"))
                }
                11 => {
                    let readable = !matches!(phase, Phase::Instantiated);
                    let s = if readable && phase != Phase::Error {
                        let v = fmu.reals(&outputs);
                        assert!(
                            v.iter().all(|x| x.is_finite()),
                            "{}",
                            context(&format!("outputs {v:?}"))
                        );
                        OK
                    } else {
                        let (s, _) = fmu.get_real(outputs[0]);
                        if !readable {
                            assert_eq!(s, ERROR, "{}", context("read before init"));
                            phase = Phase::Error;
                        }
                        s
                    };
                    (s, "read outputs".into())
                }
                12 => {
                    let s = fmu.terminate();
                    if matches!(phase, Phase::StepComplete | Phase::StepFailed) {
                        assert_eq!(s, OK, "{}", context("terminate"));
                        phase = Phase::Terminated;
                    } else {
                        assert_eq!(s, ERROR, "{}", context(&format!("terminate in {phase:?}")));
                        phase = Phase::Error;
                    }
                    (s, "terminate".into())
                }
                13 => {
                    let s = fmu.reset();
                    assert_eq!(s, OK, "{}", context("reset"));
                    phase = Phase::Instantiated;
                    t0 = 0.0;
                    time = 0.0;
                    (s, "reset".into())
                }
                14 => {
                    let (s, state) = fmu.get_state();
                    assert_eq!(s, OK, "{}", context("get state"));
                    saved.push((state, phase, time));
                    (s, "get state".into())
                }
                15 => {
                    if saved.is_empty() {
                        continue;
                    }
                    let (state, p, t) = *rng.pick(&saved);
                    let s = fmu.set_state(state);
                    assert_eq!(s, OK, "{}", context("set state"));
                    phase = p;
                    time = t;
                    tally.states_restored += 1;
                    (s, "set state".into())
                }
                16 => {
                    if saved.is_empty() {
                        continue;
                    }
                    let i = rng.below(saved.len());
                    let (state, p, t) = saved[i];
                    let (s, bytes) = fmu.serialize(state);
                    assert_eq!(s, OK, "{}", context("serialize"));
                    serialized = Some((bytes, p, t));
                    if rng.chance(0.3) {
                        assert_eq!(fmu.free_state(state), OK);
                        saved.swap_remove(i);
                    }
                    (s, "serialize".into())
                }
                17 | 18 => {
                    let Some((bytes, p, t)) = serialized.clone() else {
                        continue;
                    };
                    // Intact, or corrupted in one of the ways a file or a network can.
                    let mut b = bytes.clone();
                    let corruption = rng.below(6);
                    match corruption {
                        0 => {}
                        1 => {
                            let i = rng.below(b.len());
                            b[i] ^= 1 << rng.below(8);
                        }
                        2 => {
                            let i = rng.below(b.len());
                            b[i] = b[i].wrapping_add(1 + rng.below(255) as u8);
                        }
                        3 => b.truncate(rng.below(b.len())),
                        4 => b.extend((0..1 + rng.below(64)).map(|_| rng.next_u64() as u8)),
                        _ => {
                            let n = rng.below(2 * bytes.len());
                            b = (0..n).map(|_| rng.next_u64() as u8).collect();
                        }
                    }
                    let (s, state) = fmu.deserialize(&b);
                    if b == bytes {
                        assert_eq!(s, OK, "{}", context("deserialize intact"));
                        assert_eq!(fmu.set_state(state), OK);
                        phase = p;
                        time = t;
                        saved.push((state, p, t));
                        tally.states_restored += 1;
                    } else {
                        assert_eq!(
                            s,
                            ERROR,
                            "{}",
                            context(&format!("corruption {corruption} accepted"))
                        );
                        tally.states_refused += 1;
                        phase = Phase::Error;
                    }
                    (s, format!("deserialize ({corruption})"))
                }
                _ => {
                    const CHOICES: [&[&str]; 4] = [
                        &["logEvents"],
                        &[],
                        &["logStatusError"],
                        &["noSuchCategory"],
                    ];
                    let cats: &[&str] = CHOICES[rng.below(CHOICES.len())];
                    let on = rng.chance(0.5);
                    let s = fmu.set_debug_logging(on, cats);
                    let expect = if cats == ["noSuchCategory"] {
                        ERROR
                    } else {
                        OK
                    };
                    assert_eq!(s, expect, "{}", context("set debug logging"));
                    if s == ERROR {
                        phase = Phase::Error;
                    }
                    (s, format!("debug logging {on} {cats:?}"))
                }
            };
            if std::env::var_os("FMU_HOST_TRACE").is_some() {
                eprintln!("sequence {sequence}: {what} -> {status}");
            }
            assert!(
                matches!(status, OK | WARNING | DISCARD | ERROR),
                "{}",
                context(&what)
            );
            // Every fmi2Error moves the instance to the Error state (FMI 2.0 4.2.4).
            if status == ERROR {
                phase = Phase::Error;
            }
            let messages = take_messages();
            if status != OK {
                tally.refused += usize::from(status == ERROR);
                // fmi-sys logs Error as Error, Warning as Warn and Discard as Trace.
                let said = messages.iter().any(|(who, level, _)| {
                    who == &fmu.name && (*level <= log::Level::Warn || *level == log::Level::Trace)
                });
                assert!(
                    said,
                    "{}",
                    context(&format!("{what} returned {status} without a message"))
                );
            }
        }
        // Calls on a freed instance are refused; a double free is harmless.
        fmu.free();
        if rng.chance(0.2) {
            assert_eq!(
                fmu.step(time, 0.01),
                ERROR,
                "{}",
                context("step after free")
            );
            assert_eq!(fmu.reset(), ERROR, "{}", context("reset after free"));
            unsafe { fmi2FreeInstance(fmu.c) };
        }
        tally.sequences += 1;
    }
    tally
}

/// A pointer this library never handed out is refused without being read (an unmapped
/// address would crash the test if it were).
pub fn foreign_pointers_are_refused() {
    for address in [0x1000_usize, 0x7, usize::MAX - 15] {
        let foreign = address as fmi2Component;
        let vr = 1u32;
        let mut v = 0.0;
        unsafe {
            assert_eq!(fmi2DoStep(foreign, 0.0, 0.1, 1), ERROR);
            assert_eq!(fmi2GetReal(foreign, &vr, 1, &mut v), ERROR);
            assert_eq!(fmi2Reset(foreign), ERROR);
            assert_eq!(fmi2SetFMUstate(foreign, std::ptr::null_mut()), ERROR);
            fmi2FreeInstance(foreign);
        }
    }
}

/// The message text of an instance, for assertions on wording.
pub fn text(messages: &[(String, log::Level, String)]) -> String {
    messages
        .iter()
        .map(|(_, _, m)| m.as_str())
        .collect::<Vec<_>>()
        .join("\n")
}

/// Serialized state bytes with `payload` in the documented frame (magic, version,
/// length, payload, CRC-32): how a test crafts a state that passes the checksum so that
/// the field validation behind it is what refuses it.
pub fn reframe(original: &[u8], payload: &[u8]) -> Vec<u8> {
    let mut b = original[..12].to_vec();
    b.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    b.extend_from_slice(payload);
    let crc = crc32fast::hash(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

/// The payload of a framed state.
pub fn payload(bytes: &[u8]) -> &[u8] {
    &bytes[20..bytes.len() - 4]
}

/// `payload` with the MessagePack value following the key `key` (a str) replaced by
/// `value` (already encoded), the first occurrence.
pub fn replace_value(payload: &[u8], key: &str, old_len: usize, value: &[u8]) -> Vec<u8> {
    let mut marker = vec![0xa0 | key.len() as u8];
    marker.extend_from_slice(key.as_bytes());
    let at = payload
        .windows(marker.len())
        .position(|w| w == marker.as_slice())
        .unwrap_or_else(|| panic!("key {key} not in the state"))
        + marker.len();
    let mut out = payload[..at].to_vec();
    out.extend_from_slice(value);
    out.extend_from_slice(&payload[at + old_len..]);
    out
}

/// A NUL-terminated copy of a C string from the FMU (for names in messages).
pub fn c(s: fmi2String) -> String {
    unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned()
}
