//! # piezolab-device-side
//!
//! The DEVICE side of piezolab's device protocol (core's
//! `protocol::device`, specified in its PROTOCOL.md): the state machine a
//! DAQ microcontroller runs between the bridge and its converters, with no
//! transport, no clock and no allocation of its own. The firmware runs
//! exactly this on the board; `hw-bridge emulate-stage` runs it over a
//! pseudo-terminal with the simulated stage behind it.
//!
//! The converters sit behind core's [`Stage`] trait: `read` samples the
//! position sensor (µm), `write` sets the amplifier's input (V). A
//! [`DeviceSide`] owns the stage and a fixed transmit buffer:
//!
//! - [`DeviceSide::receive`] takes the bytes the link delivered (any chunking);
//!   every complete frame is decoded, checked and answered;
//! - [`DeviceSide::tick`] is called by the device's own sample clock, every
//!   `ts_ns` of the last configuration ([`DeviceSide::tick_period_ns`]): it
//!   checks the host watchdog, moves a safety ramp one step, and while
//!   streaming samples the sensor and sends a `Sample`;
//! - [`DeviceSide::poll`] checks the host watchdog only (a caller without a
//!   running clock, such as a lock-step emulator, calls it while it waits);
//! - [`DeviceSide::outgoing`] / [`DeviceSide::consume`] hand the encoded reply
//!   frames to the transport.
//!
//! Time is passed in by the caller as microseconds of a monotonic clock
//! (`now_us`); the library never reads a clock.
//!
//! ## Safety, enforced here whatever the host sends
//! By core's guard on core's limits ([`piezolab_core::safety`]): a
//! configuration's limits are a [`Limits`] ([`Config::limits`]), every output
//! goes through [`Guard::limit`], every reading through [`Guard::check`],
//! and every ramp step is a [`Ramp`]'s.
//! - Every output is clamped to the configuration's `[u_min_v, u_max_v]`
//!   and slew-limited to the slew step per sample (host-paced: from
//!   the output held; streaming: from the output at the last tick, however
//!   many outputs arrive within one period). A non-finite output trips
//!   (`Fault(BadOutput)`).
//! - A reading outside `[y_min_um, y_max_um]` is sent, then trips
//!   (`Fault(Travel)`); a stage read error or a non-finite reading trips
//!   without a sample (`Fault(Sensor)`).
//! - The host watchdog: while the device drives the stage (an output was
//!   applied since the last configuration or park) or streams, a silence
//!   of `watchdog_ms` trips (`Fault(Watchdog)`). A configured device that
//!   holds its safe output is not driving and is not tripped by silence
//!   (PROTOCOL.md arms the watchdog "once configured"; this refinement
//!   keeps a host that spends long in a controller's design between
//!   `Configure` and its first output from being tripped for nothing, and
//!   is no less safe: silence cannot move a parked output).
//! - A trip sends `Fault` once, stops streaming, ramps the output to
//!   `u_safe_v` at the slew limit (one step per tick) and refuses outputs
//!   and reads with `Nak(NotConfigured)` until the next `Configure`.
//! - `Park` and `Hello` ramp the same way; their answer (`Ack`,
//!   `HelloAck`) is sent when the output has reached `u_safe_v`, so a host
//!   that has its answer knows the stage is safe.
#![cfg_attr(not(test), no_std)]
#![deny(clippy::unwrap_used)]

use piezolab_core::protocol::DecodeError;
use piezolab_core::protocol::device::{
    Caps, Config, DeviceMsg, FaultCode, FrameDecoder, HostMsg, NakCode, SeqCounter, SeqTracker,
    Stats, VERSION, encode_frame_to_slice,
};
use piezolab_core::safety::{Guard, Limits, Ramp, TripReason};
use piezolab_core::session::Watchdog;
use piezolab_core::stage::Stage;

/// Bytes of encoded frames the transmit buffer holds: 34 `Sample`s of
/// `f64` values (30 bytes each on the wire). A frame that does not fit is
/// dropped and counted ([`DeviceSide::tx_dropped`]); the host sees the gap in
/// its sequence numbers.
pub const TX_CAPACITY: usize = 1024;

/// The converters of the simulated PS1H80 chain's DAQ: the thesis's
/// AIO-163202F-PE (±10 V, 16 bit) before the amplifier's gain of 15
/// (u = −150 V at code 0, 0 V at code 32768) and after the conditioner's
/// 10 µm/V (y = −100 µm at code 0); `min_ts_ns` is the shortest sample
/// time the device's clock serves. What `hw-bridge emulate-stage` and the
/// simulated board announce.
pub fn sim_caps(encoding: piezolab_core::protocol::device::Encoding, min_ts_ns: u32) -> Caps {
    use piezolab_core::stage::sim::{ADC_SCALE, DAC_SCALE};
    Caps {
        dac_bits: DAC_SCALE.bits,
        dac_v_per_code: DAC_SCALE.per_code,
        dac_offset_v: DAC_SCALE.offset,
        adc_bits: ADC_SCALE.bits,
        adc_um_per_code: ADC_SCALE.per_code,
        adc_offset_um: ADC_SCALE.offset,
        min_ts_ns,
        encoding,
    }
}

/// Called on every valid `Configure`, before it is answered: the glue's
/// chance to set its sample clock or, in an emulator, to rebuild the
/// simulated stage for the new sample time. `Ok(Some(u))` says the stage
/// now holds output `u` (a rebuilt stage at rest); `Err(code)` refuses the
/// configuration with that `Nak` code.
pub type ConfigureHook<S> = fn(&mut S, &Config) -> Result<Option<f64>, NakCode>;

/// An answer held back until a safety ramp ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Held {
    /// `HelloAck` (the caps).
    HelloAck,
    /// `Ack` of the host frame with this seq.
    Ack(u8),
}

/// The first decoded byte of the frame being received, read from its
/// COBS encoding, so that a frame whose CRC held but whose message did
/// not decode can be answered by a `Nak` carrying its seq.
#[derive(Clone, Copy, Debug, Default)]
struct FrameHead {
    /// Encoded bytes of this frame so far.
    len: usize,
    /// COBS code byte of the first group.
    code: u8,
    /// The first decoded byte (the seq), once known.
    seq: Option<u8>,
}

impl FrameHead {
    fn push(&mut self, b: u8) {
        if b == 0 {
            return;
        }
        match self.len {
            0 => {
                self.code = b;
                // A first group of no data byte stands for a leading 0x00.
                if b == 1 {
                    self.seq = Some(0);
                }
            }
            1 if self.code > 1 => self.seq = Some(b),
            _ => {}
        }
        self.len = self.len.saturating_add(1);
    }
}

/// The device: the protocol state machine over a stage `S`.
pub struct DeviceSide<S> {
    stage: S,
    caps: Caps,
    hook: Option<ConfigureHook<S>>,
    rx: FrameDecoder<HostMsg>,
    head: FrameHead,
    rx_seq: SeqTracker,
    tx_seq: SeqCounter,
    tx: [u8; TX_CAPACITY],
    tx_len: usize,
    tx_dropped: u32,
    /// A `Hello` opened a session.
    session: bool,
    /// The last accepted configuration's sample time, ns, and watchdog,
    /// ms; its limits are the guard's.
    timing: Option<(u32, u16)>,
    /// Core's guard on the last accepted configuration's limits, which
    /// also bound a ramp that outlives it (after a trip or a `Hello`). Its
    /// last applied output is set to the slew reference before each output.
    guard: Option<Guard>,
    /// Outputs and reads are accepted (configured, not tripped since).
    configured: bool,
    fault: Option<FaultCode>,
    /// The output on the DAC, V.
    u: f64,
    /// The output at the last streaming tick (the slew reference), V.
    u_tick: f64,
    /// An output was applied since the last configuration or park: the
    /// watchdog is armed.
    driven: bool,
    streaming: bool,
    /// The next streaming tick's k.
    tick_k: u32,
    last_sample: Option<u32>,
    last_applied: Option<u32>,
    /// The next host-paced `Sample`'s k.
    read_k: u32,
    /// Ramping to `u_safe_v`.
    ramping: bool,
    held: Option<Held>,
    last_rx_us: u64,
    stats: Stats,
    stage_errors: u32,
}

impl<S: Stage> DeviceSide<S> {
    /// A device with these converters: no session, output 0 V (the
    /// unpowered DAC), nothing configured.
    pub fn new(stage: S, caps: Caps) -> Self {
        Self {
            stage,
            caps,
            hook: None,
            rx: FrameDecoder::new(),
            head: FrameHead::default(),
            rx_seq: SeqTracker::new(),
            tx_seq: SeqCounter::new(),
            tx: [0; TX_CAPACITY],
            tx_len: 0,
            tx_dropped: 0,
            session: false,
            timing: None,
            guard: None,
            configured: false,
            fault: None,
            u: 0.0,
            u_tick: 0.0,
            driven: false,
            streaming: false,
            tick_k: 0,
            last_sample: None,
            last_applied: None,
            read_k: 0,
            ramping: false,
            held: None,
            last_rx_us: 0,
            stats: Stats::default(),
            stage_errors: 0,
        }
    }

    /// Sets the hook called on every valid `Configure` ([`ConfigureHook`]).
    pub fn with_configure_hook(mut self, hook: ConfigureHook<S>) -> Self {
        self.hook = Some(hook);
        self
    }

    /// Says the stage holds output `u_v` now (a board whose stage comes
    /// from another mode, parked there), so that the slew limit counts
    /// from it rather than from the unpowered 0 V.
    pub fn holding(mut self, u_v: f64) -> Self {
        if u_v.is_finite() {
            self.u = u_v;
            self.u_tick = u_v;
        }
        self
    }

    /// True while the device neither drives the stage nor streams nor
    /// ramps nor holds back an answer: the stage may be handed to another
    /// user ([`DeviceSide::into_stage`]) without a jump in its output.
    pub fn is_idle(&self) -> bool {
        !self.streaming && !self.ramping && !self.driven && self.held.is_none()
    }

    /// Gives the stage back (see [`DeviceSide::is_idle`]).
    pub fn into_stage(self) -> S {
        self.stage
    }

    /// The stage behind the device.
    pub fn stage(&self) -> &S {
        &self.stage
    }

    /// The stage behind the device, mutably (the glue's own use: never
    /// write it while the device drives it).
    pub fn stage_mut(&mut self) -> &mut S {
        &mut self.stage
    }

    /// The converters announced in `HelloAck`.
    pub fn caps(&self) -> Caps {
        self.caps
    }

    /// The configuration in force (None before `Configure`, after a trip
    /// and after `Hello`).
    pub fn config(&self) -> Option<Config> {
        let (ts_ns, watchdog_ms) = self.timing?;
        let guard = self.guard.as_ref()?;
        self.configured.then(|| Config {
            ts_ns,
            watchdog_ms,
            limits: *guard.limits(),
        })
    }

    /// The output on the DAC, V.
    pub fn output_v(&self) -> f64 {
        self.u
    }

    /// True while streaming (`StreamStart` until `StreamStop`, `Park`,
    /// `Hello` or a trip).
    pub fn is_streaming(&self) -> bool {
        self.streaming
    }

    /// True while the output ramps to `u_safe_v` (a trip, `Park`, `Hello`
    /// or [`DeviceSide::park`]): the caller must keep ticking.
    pub fn is_ramping(&self) -> bool {
        self.ramping
    }

    /// True while streaming with the last `Sample`'s output not applied yet
    /// (a lock-step emulator waits for it before the next tick).
    pub fn awaits_output(&self) -> bool {
        self.streaming && self.last_sample.is_some() && self.last_applied != self.last_sample
    }

    /// The fault of the last trip, until the next `Configure` or `Hello`.
    pub fn fault(&self) -> Option<FaultCode> {
        self.fault
    }

    /// The link counters since `Hello` (what `GetStats` answers).
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// Reply frames dropped because the transmit buffer was full.
    pub fn tx_dropped(&self) -> u32 {
        self.tx_dropped
    }

    /// Stage writes that failed during a safety ramp (nothing more can be
    /// done from here; the glue's hardware watchdog is the last resort).
    pub fn stage_errors(&self) -> u32 {
        self.stage_errors
    }

    /// The period at which the caller must call [`DeviceSide::tick`], ns: the
    /// last configuration's `ts_ns` while configured or ramping; None when
    /// nothing needs a clock.
    pub fn tick_period_ns(&self) -> Option<u32> {
        match self.timing {
            Some((ts_ns, _)) if self.configured || self.ramping => Some(ts_ns),
            _ => None,
        }
    }

    /// Counts a tick the device's clock started late ([`Stats::overruns`]).
    pub fn note_overrun(&mut self) {
        self.stats.overruns = self.stats.overruns.wrapping_add(1);
    }

    /// The encoded frames waiting to be sent, oldest first.
    pub fn outgoing(&self) -> &[u8] {
        self.tx.get(..self.tx_len).unwrap_or_default()
    }

    /// Drops the first `n` bytes of [`DeviceSide::outgoing`] (the transport
    /// sent them).
    pub fn consume(&mut self, n: usize) {
        let n = n.min(self.tx_len);
        self.tx.copy_within(n..self.tx_len, 0);
        self.tx_len -= n;
    }

    /// Takes bytes received from the link at `now_us`: every frame that
    /// ends in them is handled and answered.
    pub fn receive(&mut self, bytes: &[u8], now_us: u64) {
        for &b in bytes {
            self.head.push(b);
            if let Some(frame) = self.rx.push(b) {
                let head = self.head;
                match frame {
                    Ok((seq, msg)) => self.handle(seq, msg, now_us),
                    Err(e) => self.refuse(e, head, now_us),
                }
            }
            if b == 0 {
                self.head = FrameHead::default();
            }
        }
    }

    /// A frame that did not decode: dropped and counted if its CRC (or its
    /// framing) failed, answered by a `Nak` if only its message was bad.
    fn refuse(&mut self, e: DecodeError, head: FrameHead, now_us: u64) {
        // A frame below 4 decoded bytes (5 encoded) has no CRC to trust.
        let crc_held = head.len >= 5
            && matches!(
                e,
                DecodeError::UnknownKind { .. }
                    | DecodeError::BadValue { .. }
                    | DecodeError::TrailingBytes { .. }
                    | DecodeError::Truncated { .. }
            );
        match (crc_held, head.seq) {
            (true, Some(seq)) => {
                self.count_rx(seq, now_us);
                let code = match e {
                    DecodeError::UnknownKind { .. } => NakCode::UnknownKind,
                    _ => NakCode::Malformed,
                };
                self.send(DeviceMsg::Nak { seq, code });
            }
            _ => self.stats.frames_bad = self.stats.frames_bad.wrapping_add(1),
        }
    }

    /// A valid frame: counted, and it feeds the watchdog.
    fn count_rx(&mut self, seq: u8, now_us: u64) {
        let gap = self.rx_seq.observe(seq);
        self.stats.seq_gaps = self.stats.seq_gaps.wrapping_add(u32::from(gap));
        self.stats.frames_rx = self.stats.frames_rx.wrapping_add(1);
        self.last_rx_us = now_us;
    }

    /// Handles one decoded host frame received at `now_us` (a transport
    /// that delivers whole frames may call this instead of
    /// [`DeviceSide::receive`]).
    pub fn handle(&mut self, seq: u8, msg: HostMsg, now_us: u64) {
        if let HostMsg::Hello { .. } = msg {
            // A new session: the host restarts its numbering.
            self.rx_seq.reset();
        }
        self.count_rx(seq, now_us);
        if !self.session && !matches!(msg, HostMsg::Hello { .. }) {
            return self.nak(seq, NakCode::NotConfigured);
        }
        match msg {
            HostMsg::Hello { version } => self.hello(seq, version),
            HostMsg::Configure(cfg) => self.configure(seq, cfg, now_us),
            HostMsg::SetOutput { k, u } => {
                if !self.configured {
                    return self.nak(seq, NakCode::NotConfigured);
                }
                self.set_output(k, self.caps.u_volts(u));
            }
            HostMsg::Read => {
                if !self.configured {
                    return self.nak(seq, NakCode::NotConfigured);
                }
                if self.streaming {
                    return self.nak(seq, NakCode::Busy);
                }
                let k = self.read_k;
                self.read_k = k.wrapping_add(1);
                self.sample(k);
            }
            HostMsg::StreamStart => {
                if !self.configured {
                    return self.nak(seq, NakCode::NotConfigured);
                }
                if !self.streaming {
                    self.streaming = true;
                    self.tick_k = 0;
                    self.last_sample = None;
                    self.last_applied = None;
                    self.u_tick = self.u;
                }
                self.ack(seq);
            }
            HostMsg::StreamStop => {
                self.streaming = false;
                self.ack(seq);
            }
            HostMsg::Park => {
                self.streaming = false;
                if self.start_ramp() {
                    self.held = Some(Held::Ack(seq));
                } else {
                    self.ack(seq);
                }
            }
            HostMsg::Heartbeat => self.ack(seq),
            HostMsg::GetStats => self.send(DeviceMsg::Stats(self.stats)),
        }
    }

    fn hello(&mut self, seq: u8, version: u16) {
        if version != VERSION {
            return self.nak(seq, NakCode::BadVersion);
        }
        self.session = true;
        self.streaming = false;
        self.configured = false;
        self.fault = None;
        self.read_k = 0;
        // Its counters start afresh, this Hello being the first frame.
        self.stats = Stats {
            frames_rx: 1,
            ..Stats::default()
        };
        if self.start_ramp() {
            self.held = Some(Held::HelloAck);
        } else {
            self.send_hello_ack();
        }
    }

    fn send_hello_ack(&mut self) {
        self.send(DeviceMsg::HelloAck {
            version: VERSION,
            caps: self.caps,
        });
    }

    /// The limits of `c` if the device can serve it on its stage: core's
    /// checks of the limits ([`Limits::checked`]: a finite ordered range
    /// holding the safe value, a positive slew step, an ordered travel, +∞
    /// allowed), then the device's own: a range of some width, inside the
    /// stage's, and a sample time its clock serves.
    fn acceptable(&self, c: &Config) -> Option<Limits> {
        let ours = self.stage.info().limits;
        let limits = c.limits.checked().ok()?;
        let l = &limits.stage;
        (c.ts_ns > 0
            && c.ts_ns >= self.caps.min_ts_ns
            && l.u_min_v < l.u_max_v
            && l.u_min_v >= ours.u_min_v
            && l.u_max_v <= ours.u_max_v)
            .then_some(limits)
    }

    fn configure(&mut self, seq: u8, cfg: Config, now_us: u64) {
        if self.streaming || self.ramping {
            return self.nak(seq, NakCode::Busy);
        }
        let Some(limits) = self.acceptable(&cfg) else {
            return self.nak(seq, NakCode::Refused);
        };
        if let Some(hook) = self.hook {
            match hook(&mut self.stage, &cfg) {
                Ok(Some(u)) => self.u = u,
                Ok(None) => {}
                Err(code) => return self.nak(seq, code),
            }
        }
        self.timing = Some((cfg.ts_ns, cfg.watchdog_ms));
        self.guard = Some(Guard::new(limits, self.u));
        self.configured = true;
        self.fault = None;
        self.driven = false;
        self.read_k = 0;
        self.last_rx_us = now_us;
        // An output held from before that the new limits do not allow is
        // ramped to the new safe value before the configuration is taken.
        let l = &cfg.limits.stage;
        if !(l.u_min_v..=l.u_max_v).contains(&self.u) && self.start_ramp() {
            self.held = Some(Held::Ack(seq));
        } else {
            self.ack(seq);
        }
    }

    /// Applies a host output `x` (V): clamped, slew-limited, written.
    fn set_output(&mut self, k: u32, x: f64) {
        if self.guard.is_none() {
            return;
        }
        // The guard would hold the last output; a device trips instead.
        if !x.is_finite() {
            return self.trip(FaultCode::BadOutput);
        }
        let from = if self.streaming {
            // Newer than the output last applied, not newer than the last
            // sample (k wraps: compare the signed distance).
            let newer = self
                .last_applied
                .is_none_or(|a| (k.wrapping_sub(a) as i32) > 0);
            let known = self
                .last_sample
                .is_some_and(|s| (s.wrapping_sub(k) as i32) >= 0);
            if !(newer && known) {
                self.stats.stale = self.stats.stale.wrapping_add(1);
                return;
            }
            self.last_applied = Some(k);
            self.u_tick
        } else {
            self.u
        };
        let Some(guard) = self.guard.as_mut() else {
            return;
        };
        guard.commit(from);
        let u = guard.limit(x);
        guard.commit(u);
        self.u = u;
        self.driven = true;
        if self.stage.write(u).is_err() {
            self.trip(FaultCode::Internal);
        }
    }

    /// Samples the sensor and sends `Sample { k }`, tripping on a bad reading.
    fn sample(&mut self, k: u32) {
        let Some(guard) = self.guard.as_ref() else {
            return;
        };
        let y = match self.stage.read() {
            Ok(y) => y,
            Err(_) => return self.trip(FaultCode::Sensor),
        };
        match guard.check(y) {
            Err(TripReason::Travel { .. }) => {
                self.send_sample(k, y);
                self.trip(FaultCode::Travel);
            }
            Err(_) => self.trip(FaultCode::Sensor),
            Ok(y) => self.send_sample(k, y),
        }
    }

    fn send_sample(&mut self, k: u32, y: f64) {
        self.send(DeviceMsg::Sample {
            k,
            y: self.caps.y_value(y),
            u_applied: self.caps.u_value(self.u),
            late: self.stats.late as u16,
        });
    }

    /// Trips: `Fault` once, streaming stopped, outputs refused, ramp to safe.
    fn trip(&mut self, code: FaultCode) {
        if self.fault.is_some() && !self.configured {
            return;
        }
        self.fault = Some(code);
        self.configured = false;
        self.streaming = false;
        self.send(DeviceMsg::Fault { code });
        self.start_ramp();
    }

    /// Starts a ramp to `u_safe_v` if one is needed (the output is not at
    /// it, or was driven since the last park). Returns whether it started.
    fn start_ramp(&mut self) -> bool {
        let Some(guard) = self.guard.as_ref() else {
            return false;
        };
        if self.u == guard.limits().stage.u_safe_v && !self.driven && !self.ramping {
            return false;
        }
        self.ramping = true;
        true
    }

    /// The device parks itself (the glue's own stop: a signal, a button):
    /// streaming stops and the output ramps to `u_safe_v` on the next ticks.
    pub fn park(&mut self) {
        self.streaming = false;
        self.start_ramp();
    }

    /// One step of the ramp to safe, at the slew limit: core's ramp from
    /// the output on the DAC ([`Ramp::from_held`]: an output held outside
    /// the limits moves from where it is, never jumps into the range).
    fn ramp_step(&mut self) {
        let Some(guard) = self.guard.as_mut() else {
            self.ramping = false;
            return;
        };
        let mut ramp = Ramp::from_held(self.u, guard.limits());
        let u = ramp.next_u();
        guard.commit(u);
        self.u = u;
        if self.stage.write(u).is_err() {
            self.stage_errors = self.stage_errors.wrapping_add(1);
        }
        if ramp.done() {
            self.ramping = false;
            self.driven = false;
            match self.held.take() {
                Some(Held::HelloAck) => self.send_hello_ack(),
                Some(Held::Ack(seq)) => self.ack(seq),
                None => {}
            }
        }
    }

    /// Checks the host watchdog at `now_us`.
    pub fn poll(&mut self, now_us: u64) {
        let Some((_, watchdog_ms)) = self.timing else {
            return;
        };
        // Core's one watchdog comparison (watchdog_ms 0: off).
        let limit_us = u64::from(watchdog_ms) * 1000;
        if self.configured
            && (self.driven || self.streaming)
            && Watchdog::expired_since(limit_us, self.last_rx_us, now_us)
        {
            self.trip(FaultCode::Watchdog);
        }
    }

    /// One period of the device's sample clock at `now_us`: the watchdog,
    /// then a ramp step if ramping, else, while streaming, tick `k`:
    /// a late output counted, the sensor sampled, `Sample` sent.
    pub fn tick(&mut self, now_us: u64) {
        self.poll(now_us);
        if self.ramping {
            return self.ramp_step();
        }
        if !self.streaming {
            return;
        }
        let k = self.tick_k;
        if k > 0 && self.last_applied != Some(k.wrapping_sub(1)) {
            // The output for the previous tick did not come: held.
            self.stats.late = self.stats.late.wrapping_add(1);
        }
        self.u_tick = self.u;
        self.tick_k = k.wrapping_add(1);
        self.last_sample = Some(k);
        self.sample(k);
    }

    fn ack(&mut self, seq: u8) {
        self.send(DeviceMsg::Ack { seq });
    }

    fn nak(&mut self, seq: u8, code: NakCode) {
        self.send(DeviceMsg::Nak { seq, code });
    }

    /// Appends one encoded frame to the transmit buffer (dropped and
    /// counted when it does not fit).
    fn send(&mut self, msg: DeviceMsg) {
        let seq = self.tx_seq.next_seq();
        let room = self.tx.get_mut(self.tx_len..).unwrap_or_default();
        match encode_frame_to_slice(seq, &msg, room) {
            Some(n) => self.tx_len += n,
            None => self.tx_dropped = self.tx_dropped.wrapping_add(1),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests;
