//! The device's duties, one a test, with core's `TestStage` (scripted
//! readings, recorded writes) or the simulated stage behind the trait.

use super::*;
use piezolab_core::protocol::device::{Encoding, Value, encode_frame};
use piezolab_core::stage::sim::SimStage;
use piezolab_core::stage::test_stage::TestStage;
use piezolab_core::stage::{StageConfig, StageError, StageLimits};

const CAPS: Caps = Caps {
    dac_bits: 16,
    dac_v_per_code: 150.0 / 32768.0,
    dac_offset_v: -150.0,
    adc_bits: 16,
    adc_um_per_code: 100.0 / 32768.0,
    adc_offset_um: -100.0,
    min_ts_ns: 1000,
    encoding: Encoding::F64,
};

/// The host's side of the test: numbers its frames, decodes the answers.
struct Host {
    seq: SeqCounter,
    rx: FrameDecoder<DeviceMsg>,
    now_us: u64,
}

impl Host {
    fn new() -> Self {
        Self {
            seq: SeqCounter::new(),
            rx: FrameDecoder::new(),
            now_us: 0,
        }
    }

    /// Sends `m`; returns its seq.
    fn send<S: Stage>(&mut self, d: &mut DeviceSide<S>, m: HostMsg) -> u8 {
        let seq = self.seq.next_seq();
        let mut f = Vec::new();
        encode_frame(seq, &m, &mut f);
        d.receive(&f, self.now_us);
        seq
    }

    /// Every frame the device has sent since the last call.
    fn replies<S: Stage>(&mut self, d: &mut DeviceSide<S>) -> Vec<DeviceMsg> {
        let mut out = Vec::new();
        let bytes = d.outgoing().to_vec();
        d.consume(bytes.len());
        self.rx.feed(&bytes, |r| out.push(r.unwrap().1));
        out
    }

    /// Sends `m` and returns the answers.
    fn ask<S: Stage>(&mut self, d: &mut DeviceSide<S>, m: HostMsg) -> Vec<DeviceMsg> {
        self.send(d, m);
        self.replies(d)
    }
}

/// The test's configuration at 2 kHz with a slew step of `step` V a
/// sample, its limits changed by `f`.
fn config_with(step: f64, f: impl FnOnce(&mut StageLimits)) -> Config {
    let mut stage = StageLimits {
        u_min_v: 0.0,
        u_max_v: 65.0,
        u_safe_v: 0.0,
        slew_v_per_s: f64::NAN, // the step's, set by per_sample
        y_min_um: -3.0,
        y_max_um: 33.0,
    };
    f(&mut stage);
    Config::per_sample(500_000, 500, stage, step)
}

fn config() -> Config {
    config_with(7.5, |_| {})
}

fn test_stage(readings: Vec<f64>) -> TestStage {
    TestStage::new(readings, 0.0, 100.0)
}

/// A device after Hello and Configure (both answered).
fn configured(stage: TestStage) -> (DeviceSide<TestStage>, Host) {
    let mut d = DeviceSide::new(stage, CAPS);
    let mut h = Host::new();
    let r = h.ask(&mut d, HostMsg::Hello { version: VERSION });
    assert_eq!(
        r,
        [DeviceMsg::HelloAck {
            version: VERSION,
            caps: CAPS
        }]
    );
    let seq = h.send(&mut d, HostMsg::Configure(config()));
    assert_eq!(h.replies(&mut d), [DeviceMsg::Ack { seq }]);
    (d, h)
}

fn out(u: f64) -> HostMsg {
    HostMsg::SetOutput {
        k: 0,
        u: Value::F64(u),
    }
}

/// Hello is answered with the caps; another version is refused.
#[test]
fn hello_answers_caps_and_refuses_other_versions() {
    let mut d = DeviceSide::new(test_stage(vec![0.0]), CAPS);
    let mut h = Host::new();
    let seq = h.send(&mut d, HostMsg::Hello { version: 99 });
    assert_eq!(
        h.replies(&mut d),
        [DeviceMsg::Nak {
            seq,
            code: NakCode::BadVersion
        }]
    );
    configured(test_stage(vec![0.0]));
}

/// Before Hello, and before Configure, reads and outputs are refused.
#[test]
fn nothing_before_hello_and_configure() {
    let mut d = DeviceSide::new(test_stage(vec![0.0]), CAPS);
    let mut h = Host::new();
    let seq = h.send(&mut d, HostMsg::Read);
    let nc = |seq| DeviceMsg::Nak {
        seq,
        code: NakCode::NotConfigured,
    };
    assert_eq!(h.replies(&mut d), [nc(seq)]);
    h.ask(&mut d, HostMsg::Hello { version: VERSION });
    for m in [HostMsg::Read, out(1.0), HostMsg::StreamStart] {
        let seq = h.send(&mut d, m);
        assert_eq!(h.replies(&mut d), [nc(seq)]);
    }
    assert!(d.stage().written.is_empty());
}

/// A configuration beyond the stage's range, below the device's shortest
/// sample time, with a safe value outside its range or a NaN slew is refused.
#[test]
fn impossible_configurations_are_refused() {
    let mut d = DeviceSide::new(test_stage(vec![0.0]), CAPS);
    let mut h = Host::new();
    h.ask(&mut d, HostMsg::Hello { version: VERSION });
    for bad in [
        config_with(7.5, |l| l.u_max_v = 150.0),
        Config {
            ts_ns: 999,
            ..config()
        },
        config_with(7.5, |l| l.u_safe_v = -1.0),
        config_with(f64::NAN, |_| {}),
        config_with(7.5, |l| l.y_min_um = 40.0),
    ] {
        let seq = h.send(&mut d, HostMsg::Configure(bad));
        assert_eq!(
            h.replies(&mut d),
            [DeviceMsg::Nak {
                seq,
                code: NakCode::Refused
            }],
            "{bad:?}"
        );
    }
    assert!(d.config().is_none());
}

/// Host-paced: Read answers one Sample (k counts Reads), SetOutput is
/// applied at once and shows in the next Sample's u_applied.
#[test]
fn host_paced_read_and_output() {
    let (mut d, mut h) = configured(test_stage(vec![1.0, 2.0, 3.0]));
    let r = h.ask(&mut d, HostMsg::Read);
    assert_eq!(
        r,
        [DeviceMsg::Sample {
            k: 0,
            y: Value::F64(1.0),
            u_applied: Value::F64(0.0),
            late: 0
        }]
    );
    assert!(h.ask(&mut d, out(5.0)).is_empty());
    d.stage_mut().read().unwrap();
    let r = h.ask(&mut d, HostMsg::Read);
    assert!(
        matches!(r[..], [DeviceMsg::Sample { k: 1, u_applied: Value::F64(u), .. }] if u == 5.0),
        "{r:?}"
    );
    assert_eq!(d.stage().written, [5.0]);
}

/// Outputs are clamped to [u_min, u_max] and move at most the slew limit a
/// sample, whatever the host sends.
#[test]
fn outputs_are_clamped_and_slew_limited() {
    let (mut d, mut h) = configured(test_stage(vec![0.0]));
    for u in [1000.0, 1000.0, 20.0, -50.0, 3.0] {
        h.ask(&mut d, out(u));
    }
    assert_eq!(d.stage().written, [7.5, 15.0, 20.0, 12.5, 5.0]);
    // An output within the limit passes bit for bit.
    let x = 5.0 + f64::EPSILON * 4.0;
    h.ask(&mut d, out(x));
    assert_eq!(d.stage().written.last().unwrap().to_bits(), x.to_bits());
}

/// Ticks `d` until its ramp ends (at most `n` ticks).
fn ramp_out(d: &mut DeviceSide<TestStage>, now_us: u64, n: usize) {
    for _ in 0..n {
        if !d.is_ramping() {
            return;
        }
        d.tick(now_us);
    }
    assert!(!d.is_ramping(), "ramp did not end in {n} ticks");
}

/// A reading outside the travel is sent, then trips: Fault(Travel), the
/// output ramps to u_safe at the slew limit, outputs are refused.
#[test]
fn travel_trips_and_ramps_to_safe() {
    let (mut d, mut h) = configured(test_stage(vec![0.0, 0.0, 0.0, 40.0]));
    for _ in 0..3 {
        h.ask(&mut d, HostMsg::Read);
        h.ask(&mut d, out(30.0));
    }
    assert_eq!(d.stage().written, [7.5, 15.0, 22.5]);
    let r = h.ask(&mut d, HostMsg::Read);
    assert!(
        matches!(
            r[..],
            [
                DeviceMsg::Sample { k: 3, y: Value::F64(y), .. },
                DeviceMsg::Fault { code: FaultCode::Travel }
            ] if y == 40.0
        ),
        "{r:?}"
    );
    ramp_out(&mut d, 0, 10);
    assert_eq!(d.stage().written, [7.5, 15.0, 22.5, 15.0, 7.5, 0.0]);
    let seq = h.send(&mut d, out(10.0));
    assert_eq!(
        h.replies(&mut d),
        [DeviceMsg::Nak {
            seq,
            code: NakCode::NotConfigured
        }]
    );
    assert_eq!(d.fault(), Some(FaultCode::Travel));
    // A new Configure clears the trip.
    let seq = h.send(&mut d, HostMsg::Configure(config()));
    assert_eq!(h.replies(&mut d), [DeviceMsg::Ack { seq }]);
    assert_eq!(d.fault(), None);
}

/// A non-finite reading or a failed sensor read trips with Fault(Sensor)
/// and sends no sample; a non-finite output trips with Fault(BadOutput).
#[test]
fn bad_readings_and_outputs_trip() {
    let (mut d, mut h) = configured(test_stage(vec![f64::NAN]));
    assert_eq!(
        h.ask(&mut d, HostMsg::Read),
        [DeviceMsg::Fault {
            code: FaultCode::Sensor
        }]
    );
    let stage = test_stage(vec![0.0]).fail_at(0, StageError::Timeout);
    let (mut d, mut h) = configured(stage);
    assert_eq!(
        h.ask(&mut d, HostMsg::Read),
        [DeviceMsg::Fault {
            code: FaultCode::Sensor
        }]
    );
    let (mut d, mut h) = configured(test_stage(vec![0.0]));
    h.ask(&mut d, out(7.0));
    assert_eq!(
        h.ask(&mut d, out(f64::INFINITY)),
        [DeviceMsg::Fault {
            code: FaultCode::BadOutput
        }]
    );
    ramp_out(&mut d, 0, 3);
    assert_eq!(d.stage().written, [7.0, 0.0]);
}

/// The watchdog: once driving, a host silence of watchdog_ms trips it
/// (not a moment before), and the output ramps down; any frame feeds it.
#[test]
fn watchdog_trips_a_silent_host() {
    let (mut d, mut h) = configured(test_stage(vec![0.0]));
    h.now_us = 1_000;
    h.ask(&mut d, out(15.0));
    h.ask(&mut d, out(15.0));
    d.poll(400_000);
    h.now_us = 400_000;
    h.ask(&mut d, HostMsg::Heartbeat);
    d.tick(899_999);
    assert!(h.replies(&mut d).is_empty());
    d.tick(900_000);
    assert_eq!(
        h.replies(&mut d),
        [DeviceMsg::Fault {
            code: FaultCode::Watchdog
        }]
    );
    ramp_out(&mut d, 900_000, 5);
    assert_eq!(d.stage().written, [7.5, 15.0, 7.5, 0.0]);
    // Sent once: more silence sends nothing more.
    d.tick(5_000_000);
    assert!(h.replies(&mut d).is_empty());
}

/// A configured device that does not drive is not tripped by silence.
#[test]
fn watchdog_sleeps_while_parked() {
    let (mut d, mut h) = configured(test_stage(vec![0.0]));
    d.tick(10_000_000);
    assert!(h.replies(&mut d).is_empty());
    assert!(d.config().is_some());
}

/// Park ramps to u_safe at the slew limit and answers Ack once there.
#[test]
fn park_ramps_then_acks() {
    let (mut d, mut h) = configured(test_stage(vec![0.0]));
    for _ in 0..4 {
        h.ask(&mut d, out(30.0));
    }
    let seq = h.send(&mut d, HostMsg::Park);
    assert!(h.replies(&mut d).is_empty(), "no Ack before the ramp ends");
    d.tick(0);
    d.tick(0);
    d.tick(0);
    assert!(h.replies(&mut d).is_empty());
    d.tick(0);
    assert_eq!(h.replies(&mut d), [DeviceMsg::Ack { seq }]);
    assert_eq!(
        d.stage().written,
        [7.5, 15.0, 22.5, 30.0, 22.5, 15.0, 7.5, 0.0]
    );
    // Parked already: a second Park is answered at once, without a write.
    let seq = h.send(&mut d, HostMsg::Park);
    assert_eq!(h.replies(&mut d), [DeviceMsg::Ack { seq }]);
    assert_eq!(d.stage().written.len(), 8);
}

/// Hello while driving parks first: HelloAck comes once the output is safe.
#[test]
fn hello_parks_before_answering() {
    let (mut d, mut h) = configured(test_stage(vec![0.0]));
    h.ask(&mut d, out(7.5));
    assert!(
        h.ask(&mut d, HostMsg::Hello { version: VERSION })
            .is_empty()
    );
    assert!(d.config().is_none());
    assert_eq!(
        d.tick_period_ns(),
        Some(500_000),
        "the ramp needs the clock"
    );
    d.tick(0);
    assert!(matches!(
        h.replies(&mut d)[..],
        [DeviceMsg::HelloAck { .. }]
    ));
    assert_eq!(d.stage().written, [7.5, 0.0]);
    assert_eq!(d.tick_period_ns(), None);
}

/// Streaming: a Sample every tick; the output for tick k applies when it
/// comes; a missing one is counted late and the output held; an old or a
/// future k is stale.
#[test]
fn streaming_rules() {
    let (mut d, mut h) = configured(test_stage(vec![1.0, 2.0, 3.0, 4.0, 5.0]));
    let seq = h.send(&mut d, HostMsg::StreamStart);
    assert_eq!(h.replies(&mut d), [DeviceMsg::Ack { seq }]);
    let sample = |k, y: f64, u: f64, late| DeviceMsg::Sample {
        k,
        y: Value::F64(y),
        u_applied: Value::F64(u),
        late,
    };
    d.tick(0);
    assert_eq!(h.replies(&mut d), [sample(0, 1.0, 0.0, 0)]);
    assert!(d.awaits_output());
    let so = |k, u| HostMsg::SetOutput {
        k,
        u: Value::F64(u),
    };
    h.ask(&mut d, so(1, 3.0)); // a future k: stale
    h.ask(&mut d, so(0, 2.0));
    assert!(!d.awaits_output());
    h.ask(&mut d, so(0, 4.0)); // already applied: stale
    // TestStage advances its readings on write: y = 2 at tick 1.
    d.tick(0);
    assert_eq!(h.replies(&mut d), [sample(1, 2.0, 2.0, 0)]);
    // No output for tick 1: tick 2 counts it late and holds 2 V.
    d.tick(0);
    assert_eq!(h.replies(&mut d), [sample(2, 2.0, 2.0, 1)]);
    // A late output for k = 1 still applies, then k = 2 (both within one
    // slew step of the output at the last tick).
    h.ask(&mut d, so(1, 5.0));
    h.ask(&mut d, so(2, 6.0));
    assert_eq!(d.stage().written, [2.0, 5.0, 6.0]);
    let s = d.stats();
    assert_eq!((s.late, s.stale), (1, 2));
    // Read is not for streaming; StreamStop holds the output.
    let seq = h.send(&mut d, HostMsg::Read);
    assert_eq!(
        h.replies(&mut d),
        [DeviceMsg::Nak {
            seq,
            code: NakCode::Busy
        }]
    );
    let seq = h.send(&mut d, HostMsg::StreamStop);
    assert_eq!(h.replies(&mut d), [DeviceMsg::Ack { seq }]);
    d.tick(0);
    assert!(h.replies(&mut d).is_empty());
    assert_eq!(d.output_v(), 6.0);
}

/// While streaming, the slew limit holds per tick even when several
/// outputs arrive within one period.
#[test]
fn streaming_slew_is_per_tick() {
    let (mut d, mut h) = configured(test_stage(vec![0.0; 8]));
    h.ask(&mut d, HostMsg::StreamStart);
    d.tick(0);
    d.tick(0);
    h.replies(&mut d);
    for (k, u) in [(0, 60.0), (1, 60.0)] {
        h.ask(
            &mut d,
            HostMsg::SetOutput {
                k,
                u: Value::F64(u),
            },
        );
    }
    assert_eq!(d.stage().written, [7.5, 7.5]);
}

/// A silent host while streaming trips the watchdog on the device's own
/// clock, which stops the stream.
#[test]
fn watchdog_trips_while_streaming() {
    let (mut d, mut h) = configured(test_stage(vec![0.0]));
    h.ask(&mut d, HostMsg::StreamStart);
    let (mut t, mut r) = (0, Vec::new());
    while d.fault().is_none() {
        t += 500;
        d.tick(t);
        r.extend(h.replies(&mut d));
        assert!(t <= 500_000);
    }
    assert_eq!(t, 500_000);
    assert_eq!(
        r.last(),
        Some(&DeviceMsg::Fault {
            code: FaultCode::Watchdog
        })
    );
    assert_eq!(r.len(), 1000, "999 samples, then the fault");
    assert!(!d.is_streaming());
}

/// Garbage, a bad CRC and an oversized frame are dropped and counted; a
/// good CRC with an unknown kind or a bad payload gets a Nak with its seq;
/// the next valid frame is answered.
#[test]
fn garbage_is_counted_and_survived() {
    let (mut d, mut h) = configured(test_stage(vec![0.0]));
    d.receive(&[0x13, 0x37, 0xFF, 0x00], 0);
    let mut f = Vec::new();
    encode_frame(9, &HostMsg::Heartbeat, &mut f);
    f[2] ^= 0x40;
    d.receive(&f, 0);
    d.receive(&[0x22; 3000], 0);
    d.receive(&[0], 0);
    assert!(h.replies(&mut d).is_empty());
    // An unknown kind (0x7E) with a valid CRC, seq 0 (COBS code byte 1).
    let body = [0u8, 0x7E];
    let crc = piezolab_core::protocol::device::crc16(&body).to_le_bytes();
    let raw = [body[0], body[1], crc[0], crc[1]];
    assert!(!raw[1..].contains(&0));
    d.receive(&[1, 4, raw[1], raw[2], raw[3], 0], 0);
    // A Read with a trailing payload byte, seq 5.
    let body = [5u8, 0x04, 0xAA];
    let crc = piezolab_core::protocol::device::crc16(&body).to_le_bytes();
    d.receive(&[6, 5, 0x04, 0xAA, crc[0], crc[1], 0], 0);
    assert_eq!(
        h.replies(&mut d),
        [
            DeviceMsg::Nak {
                seq: 0,
                code: NakCode::UnknownKind
            },
            DeviceMsg::Nak {
                seq: 5,
                code: NakCode::Malformed
            }
        ]
    );
    let seq = h.send(&mut d, HostMsg::Heartbeat);
    assert_eq!(h.replies(&mut d), [DeviceMsg::Ack { seq }]);
    match h.ask(&mut d, HostMsg::GetStats)[..] {
        [DeviceMsg::Stats(s)] => assert_eq!(s.frames_bad, 3, "{s:?}"),
        ref r => panic!("{r:?}"),
    }
}

/// Lost host frames show as sequence gaps in the stats.
#[test]
fn sequence_gaps_are_counted() {
    let (mut d, mut h) = configured(test_stage(vec![0.0]));
    h.seq.next_seq();
    h.seq.next_seq();
    h.ask(&mut d, HostMsg::Heartbeat);
    match h.ask(&mut d, HostMsg::GetStats)[..] {
        [DeviceMsg::Stats(s)] => assert_eq!((s.seq_gaps, s.frames_rx), (2, 4)),
        ref r => panic!("{r:?}"),
    }
}

/// A frame that does not fit the transmit buffer is dropped and counted.
#[test]
fn full_transmit_buffer_drops_frames() {
    let (mut d, mut h) = configured(test_stage(vec![0.0]));
    for _ in 0..200 {
        h.send(&mut d, HostMsg::Heartbeat);
    }
    assert!(d.outgoing().len() <= TX_CAPACITY);
    assert!(d.tx_dropped() > 0);
    // Consuming makes room again.
    let n = d.outgoing().len();
    d.consume(n);
    let seq = h.send(&mut d, HostMsg::Heartbeat);
    assert!(h.replies(&mut d).contains(&DeviceMsg::Ack { seq }));
}

/// The simulated stage behind the device, host-paced in lock-step, gives
/// the bits of the same stage driven directly (F64 values).
#[test]
fn sim_stage_through_the_device_is_bit_identical() {
    let cfg = StageConfig::default();
    let ts = 0.0005;
    let mut direct = SimStage::new(&cfg, ts).unwrap();
    let mut d = DeviceSide::new(SimStage::new(&cfg, ts).unwrap(), CAPS);
    let mut h = Host::new();
    h.ask(&mut d, HostMsg::Hello { version: VERSION });
    // The PS1H80's slew limit at 2 kHz: 1.5e5 V/s · 0.5 ms.
    let cfg_2khz = config_with(75.0, |_| {});
    h.ask(&mut d, HostMsg::Configure(cfg_2khz));
    for k in 0..2000u32 {
        let u = 20.0 + 15.0 * (f64::from(k) * 0.01).sin();
        let y = direct.read().unwrap();
        direct.write(u).unwrap();
        let r = h.ask(&mut d, HostMsg::Read);
        match r[..] {
            [
                DeviceMsg::Sample {
                    y: Value::F64(got), ..
                },
            ] => assert_eq!(got.to_bits(), y.to_bits(), "k = {k}"),
            _ => panic!("{r:?}"),
        }
        h.ask(
            &mut d,
            HostMsg::SetOutput {
                k,
                u: Value::F64(u),
            },
        );
    }
}

/// An output held from before (here 80 V, above the configuration's
/// 65 V) is ramped down from where it is at the slew limit before the
/// `Configure` is answered: core's ramp from the held output
/// ([`Ramp::from_held`]), not [`Ramp::new`], whose start is clamped into
/// the range and would jump the DAC by 15 V to 65 V first.
#[test]
fn a_held_output_outside_the_range_ramps_without_a_jump() {
    let mut d = DeviceSide::new(test_stage(vec![0.0]), CAPS).holding(80.0);
    let mut h = Host::new();
    h.send(&mut d, HostMsg::Hello { version: VERSION });
    assert!(matches!(
        h.replies(&mut d)[..],
        [DeviceMsg::HelloAck { .. }]
    ));
    let seq = h.send(&mut d, HostMsg::Configure(config()));
    assert_eq!(h.replies(&mut d), []);
    assert!(d.is_ramping());
    ramp_out(&mut d, 0, 20);
    let w = &d.stage().written;
    assert_eq!(w.first(), Some(&72.5));
    let mut from = 80.0;
    for &u in w {
        assert!((u - from).abs() <= 7.5, "{from} V to {u} V");
        from = u;
    }
    assert_eq!(w.last(), Some(&0.0));
    assert_eq!(h.replies(&mut d), [DeviceMsg::Ack { seq }]);
}

/// The configuration in force is the one received: core's [`Limits`],
/// the slew step bit for bit and the stage's rate that step over Ts.
#[test]
fn config_limits_round_trip() {
    let (d, _) = configured(test_stage(vec![0.0]));
    let c = d.config().unwrap();
    assert_eq!(c, config());
    assert_eq!(c.limits.slew_per_sample, 7.5);
    assert_eq!(c.limits.stage.slew_v_per_s, 7.5 / 5e-4);
}
