//! What `twolink simulate --mpc` and `twolink ssp` share for a plant + controller pair
//! of any shape: the wiring (`--connect`, else by names), the coupling, and the
//! controller's references.

use anyhow::Result;
use std::path::Path;
use twolink_cosim::closed_loop::{self, parse_connection};
use twolink_cosim::{read_model_description, Coupling, VarRef};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CouplingArg {
    /// Read the controller after setting its inputs (no delay)
    FeedThrough,
    /// Every connection one communication step late (outputs read right after each step)
    Jacobi,
    /// As jacobi, every connection 0 before the first step (fmpy's SSP runner)
    JacobiFromZero,
}

impl From<CouplingArg> for Coupling {
    fn from(c: CouplingArg) -> Self {
        match c {
            CouplingArg::FeedThrough => Coupling::FeedThrough,
            CouplingArg::Jacobi => Coupling::Jacobi,
            CouplingArg::JacobiFromZero => Coupling::JacobiFromZero,
        }
    }
}

/// `--connect A.x=B.y` items, parsed.
pub fn connections(items: &[String]) -> Result<Vec<(VarRef, VarRef)>> {
    Ok(items
        .iter()
        .map(|s| parse_connection(s))
        .collect::<Result<_, _>>()?)
}

/// The wiring of the pair: `explicit`, else by names (checked: the loop is closed).
pub fn wiring(
    plant: &Path,
    controller: &Path,
    explicit: &[(VarRef, VarRef)],
) -> Result<Vec<(VarRef, VarRef)>> {
    // From the archives alone: `simulate` asks this before it loads the pair to run it.
    let plant = read_model_description(plant)?;
    let controller = read_model_description(controller)?;
    Ok(closed_loop::wiring(&plant, &controller, explicit)?)
}

/// The controller's references under `explicit` wiring (else by names): its Real
/// inputs no connection drives.
pub fn references(
    plant: &Path,
    controller: &Path,
    explicit: &[(VarRef, VarRef)],
) -> Result<Vec<String>> {
    let connections = wiring(plant, controller, explicit)?;
    let controller = read_model_description(controller)?;
    Ok(closed_loop::references(&controller, &connections)
        .into_iter()
        .map(String::from)
        .collect())
}
