//! hw-bridge.
fn main() {}
