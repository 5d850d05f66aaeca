//! The lab session (core's `session::Session`) explored exhaustively with
//! stateright: every interleaving of three clients' requests, the host's
//! work and the run's events, breadth-first up to a bounded depth, each
//! invariant a `Property::always`. A broken one fails with the shortest
//! trace that breaks it (kept as a regression test in `session_props.rs`).

#![allow(clippy::unwrap_used)]

mod session_harness;

use session_harness::{Act, Req, World};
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

    /// Three clients connected and said Hello (client 1 controls): the
    /// depth goes to what they do, not to the order they arrived in (the
    /// property test covers arrivals).
    fn init_states(&self) -> Vec<World> {
        let mut w = World::new();
        for c in 1..=3 {
            w.step(&Act::Connect(c));
            w.step(&Act::Request(c, Req::Hello));
        }
        assert!(w.broken.is_empty());
        w.steps = 0;
        vec![w]
    }

    /// Every action but a second Hello (always refused, the property test
    /// sends it): depth for what matters.
    fn actions(&self, s: &World, out: &mut Vec<Act>) {
        s.actions(out);
        out.retain(|a| !matches!(a, Act::Request(_, Req::Hello)));
    }

    fn next_state(&self, s: &World, a: Act) -> Option<World> {
        let mut n = s.clone();
        n.step(&a);
        n.steps = 0;
        Some(n)
    }

    fn properties(&self) -> Vec<Property<Self>> {
        // stateright takes fn pointers: one closure without captures each.
        macro_rules! holds {
            ($($i:literal),*) => {
                vec![$(Property::always(INVARIANTS[$i], |_, s: &World| {
                    !s.broken.contains(&INVARIANTS[$i])
                })),*]
            };
        }
        let mut p: Vec<Property<Self>> = holds!(0, 1, 2, 3, 4, 5, 6, 7, 8, 9);
        p.push(Property::always(
            "no other invariant broke",
            |_, s: &World| s.broken.iter().all(|b| INVARIANTS.contains(b)),
        ));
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
        .unwrap_or(8);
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
