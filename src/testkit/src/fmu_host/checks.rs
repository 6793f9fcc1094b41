//! The checks every FMU's reliability tests run, on a [`Fixture`] of the FMU.

use super::Instance;

/// What the shared reliability checks need of an FMU: instances, and one step of a
/// deterministic run that depends on which instance runs it.
pub trait Fixture: Sync {
    /// A new instance called `name`, not yet initialised.
    fn instance(&self, name: &str) -> Instance;
    /// Communication point `k` of run `which` on an initialised instance: its inputs
    /// set, one step taken (its status checked), and the bits of the values it compares.
    fn step(&self, fmu: &Instance, k: usize, which: usize) -> Vec<u64>;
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
