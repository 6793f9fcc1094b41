//! Reliability of the plant FMU, over its C ABI in process: random call
//! sequences, corrupted and crafted serialized states, a fuzz of the state
//! deserialiser, stiff damping, large start times, errors reaching the host whatever
//! the log categories, threads and a thousand live instances.

#![allow(clippy::undocumented_unsafe_blocks)]

use twolink_testkit::fmu_host as host;

use host::{take_messages, text, Instance, Rng, DISCARD, ERROR, OK};
use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmParams, ArmState, Integrator, Method, RK4_MAX_SUBSTEP};
use twolink_plant::vr::*;
use twolink_plant::INFO;

const STATE: [u32; 4] = [Q1, Q2, DQ1, DQ2];

fn plant(name: &str) -> Instance {
    Instance::new(&INFO, name, None)
}

/// A deterministic torque per step and instance (a few hundred N·m).
fn torque(k: usize, which: usize) -> [f64; 2] {
    let t = k as f64 * 0.01;
    let w = 1.0 + which as f64 * 0.01;
    [300.0 * (w * t).sin() + 800.0, 200.0 * (2.0 * w * t).cos()]
}

/// The plant in the shared checks: steps of 0.01 s under [`torque`], the state compared.
struct Plant;

impl host::Fixture for Plant {
    fn instance(&self, name: &str) -> Instance {
        plant(name)
    }
    fn step(&self, fmu: &Instance, k: usize, which: usize) -> Vec<u64> {
        let tau = torque(k, which);
        assert_eq!(fmu.set_real(TAU1, tau[0]), OK);
        assert_eq!(fmu.set_real(TAU2, tau[1]), OK);
        assert_eq!(fmu.step(k as f64 * 0.01, 0.01), OK);
        fmu.reals(&STATE).iter().map(|v| v.to_bits()).collect()
    }
}

/// `steps` steps of 0.01 s under [`torque`]; the bits of the state after each.
fn trajectory(fmu: &Instance, which: usize, steps: usize) -> Vec<u64> {
    let mut bits = Vec::with_capacity(4 * steps);
    for k in 0..steps {
        let tau = torque(k, which);
        assert_eq!(fmu.set_real(TAU1, tau[0]), OK);
        assert_eq!(fmu.set_real(TAU2, tau[1]), OK);
        assert_eq!(fmu.step(k as f64 * 0.01, 0.01), OK);
        bits.extend(fmu.reals(&STATE).iter().map(|v| v.to_bits()));
    }
    bits
}

#[test]
fn ten_thousand_random_call_sequences_return_correct_statuses() {
    let prepare = |_: &Instance, _: &mut Rng| {};
    let tally = host::random_sequences(&INFO, None, &[], &prepare, 20261216, 10_000, 24);
    eprintln!("plant property test: {tally:?}");
    assert_eq!(tally.sequences, 10_000);
    // The sequences did reach the interesting places.
    assert!(tally.steps_ok > 10_000, "{tally:?}");
    assert!(tally.discarded > 1_000, "{tally:?}");
    assert!(tally.states_refused > 500, "{tally:?}");
    assert!(tally.states_restored > 1_000, "{tally:?}");
}

/// A real state after 50 steps of a run, serialized.
fn real_state(fmu: &Instance) -> Vec<u8> {
    fmu.init(0.0);
    trajectory(fmu, 0, 50);
    let (s, state) = fmu.get_state();
    assert_eq!(s, OK);
    let (s, bytes) = fmu.serialize(state);
    assert_eq!(s, OK);
    bytes
}

#[test]
fn every_single_byte_corruption_of_a_real_state_is_refused() {
    // A corruption the checksum missed could change the trajectory silently. Every
    // position, two corruptions each.
    let fmu = plant("corrupt");
    let bytes = real_state(&fmu);
    let (s, intact) = fmu.deserialize(&bytes);
    assert_eq!(s, OK);
    assert_eq!(fmu.set_state(intact), OK);
    let mut refused = 0;
    for i in 0..bytes.len() {
        for change in [0xffu8, 0x01] {
            let mut b = bytes.clone();
            b[i] ^= change;
            let (s, _) = fmu.deserialize(&b);
            assert_eq!(s, ERROR, "byte {i} ^ {change:#x} was accepted");
            assert_eq!(fmu.reset(), OK);
            refused += 1;
        }
    }
    let log = text(&take_messages());
    assert!(log.contains("serialized FMU state refused"), "{log}");
    eprintln!(
        "plant: {refused} corruptions of a {}-byte state refused",
        bytes.len()
    );
}

#[test]
fn crafted_states_with_a_valid_checksum_are_refused_field_by_field() {
    let fmu = plant("crafted");
    let bytes = real_state(&fmu);
    let payload = host::payload(&bytes).to_vec();
    let nan = {
        let mut v = vec![0x94, 0xcb];
        v.extend_from_slice(&f64::NAN.to_bits().to_be_bytes());
        v
    };
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        // q1 = NaN in the simulated state (array of four f64: replace the first).
        (
            "q1 = NaN",
            host::reframe(&bytes, &host::replace_value(&payload, "state", 10, &nan)),
            "`q1` = NaN must be a finite number",
        ),
        (
            "max_substep = -1",
            host::reframe(
                &bytes,
                &host::replace_value(&payload, "max_substep", 9, &{
                    let mut v = vec![0xcb];
                    v.extend_from_slice(&(-1.0f64).to_bits().to_be_bytes());
                    v
                }),
            ),
            "`max_substep` = -1 is outside its declared range",
        ),
        (
            "integrator = 7",
            // A positive fixint: one byte, the default 1 → 7.
            host::reframe(
                &bytes,
                &host::replace_value(&payload, "integrator", 1, &[0x07]),
            ),
            "`integrator` = 7 is outside its declared range",
        ),
        (
            "trailing byte inside the frame",
            host::reframe(&bytes, &[payload.as_slice(), &[0xc0]].concat()),
            "trailing",
        ),
        (
            "1 MiB of trailing bytes",
            [bytes.as_slice(), &vec![0u8; 1 << 20]].concat(),
            "trailing bytes",
        ),
        (
            "a future format version",
            {
                let mut b = bytes.clone();
                b[8] = 3;
                host::reframe(&b, &payload)
            },
            "format version 3",
        ),
    ];
    for (what, crafted, words) in cases {
        take_messages();
        let (s, _) = fmu.deserialize(&crafted);
        assert_eq!(s, ERROR, "{what} was accepted");
        let log = text(&take_messages());
        assert!(log.contains(words), "{what}: {log}");
        assert_eq!(fmu.reset(), OK);
    }
}

#[test]
fn arbitrary_bytes_never_deserialize_and_never_panic() {
    // A fuzz of the deserialiser: random buffers, and random payloads in a valid frame
    // (right magic, version, length and checksum), so that the MessagePack parser and
    // the field checks behind the checksum see arbitrary input too.
    let fmu = plant("fuzz");
    let template = real_state(&fmu);
    let mut rng = Rng::new(7);
    let mut tried = 0;
    let mut accepted = 0;
    for round in 0..20_000 {
        let n = rng.below(512);
        let random: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
        let bytes = if round % 2 == 0 {
            random
        } else {
            // A real payload with a random stretch overwritten, re-framed.
            let mut p = host::payload(&template).to_vec();
            let at = rng.below(p.len());
            for (i, b) in random.iter().take(1 + rng.below(16)).enumerate() {
                if at + i < p.len() {
                    p[at + i] = *b;
                }
            }
            host::reframe(&template, &p)
        };
        let (s, state) = fmu.deserialize(&bytes);
        if round % 2 == 0 {
            assert_eq!(
                s,
                ERROR,
                "round {round}: {} random bytes accepted",
                bytes.len()
            );
        } else if s == OK {
            // A mutation that is still a valid state (a number changed into another
            // allowed one): it must then behave like one.
            accepted += 1;
            assert_eq!(fmu.set_state(state), OK);
            let (s, t) = fmu.time();
            if s == OK {
                let step = fmu.step(t, 0.01);
                assert!(matches!(step, OK | host::WARNING | host::DISCARD | ERROR));
            }
            assert_eq!(fmu.free_state(state), OK);
        } else {
            assert_eq!(s, ERROR);
        }
        assert_eq!(fmu.reset(), OK);
        tried += 1;
    }
    let log = text(&take_messages());
    assert!(!log.contains("internal error"), "a panic was caught: {log}");
    eprintln!("plant: {tried} arbitrary states: {accepted} valid mutations, the rest refused");
}

#[test]
fn stiff_damping_gives_the_physical_result_not_garbage() {
    // b1 = 1e6 at a fixed default substep would make q1 reach 119 rad in 10 s with
    // every step fmi2OK. Expected: joint 1 is all but locked (its torque is 0), the
    // energy never rises, and the run equals a 16 times finer integration.
    let fmu = plant("stiff");
    assert_eq!(fmu.setup(0.0), OK);
    assert_eq!(fmu.set_real(B1, 1e6), OK);
    assert_eq!(fmu.enter(), OK);
    assert_eq!(fmu.exit(), OK);
    let start = fmu.reals(&STATE);
    let p = ArmParams {
        b1: 1e6,
        b2: 100.0,
        ..ArmParams::default()
    };
    // Below the stiffness bound of either method.
    let fine = Integrator::new(Method::Rk4, RK4_MAX_SUBSTEP / 16.0).unwrap();
    let mut reference = ArmState::from_array([start[0], start[1], start[2], start[3]]);
    let mut energy = p.total_energy(&reference.q, &reference.dq);
    for k in 0..1000 {
        assert_eq!(fmu.step(k as f64 * 0.01, 0.01), OK, "{:?}", take_messages());
        reference = fine
            .advance(&p, &reference, Vector2::zeros(), 0.01)
            .unwrap();
        let x = fmu.reals(&STATE);
        let e = p.total_energy(&Vector2::new(x[0], x[1]), &Vector2::new(x[2], x[3]));
        assert!(e <= energy + 1e-9 * energy.abs(), "step {k}: energy rose");
        energy = e;
    }
    let x = fmu.reals(&STATE);
    assert!((x[0] - start[0]).abs() < 1e-3, "q1 moved to {}", x[0]);
    assert!((x[1] - reference.q[1]).abs() < 1e-9 && (x[0] - reference.q[0]).abs() < 1e-9);
    // Damping beyond any substep is refused with a message, never integrated.
    let too_stiff = plant("too-stiff");
    assert_eq!(too_stiff.setup(0.0), OK);
    assert_eq!(too_stiff.set_real(B1, 1e300), OK);
    assert_eq!(too_stiff.enter(), OK);
    assert_eq!(too_stiff.exit(), OK);
    take_messages();
    assert_eq!(too_stiff.step(0.0, 0.01), DISCARD);
    assert!(text(&take_messages()).contains("too stiff"));
}

#[test]
fn communication_points_are_checked_relative_to_the_start_time() {
    // A tolerance of 1e-9·|t| would accept a point 1 s off at t0 = 1.7e9.
    for t0 in [1e7, 1.7e9] {
        let fmu = plant("late");
        fmu.init(t0);
        for k in 0..20 {
            assert_eq!(
                fmu.step(t0 + k as f64 * 0.05, 0.05),
                OK,
                "t0 = {t0}, k = {k}"
            );
        }
        let now = t0 + 1.0;
        let (s, before) = fmu.get_state();
        assert_eq!(s, OK);
        for off in [1.0, -1.0, 1e-3, 1e-4] {
            assert_eq!(
                fmu.step(now + off, 0.05),
                ERROR,
                "t0 = {t0}: {off} s off accepted"
            );
            assert!(text(&take_messages()).contains("currentCommunicationPoint"));
            assert_eq!(fmu.set_state(before), OK);
        }
        // The exact point (as t0 + k·h rounds it) is still accepted.
        assert_eq!(fmu.step(now, 0.05), OK);
    }
}

#[test]
fn errors_reach_the_host_whatever_categories_are_enabled() {
    // Errors reach the host whatever fmi2SetDebugLogging enabled (e.g. only "logEvents").
    for categories in [&["logEvents"][..], &["logStatusWarning"], &[]] {
        for on in [true, false] {
            let fmu = plant("categories");
            assert_eq!(fmu.set_debug_logging(on, categories), OK);
            take_messages();
            assert_eq!(fmu.step(0.0, 0.01), ERROR);
            let log = text(&take_messages());
            assert!(
                log.contains("fmi2DoStep is not allowed"),
                "{categories:?} {on}: {log}"
            );
        }
    }
}

#[test]
fn foreign_pointers_are_refused_without_being_read() {
    host::foreign_pointers_are_refused();
}

#[test]
fn eight_and_sixteen_threads_are_bit_identical_to_serial() {
    host::threads_are_bit_identical_to_serial(&Plant, 300);
}

#[test]
fn a_thousand_live_instances_each_keep_their_own_state() {
    host::live_instances_keep_their_own_state(&Plant, 20);
}
