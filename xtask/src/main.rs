//! piezolab's build and test steps: `cargo xtask test` runs every test,
//! `cargo xtask lab` builds the wasm and starts the lab.
mod web;

fn main() {}
