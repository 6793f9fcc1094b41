//! Where the recorded rows go: the in-memory [`Trajectory`] or any [`RowSink`].

use crate::error::CosimError;
use twolink_fmi_import::LogMessage;

/// The recorded trajectory: one row per communication point (N + 1 rows).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Column labels (without `time`).
    pub names: Vec<String>,
    pub time: Vec<f64>,
    /// One vector per column, each as long as `time`.
    pub columns: Vec<Vec<f64>>,
}

impl Trajectory {
    /// The column called `name`.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        if name == "time" {
            return Some(&self.time);
        }
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
    }

    pub fn len(&self) -> usize {
        self.time.len()
    }

    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }
}

/// Where [`CoSimulation::run_into`] puts the recorded rows, as they are produced: a
/// run of 10⁹ steps to a CSV file ([`crate::CsvFileSink`]) then needs memory for one
/// row, not for the trajectory. [`Trajectory`] is the in-memory sink.
pub trait RowSink {
    /// Called once, before the first row, with the column labels (without `time`).
    fn begin(&mut self, names: &[String]) -> Result<(), CosimError>;
    /// One row: the communication point `t_k` and the recorded values in label order.
    fn row(&mut self, time: f64, values: &[f64]) -> Result<(), CosimError>;
}

impl RowSink for Trajectory {
    fn begin(&mut self, names: &[String]) -> Result<(), CosimError> {
        self.names = names.to_vec();
        self.time.clear();
        self.columns = vec![Vec::new(); names.len()];
        Ok(())
    }

    fn row(&mut self, time: f64, values: &[f64]) -> Result<(), CosimError> {
        self.time.push(time);
        for (c, v) in self.columns.iter_mut().zip(values) {
            c.push(*v);
        }
        Ok(())
    }
}

/// The trajectory and every instance's log after a successful run.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub trajectory: Trajectory,
    /// `(instance name, its log messages)` in step order.
    pub logs: Vec<(String, Vec<LogMessage>)>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trajectory_sink_collects_rows_in_order() {
        let mut t = Trajectory {
            names: vec![],
            time: vec![9.0],
            columns: vec![],
        };
        t.begin(&["a".into(), "b".into()]).unwrap();
        t.row(0.0, &[1.0, 2.0]).unwrap();
        t.row(0.5, &[3.0, 4.0]).unwrap();
        assert_eq!(t.time, [0.0, 0.5]);
        assert_eq!(t.column("b").unwrap(), [2.0, 4.0]);
    }
}
