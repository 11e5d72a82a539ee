"""Gymnasium environments over the Rust core: the single env, the native vector env, wrappers."""
