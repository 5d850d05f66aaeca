//! wasm-bindgen layer over piezolab-core: thin, one forward per method.
