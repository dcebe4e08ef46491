//! Shared by the transport's tests with an iceoryx2 config of their own.

use std::os::unix::ffi::OsStrExt;
use std::path::Path;

use iceoryx2::prelude::*;

/// Makes `root` and `prefix` this process's global iceoryx2 config, the one
/// iceoryx2's cleanup falls back to for a dead node whose details are gone
/// (as they are after a failed cleanup).
pub fn setup(root: &Path, prefix: &str) {
    std::fs::create_dir_all(root).unwrap();
    let file = root.join("iceoryx2.toml");
    std::fs::write(
        &file,
        format!(
            "[global]\nroot-path = \"{}/\"\nprefix = \"{prefix}\"\n",
            root.display()
        ),
    )
    .unwrap();
    let file = FilePath::new(file.as_os_str().as_bytes()).unwrap();
    let config = Config::setup_global_config_from_file(&file).unwrap();
    assert_eq!(config.global.prefix.as_bytes(), prefix.as_bytes());
}
