//! Build script of `aifm._core`: embeds `AIFM_SOURCE_HASH`, a SHA-256 over the Rust sources
//! compiled into the extension, so that Python can tell a stale build from a checkout
//! (`aifm/__init__.py` recomputes the same hash from the files).
//!
//! The hash covers every regular file under `env-core/src`, `bindings/shm/src` and
//! `bindings/python/src` (paths relative to the workspace root, `/`-separated, sorted
//! byte-wise). For each file it digests `path`, a NUL byte, the length of the contents in
//! decimal, a newline, then the contents. Missing directories contribute nothing.

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// Source directories, relative to the workspace root.
const DIRS: [&str; 3] = ["env-core/src", "bindings/shm/src", "bindings/python/src"];

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let root = manifest.join("../..");
    println!("cargo:rerun-if-changed=build.rs");
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    for dir in DIRS {
        // cargo scans a directory given to rerun-if-changed recursively (file mtimes)
        println!("cargo:rerun-if-changed=../../{dir}");
        collect(&root, &root.join(dir), &mut files);
    }
    files.sort_by(|a, b| a.0.as_bytes().cmp(b.0.as_bytes()));
    let mut h = Sha256::new();
    for (rel, path) in &files {
        let data = std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
        h.update(rel.as_bytes());
        h.update(b"\0");
        h.update(format!("{}\n", data.len()).as_bytes());
        h.update(&data);
    }
    let hex: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    println!("cargo:rustc-env=AIFM_SOURCE_HASH={hex}");
}

/// Every regular file under `dir`, with its path relative to `root`.
fn collect(root: &Path, dir: &Path, out: &mut Vec<(String, PathBuf)>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        let Ok(t) = e.file_type() else { continue };
        if t.is_dir() {
            collect(root, &p, out);
        } else if t.is_file() {
            let rel = p.strip_prefix(root).unwrap_or(&p);
            let parts: Vec<String> =
                rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
            out.push((parts.join("/"), p));
        }
    }
}
