//! The lab session (core's `session::Session`) explored exhaustively with
//! stateright: every interleaving of three clients' requests, the host's
//! work and the run's events, breadth-first up to a bounded depth, each
//! invariant a `Property::always`. A broken one fails with the shortest
//! trace that breaks it (kept as a regression test in `session_props.rs`).

#![allow(clippy::unwrap_used)]

mod session_harness;

use session_harness::{Act, World};
use stateright::{Checker, Model, Property};

struct SessionModel;

const INVARIANTS: [&str; 10] = [
    "at most one controller",
    "the controller is who the session says",
    "every request gets exactly one reply",
    "only the controller's Start puts the stage in motion",
    "one run on the stage at a time",
    "no sample of any run follows an e-stop until a new Start",
    "a stop or e-stop after a Start is never lost",
    "a silent controller always trips within its limit",
    "queue memory under its bound",
    "every client that saw a run start sees how it ended",
];

impl Model for SessionModel {
    type State = World;
    type Action = Act;

    fn init_states(&self) -> Vec<World> {
        vec![World::new()]
    }

    fn actions(&self, s: &World, out: &mut Vec<Act>) {
        s.actions(out);
    }

    fn next_state(&self, s: &World, a: Act) -> Option<World> {
        let mut n = s.clone();
        n.step(&a);
        n.steps = 0;
        Some(n)
    }

    fn properties(&self) -> Vec<Property<Self>> {
        let mut p: Vec<Property<Self>> = INVARIANTS
            .iter()
            .map(|&name| Property::always(name, move |_, s: &World| !s.broken.contains(&name)))
            .collect();
        p.push(Property::always("no other invariant broke", |_, s: &World| {
            s.broken.iter().all(|b| INVARIANTS.contains(b))
        }));
        p
    }
}

/// Every interleaving up to the depth holds every invariant. Depth and
/// state count are printed (`cargo test -p piezolab-core --test
/// session_model -- --nocapture`).
#[test]
fn every_interleaving_keeps_the_session_rules() {
    let depth: usize = std::env::var("SESSION_MODEL_DEPTH")
        .ok()
        .and_then(|d| d.parse().ok())
        .unwrap_or(7);
    let checker = SessionModel
        .checker()
        .target_max_depth(depth)
        .spawn_bfs()
        .join();
    println!(
        "session model: depth {depth}, {} unique states, {} states visited, max depth {}",
        checker.unique_state_count(),
        checker.state_count(),
        checker.max_depth()
    );
    checker.assert_properties();
}
