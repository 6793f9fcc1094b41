//! Reliability of the MPC FMU, over its C ABI in process: the shared suite of
//! `twolink_testkit::fmu_host` on the MPC (random call sequences, corrupted and crafted
//! serialized states, a fuzz of the state deserialiser, errors reaching the host
//! whatever the log categories, threads and a thousand live instances), and the MPC's
//! own: the memory budget (settings and restored states), model-set states, sample
//! counting at large start times.

#![allow(clippy::undocumented_unsafe_blocks)]

use twolink_testkit::fmu_host as host;

use host::{take_messages, text, Instance, Rng, Tally, ERROR, OK, WARNING};
use twolink_mpc::arm_info;
use twolink_mpc::vr::*;

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;
/// What is compared bit for bit between runs (solve_time is wall time).
const OUTPUTS: [u32; 3] = [TAU1, TAU2, SLACK];

fn resources() -> String {
    format!("file://{}/resources", env!("CARGO_MANIFEST_DIR"))
}

fn mpc(name: &str) -> Instance {
    Instance::new(arm_info(), name, Some(&resources()))
}

/// A deterministic measurement per communication point `k` (a settling response).
fn measure(fmu: &Instance, k: usize, which: usize) {
    let t = k as f64 * 0.05;
    let q1 = -HALF_PI + 0.01 * (0.7 * t + which as f64).sin();
    let q2 = HALF_PI - 0.3 * (-0.4 * t).exp();
    assert_eq!(fmu.set_real(Q1_MEAS, q1), OK);
    assert_eq!(fmu.set_real(Q2_MEAS, q2), OK);
}

/// The MPC in the shared checks: a measurement per 0.05 s point, its outputs compared.
struct Mpc;

impl host::Fixture for Mpc {
    fn label(&self) -> &'static str {
        "MPC"
    }
    fn instance(&self, name: &str) -> Instance {
        mpc(name)
    }
    fn step(&self, fmu: &Instance, k: usize, which: usize) -> Vec<u64> {
        measure(fmu, k, which);
        let bits = fmu.reals(&OUTPUTS).iter().map(|v| v.to_bits()).collect();
        let s = fmu.step(k as f64 * 0.05, 0.05);
        assert!(s == OK || s == WARNING, "step {k}: {:?}", take_messages());
        bits
    }
    fn sequences(&self) -> host::Sequences {
        host::Sequences {
            info: arm_info(),
            resources: Some(resources()),
            integers: &[(NP, &[3, 6, 10]), (NU, &[1, 2, 3])],
            seed: 20261217,
            sequences: 10_000,
            calls: 16,
            at_least: Tally {
                steps_ok: 5_001,
                states_refused: 101,
                states_restored: 301,
                ..Tally::default()
            },
        }
    }
    fn prepare_sequence(&self, fmu: &Instance, rng: &mut Rng) {
        // Small horizons keep each of the 10,000 sequences' initialisations cheap (the
        // default horizons are exercised by every other test).
        let np = *rng.pick(&[3, 4, 6, 8]);
        let nu = *rng.pick(&[1, 2]);
        assert_eq!(fmu.set_integer(NP, np), OK);
        assert_eq!(fmu.set_integer(NU, nu), OK);
    }
    fn state_steps(&self) -> usize {
        20
    }
    fn crafted_states(
        &self,
        fmu: &Instance,
        bytes: &[u8],
    ) -> Vec<(&'static str, Vec<u8>, &'static str)> {
        let payload = host::payload(bytes).to_vec();
        let f64_value = |v: f64| {
            let mut b = vec![0xcb];
            b.extend_from_slice(&v.to_bits().to_be_bytes());
            b
        };
        assert_eq!(samples_done(fmu), 20);
        let framed = |p: Vec<u8>| host::reframe(bytes, &p);
        vec![
            // np = 2³¹ − 1: the restored controller would have allocated 206 GB.
            (
                "np = 2^31 - 1",
                framed(host::replace_value(
                    &payload,
                    "np",
                    1,
                    &[0xce, 0x7f, 0xff, 0xff, 0xff],
                )),
                "`Np` = 2147483647 is outside its declared range",
            ),
            (
                "np = nu = 10000",
                framed(host::replace_value(
                    &host::replace_value(&payload, "np", 1, &[0xcd, 0x27, 0x10]),
                    "nu",
                    1,
                    &[0xcd, 0x27, 0x10],
                )),
                "budget of 256 MiB",
            ),
            (
                "ts = NaN",
                framed(host::replace_value(&payload, "ts", 9, &f64_value(f64::NAN))),
                "`Ts` = NaN must be a finite number",
            ),
            (
                "samples_done = 2^64 - 1",
                framed(host::replace_value(
                    &payload,
                    "samples_done",
                    1,
                    &[0xcf; 1]
                        .iter()
                        .chain(&[0xff; 8])
                        .copied()
                        .collect::<Vec<_>>(),
                )),
                "samples",
            ),
            (
                "samples_done = 21",
                framed(host::replace_value(&payload, "samples_done", 1, &[21])),
                "samples",
            ),
            // The estimate held by a local model a single model file does not have.
            (
                "local model 1 of a single model",
                framed(with_estimator_model(&payload, 1)),
                "held by local model 1, the model file has 1",
            ),
            // Refused without parsing them.
            (
                "100 MiB of trailing bytes",
                [bytes, &vec![0u8; 100 << 20]].concat(),
                "trailing bytes",
            ),
        ]
    }
    fn fuzz(&self) -> host::Fuzz {
        host::Fuzz {
            seed: 11,
            rounds: 10_000,
            max_len: 1024,
        }
    }
    fn finite_real(&self) -> (u32, &'static str) {
        (Q1_MEAS, "q1_meas")
    }
}

/// `steps` communication steps of `h` from `t0` (measurements on the 0.05 s grid of
/// `k·h`); the bits of the outputs at every point.
fn run(fmu: &Instance, t0: f64, h: f64, steps: usize, which: usize) -> Vec<u64> {
    let mut bits = Vec::new();
    for k in 0..steps {
        measure(fmu, ((k as f64 * h) / 0.05).floor() as usize, which);
        let out = fmu.reals(&OUTPUTS);
        bits.extend(out.iter().map(|v| v.to_bits()));
        let s = fmu.step(t0 + k as f64 * h, h);
        assert!(s == OK || s == WARNING, "step {k}: {:?}", take_messages());
    }
    bits
}

/// The controller's sample counter, read from a serialized state.
fn samples_done(fmu: &Instance) -> u64 {
    let (s, state) = fmu.get_state();
    assert_eq!(s, OK);
    let (s, bytes) = fmu.serialize(state);
    assert_eq!(s, OK);
    assert_eq!(fmu.free_state(state), OK);
    let payload = host::payload(&bytes);
    let key = b"\xacsamples_done";
    let at = payload.windows(key.len()).position(|w| w == key).unwrap() + key.len();
    let v = &payload[at..];
    match v[0] {
        0x00..=0x7f => u64::from(v[0]),
        0xcc => u64::from(v[1]),
        0xcd => u64::from(u16::from_be_bytes([v[1], v[2]])),
        0xce => u64::from(u32::from_be_bytes(v[1..5].try_into().unwrap())),
        0xcf => u64::from_be_bytes(v[1..9].try_into().unwrap()),
        m => panic!("unexpected marker {m:#x}"),
    }
}

#[test]
fn ten_thousand_random_call_sequences_return_correct_statuses() {
    host::random_call_sequences_return_correct_statuses(&Mpc);
}

#[test]
fn horizons_beyond_the_memory_budget_fail_initialisation_cleanly() {
    // Unchecked, Np = Nu = 10000 aborts the host ("memory allocation of 3200000000
    // bytes failed") and Np = 10000, Nu = 5 peaks at 3.1 GB.
    for (np, nu) in [(10_000, 10_000), (10_000, 5)] {
        let fmu = mpc("budget");
        assert_eq!(fmu.setup(0.0), OK);
        assert_eq!(fmu.set_integer(NP, np), OK);
        assert_eq!(fmu.set_integer(NU, nu), OK);
        assert_eq!(fmu.enter(), OK);
        take_messages();
        assert_eq!(fmu.exit(), ERROR);
        let log = text(&take_messages());
        assert!(
            log.contains("budget of 256 MiB") && log.contains(&format!("Np = {np}, Nu = {nu}")),
            "{log}"
        );
    }
    // Long but affordable horizons still work.
    let fmu = mpc("long");
    assert_eq!(fmu.setup(0.0), OK);
    assert_eq!(fmu.set_integer(NP, 1000), OK);
    assert_eq!(fmu.enter(), OK);
    assert_eq!(fmu.exit(), OK, "{:?}", take_messages());
}

#[test]
fn every_single_byte_corruption_of_a_real_state_is_refused() {
    host::every_single_byte_corruption_of_a_real_state_is_refused(&Mpc);
}

#[test]
fn crafted_states_with_a_valid_checksum_are_refused_field_by_field() {
    host::crafted_states_with_a_valid_checksum_are_refused_field_by_field(&Mpc);
}

/// A model-set file of two copies of the packaged model, at q2 = π/2 − 0.3 and π/2 (the
/// measurements of [`measure`] move from one to the other at about sample 35).
fn two_pose_set(dir: &std::path::Path) -> String {
    use twolink_lti::model_set::{LocalModel, ModelSet};
    let text = std::fs::read_to_string(format!(
        "{}/resources/model.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let model = twolink_lti::StateSpaceModel::from_json_str(&text, "model.json").unwrap();
    let local = |q2: f64| LocalModel {
        q: vec![-HALF_PI, q2],
        tau: model.u0.iter().copied().collect(),
        state_offset: vec![0.0; model.nx()],
        fit_percent: vec![],
        model: model.clone(),
    };
    let set = ModelSet::new(vec![local(HALF_PI - 0.3), local(HALF_PI)], None).unwrap();
    let path = dir.join("two_pose_set.json");
    set.save(&path).unwrap();
    path.display().to_string()
}

/// Where, in a payload, the value of `controller_state.model` (the local model holding
/// the estimate; a positive fixint) is.
fn estimator_model_at(payload: &[u8]) -> usize {
    let find = |key: &[u8], from: usize| {
        from + payload[from..]
            .windows(key.len())
            .position(|w| w == key)
            .unwrap()
            + key.len()
    };
    find(b"\xa5model", find(b"\xb0controller_state", 0))
}

fn estimator_model(bytes: &[u8]) -> u8 {
    let payload = host::payload(bytes);
    payload[estimator_model_at(payload)]
}

/// `payload` with `controller_state.model` set to `model` (< 128).
fn with_estimator_model(payload: &[u8], model: u8) -> Vec<u8> {
    let mut out = payload.to_vec();
    out[estimator_model_at(payload)] = model;
    out
}

#[test]
fn a_model_set_state_restores_exactly_and_refuses_a_local_model_it_does_not_have() {
    let dir = std::env::temp_dir().join(format!("twolink-mpc-set-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let set_path = two_pose_set(&dir);
    let start = || {
        let fmu = mpc("set");
        assert_eq!(fmu.set_string(MODEL_PATH, &set_path), OK);
        fmu.init(0.0);
        fmu
    };
    // 40 samples: the estimate moves from local model 0 to local model 1.
    let fmu = start();
    let first = run(&fmu, 0.0, 0.05, 40, 0);
    let (s, state) = fmu.get_state();
    assert_eq!(s, OK);
    let (s, bytes) = fmu.serialize(state);
    assert_eq!(s, OK);
    assert_eq!(estimator_model(&bytes), 1);
    let cont = |fmu: &Instance| output_bits_of_samples(fmu, 40..60);
    let expected = cont(&fmu);
    // Into a fresh instance (the single packaged model until the state arrives).
    let other = mpc("other");
    let (s, restored) = other.deserialize(&bytes);
    assert_eq!(s, OK, "{:?}", take_messages());
    assert_eq!(other.set_state(restored), OK);
    assert_eq!(cont(&other), expected);
    // Same run as an instance that never saved: saving changes nothing.
    assert_eq!(run(&start(), 0.0, 0.05, 40, 0), first);
    // A local model the set does not have.
    let payload = host::payload(&bytes).to_vec();
    take_messages();
    let crafted = host::reframe(&bytes, &with_estimator_model(&payload, 2));
    assert_eq!(fmu.deserialize(&crafted).0, ERROR);
    let log = text(&take_messages());
    assert!(
        log.contains("held by local model 2, the model file has 2"),
        "{log}"
    );
    // And every single-byte corruption of the model-set state.
    for i in 0..bytes.len() {
        let mut b = bytes.clone();
        b[i] ^= 0x01 << (i % 8);
        assert_eq!(fmu.deserialize(&b).0, ERROR, "byte {i} was accepted");
    }
    eprintln!(
        "MPC with a model set: {} single-byte corruptions refused",
        bytes.len()
    );
    assert_eq!(fmu.free_state(state), OK);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Samples `samples` (Ts = 0.05 s, measurements of `measure`): the bits of the outputs
/// read at each sample instant before its step.
fn output_bits_of_samples(fmu: &Instance, samples: std::ops::Range<usize>) -> Vec<u64> {
    samples
        .flat_map(|k| {
            measure(fmu, k, 0);
            let out = fmu.reals(&OUTPUTS);
            let s = fmu.step(k as f64 * 0.05, 0.05);
            assert!(s == OK || s == WARNING, "{:?}", take_messages());
            out.into_iter().map(f64::to_bits).collect::<Vec<_>>()
        })
        .collect()
}

/// A master that reads the torques at a sample instant and saves the state before the
/// step (to retry it, or fmusim's `--final-fmu-state-file` after its last output) saves
/// the computed, not yet committed move with the inputs it was computed from.
#[test]
fn a_state_saved_with_a_move_pending_restores_exactly() {
    let fmu = mpc("pending");
    fmu.init(0.0);
    run(&fmu, 0.0, 0.05, 10, 0);
    measure(&fmu, 10, 0);
    let pending: Vec<u64> = fmu.reals(&OUTPUTS).iter().map(|v| v.to_bits()).collect();
    let (s, state) = fmu.get_state();
    assert_eq!(s, OK);
    let (s, bytes) = fmu.serialize(state);
    assert_eq!(s, OK);
    assert_eq!(fmu.free_state(state), OK);
    // Ten more samples from the same inputs: the pending move is the first one committed.
    let cont = |fmu: &Instance| output_bits_of_samples(fmu, 10..20);
    let expected = cont(&fmu);
    assert_eq!(expected[..OUTPUTS.len()], pending[..]);
    let other = mpc("restored");
    let (s, restored) = other.deserialize(&bytes);
    assert_eq!(s, OK, "{:?}", take_messages());
    assert_eq!(other.set_state(restored), OK);
    assert_eq!(cont(&other), expected);
    assert_eq!(other.free_state(restored), OK);
}

#[test]
fn arbitrary_bytes_never_deserialize_and_never_panic() {
    host::arbitrary_bytes_never_deserialize_and_never_panic(&Mpc);
}

#[test]
fn samples_are_counted_from_the_start_time_whatever_it_is() {
    // Samples are counted from t0: 20 in 1 s whatever t0 (a tolerance relative to |t|
    // would give 21 at t0 = 1e7 and 54 at t0 = 1.7e9).
    for t0 in [0.0, 1e7, 1.7e9] {
        let fmu = mpc("count");
        fmu.init(t0);
        run(&fmu, t0, 0.05, 20, 0);
        assert_eq!(samples_done(&fmu), 20, "t0 = {t0}, h = 0.05");
        let fmu = mpc("count-fine");
        fmu.init(t0);
        run(&fmu, t0, 0.01, 100, 0);
        assert_eq!(samples_done(&fmu), 20, "t0 = {t0}, h = 0.01");
    }
    // And the controller does the same thing at any start time, bit for bit.
    let at = |t0: f64| {
        let fmu = mpc("same");
        fmu.init(t0);
        run(&fmu, t0, 0.01, 200, 0)
    };
    let reference = at(0.0);
    assert_eq!(at(1e7), reference);
    assert_eq!(at(1.7e9), reference);
}

#[test]
fn errors_reach_the_host_whatever_categories_are_enabled() {
    host::errors_reach_the_host_whatever_categories_are_enabled(&Mpc);
}

#[test]
fn foreign_pointers_are_refused_without_being_read() {
    host::foreign_pointers_are_refused();
}

#[test]
fn eight_and_sixteen_threads_are_bit_identical_to_serial() {
    host::threads_are_bit_identical_to_serial(&Mpc, 60);
}

#[test]
fn a_thousand_live_instances_each_keep_their_own_state() {
    host::live_instances_keep_their_own_state(&Mpc, 5);
}
