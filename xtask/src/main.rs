//! piezolab's build and test steps.
fn main() {}
