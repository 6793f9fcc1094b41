//! CSV fixtures in fmpy's layout (`"time"`, then the signals).

/// A 2-in 2-out first-order system under a clocked ±1 input (a new level every 5
/// samples, from the kit's generator at a fixed seed), sampled at 0.01 s:
/// `(t, [u1, u2], [x1, x2])` per row.
/// `x1' = 0.9 x1 + 0.1 u1`, `x2' = 0.7 x2 + 0.2 u2 + 0.05 u1` — identifiable at order 2.
pub fn first_order_rows(n: usize) -> Vec<(f64, [f64; 2], [f64; 2])> {
    let (mut x1, mut x2) = (0.0f64, 0.0f64);
    let mut rng = crate::rng::Rng::new(12345);
    let mut u = [0.0f64; 2];
    let mut rows = Vec::with_capacity(n);
    for k in 0..n {
        if k % 5 == 0 {
            for v in u.iter_mut() {
                *v = if rng.chance(0.5) { 1.0 } else { -1.0 };
            }
        }
        rows.push((k as f64 * 0.01, u, [x1, x2]));
        x1 = 0.9 * x1 + 0.1 * u[0];
        x2 = 0.7 * x2 + 0.2 * u[1] + 0.05 * u[0];
    }
    rows
}

/// [`first_order_rows`] as an identification CSV, columns `time,tau1,tau2,q1,q2`
/// (`n` rows).
pub fn good_csv(n: usize) -> String {
    let mut s = String::from("\"time\",\"tau1\",\"tau2\",\"q1\",\"q2\"\n");
    for (t, u, x) in first_order_rows(n) {
        s += &format!("{},{},{},{},{}\n", t, u[0], u[1], x[0], x[1]);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fixture_follows_its_difference_equations() {
        let rows = first_order_rows(50);
        for w in rows.windows(2) {
            let ((_, u, x), (_, _, next)) = (w[0], w[1]);
            assert_eq!(next[0], 0.9 * x[0] + 0.1 * u[0]);
            assert_eq!(next[1], 0.7 * x[1] + 0.2 * u[1] + 0.05 * u[0]);
        }
        assert!(rows
            .iter()
            .all(|(_, u, _)| u.iter().all(|v| v.abs() == 1.0)));
        let csv = good_csv(3);
        assert_eq!(csv.lines().count(), 4);
        assert!(csv.starts_with("\"time\",\"tau1\",\"tau2\",\"q1\",\"q2\"\n0,"));
    }
}
