//! Reliability of the plant FMU, over its C ABI in process: the shared suite of
//! `twolink_testkit::fmu_host` on the plant (random call sequences, corrupted and
//! crafted serialized states, a fuzz of the state deserialiser, errors reaching the
//! host whatever the log categories, threads and a thousand live instances), and the
//! plant's own: stiff damping, large start times.

#![allow(clippy::undocumented_unsafe_blocks)]

use twolink_testkit::fmu_host as host;

use host::{take_messages, text, Instance, Tally, DISCARD, ERROR, OK};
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
    fn label(&self) -> &'static str {
        "plant"
    }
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
    fn sequences(&self) -> host::Sequences {
        host::Sequences {
            info: &INFO,
            resources: None,
            integers: &[],
            seed: 20261216,
            sequences: 10_000,
            calls: 24,
            at_least: Tally {
                steps_ok: 10_001,
                discarded: 1_001,
                states_refused: 501,
                states_restored: 1_001,
                ..Tally::default()
            },
        }
    }
    fn state_steps(&self) -> usize {
        50
    }
    fn crafted_states(
        &self,
        _: &Instance,
        bytes: &[u8],
    ) -> Vec<(&'static str, Vec<u8>, &'static str)> {
        let payload = host::payload(bytes).to_vec();
        let nan = {
            let mut v = vec![0x94, 0xcb];
            v.extend_from_slice(&f64::NAN.to_bits().to_be_bytes());
            v
        };
        vec![
            // q1 = NaN in the simulated state (array of four f64: replace the first).
            (
                "q1 = NaN",
                host::reframe(bytes, &host::replace_value(&payload, "state", 10, &nan)),
                "`q1` = NaN must be a finite number",
            ),
            (
                "max_substep = -1",
                host::reframe(
                    bytes,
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
                    bytes,
                    &host::replace_value(&payload, "integrator", 1, &[0x07]),
                ),
                "`integrator` = 7 is outside its declared range",
            ),
            (
                "trailing byte inside the frame",
                host::reframe(bytes, &[payload.as_slice(), &[0xc0]].concat()),
                "trailing",
            ),
            (
                "1 MiB of trailing bytes",
                [bytes, &vec![0u8; 1 << 20]].concat(),
                "trailing bytes",
            ),
            (
                "a future format version",
                {
                    let mut b = bytes.to_vec();
                    b[8] = 4;
                    host::reframe(&b, &payload)
                },
                "format version 4",
            ),
        ]
    }
    fn fuzz(&self) -> host::Fuzz {
        host::Fuzz {
            seed: 7,
            rounds: 20_000,
            max_len: 512,
        }
    }
    fn finite_real(&self) -> (u32, &'static str) {
        (TAU1, "tau1")
    }
}

#[test]
fn ten_thousand_random_call_sequences_return_correct_statuses() {
    host::random_call_sequences_return_correct_statuses(&Plant);
}

#[test]
fn every_single_byte_corruption_of_a_real_state_is_refused() {
    host::every_single_byte_corruption_of_a_real_state_is_refused(&Plant);
}

#[test]
fn crafted_states_with_a_valid_checksum_are_refused_field_by_field() {
    host::crafted_states_with_a_valid_checksum_are_refused_field_by_field(&Plant);
}

#[test]
fn arbitrary_bytes_never_deserialize_and_never_panic() {
    host::arbitrary_bytes_never_deserialize_and_never_panic(&Plant);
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
    host::errors_reach_the_host_whatever_categories_are_enabled(&Plant);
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
