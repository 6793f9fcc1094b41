//! Compiles the C logger shim (`csrc/logger_shim.c`).
//!
//! The FMI 2.0 logger callback is C-variadic (`const char* message, ...`), which stable
//! Rust cannot define. The shim formats the message with `vsnprintf` and forwards the
//! finished string, with the instance's `componentEnvironment`, to a plain Rust callback.

fn main() {
    println!("cargo:rerun-if-changed=csrc/logger_shim.c");
    cc::Build::new()
        .file("csrc/logger_shim.c")
        .warnings(true)
        .compile("twolink_fmi_import_logger_shim");
}
