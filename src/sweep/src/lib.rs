//! Robustness sweeps (`twolink sweep`): many closed loops of one plant + controller pair,
//! each with its parameters drawn from a spec, summarised in a table and a report.
//!
//! * [`spec`] — the TOML spec: loop, task, fixed settings, parameters and their
//!   distributions (uniform, normal, list, grid), samples, seed, metrics, criteria.
//! * [`draw`] — every parameter's value for every sample id, a pure function of (seed,
//!   parameter, id): the same on any thread, in any order, on any machine.
//! * [`run`] — a sweep made ready once ([`run::Prepared`]), one loaded FMU pair per
//!   thread ([`run::Worker`]) and the closed loop of each sample on the project's
//!   master; [`run::run_ids`] runs ids on all cores.
//! * [`metrics`] — what each run records (tracking errors, settling, peak inputs and
//!   rates, bound violations, QP failures) and the pass criteria.
//! * [`table`] — the results table (sorted, byte-reproducible), its timing file and the
//!   journal that makes a sweep resumable.
//! * [`session`] — local runs into a table, batches to standard output and their
//!   collection (the dask entry point `python -m twolink.sweep` drives these), the plan.
//! * [`report`] — the robustness report: summary table, histograms, error envelopes.

pub mod draw;
pub mod metrics;
pub mod report;
pub mod run;
pub mod session;
pub mod spec;
pub mod table;

pub use run::{Prepared, Row, Status, Worker};
pub use spec::Spec;
