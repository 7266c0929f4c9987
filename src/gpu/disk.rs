//! What the engine keeps on disk about an adapter between runs: the tuner's picks and the
//! driver's compiled pipelines. Both live in one cache directory, `UTM_CACHE_DIR` when set, else
//! the platform's user cache directory (`$XDG_CACHE_HOME/utm` or `~/.cache/utm` on Linux,
//! `~/Library/Caches/utm` on macOS, `%LOCALAPPDATA%\utm` on Windows). A cache that cannot be read
//! or written costs speed, never results: the engine carries on without it.

use std::path::{Path, PathBuf};

/// The cache directory, or `None` where the platform gives none.
pub fn cache_dir() -> Option<PathBuf> {
    let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(dir) = env("UTM_CACHE_DIR") {
        return Some(dir);
    }
    let base = if cfg!(target_os = "windows") {
        env("LOCALAPPDATA")
    } else if cfg!(target_os = "macos") {
        env("HOME").map(|h| h.join("Library").join("Caches"))
    } else {
        env("XDG_CACHE_HOME").or_else(|| env("HOME").map(|h| h.join(".cache")))
    };
    base.map(|b| b.join("utm"))
}

/// A file name part that names the adapter and its driver: what the cached data is valid for.
pub fn adapter_key(info: &wgpu::AdapterInfo) -> String {
    file_part(&format!("{:?}-{}-{}-{}-{}-{}", info.backend, info.vendor, info.device, info.name, info.driver, info.driver_info))
}

/// `raw` with every character but ASCII letters, digits, `-` and `.` replaced by `_`.
fn file_part(raw: &str) -> String {
    raw.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '.' { c } else { '_' }).collect()
}

/// FNV-1a of `bytes` (a stable fingerprint of the kernels' sources, not a security hash).
pub fn fingerprint(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// Write `data` to `path` through a temporary file and a rename, so a reader never sees half a file
/// (and two processes writing at once leave one whole file).
pub fn write_atomic(path: &Path, data: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, data)?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adapter_keys_are_file_names() {
        let k = file_part("Vulkan-65541-0-llvmpipe (LLVM 15.0.6, 256 bits)-llvmpipe-Mesa 22.3.6/x");
        assert_eq!(k, "Vulkan-65541-0-llvmpipe__LLVM_15.0.6__256_bits_-llvmpipe-Mesa_22.3.6_x");
        assert_ne!(fingerprint(b"a"), fingerprint(b"b"));
    }
}
