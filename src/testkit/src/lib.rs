//! What the project's tests share, so that no test file carries its own copy: one
//! seeded pseudo-random generator ([`Rng`]), the CSV fixtures ([`csv`]), the check of
//! committed generated files ([`committed`]); with the
//! feature `fmu-host`, the in-process host of an FMU's C ABI (`fmu_host`); with the
//! feature `mock-fmu`, the mock FMU of the importer's and the master's tests
//! (`mock_fmu`). A dev-dependency of the crates whose tests use it; never a dependency
//! of the product.

pub mod committed;
pub mod csv;
#[cfg(feature = "fmu-host")]
pub mod fmu_host;
#[cfg(feature = "mock-fmu")]
pub mod mock_fmu;
mod rng;

pub use rng::Rng;
