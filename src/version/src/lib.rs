//! The version `twolink --version` prints and every FMU this project writes records
//! (`generationTool`, and `version` without the commit).

/// Cargo's version of the project (the workspace's `version`).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The git commit this build comes from (12 hex digits), or empty when it was built
/// from a source tree without git.
pub const GIT_COMMIT: &str = env!("TWOLINK_GIT_COMMIT");

/// [`VERSION`], plus ` (git <commit>)` when the commit is known: the build's full name.
pub const BUILD: &str = env!("TWOLINK_BUILD");

/// What the FMUs' `generationTool` attribute says: `twolink` and [`BUILD`].
pub const GENERATION_TOOL: &str = concat!("twolink ", env!("TWOLINK_BUILD"));

/// [`GENERATION_TOOL`] without the commit: what the committed copies of the FMUs'
/// `modelDescription.xml` hold, so that they do not change with every commit.
pub const GENERATION_TOOL_RELEASE: &str = concat!("twolink ", env!("CARGO_PKG_VERSION"));

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn build_names_the_version_and_commit() {
        if GIT_COMMIT.is_empty() {
            assert_eq!(BUILD, VERSION);
        } else {
            assert_eq!(GIT_COMMIT.len(), 12);
            assert!(GIT_COMMIT.chars().all(|c| c.is_ascii_hexdigit()));
            assert_eq!(BUILD, format!("{VERSION} (git {GIT_COMMIT})"));
        }
        assert_eq!(GENERATION_TOOL, format!("twolink {BUILD}"));
        assert_eq!(GENERATION_TOOL_RELEASE, format!("twolink {VERSION}"));
    }
}
