//! Finding and running the `povray` executable.

use std::path::PathBuf;

/// How to install POV-Ray, for error messages.
pub const INSTALL_HINT: &str =
    "install POV-Ray (Debian/Ubuntu: `apt-get install povray`; other systems: https://www.povray.org/download/)";

/// The `povray` executable on `PATH`, if any.
pub fn povray_path() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join("povray"))
        .find(|p| is_executable(p))
}

/// Whether `povray` is installed (on `PATH`). Cheap: looks at the file system only.
pub fn povray_available() -> bool {
    povray_path().is_some()
}

#[cfg(unix)]
fn is_executable(p: &std::path::Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p)
        .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        .unwrap_or(false)
}

#[cfg(not(unix))]
fn is_executable(p: &std::path::Path) -> bool {
    p.is_file()
}
