//! The reliability suite every FMU runs over its C ABI, on a [`Fixture`] of the FMU:
//! each FMU's `tests/reliability.rs` calls these from one `#[test]` each, and keeps
//! only the checks of its own physics or controller.

use super::{payload, random_sequences, reframe, take_messages, text, Instance, Tally};
use super::{DISCARD, ERROR, OK, WARNING};
use crate::Rng;
use twolink_fmi2::ModelInfo;

/// What the shared reliability checks need of an FMU: instances, one step of a
/// deterministic run that depends on which instance runs it, and the FMU's own numbers
/// for the checks that take them.
pub trait Fixture: Sync {
    /// The FMU's name in what the checks print ("plant", "MPC").
    fn label(&self) -> &'static str;
    /// A new instance called `name`, not yet initialised.
    fn instance(&self, name: &str) -> Instance;
    /// Communication point `k` of run `which` on an initialised instance: its inputs
    /// set, one step taken (its status checked), and the bits of the values it compares.
    fn step(&self, fmu: &Instance, k: usize, which: usize) -> Vec<u64>;
    /// The random call sequences' set-up and the least they must reach.
    fn sequences(&self) -> Sequences;
    /// Runs right after each random sequence's instantiation (e.g. small horizons, so
    /// that many sequences run quickly).
    fn prepare_sequence(&self, _fmu: &Instance, _rng: &mut Rng) {}
    /// Communication points of run 0 before [`real_state`] takes the state.
    fn state_steps(&self) -> usize;
    /// Serialized states made from `real` (taken on `fmu` by [`real_state`]) whose
    /// checksum is valid but which the FMU must refuse: (what, bytes, words its message
    /// must contain).
    fn crafted_states(
        &self,
        fmu: &Instance,
        real: &[u8],
    ) -> Vec<(&'static str, Vec<u8>, &'static str)>;
    /// The deserialiser fuzz's seed, rounds and longest random buffer.
    fn fuzz(&self) -> Fuzz;
    /// A Real variable that refuses NaN: (value reference, name).
    fn finite_real(&self) -> (u32, &'static str);
}

/// The random call sequences of an FMU ([`random_sequences`]).
pub struct Sequences {
    pub info: &'static ModelInfo,
    pub resources: Option<String>,
    /// (vr, typical values) of the Integer parameters to vary.
    pub integers: &'static [(u32, &'static [i32])],
    pub seed: u64,
    pub sequences: usize,
    /// Calls per sequence.
    pub calls: usize,
    /// The least each count must reach: the sequences did get to the interesting places
    /// (steps taken, steps discarded, states refused and restored).
    pub at_least: Tally,
}

/// The deserialiser fuzz of an FMU.
pub struct Fuzz {
    pub seed: u64,
    pub rounds: usize,
    /// Random buffers are shorter than this.
    pub max_len: usize,
}

/// `steps` points of run `which` on a fresh, initialised instance called `name`.
fn run_alone(fixture: &dyn Fixture, name: &str, which: usize, steps: usize) -> Vec<u64> {
    let fmu = fixture.instance(name);
    fmu.init(0.0);
    (0..steps)
        .flat_map(|k| fixture.step(&fmu, k, which))
        .collect()
}

/// 16 runs of `steps` points, serially and on 8 and 16 threads at once: the same bits.
pub fn threads_are_bit_identical_to_serial(fixture: &dyn Fixture, steps: usize) {
    let serial: Vec<Vec<u64>> = (0..16)
        .map(|i| run_alone(fixture, &format!("serial-{i}"), i, steps))
        .collect();
    for threads in [8, 16] {
        let parallel: Vec<Vec<u64>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..threads)
                .map(|i| {
                    scope.spawn(move || {
                        run_alone(fixture, &format!("thread-{threads}-{i}"), i, steps)
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (i, bits) in parallel.iter().enumerate() {
            assert_eq!(bits, &serial[i], "{threads} threads: instance {i} differs");
        }
    }
}

/// 1000 live instances stepped interleaved, one point each in turn, each on its own
/// run: every one gives the bits of its run alone.
pub fn live_instances_keep_their_own_state(fixture: &dyn Fixture, steps: usize) {
    let instances: Vec<Instance> = (0..1000)
        .map(|i| fixture.instance(&format!("many-{i}")))
        .collect();
    for fmu in &instances {
        fmu.init(0.0);
    }
    let mut results = vec![Vec::new(); instances.len()];
    for k in 0..steps {
        for (i, fmu) in instances.iter().enumerate() {
            results[i].extend(fixture.step(fmu, k, i));
        }
    }
    drop(instances);
    for i in [0, 1, 499, 999] {
        assert_eq!(
            results[i],
            run_alone(fixture, "alone", i, steps),
            "instance {i}"
        );
    }
}

/// Random call sequences, each call's status checked against a shadow of the FMI 2.0
/// state machine ([`random_sequences`]), reaching [`Sequences::at_least`].
pub fn random_call_sequences_return_correct_statuses(fixture: &dyn Fixture) {
    let spec = fixture.sequences();
    let prepare = |fmu: &Instance, rng: &mut Rng| fixture.prepare_sequence(fmu, rng);
    let tally = random_sequences(
        spec.info,
        spec.resources.as_deref(),
        spec.integers,
        &prepare,
        spec.seed,
        spec.sequences,
        spec.calls,
    );
    eprintln!("{} property test: {tally:?}", fixture.label());
    assert_eq!(tally.sequences, spec.sequences);
    let least = &spec.at_least;
    assert!(tally.steps_ok >= least.steps_ok, "{tally:?}");
    assert!(tally.discarded >= least.discarded, "{tally:?}");
    assert!(tally.states_refused >= least.states_refused, "{tally:?}");
    assert!(tally.states_restored >= least.states_restored, "{tally:?}");
}

/// A real state: [`Fixture::state_steps`] points of run 0 from t = 0, serialized.
pub fn real_state(fixture: &dyn Fixture, fmu: &Instance) -> Vec<u8> {
    fmu.init(0.0);
    for k in 0..fixture.state_steps() {
        fixture.step(fmu, k, 0);
    }
    let (s, state) = fmu.get_state();
    assert_eq!(s, OK);
    let (s, bytes) = fmu.serialize(state);
    assert_eq!(s, OK);
    bytes
}

/// Every byte of a real state flipped three ways (all bits, the lowest, one bit that
/// moves with the position): each refused by the checksum with a message. A corruption
/// the checksum missed could change the run silently.
pub fn every_single_byte_corruption_of_a_real_state_is_refused(fixture: &dyn Fixture) {
    let fmu = fixture.instance("corrupt");
    let bytes = real_state(fixture, &fmu);
    let (s, intact) = fmu.deserialize(&bytes);
    assert_eq!(s, OK);
    assert_eq!(fmu.set_state(intact), OK);
    let mut refused = 0;
    for i in 0..bytes.len() {
        let mut changes = vec![0xffu8, 0x01, 0x01 << (i % 8)];
        changes.dedup();
        for change in changes {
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
        "{}: {refused} corruptions of a {}-byte state refused",
        fixture.label(),
        bytes.len()
    );
}

/// The FMU's [`Fixture::crafted_states`]: each refused, with its words in the message.
pub fn crafted_states_with_a_valid_checksum_are_refused_field_by_field(fixture: &dyn Fixture) {
    let fmu = fixture.instance("crafted");
    let bytes = real_state(fixture, &fmu);
    for (what, crafted, words) in fixture.crafted_states(&fmu, &bytes) {
        take_messages();
        let (s, _) = fmu.deserialize(&crafted);
        assert_eq!(s, ERROR, "{what} was accepted");
        let log = text(&take_messages());
        assert!(log.contains(words), "{what}: {log}");
        assert_eq!(fmu.reset(), OK);
    }
}

/// A fuzz of the deserialiser: random buffers, and random payloads in a valid frame
/// (right magic, version, length and checksum), so that the MessagePack parser and the
/// field checks behind the checksum see arbitrary input too. Random buffers are
/// refused; a mutation that is still a valid state must behave like one; nothing panics.
pub fn arbitrary_bytes_never_deserialize_and_never_panic(fixture: &dyn Fixture) {
    let fuzz = fixture.fuzz();
    let fmu = fixture.instance("fuzz");
    let template = real_state(fixture, &fmu);
    let mut rng = Rng::new(fuzz.seed);
    let mut accepted = 0;
    for round in 0..fuzz.rounds {
        let n = rng.below(fuzz.max_len);
        let random: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
        let bytes = if round % 2 == 0 {
            random
        } else {
            // A real payload with a random stretch overwritten, re-framed.
            let mut p = payload(&template).to_vec();
            let at = rng.below(p.len());
            for (i, b) in random.iter().take(1 + rng.below(16)).enumerate() {
                if at + i < p.len() {
                    p[at + i] = *b;
                }
            }
            reframe(&template, &p)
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
            // A number changed into another allowed one.
            accepted += 1;
            assert_eq!(fmu.set_state(state), OK);
            let (s, t) = fmu.time();
            if s == OK {
                let step = fmu.step(t, 0.01);
                assert!(matches!(step, OK | WARNING | DISCARD | ERROR));
            }
            assert_eq!(fmu.free_state(state), OK);
        } else {
            assert_eq!(s, ERROR);
        }
        assert_eq!(fmu.reset(), OK);
    }
    let log = text(&take_messages());
    assert!(!log.contains("internal error"), "a panic was caught: {log}");
    eprintln!(
        "{}: {} arbitrary states: {accepted} valid mutations, the rest refused",
        fixture.label(),
        fuzz.rounds
    );
}

/// Errors reach the host whatever fmi2SetDebugLogging enabled (e.g. only "logEvents"):
/// a call out of sequence (fmi2DoStep before initialisation) and a NaN set on
/// [`Fixture::finite_real`].
pub fn errors_reach_the_host_whatever_categories_are_enabled(fixture: &dyn Fixture) {
    let (vr, name) = fixture.finite_real();
    for categories in [&["logEvents"][..], &["logStatusWarning"], &[]] {
        for on in [true, false] {
            let fmu = fixture.instance("categories");
            assert_eq!(fmu.set_debug_logging(on, categories), OK);
            take_messages();
            assert_eq!(fmu.step(0.0, 0.01), ERROR);
            let log = text(&take_messages());
            assert!(
                log.contains("fmi2DoStep is not allowed"),
                "{categories:?} {on}: {log}"
            );

            let fmu = fixture.instance("categories-nan");
            assert_eq!(fmu.set_debug_logging(on, categories), OK);
            take_messages();
            assert_eq!(fmu.set_real(vr, f64::NAN), ERROR);
            let log = text(&take_messages());
            let expected = format!("`{name}` (vr {vr}) was set to NaN");
            assert!(log.contains(&expected), "{categories:?} {on}: {log}");
        }
    }
}
