//! The automatic horizon and order rules (see the crate docs).

/// The order that was used and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OrderChoice {
    pub order: usize,
    pub automatic: bool,
    /// One-sentence justification, e.g. the gap that selected it.
    pub reason: String,
    /// The largest order the automatic search considered.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub searched: Option<usize>,
}

/// The automatic horizon rule (see the crate docs) for an upper order bound, outputs `l`,
/// inputs `m` and `n_samples` estimation samples.
pub fn auto_horizon(n_max: usize, m: usize, l: usize, n_samples: usize) -> usize {
    let min_i = n_max.div_ceil(l) + 1;
    let mut i = (2 * (n_max + 1).div_ceil(l)).max(10).max(min_i);
    while i > min_i {
        let q = 2 * i * (m + l);
        if n_samples + 1 >= 2 * i + 10 * q {
            break;
        }
        i -= 1;
    }
    i
}

/// The automatic order rule (see the crate docs) on singular values sorted decreasingly.
pub fn choose_order(sv: &[f64], n_max: usize) -> OrderChoice {
    let kmax = n_max.min(sv.len().saturating_sub(1)).max(1);
    let floor = sv.first().copied().unwrap_or(0.0) * 1e-15;
    let gap = |k: usize| -> f64 {
        // log10(σ_k / σ_{k+1}), k 1-based
        (sv[k - 1].max(floor) / sv.get(k).copied().unwrap_or(0.0).max(floor)).log10()
    };
    if sv.len() < 2 {
        return OrderChoice {
            order: 1,
            automatic: true,
            reason: "only one singular value".into(),
            searched: Some(1),
        };
    }
    let gaps: Vec<f64> = (1..=kmax).map(gap).collect();
    let best = gaps.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let order = (1..=kmax)
        .rev()
        .find(|&k| gaps[k - 1] >= best - 0.3)
        .unwrap_or(1);
    let kbest = (1..=kmax).find(|&k| gaps[k - 1] == best).unwrap_or(order);
    let reason = if order == kbest {
        format!(
            "largest singular-value gap: σ{order}/σ{} = {:.3} ({:.2} decades), searched 1..={kmax}",
            order + 1,
            10f64.powf(gaps[order - 1]),
            gaps[order - 1]
        )
    } else {
        format!(
            "σ{order}/σ{} = {:.3} ({:.2} decades) is within 0.3 decades of the largest gap \
             (at {kbest}: {:.2} decades); the larger order is taken, searched 1..={kmax}",
            order + 1,
            10f64.powf(gaps[order - 1]),
            gaps[order - 1],
            best
        )
    };
    OrderChoice {
        order,
        automatic: true,
        reason,
        searched: Some(kmax),
    }
}
