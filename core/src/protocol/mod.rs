#![doc = include_str!("PROTOCOL.md")]

pub mod device;
pub mod lab;
pub mod stream;
pub mod wire;

pub use wire::DecodeError;

/// Strategies for random messages, shared by the round-trip property tests
/// and the mutation fuzz test.
#[cfg(test)]
pub(crate) mod arb {
    use super::{device, lab};
    use alloc::string::String;
    // prop_oneof! expands to vec![], which no_std does not import.
    use alloc::vec;
    use alloc::vec::Vec;
    use proptest::collection::vec;
    use proptest::prelude::*;
    use proptest::strategy::ValueTree;

    /// Short strings of any printable characters, multi-byte ones included.
    pub fn text() -> impl Strategy<Value = String> {
        "\\PC{0,10}"
    }

    /// Any float, with the special values well represented.
    pub fn float() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -1e3..1e3f64,
            2 => any::<f64>(),
            1 => Just(f64::NAN),
            1 => Just(-0.0),
            1 => Just(f64::INFINITY),
        ]
    }

    fn role() -> impl Strategy<Value = lab::Role> {
        prop_oneof![Just(lab::Role::Observer), Just(lab::Role::Controller)]
    }

    fn run_info() -> impl Strategy<Value = lab::RunInfo> {
        (any::<u32>(), any::<u32>(), text(), any::<u64>(), float()).prop_map(
            |(run, owner, controller_kind, samples, ts_s)| lab::RunInfo {
                run,
                owner,
                controller_kind,
                samples,
                ts_s,
            },
        )
    }

    fn stage_facts() -> impl Strategy<Value = lab::StageFacts> {
        [
            float(),
            float(),
            float(),
            float(),
            float(),
            float(),
            float(),
        ]
        .prop_map(|v| lab::StageFacts {
            limits: crate::stage::StageLimits {
                u_min_v: v[0],
                u_max_v: v[1],
                u_safe_v: v[2],
                slew_v_per_s: v[3],
                y_min_um: v[4],
                y_max_um: v[5],
            },
            min_ts_s: v[6],
        })
    }

    /// Any lab request with any seq.
    pub fn client() -> impl Strategy<Value = (u32, lab::ClientMsg)> {
        use lab::ClientMsg as C;
        let msg = prop_oneof![
            (any::<u16>(), text()).prop_map(|(version, name)| C::Hello { version, name }),
            text().prop_map(|text| C::Load { text }),
            Just(C::Start),
            Just(C::Stop),
            Just(C::EStop),
            (text(), float()).prop_map(|(name, value)| C::SetParam { name, value }),
            Just(C::TakeControl),
            Just(C::Release),
            Just(C::Heartbeat),
            Just(C::QueueStatus),
            any::<u32>().prop_map(|run| C::Cancel { run }),
            (text(), text()).prop_map(|(text, request)| C::Tune { text, request }),
        ];
        (any::<u32>(), msg)
    }

    /// Any server message.
    pub fn server() -> impl Strategy<Value = lab::ServerMsg> {
        use lab::ServerMsg as S;
        let telemetry = (1u8..=6, 0usize..5).prop_flat_map(|(cols, rows)| {
            (
                any::<u32>(),
                any::<u64>(),
                Just(cols),
                vec(float(), rows * usize::from(cols)),
            )
                .prop_map(|(run, first_k, cols, values)| S::Telemetry {
                    run,
                    first_k,
                    cols,
                    values,
                })
        });
        prop_oneof![
            (
                any::<u16>(),
                any::<u32>(),
                role(),
                text(),
                stage_facts(),
                any::<u32>(),
                any::<u32>()
            )
                .prop_map(
                    |(version, client, role, backend, stage, watchdog_ms, max_frame)| {
                        S::Welcome {
                            version,
                            client,
                            role,
                            backend,
                            stage,
                            watchdog_ms,
                            max_frame,
                        }
                    }
                ),
            any::<u32>().prop_map(|seq| S::Ack { seq }),
            (any::<u32>(), any::<u16>(), text(), text()).prop_map(|(seq, c, path, message)| {
                S::Error {
                    seq,
                    code: lab::ErrorCode::from_code(c),
                    path,
                    message,
                }
            }),
            role().prop_map(|role| S::Role { role }),
            (proptest::option::of(run_info()), vec(run_info(), 0..4))
                .prop_map(|(running, waiting)| S::Queue { running, waiting }),
            (any::<u32>(), any::<u64>(), float(), vec(text(), 0..6)).prop_map(
                |(run, samples, ts_s, columns)| S::RunStarted {
                    run,
                    samples,
                    ts_s,
                    columns,
                }
            ),
            telemetry,
            (any::<u32>(), any::<u64>(), any::<u16>(), text()).prop_map(
                |(run, k, reason, message)| S::Trip {
                    run,
                    k,
                    reason,
                    message,
                }
            ),
            (
                any::<u32>(),
                [float(), float(), float(), float(), float()],
                any::<u64>(),
                any::<u64>()
            )
                .prop_map(|(run, t, overruns, samples)| S::Timing {
                    run,
                    rate_hz: t[0],
                    p50_us: t[1],
                    p99_us: t[2],
                    p999_us: t[3],
                    max_us: t[4],
                    overruns,
                    samples,
                }),
            (any::<u32>(), text()).prop_map(|(run, json)| S::Summary { run, json }),
            (any::<u32>(), text(), float(), any::<bool>()).prop_map(|(run, name, value, live)| {
                S::ParamSet {
                    run,
                    name,
                    value,
                    live,
                }
            }),
            (
                any::<u32>(),
                [any::<u32>(), any::<u32>(), any::<u32>()],
                float()
            )
                .prop_map(|(run, n, best_cost)| S::TuneProgress {
                    run,
                    iteration: n[0],
                    iterations: n[1],
                    evaluations: n[2],
                    best_cost,
                }),
            (any::<u32>(), text()).prop_map(|(run, json)| S::TuneResult { run, json }),
        ]
    }

    fn value() -> impl Strategy<Value = device::Value> {
        prop_oneof![
            any::<i32>().prop_map(device::Value::Code),
            float().prop_map(device::Value::F64),
        ]
    }

    /// Any host message with any seq.
    pub fn host() -> impl Strategy<Value = (u8, device::HostMsg)> {
        use device::HostMsg as H;
        let config = (
            any::<u32>(),
            any::<u16>(),
            [float(), float(), float(), float(), float(), float()],
        )
            .prop_map(|(ts_ns, watchdog_ms, v)| {
                let stage = crate::stage::StageLimits {
                    u_min_v: v[0],
                    u_max_v: v[1],
                    u_safe_v: v[2],
                    slew_v_per_s: f64::NAN,
                    y_min_um: v[4],
                    y_max_um: v[5],
                };
                H::Configure(device::Config::per_sample(ts_ns, watchdog_ms, stage, v[3]))
            });
        let msg = prop_oneof![
            any::<u16>().prop_map(|version| H::Hello { version }),
            config,
            (any::<u32>(), value()).prop_map(|(k, u)| H::SetOutput { k, u }),
            Just(H::Read),
            Just(H::StreamStart),
            Just(H::StreamStop),
            Just(H::Park),
            Just(H::Heartbeat),
            Just(H::GetStats),
        ];
        (any::<u8>(), msg)
    }

    /// Any device message with any seq.
    pub fn device() -> impl Strategy<Value = (u8, device::DeviceMsg)> {
        use device::DeviceMsg as D;
        let caps = (
            1u8..=31,
            1u8..=31,
            [float(), float(), float(), float()],
            any::<u32>(),
            any::<bool>(),
        )
            .prop_map(|(dac_bits, adc_bits, s, min_ts_ns, f)| D::HelloAck {
                version: 1,
                caps: device::Caps {
                    dac_bits,
                    dac_v_per_code: s[0],
                    dac_offset_v: s[1],
                    adc_bits,
                    adc_um_per_code: s[2],
                    adc_offset_um: s[3],
                    min_ts_ns,
                    encoding: if f {
                        device::Encoding::F64
                    } else {
                        device::Encoding::Codes
                    },
                },
            });
        let stats = [any::<u32>(); 6].prop_map(|s| {
            D::Stats(device::Stats {
                frames_rx: s[0],
                frames_bad: s[1],
                seq_gaps: s[2],
                late: s[3],
                stale: s[4],
                overruns: s[5],
            })
        });
        let msg = prop_oneof![
            caps,
            (any::<u32>(), value(), value(), any::<u16>()).prop_map(|(k, y, u_applied, late)| {
                D::Sample {
                    k,
                    y,
                    u_applied,
                    late,
                }
            }),
            any::<u8>().prop_map(|seq| D::Ack { seq }),
            (any::<u8>(), any::<u16>()).prop_map(|(seq, c)| D::Nak {
                seq,
                code: device::NakCode::from_code(c),
            }),
            any::<u16>().prop_map(|c| D::Fault {
                code: device::FaultCode::from_code(c),
            }),
            stats,
        ];
        (any::<u8>(), msg)
    }

    /// `n` values of `s`, the same on every run (proptest's fixed-seed runner).
    pub fn sample<S: Strategy>(s: S, n: usize) -> Vec<S::Value> {
        let mut runner = proptest::test_runner::TestRunner::deterministic();
        (0..n)
            .map(|_| s.new_tree(&mut runner).expect("strategy").current())
            .collect()
    }
}

/// The mutation fuzz test: valid frames, mutated (bits flipped, bytes set,
/// inserted, deleted, truncated, spliced, extended) and pure random bytes,
/// through every decoder. It counts the frames it tries and asserts the count.
#[cfg(test)]
mod fuzz {
    use super::wire::DecodeError;
    use super::{arb, device, lab};
    use crate::rng::Rng;
    use alloc::vec;
    use alloc::vec::Vec;

    /// A counting allocator (test binary only): the bytes each thread asks
    /// for, so a test can bound what one decode allocates.
    mod counting {
        use core::cell::Cell;
        use std::alloc::{GlobalAlloc, Layout, System};

        std::thread_local! {
            static BYTES: Cell<usize> = const { Cell::new(0) };
        }

        pub struct Counting;

        fn count(n: usize) {
            // try_with: a thread being torn down has no counter; skip it.
            let _ = BYTES.try_with(|b| b.set(b.get().saturating_add(n)));
        }

        // SAFETY: every method forwards to `System` with the caller's own
        // arguments, so `System`'s guarantees hold unchanged; the counter is
        // a const-initialised thread-local `Cell` without destructor, whose
        // access never allocates (no re-entry).
        #[allow(unsafe_code)]
        unsafe impl GlobalAlloc for Counting {
            unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
                count(layout.size());
                // SAFETY: forwarded unchanged (see above).
                unsafe { System.alloc(layout) }
            }
            unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
                count(layout.size());
                // SAFETY: forwarded unchanged (see above).
                unsafe { System.alloc_zeroed(layout) }
            }
            unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
                // SAFETY: forwarded unchanged (see above).
                unsafe { System.dealloc(ptr, layout) }
            }
            unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
                count(new_size);
                // SAFETY: forwarded unchanged (see above).
                unsafe { System.realloc(ptr, layout, new_size) }
            }
        }

        #[global_allocator]
        static GLOBAL: Counting = Counting;

        /// Bytes this thread allocated while running `f`.
        pub fn allocated<T>(f: impl FnOnce() -> T) -> (T, usize) {
            let before = BYTES.with(Cell::get);
            let out = f();
            (out, BYTES.with(Cell::get) - before)
        }
    }

    /// What one decode may allocate for an input of `n` bytes: every list
    /// and string is paid for by its wire bytes; the factor covers the
    /// in-memory size of a `String` (24 bytes) per 4-byte empty string.
    fn alloc_bound(n: usize) -> usize {
        8 * n + 64
    }

    /// One random mutation of `f`, drawing on `other` for splices.
    fn mutate(rng: &mut Rng, f: &mut Vec<u8>, other: &[u8]) {
        let pick = |rng: &mut Rng, n: usize| (rng.next_u64() % n.max(1) as u64) as usize;
        match rng.next_u64() % 8 {
            0 if !f.is_empty() => {
                let i = pick(rng, f.len());
                f[i] ^= 1 << (rng.next_u64() % 8);
            }
            1 if !f.is_empty() => {
                let i = pick(rng, f.len());
                f[i] = rng.next_u64() as u8;
            }
            2 => {
                let i = pick(rng, f.len() + 1);
                f.insert(i, rng.next_u64() as u8);
            }
            3 if !f.is_empty() => {
                let i = pick(rng, f.len());
                f.remove(i);
            }
            4 => {
                let n = pick(rng, f.len() + 1);
                f.truncate(n);
            }
            5 => {
                // Splice: our head, another frame's tail.
                let i = pick(rng, f.len() + 1);
                let j = pick(rng, other.len() + 1);
                f.truncate(i);
                f.extend_from_slice(&other[j..]);
            }
            6 => {
                // A length field set huge: the first 4 bytes after a random offset.
                let i = pick(rng, f.len() + 1);
                for (k, b) in [0xFF, 0xFF, 0xFF, 0x7F].into_iter().enumerate() {
                    if let Some(x) = f.get_mut(i + k) {
                        *x = b;
                    }
                }
            }
            _ => {
                let n = pick(rng, 16);
                f.extend((0..n).map(|_| rng.next_u64() as u8));
            }
        }
    }

    /// Random bytes of a random length below 128, with small kinds and
    /// version 1 often in place so that payload decoders are reached.
    fn random_frame(rng: &mut Rng) -> Vec<u8> {
        let n = (rng.next_u64() % 128) as usize;
        let mut f: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
        if rng.next_u64().is_multiple_of(2) && f.len() >= 4 {
            f[1] = 1;
            f[2] = 0;
            f[3] = 0;
        }
        f
    }

    /// Decodes `f` with every lab decoder; checks that nothing panics, that
    /// allocation is bounded by the input, and that whatever decodes is
    /// canonical (re-encodes to the same bytes).
    fn check_lab(f: &[u8]) -> bool {
        let (client, a) = counting::allocated(|| lab::ClientMsg::decode(f));
        assert!(
            a <= alloc_bound(f.len()),
            "client decode of {} bytes allocated {a}",
            f.len()
        );
        let (server, a) = counting::allocated(|| lab::ServerMsg::decode(f));
        assert!(
            a <= alloc_bound(f.len()),
            "server decode of {} bytes allocated {a}",
            f.len()
        );
        let (view, a) = counting::allocated(|| lab::TelemetryView::decode(f));
        assert_eq!(a, 0, "a telemetry view allocates nothing");
        let mut out = Vec::new();
        if let Ok((seq, m)) = &client {
            m.encode(*seq, &mut out);
            assert_eq!(out, f, "client frame not canonical: {m:?}");
        }
        if let Ok(m) = &server {
            out.clear();
            m.encode(&mut out);
            assert_eq!(out, f, "server frame not canonical: {m:?}");
        }
        match (&view, &server) {
            (Ok(Some(v)), Ok(lab::ServerMsg::Telemetry { values, .. })) => {
                assert_eq!(v.len(), values.len());
                assert!(8 * v.len() <= f.len());
            }
            (Ok(Some(_)), _) | (_, Ok(lab::ServerMsg::Telemetry { .. })) => {
                panic!("the view and the full decoder disagree on a telemetry frame")
            }
            _ => {}
        }
        // Every failure is an error with a reply; the reply itself encodes.
        for e in [client.as_ref().err(), server.as_ref().err()]
            .into_iter()
            .flatten()
        {
            let reply = lab::error_reply(lab::seq_of(f), e);
            out.clear();
            reply.encode(&mut out);
            assert!(lab::ServerMsg::decode(&out).is_ok());
        }
        client.is_ok() || server.is_ok()
    }

    /// Over 100 000 lab frames: mutated valid frames and random bytes.
    #[test]
    fn lab_decoders_survive_mutated_and_random_frames() {
        let mut frames: Vec<Vec<u8>> = Vec::new();
        for (seq, m) in arb::sample(arb::client(), 300) {
            let mut f = Vec::new();
            m.encode(seq, &mut f);
            frames.push(f);
        }
        for m in arb::sample(arb::server(), 300) {
            let mut f = Vec::new();
            m.encode(&mut f);
            frames.push(f);
        }
        // The valid frames themselves.
        for f in &frames {
            assert!(check_lab(f), "a valid frame failed to decode");
        }
        let mut rng = Rng::new(0x05ee_d1ab);
        let (mut tried, mut accepted) = (frames.len(), 0usize);
        for i in 0..100_000 {
            let f = if i % 10 == 9 {
                random_frame(&mut rng)
            } else {
                let src = &frames[(rng.next_u64() % frames.len() as u64) as usize];
                let other = &frames[(rng.next_u64() % frames.len() as u64) as usize];
                let mut f = src.clone();
                for _ in 0..=(rng.next_u64() % 3) {
                    mutate(&mut rng, &mut f, other);
                }
                f
            };
            accepted += usize::from(check_lab(&f));
            tried += 1;
        }
        std::println!("lab fuzz: {tried} frames tried, {accepted} decoded (canonical)");
        assert_eq!(tried, 100_600);
        // Mutations hit payload bytes that any value accepts (floats, ids),
        // so some frames still decode; most must not.
        assert!(accepted > 1_000 && accepted < 60_000, "{accepted}");
    }

    /// A huge declared length allocates nothing beyond the frame.
    #[test]
    fn huge_declared_lengths_allocate_nothing() {
        // Load with a text length of 4 GiB − 1 and 4 bytes of text.
        let mut f = vec![0x02, 1, 0, 0, 7, 0, 0, 0, 0xFF, 0xFF, 0xFF, 0xFF];
        f.extend_from_slice(b"toml");
        let (r, a) = counting::allocated(|| lab::ClientMsg::decode(&f));
        assert!(
            matches!(r, Err(DecodeError::TooLarge { at: 8, .. })),
            "{r:?}"
        );
        assert_eq!(a, 0);
        // A queue of 4096 runs in 30 bytes.
        let mut f = vec![0x85, 1, 0, 0, 0, 0, 0, 0, 0];
        f.extend_from_slice(&4096u32.to_le_bytes());
        f.extend_from_slice(&[0; 17]);
        let (r, a) = counting::allocated(|| lab::ServerMsg::decode(&f));
        assert!(
            matches!(r, Err(DecodeError::Truncated { at: 13, .. })),
            "{r:?}"
        );
        assert_eq!(a, 0);
    }

    /// Feeds `bytes` to a decoder and returns every frame it yields,
    /// checking the buffer bound after each byte.
    fn drain<M: device::Message>(
        d: &mut device::FrameDecoder<M>,
        bytes: &[u8],
        out: &mut Vec<Result<(u8, M), DecodeError>>,
    ) {
        for &b in bytes {
            if let Some(r) = d.push(b) {
                out.push(r);
            }
            assert!(d.buffered() <= device::MAX_FRAME);
        }
    }

    /// Encodes the messages as one stream: each frame, 0x00-terminated.
    fn stream<M: device::Message>(msgs: &[(u8, M)]) -> Vec<Vec<u8>> {
        msgs.iter()
            .map(|(seq, m)| {
                let mut f = Vec::new();
                device::encode_frame(*seq, m, &mut f);
                f
            })
            .collect()
    }

    /// One decoder direction: garbage or a mutated frame, then a 0x00 and a
    /// valid frame, which must come out intact: the decoder resynchronises.
    fn device_direction<M: device::Message + core::fmt::Debug>(
        msgs: &[(u8, M)],
        rng: &mut Rng,
        rounds: usize,
    ) -> (usize, usize) {
        let frames = stream(msgs);
        let mut d = device::FrameDecoder::<M>::new();
        let mut out = Vec::new();
        let (mut tried, mut accepted) = (0, 0);
        for i in 0..rounds {
            let k = (rng.next_u64() % frames.len() as u64) as usize;
            let mut bad = if i % 4 == 3 {
                // Pure garbage, up to 2 KiB: longer than any frame.
                let n = (rng.next_u64() % 2048) as usize;
                (0..n).map(|_| rng.next_u64() as u8).collect()
            } else {
                let other = &frames[(rng.next_u64() % frames.len() as u64) as usize];
                let mut f = frames[k].clone();
                for _ in 0..=(rng.next_u64() % 3) {
                    mutate(rng, &mut f, other);
                }
                f
            };
            bad.push(0);
            out.clear();
            drain(&mut d, &bad, &mut out);
            tried += out.len();
            for r in &out {
                if let Ok((seq, m)) = r {
                    // Whatever decodes re-encodes and decodes to itself.
                    let mut again = Vec::new();
                    device::encode_frame(*seq, m, &mut again);
                    let mut d2 = device::FrameDecoder::<M>::new();
                    let mut back = Vec::new();
                    drain(&mut d2, &again, &mut back);
                    assert_eq!(alloc::format!("{back:?}"), alloc::format!("{:?}", [r]));
                    accepted += 1;
                }
            }
            // Resynchronised: the next valid frame comes out exactly.
            let j = (rng.next_u64() % frames.len() as u64) as usize;
            out.clear();
            drain(&mut d, &frames[j], &mut out);
            tried += 1;
            assert_eq!(out.len(), 1, "round {i}: {out:?}");
            let want = alloc::format!("{:?}", Ok::<_, DecodeError>(msgs[j]));
            assert_eq!(alloc::format!("{:?}", out[0]), want, "round {i}");
        }
        (tried, accepted)
    }

    /// Over 60 000 device frames both ways: mutated frames and garbage up to
    /// 2 KiB, each followed by a valid frame that must decode intact.
    #[test]
    fn device_decoder_resynchronises_after_garbage() {
        let mut rng = Rng::new(0xde71ce);
        let host = arb::sample(arb::host(), 200);
        let dev = arb::sample(arb::device(), 200);
        let (t1, a1) = device_direction(&host, &mut rng, 20_000);
        let (t2, a2) = device_direction(&dev, &mut rng, 20_000);
        let tried = t1 + t2;
        std::println!("device fuzz: {tried} frames tried, {} decoded", a1 + a2);
        // At least the 40 000 valid frames and one per garbage burst.
        assert!(tried >= 80_000, "{tried}");
    }
}
