//! The QP sequence of the scheduled bench written out for other solvers
//! (`SCHEDULED_QP_DUMP=dir`, read by `benches/mpc/bench_ltv.py`): per sample the
//! stage-wise LTV data and the condensed QP, both rebuilt here from their definitions
//! (the module documentation of `controller/schedule.rs` and of [`Mpc`]) through the
//! public API only, never read out of the controller:
//!
//! * stage `t` (the transition from `k+t` to `k+t+1`, deviation coordinates of the
//!   estimator's model `j`): `ξ[t+1] = Aₜ ξ[t] + Bₜ δuₜ + eₜ`,
//!   `y[t+1] = y0_j + Cₜ ξ[t+1] + hₜ`, `Aₜ, Bₜ, Cₜ, eₜ, hₜ` the schedule's weighted mean
//!   of the local models' augmented matrices and offset terms (each local model's estimator from
//!   [`Mpc::new`] with the same settings: the scheduled controller builds its local
//!   controllers so);
//! * the condensed QP `min ½ zᵀPz + qᵀz, A z ≤ b` in the moves, `P = 2H/σ`, `q = 2g/σ`,
//!   `H = SᵀQ_yS + Tᵀ(M⊗Q_u)T + I⊗Q_Δu + δI` with the controller's `δ`
//!   ([`Mpc::hessian_regularization`]), `S` and the free response by simulating the
//!   stage models, rows as [`Mpc`] orders them (per move and input: u_max, u_min,
//!   Δu_max, Δu_min);
//! * its minimiser from [`DualActiveSetQp`] (cold) and that solver's active rows; the
//!   run stops unless its first move equals the controller's within 1e-9 N·m.
//!
//! Files in `dir`: `qp_sequence.f64` (every sample's record, little-endian f64,
//! row-major arrays in the order of `fields` in `qp_sequence.json`) and
//! `qp_sequence.json` (sizes, fields, the constant constraint matrix, the weights and
//! bounds, the largest move difference found).

use nalgebra::{DMatrix, DVector};
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;
use twolink_controller::active_set::{ActiveSetStatus, DualActiveSetQp};
use twolink_controller::{Mpc, MpcSettings, MpcStep, SteadyStateKalman};
use twolink_lti::model_set::ModelSet;

/// Largest difference allowed between the first move of the rebuilt QP and the
/// controller's, relative to the largest move of the QP's minimiser (N·m over N·m): the
/// two QPs are the same up to the rounding of two constructions (about 1e-12 relative in
/// their entries, moves of hundreds of N·m).
const MOVE_TOLERANCE: f64 = 1e-10;

/// One stage of the LTV prediction.
struct Stage {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    e: DVector<f64>,
    h: DVector<f64>,
}

pub struct QpDump {
    dir: PathBuf,
    set: ModelSet,
    settings: MpcSettings,
    /// Each local model's estimator (augmented matrices).
    kalman: Vec<SteadyStateKalman>,
    /// `X_m = [state_offset_m; 0]`, the augmented state at each operating point.
    operating_states: Vec<DVector<f64>>,
    a: DMatrix<f64>,
    data: Vec<u8>,
    fields: Vec<(String, Vec<usize>)>,
    samples: usize,
    max_move_difference: f64,
    constrained_samples: usize,
}

/// `(move variable, kind)` rows of the condensed constraint matrix: per move `j` and input `i`,
/// `u_max`, `u_min`, `Δu_max`, `Δu_min` (finite bounds only), as [`Mpc`] orders them.
#[derive(Clone, Copy)]
enum Row {
    UMax(usize),
    UMin(usize),
    DuMax(usize),
    DuMin(usize),
}

fn rows(settings: &MpcSettings, nu: usize) -> Vec<(usize, Row)> {
    let mut out = Vec::new();
    for j in 0..settings.control_horizon {
        for i in 0..nu {
            let z = j * nu + i;
            if settings.u_max[i].is_finite() {
                out.push((z, Row::UMax(i)));
            }
            if settings.u_min[i].is_finite() {
                out.push((z, Row::UMin(i)));
            }
            if settings.du_max[i].is_finite() {
                out.push((z, Row::DuMax(i)));
            }
            if settings.du_min[i].is_finite() {
                out.push((z, Row::DuMin(i)));
            }
        }
    }
    out
}

impl QpDump {
    pub fn new(dir: PathBuf, set: &ModelSet, settings: &MpcSettings) -> QpDump {
        assert!(
            !settings.has_output_bounds(),
            "SCHEDULED_QP_DUMP: the dump covers input and rate bounds only"
        );
        let kalman: Vec<SteadyStateKalman> = set
            .models
            .iter()
            .map(|l| {
                Mpc::new(l.model.clone(), settings.clone())
                    .expect("local controller")
                    .estimator()
                    .clone()
            })
            .collect();
        let operating_states = set
            .models
            .iter()
            .zip(&kalman)
            .map(|(l, k)| {
                let mut x = DVector::zeros(k.a.nrows());
                x.rows_mut(0, l.state_offset.len())
                    .copy_from_slice(&l.state_offset);
                x
            })
            .collect();
        let nu = set.models[0].model.nu();
        let nz = nu * settings.control_horizon;
        let rows = rows(settings, nu);
        let mut a = DMatrix::zeros(rows.len(), nz);
        for (r, &(z, kind)) in rows.iter().enumerate() {
            let (j, i) = (z / nu, z % nu);
            match kind {
                // u_j = u[k−1] + Σ_{l ≤ j} Δu_l.
                Row::UMax(_) | Row::UMin(_) => {
                    let sign = if matches!(kind, Row::UMax(_)) {
                        1.0
                    } else {
                        -1.0
                    };
                    for l in 0..=j {
                        a[(r, l * nu + i)] = sign;
                    }
                }
                Row::DuMax(_) => a[(r, z)] = 1.0,
                Row::DuMin(_) => a[(r, z)] = -1.0,
            }
        }
        std::fs::create_dir_all(&dir).expect("SCHEDULED_QP_DUMP is a writable directory");
        QpDump {
            dir,
            set: set.clone(),
            settings: settings.clone(),
            kalman,
            operating_states,
            a,
            data: Vec::new(),
            fields: Vec::new(),
            samples: 0,
            max_move_difference: 0.0,
            constrained_samples: 0,
        }
    }

    /// The stage of one prediction step with `weights`, relative to model `j`.
    fn stage(&self, j: usize, weights: &[(usize, f64)]) -> Stage {
        let k0 = &self.kalman[j];
        let (n, nu, ny) = (k0.a.nrows(), k0.b.ncols(), k0.c.nrows());
        let mut stage = Stage {
            a: DMatrix::zeros(n, n),
            b: DMatrix::zeros(n, nu),
            c: DMatrix::zeros(ny, n),
            e: DVector::zeros(n),
            h: DVector::zeros(ny),
        };
        let (model_j, x_j) = (&self.set.models[j].model, &self.operating_states[j]);
        for &(m, w) in weights {
            let k = &self.kalman[m];
            let model_m = &self.set.models[m].model;
            let dx = &self.operating_states[m] - x_j;
            let e = &dx - &k.a * &dx - &k.b * (&model_m.u0 - &model_j.u0);
            let h = (&model_m.y0 - &model_j.y0) - &k.c * &dx;
            stage.a += &k.a * w;
            stage.b += &k.b * w;
            stage.c += &k.c * w;
            stage.e += e * w;
            stage.h += h * w;
        }
        stage
    }

    /// `Y − 1⊗y0_j` along `stages` from `ξ[0] = x`, input deviation `d` before the first
    /// move and the moves `dz` (held after the control horizon).
    fn simulate(
        stages: &[Stage],
        nc: usize,
        x: &DVector<f64>,
        d: &DVector<f64>,
        dz: &[f64],
    ) -> DVector<f64> {
        let (nu, ny) = (d.len(), stages[0].c.nrows());
        let mut xi = x.clone();
        let mut du = d.clone();
        let mut y = DVector::zeros(ny * stages.len());
        for (t, s) in stages.iter().enumerate() {
            if t < nc {
                for i in 0..nu {
                    du[i] += dz[t * nu + i];
                }
            }
            xi = &s.a * &xi + &s.b * &du + &s.e;
            y.rows_mut(t * ny, ny).copy_from(&(&s.c * &xi + &s.h));
        }
        y
    }

    fn push(&mut self, name: &str, shape: &[usize], values: impl IntoIterator<Item = f64>) {
        if self.samples == 0 {
            self.fields.push((name.to_string(), shape.to_vec()));
        }
        let before = self.data.len();
        for v in values {
            self.data.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(
            self.data.len() - before,
            8 * shape.iter().product::<usize>(),
            "field {name}"
        );
    }

    /// Record the sample the controller just computed: `u_last` the absolute input before
    /// it, `r` the preview given to it, `step` its result.
    pub fn record(&mut self, mpc: &Mpc, u_last: &[f64], r: &[f64], step: &MpcStep) {
        let s = self.settings.clone();
        let (np, nc) = (s.prediction_horizon, s.control_horizon);
        let j = mpc.state().model;
        let k_j = &self.kalman[j];
        let (n, nu, ny) = (k_j.a.nrows(), k_j.b.ncols(), k_j.c.nrows());
        let nz = nu * nc;
        let stages: Vec<Stage> = mpc
            .last_schedule()
            .iter()
            .map(|w| self.stage(j, w))
            .collect();
        assert_eq!(stages.len(), np, "one schedule entry per prediction step");
        let model_j = self.set.models[j].model.clone();
        let x_hat = DVector::from_column_slice(&step.x_filtered);
        let d = DVector::from_column_slice(u_last) - &model_j.u0;
        // The reference rows as the controller stacks them (the last one held).
        let reference = DVector::from_fn(ny * np, |k, _| {
            let rows = r.len() / ny;
            r[(k / ny).min(rows - 1) * ny + k % ny]
        });
        let zero_moves = vec![0.0; nz];
        let zero_x = DVector::zeros(n);
        let zero_d = DVector::zeros(nu);
        let base = Self::simulate(&stages, nc, &zero_x, &zero_d, &zero_moves);
        let mut dynamic = DMatrix::zeros(ny * np, nz);
        let mut unit = vec![0.0; nz];
        for c in 0..nz {
            unit[c] = 1.0;
            dynamic.set_column(
                c,
                &(Self::simulate(&stages, nc, &zero_x, &zero_d, &unit) - &base),
            );
            unit[c] = 0.0;
        }
        let y0 = DVector::from_fn(ny * np, |k, _| model_j.y0[k % ny]);
        let free = Self::simulate(&stages, nc, &x_hat, &d, &zero_moves) + y0;
        let qy = DVector::from_fn(ny * np, |k, _| {
            (s.output_weights[k % ny] / s.output_scale[k % ny]).powi(2)
        });
        let qu: Vec<f64> = (0..nu)
            .map(|i| (s.input_weights[i] / s.input_scale[i]).powi(2))
            .collect();
        let qdu: Vec<f64> = (0..nu)
            .map(|i| (s.input_rate_weights[i] / s.input_scale[i]).powi(2))
            .collect();
        let u_target = s
            .input_target
            .clone()
            .map(DVector::from_vec)
            .unwrap_or_else(|| model_j.u0.clone());
        // Move l is applied at the steps l..Nu−1 and, the last one, to the end of the
        // horizon: Σ_{j ≥ max(l, m)} mult_j = Np − max(l, m).
        let applied = |l: usize| (np - l) as f64;
        let delta = mpc.hessian_regularization();
        let weighted_s = DMatrix::from_fn(ny * np, nz, |k, c| qy[k] * dynamic[(k, c)]);
        let mut h = dynamic.transpose() * &weighted_s;
        for r in 0..nz {
            for c in 0..nz {
                if r % nu == c % nu {
                    h[(r, c)] += applied((r / nu).max(c / nu)) * qu[r % nu];
                }
            }
            h[(r, r)] += qdu[r % nu] + delta;
        }
        let mut g = weighted_s.transpose() * (&free - &reference);
        for r in 0..nz {
            g[r] += applied(r / nu) * qu[r % nu] * (u_last[r % nu] - u_target[r % nu]);
        }
        let sigma = h.diagonal().max();
        let p = &h * (2.0 / sigma);
        let q: Vec<f64> = g.iter().map(|v| 2.0 * v / sigma).collect();
        let b: Vec<f64> = rows(&s, nu)
            .iter()
            .map(|&(_, kind)| match kind {
                Row::UMax(i) => s.u_max[i] - u_last[i],
                Row::UMin(i) => u_last[i] - s.u_min[i],
                Row::DuMax(i) => s.du_max[i],
                Row::DuMin(i) => -s.du_min[i],
            })
            .collect();
        // Timed on the second of two identical builds and solves: the first brings the
        // data into the caches the dump's own work above has evicted (a solver called in
        // a loop, as the Python peers are, finds them there).
        let mut cold_time = 0.0;
        let mut solved = None;
        for _ in 0..2 {
            let t0 = Instant::now();
            let mut qp = DualActiveSetQp::new(&p, &self.a, 1000).expect("P positive definite");
            let (status, _) = qp.solve(&q, &b, false);
            cold_time = t0.elapsed().as_secs_f64();
            solved = Some((qp, status));
        }
        let (qp, status) = solved.expect("solved twice");
        assert_eq!(status, ActiveSetStatus::Solved, "sample {}", self.samples);
        let z = qp.solution().to_vec();
        let scale = z.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
        for (i, (zi, du)) in z.iter().zip(&step.du).enumerate() {
            let diff = (zi - du).abs();
            assert!(
                diff <= MOVE_TOLERANCE * scale,
                "sample {}: move {i} of the rebuilt QP differs from the controller's by {diff:e} N·m \
                 (largest move {scale:e} N·m)",
                self.samples
            );
            self.max_move_difference = self.max_move_difference.max(diff);
        }
        let mut active = vec![0.0; self.a.nrows()];
        for &row in qp.working_set() {
            active[row] = 1.0;
        }
        self.constrained_samples += usize::from(!qp.working_set().is_empty());

        let row_major = |m: &DMatrix<f64>| {
            let (r, c) = m.shape();
            (0..r * c)
                .map(move |k| m[(k / c, k % c)])
                .collect::<Vec<_>>()
        };
        let stacked =
            |f: &dyn Fn(&Stage) -> Vec<f64>| stages.iter().flat_map(f).collect::<Vec<_>>();
        let a_steps = stacked(&|st| row_major(&st.a));
        let b_steps = stacked(&|st| row_major(&st.b));
        let c_steps = stacked(&|st| row_major(&st.c));
        let e_steps = stacked(&|st| st.e.iter().copied().collect());
        let h_steps = stacked(&|st| st.h.iter().copied().collect());
        let p_rows = row_major(&p);
        let record: Vec<(&str, Vec<usize>, Vec<f64>)> = vec![
            ("a_steps", vec![np, n, n], a_steps),
            ("b_steps", vec![np, n, nu], b_steps),
            ("c_steps", vec![np, ny, n], c_steps),
            ("e_steps", vec![np, n], e_steps),
            ("h_steps", vec![np, ny], h_steps),
            ("x0", vec![n], x_hat.iter().copied().collect()),
            ("u_last", vec![nu], u_last.to_vec()),
            ("u0", vec![nu], model_j.u0.iter().copied().collect()),
            ("y0", vec![ny], model_j.y0.iter().copied().collect()),
            ("u_target", vec![nu], u_target.iter().copied().collect()),
            (
                "reference",
                vec![np, ny],
                reference.iter().copied().collect(),
            ),
            ("regularization", vec![1], vec![delta]),
            ("sigma", vec![1], vec![sigma]),
            ("p", vec![nz, nz], p_rows),
            ("q", vec![nz], q),
            ("b", vec![b.len()], b),
            ("z", vec![nz], z),
            ("active", vec![active.len()], active),
            ("du", vec![nu], step.du.clone()),
            ("u", vec![nu], step.u.clone()),
            ("active_set_cold_time", vec![1], vec![cold_time]),
            ("solve_time", vec![1], vec![step.solve_time]),
        ];
        for (name, shape, values) in record {
            self.push(name, &shape, values);
        }
        self.samples += 1;
    }

    /// Write the files; returns a one-line summary.
    pub fn finish(self) -> String {
        let s = &self.settings;
        let nu = self.set.models[0].model.nu();
        let ny = self.set.models[0].model.ny();
        let a_rows: Vec<Vec<f64>> = (0..self.a.nrows())
            .map(|r| self.a.row(r).iter().copied().collect())
            .collect();
        let header = json!({
            "samples": self.samples,
            "n": self.kalman[0].a.nrows(), "nu": nu, "ny": ny,
            "np": s.prediction_horizon, "nc": s.control_horizon,
            "fields": self.fields,
            "a": a_rows,
            "qy": (0..ny).map(|i| (s.output_weights[i] / s.output_scale[i]).powi(2)).collect::<Vec<_>>(),
            "qu": (0..nu).map(|i| (s.input_weights[i] / s.input_scale[i]).powi(2)).collect::<Vec<_>>(),
            "qdu": (0..nu).map(|i| (s.input_rate_weights[i] / s.input_scale[i]).powi(2)).collect::<Vec<_>>(),
            "u_min": s.u_min, "u_max": s.u_max, "du_min": s.du_min, "du_max": s.du_max,
            "max_move_difference": self.max_move_difference,
            "constrained_samples": self.constrained_samples,
        });
        std::fs::File::create(self.dir.join("qp_sequence.f64"))
            .and_then(|mut f| f.write_all(&self.data))
            .expect("writing qp_sequence.f64");
        std::fs::write(self.dir.join("qp_sequence.json"), header.to_string())
            .expect("writing qp_sequence.json");
        format!(
            "QP dump: {} samples in {}, first moves of the rebuilt QPs within {:.1e} N·m of the \
             controller's, {} with active bounds",
            self.samples,
            self.dir.display(),
            self.max_move_difference,
            self.constrained_samples
        )
    }
}
