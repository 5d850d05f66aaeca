//! The wasm build and the browser tests.
