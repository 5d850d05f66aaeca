//! The `serial:PATH` backend: a DAQ microcontroller (or `hw-bridge
//! emulate-stage`) speaking core's device protocol over a serial device.
//!
//! The link: the path is opened 8N1, raw, exclusively (a pseudo-terminal
//! ignores the baud rate; a USB CDC device too). [`SerialLink`] owns the
//! port, the frame decoder (fixed buffer), the sequence numbers of both
//! directions and the counters; it never allocates per frame.
//!
//! A session ([`SerialStage::session`]): a lone 0x00 (ends whatever the
//! device held), `Hello` → `HelloAck` with the device's [`Caps`] (its
//! version must be ours, [`VERSION`]), then `Configure` with the
//! experiment's Ts (`ts_ns = round(Ts · 1e9)`) and the limits of
//! [`stage_limits`], answered `Ack` (a `Nak(Refused)` is a refused input).
//!
//! The limits: the device's caps give only its converters' ranges and
//! speed; what the amplifier and the stage may take is the experiment's:
//! `[stage] u_min_v`/`u_max_v`, else the PS1H80 defaults of core's sim
//! preset (0–65 V); the safe output the sim's (0 V clamped into the
//! range); the slew limit and the travel those of the PS1H80
//! (`PS1H80_SLEW_V_PER_S` = 1.5e5 V/s, `PS1H80_TRAVEL_UM` = −3..33 µm),
//! whatever the preset: a real stage is a physical stage. A `nominal`-preset
//! file therefore runs through the serial backend with the PS1H80's range,
//! not the nominal model's −10..100 V, and its digest differs from the
//! sim backend's; every `ps1h80` file (the default preset) gets the limits
//! of its simulated stage exactly.
//!
//! Lock-step, host-paced ([`StageTiming::HostPaced`] with the caps'
//! `min_ts_ns`): `read` sends `Read` and waits for its `Sample` (deadline
//! [`SerialOptions::timeout`], default max(10 Ts, 100 ms): a loaded PC
//! schedules the two ends of a pseudo-terminal tens of ms apart); `write`
//! sends `SetOutput { k, u }` and does not wait (the next `Sample` says what
//! was applied); `park` sends `Park` and waits for its `Ack`, which the
//! device sends once its ramp has reached the safe output.
//!
//! Streaming, behind [`SerialOptions::streaming`]
//! ([`StageTiming::DevicePaced`]): after `Configure`, `StreamStart`; the
//! device samples on its own clock; `read` blocks until its next `Sample`
//! (or takes the newest already received, counting those skipped), `write`
//! answers it with `SetOutput { k }` for that sample's k, and a `Sample`
//! whose `late` count grew shows that the device held its output
//! ([`LinkCounters::held`]). Through `emulate-stage` (lock-step) a
//! streaming run gives the sim's bits too; `emulate-stage --realtime`
//! paces the ticks at Ts.
//!
//! Errors: a `Fault` from the device (its own trip: travel, watchdog, …)
//! is `StageError::Device(code)` with the fault's code; a `Nak` is
//! `StageError::Device(NAK_BASE + code)` ([`NAK_BASE`]); a deadline missed
//! is `StageError::Timeout`; a closed or failed port is `StageError::Link`.
//! Frames that fail their CRC or framing are dropped and counted
//! ([`LinkCounters`]); sequence gaps are counted as lost frames.

use std::io::{Read, Write};
use std::path::Path;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use piezolab_core::Experiment;
use piezolab_core::protocol::device::{
    Caps, Config, DeviceMsg, Encoding, FaultCode, FrameDecoder, HostMsg, NakCode, SeqCounter,
    SeqTracker, VERSION, encode_frame,
};
use piezolab_core::safety::Limits;
use piezolab_core::stage::sim::{PS1H80_SLEW_V_PER_S, PS1H80_TRAVEL_UM, PS1H80_U_RANGE};
use piezolab_core::stage::{Stage, StageConfig, StageError, StageInfo, StageLimits, StageTiming};
use piezolab_core::{ConfigError, protocol};
use serialport::{SerialPort, TTYPort};

use crate::BridgeError;

/// `StageError::Device(NAK_BASE + code)` reports a `Nak` of the device
/// (its [`NakCode`]); `StageError::Device(code)` below it reports a `Fault`
/// ([`FaultCode`]). Both code sets start at 1, so the offset keeps them apart.
pub const NAK_BASE: u16 = 0x100;

/// A stage error in words, naming the device's fault or nak.
pub fn describe(e: &StageError) -> String {
    match *e {
        StageError::Device(c) if c >= NAK_BASE => {
            let why = match NakCode::from_code(c - NAK_BASE) {
                NakCode::Malformed => "malformed",
                NakCode::UnknownKind => "unknown kind",
                NakCode::BadVersion => "bad version",
                NakCode::NotConfigured => "not configured",
                NakCode::Refused => "refused",
                NakCode::Busy => "busy",
                NakCode::Other(_) => "unknown nak",
            };
            format!("the device refused a request: {why} (nak {})", c - NAK_BASE)
        }
        StageError::Device(c) => {
            let why = match FaultCode::from_code(c) {
                FaultCode::Watchdog => "the host went silent (watchdog)",
                FaultCode::Travel => "a reading outside the travel",
                FaultCode::Sensor => "a missing or non-finite reading",
                FaultCode::Overrun => "it missed its sample deadline",
                FaultCode::BadOutput => "an output it had to refuse",
                FaultCode::Internal => "an internal fault",
                FaultCode::Other(_) => "an unknown fault",
            };
            format!("the device tripped: {why} (fault {c})")
        }
        ref other => other.to_string(),
    }
}

/// How a serial stage is driven.
#[derive(Clone, Debug, PartialEq)]
pub struct SerialOptions {
    /// The host watchdog the device enforces, ms (0: off). Default 500, as
    /// the bridge's own client watchdog.
    pub watchdog_ms: u16,
    /// How long `read` waits for its `Sample`; None: max(10 Ts, 100 ms).
    pub timeout: Option<Duration>,
    /// Streaming instead of host-paced: the device samples on its own
    /// clock (`StreamStart` after `Configure`), `read` blocks until its next
    /// `Sample` and `write` answers it (`SetOutput { k }` for that sample's
    /// k); [`StageTiming::DevicePaced`]. Off by default.
    pub streaming: bool,
}

impl Default for SerialOptions {
    fn default() -> Self {
        Self {
            watchdog_ms: 500,
            timeout: None,
            streaming: false,
        }
    }
}

/// The link's own counters since it was opened.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Device frames dropped: bad CRC, bad COBS, too long, or a message
    /// that did not decode.
    pub frames_bad: u64,
    /// Device frames missing by sequence number.
    pub lost: u64,
    /// Samples received that answered no pending `Read` (after a timeout).
    pub stale: u64,
    /// Device frames received and decoded.
    pub frames_rx: u64,
    /// Streaming: samples the host skipped to answer the newest (it fell behind).
    pub skipped: u64,
    /// Streaming: samples whose `late` count had grown, i.e. the device
    /// held its output because the host's answer came after the tick.
    pub held: u64,
}

/// A serial link that sessions share ([`SerialStage::session`]): one open
/// port for a whole tuning.
pub type SharedLink = Arc<Mutex<SerialLink>>;

/// An open serial port speaking the device protocol.
pub struct SerialLink {
    port: TTYPort,
    path: String,
    rx: FrameDecoder<DeviceMsg>,
    rx_buf: [u8; 512],
    rx_pos: usize,
    rx_len: usize,
    tx_seq: SeqCounter,
    rx_seq: SeqTracker,
    out: Vec<u8>,
    counters: LinkCounters,
    /// The device's last `Fault`, until the next session.
    fault: Option<FaultCode>,
}

fn link_error(path: &str, e: impl std::fmt::Display) -> StageError {
    StageError::Link(format!("{path}: {e}"))
}

impl SerialLink {
    /// Opens `path` (8N1, raw, exclusive) and sends a lone 0x00, which ends
    /// whatever frame the device had begun.
    pub fn open(path: &Path) -> Result<Self, StageError> {
        let name = path.display().to_string();
        let port = serialport::new(&name, 115_200)
            .timeout(Duration::from_millis(100))
            .open_native()
            .map_err(|e| link_error(&name, e))?;
        let mut link = Self {
            port,
            path: name,
            rx: FrameDecoder::new(),
            rx_buf: [0; 512],
            rx_pos: 0,
            rx_len: 0,
            tx_seq: SeqCounter::new(),
            rx_seq: SeqTracker::new(),
            out: Vec::with_capacity(protocol::device::MAX_ENCODED),
            counters: LinkCounters::default(),
            fault: None,
        };
        link.write_raw(&[0])?;
        Ok(link)
    }

    /// The path it was opened at.
    #[allow(
        dead_code,
        reason = "API for `run --backend`, `serve` and their reports"
    )]
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Its counters.
    #[allow(
        dead_code,
        reason = "API for `run --backend`, `serve` and their reports"
    )]
    pub fn counters(&self) -> LinkCounters {
        self.counters
    }

    fn write_raw(&mut self, bytes: &[u8]) -> Result<(), StageError> {
        match self.port.write_all(bytes) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => Err(StageError::Timeout),
            Err(e) => Err(link_error(&self.path, e)),
        }
    }

    /// Sends one frame; returns its seq. Allocation-free once warm.
    pub fn send(&mut self, msg: &HostMsg) -> Result<u8, StageError> {
        let seq = self.tx_seq.next_seq();
        let mut out = std::mem::take(&mut self.out);
        out.clear();
        encode_frame(seq, msg, &mut out);
        let r = self.write_raw(&out);
        self.out = out;
        r.map(|()| seq)
    }

    /// The next decoded device frame, waiting until `deadline` at most
    /// (`StageError::Timeout`). A `Fault` is also kept for
    /// [`SerialLink::fault`].
    pub fn next_frame(&mut self, deadline: Instant) -> Result<DeviceMsg, StageError> {
        loop {
            while self.rx_pos < self.rx_len {
                let b = self.rx_buf[self.rx_pos];
                self.rx_pos += 1;
                match self.rx.push(b) {
                    Some(Ok((seq, msg))) => {
                        self.counters.lost += u64::from(self.rx_seq.observe(seq));
                        self.counters.frames_rx += 1;
                        if let DeviceMsg::Fault { code } = msg {
                            self.fault = Some(code);
                        }
                        return Ok(msg);
                    }
                    Some(Err(_)) => self.counters.frames_bad += 1,
                    None => {}
                }
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(StageError::Timeout);
            }
            self.port
                .set_timeout(left)
                .map_err(|e| link_error(&self.path, e))?;
            match self.port.read(&mut self.rx_buf) {
                Ok(0) => return Err(link_error(&self.path, "the device closed the link")),
                Ok(n) => {
                    self.rx_pos = 0;
                    self.rx_len = n;
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                    return Err(StageError::Timeout);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(link_error(&self.path, e)),
            }
        }
    }

    /// The device's fault since the last session, if it sent one.
    #[allow(
        dead_code,
        reason = "API for `run --backend`, `serve` and their reports"
    )]
    pub fn fault(&self) -> Option<FaultCode> {
        self.fault
    }

    /// Waits for the answer to the frame `seq`: `Ok` on its `Ack`, the
    /// `Nak` as an error; other frames are skipped (a `Fault` is kept).
    fn await_ack(&mut self, seq: u8, deadline: Instant) -> Result<(), StageError> {
        loop {
            match self.next_frame(deadline)? {
                DeviceMsg::Ack { seq: s } if s == seq => return Ok(()),
                DeviceMsg::Nak { seq: s, code } if s == seq => {
                    return Err(StageError::Device(NAK_BASE + code.code()));
                }
                _ => {}
            }
        }
    }

    /// `Hello` → `HelloAck`: opens a session (the device parks first, so
    /// the answer may take its ramp). Tries three times.
    pub fn hello(&mut self) -> Result<Caps, StageError> {
        let mut last = StageError::Timeout;
        for _ in 0..3 {
            let seq = self.send(&HostMsg::Hello { version: VERSION })?;
            let deadline = Instant::now() + Duration::from_millis(500);
            loop {
                match self.next_frame(deadline) {
                    Ok(DeviceMsg::HelloAck { version, caps }) => {
                        if version != VERSION {
                            return Err(link_error(
                                &self.path,
                                format!(
                                    "the device speaks protocol version {version}, this bridge {VERSION}"
                                ),
                            ));
                        }
                        // A new session: the device's stream starts afresh.
                        self.rx_seq.reset();
                        self.fault = None;
                        return Ok(caps);
                    }
                    Ok(DeviceMsg::Nak { seq: s, code }) if s == seq => {
                        if code == NakCode::BadVersion {
                            return Err(link_error(
                                &self.path,
                                format!("the device does not speak protocol version {VERSION}"),
                            ));
                        }
                        last = StageError::Device(NAK_BASE + code.code());
                        break;
                    }
                    Ok(_) => {}
                    Err(StageError::Timeout) => {
                        last = StageError::Timeout;
                        break;
                    }
                    Err(e) => return Err(e),
                }
            }
        }
        Err(last)
    }

    /// `Configure` → `Ack`.
    pub fn configure(&mut self, cfg: &Config) -> Result<(), StageError> {
        let seq = self.send(&HostMsg::Configure(*cfg))?;
        self.await_ack(seq, Instant::now() + Duration::from_millis(1000))
    }
}

/// The limits the serial backend configures for a `[stage]` table (see the
/// module doc): the file's output range, else the PS1H80's; the sim's safe
/// output; the PS1H80's slew limit and travel. `timing` is filled by the
/// session from the device's caps.
pub fn stage_limits(cfg: &StageConfig) -> StageInfo {
    let lo = cfg.u_min_v.unwrap_or(PS1H80_U_RANGE.0);
    let hi = cfg.u_max_v.unwrap_or(PS1H80_U_RANGE.1);
    StageInfo {
        name: "serial",
        limits: StageLimits {
            u_min_v: lo,
            u_max_v: hi,
            // As the simulated stage: 0 V (no field across the ceramic), in range.
            u_safe_v: lo.max(0.0).min(hi),
            slew_v_per_s: PS1H80_SLEW_V_PER_S,
            y_min_um: PS1H80_TRAVEL_UM.0,
            y_max_um: PS1H80_TRAVEL_UM.1,
        },
        timing: StageTiming::HostPaced { min_ts_s: 0.0 },
    }
}

/// The sample time on the wire, ns: `round(ts · 1e9)`. Every Ts that is a
/// whole number of ns (the examples' 0.0005 s is 500 000 ns) comes back as
/// the same f64 from `ts_ns as f64 / 1e9` (both are the double nearest the
/// same decimal); others are served at the nearest ns.
pub fn ts_ns(ts: f64) -> u32 {
    (ts * 1e9).round().clamp(1.0, f64::from(u32::MAX)) as u32
}

/// A stage behind a serial device, host-paced in lock-step (see the module
/// doc). It implements core's [`Stage`]; `runner::MeasuredLoop::with_stage` drives it.
pub struct SerialStage {
    link: SharedLink,
    info: StageInfo,
    caps: Caps,
    /// The `k` of the next `Sample` (Reads since `Configure`).
    k: u32,
    timeout: Duration,
    park_timeout: Duration,
    /// Written since the last park: dropping it parks it.
    driven: bool,
    /// Streaming (see [`SerialOptions::streaming`]).
    streaming: bool,
    /// Streaming: the `late` count of the last sample.
    late: Option<u16>,
}

impl SerialStage {
    /// Opens `path` and starts a session for `exp` ([`SerialStage::session`]).
    #[allow(
        dead_code,
        reason = "API for `run --backend`, `serve` and their reports"
    )]
    pub fn open(path: &Path, exp: &Experiment, opts: &SerialOptions) -> Result<Self, BridgeError> {
        let link = SerialLink::open(path).map_err(|e| open_error(path, &e))?;
        Self::session(Arc::new(Mutex::new(link)), exp, opts)
    }

    /// A session on an open link for `exp`: `Hello` (the version checked),
    /// then `Configure` with the experiment's Ts and [`stage_limits`]. A
    /// link reused for another session (another particle of a tuning)
    /// starts from a parked device whose counters and trip are cleared.
    pub fn session(
        link: SharedLink,
        exp: &Experiment,
        opts: &SerialOptions,
    ) -> Result<Self, BridgeError> {
        let mut info = stage_limits(&exp.file().stage);
        let ts = exp.ts();
        let path = lock(&link)
            .map(|l| l.path.clone())
            .map_err(|e| BridgeError::Other(e.to_string()))?;
        let (caps, cfg) = {
            let mut l = lock(&link).map_err(|e| BridgeError::Other(e.to_string()))?;
            let caps = l.hello().map_err(|e| open_error(Path::new(&path), &e))?;
            // Core's limits, checked here as the host's guard checks them;
            // the device checks them again and enforces them itself.
            let cfg = Config {
                ts_ns: ts_ns(ts),
                watchdog_ms: opts.watchdog_ms,
                limits: Limits::new(&info.limits, ts)?,
            };
            if cfg.ts_ns < caps.min_ts_ns {
                return Err(ConfigError::OutOfRange {
                    path: "run.sample_time_s".into(),
                    value: ts,
                    range: format!("[{}, 1] (serial:{path})", caps.min_ts_ns as f64 / 1e9),
                    equation: "",
                }
                .into());
            }
            if caps.encoding == Encoding::Codes
                && !(caps.dac().is_usable() && caps.adc().is_usable())
            {
                return Err(BridgeError::Other(format!(
                    "serial:{path}: the device announced unusable converter scales"
                )));
            }
            match l.configure(&cfg) {
                Ok(()) => {}
                Err(StageError::Device(c)) if c == NAK_BASE + NakCode::Refused.code() => {
                    return Err(ConfigError::invalid(
                        "stage",
                        format!(
                            "serial:{path} refused the configuration: Ts {} ns, u in [{}, {}] V, \
                             safe {} V, slew {} V a sample, travel [{}, {}] um",
                            cfg.ts_ns,
                            cfg.limits.stage.u_min_v,
                            cfg.limits.stage.u_max_v,
                            cfg.limits.stage.u_safe_v,
                            cfg.limits.slew_per_sample,
                            cfg.limits.stage.y_min_um,
                            cfg.limits.stage.y_max_um
                        ),
                    )
                    .into());
                }
                Err(e) => return Err(open_error(Path::new(&path), &e)),
            }
            (caps, cfg)
        };
        info.timing = if opts.streaming {
            lock(&link)
                .and_then(|mut l| {
                    let seq = l.send(&HostMsg::StreamStart)?;
                    l.await_ack(seq, Instant::now() + Duration::from_millis(1000))
                })
                .map_err(|e| open_error(Path::new(&path), &e))?;
            let on_wire = cfg.ts_s();
            if on_wire != ts {
                eprintln!(
                    "hw-bridge: warning: Ts = {ts} s is not a whole number of ns: serial:{path} samples every {} ns",
                    cfg.ts_ns
                );
            }
            StageTiming::DevicePaced { ts_s: on_wire }
        } else {
            StageTiming::HostPaced {
                min_ts_s: f64::from(caps.min_ts_ns) / 1e9,
            }
        };
        let timeout = opts
            .timeout
            .unwrap_or_else(|| Duration::from_secs_f64((10.0 * ts).max(0.1)));
        // The longest ramp: the whole range at the slew limit, one step a sample.
        let l = &cfg.limits;
        let steps = ((l.stage.u_max_v - l.stage.u_min_v) / l.slew_per_sample).ceil();
        let ramp_s = if steps.is_finite() { steps * ts } else { 0.0 };
        let park_timeout = Duration::from_secs_f64((2.0 * ramp_s).clamp(1.0, 60.0));
        Ok(Self {
            link,
            info,
            caps,
            k: 0,
            timeout,
            park_timeout,
            driven: false,
            streaming: opts.streaming,
            late: None,
        })
    }

    /// The link, to share with the next session.
    #[allow(
        dead_code,
        reason = "API for `run --backend`, `serve` and their reports"
    )]
    pub fn link(&self) -> SharedLink {
        Arc::clone(&self.link)
    }

    /// The device's converters, as agreed in the handshake.
    #[allow(
        dead_code,
        reason = "API for `run --backend`, `serve` and their reports"
    )]
    pub fn caps(&self) -> Caps {
        self.caps
    }

    /// The link's counters.
    #[allow(
        dead_code,
        reason = "API for `run --backend`, `serve` and their reports"
    )]
    pub fn counters(&self) -> LinkCounters {
        lock(&self.link).map(|l| l.counters).unwrap_or_default()
    }

    fn lock(&self) -> Result<MutexGuard<'_, SerialLink>, StageError> {
        lock(&self.link)
    }
}

fn lock(link: &SharedLink) -> Result<MutexGuard<'_, SerialLink>, StageError> {
    link.lock()
        .map_err(|_| StageError::Link("the serial link's lock was poisoned".into()))
}

fn open_error(path: &Path, e: &StageError) -> BridgeError {
    BridgeError::Other(format!("serial:{}: {e}", path.display()))
}

impl Stage for SerialStage {
    fn info(&self) -> StageInfo {
        self.info
    }

    fn read(&mut self) -> Result<f64, StageError> {
        if self.streaming {
            return self.read_streaming();
        }
        let deadline = Instant::now() + self.timeout;
        let want = self.k;
        let caps = self.caps;
        let mut l = self.lock()?;
        if let Some(code) = l.fault {
            return Err(StageError::Device(code.code()));
        }
        l.send(&HostMsg::Read)?;
        loop {
            match l.next_frame(deadline)? {
                DeviceMsg::Sample { k, y, .. } => {
                    // Older than the pending Read: the answer to a Read that
                    // timed out. Skip it.
                    if (k.wrapping_sub(want) as i32) < 0 {
                        l.counters.stale += 1;
                        continue;
                    }
                    drop(l);
                    self.k = k.wrapping_add(1);
                    let y = caps.y_um(y);
                    return if y.is_finite() {
                        Ok(y)
                    } else {
                        Err(StageError::NotFinite)
                    };
                }
                DeviceMsg::Fault { code } => return Err(StageError::Device(code.code())),
                DeviceMsg::Nak { code, .. } => {
                    return Err(StageError::Device(NAK_BASE + code.code()));
                }
                DeviceMsg::HelloAck { .. } | DeviceMsg::Ack { .. } | DeviceMsg::Stats(_) => {}
            }
        }
    }

    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        if !u_v.is_finite() {
            return Err(StageError::NotFinite);
        }
        let msg = HostMsg::SetOutput {
            k: self.k.wrapping_sub(1),
            u: self.caps.u_value(u_v),
        };
        let mut l = self.lock()?;
        if let Some(code) = l.fault {
            return Err(StageError::Device(code.code()));
        }
        l.send(&msg)?;
        drop(l);
        self.driven = true;
        Ok(())
    }

    /// `Park` → `Ack`: the device ramps to the safe output at its slew
    /// limit and answers once there (also after its own trip).
    fn park(&mut self) -> Result<(), StageError> {
        let deadline = Instant::now() + self.park_timeout;
        let mut l = self.lock()?;
        let seq = l.send(&HostMsg::Park)?;
        l.await_ack(seq, deadline)?;
        drop(l);
        self.driven = false;
        Ok(())
    }
}

impl SerialStage {
    /// Streaming `read`: the device's next `Sample` (blocking up to the
    /// timeout), or the newest of those already received if the host fell
    /// behind (the older ones are skipped and counted).
    fn read_streaming(&mut self) -> Result<f64, StageError> {
        let deadline = Instant::now() + self.timeout;
        let caps = self.caps;
        let want = self.k;
        let mut l = self.lock()?;
        if let Some(code) = l.fault {
            return Err(StageError::Device(code.code()));
        }
        let mut got: Option<(u32, f64, u16)> = None;
        loop {
            // Once a sample is in hand, only what is already buffered is read.
            let until = if got.is_some() {
                Instant::now()
            } else {
                deadline
            };
            match l.next_frame(until) {
                Ok(DeviceMsg::Sample { k, y, late, .. }) => {
                    if (k.wrapping_sub(want) as i32) < 0 {
                        l.counters.stale += 1;
                        continue;
                    }
                    if got.is_some() {
                        l.counters.skipped += 1;
                    }
                    got = Some((k, caps.y_um(y), late));
                }
                Ok(DeviceMsg::Fault { code }) => return Err(StageError::Device(code.code())),
                Ok(DeviceMsg::Nak { code, .. }) => {
                    return Err(StageError::Device(NAK_BASE + code.code()));
                }
                Ok(_) => {}
                Err(StageError::Timeout) if got.is_some() => break,
                Err(e) => return Err(e),
            }
        }
        let Some((k, y, late)) = got else {
            return Err(StageError::Timeout);
        };
        if self.late.is_some_and(|l0| l0 != late) {
            l.counters.held += 1;
        }
        drop(l);
        self.late = Some(late);
        self.k = k.wrapping_add(1);
        if y.is_finite() {
            Ok(y)
        } else {
            Err(StageError::NotFinite)
        }
    }
}

impl Drop for SerialStage {
    /// The last resort: a stage dropped while driven is parked.
    fn drop(&mut self) {
        if self.driven {
            let _ = self.park();
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::emulate::Emulator;
    use piezolab_core::runner::{self, MeasuredLoop};

    /// The example `name` of the repository's `examples/`.
    fn example(name: &str) -> Experiment {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../examples")
            .join(name);
        Experiment::new(crate::run::load(&path).unwrap()).unwrap()
    }

    /// Runs `exp` on a serial stage at `path` and returns the run.
    fn run_serial(path: &Path, exp: &Experiment) -> runner::RunOutput {
        let stage = SerialStage::open(path, exp, &SerialOptions::default()).unwrap();
        let mut l = MeasuredLoop::with_stage(exp, Box::new(stage)).unwrap();
        l.run_to_end();
        l.stage_mut().park().unwrap();
        l.finish()
    }

    /// Through the emulator over a pty, host-paced with f64 values, the
    /// examples give the sim backend's digest, bit for bit.
    #[test]
    fn emulated_runs_give_the_sim_digest() {
        for name in ["sine-pid.toml", "step-ppf-dsmc.toml"] {
            let exp = example(name);
            let emu = Emulator::ps1h80();
            let serial = run_serial(&emu.path, &exp);
            let sim = runner::run(&exp).unwrap();
            assert_eq!(serial.stopped, None, "{name}");
            assert_eq!(serial.summary.samples, exp.samples());
            assert_eq!(serial.summary.digest, sim.summary.digest, "{name}");
            assert_eq!(serial.summary.stage, "serial");
            // The host closing the device ends the emulator.
            assert_eq!(emu.join().unwrap(), crate::emulate::Ended::HostClosed);
        }
    }

    /// The Ts on the wire comes back as the f64 of the examples' files.
    #[test]
    fn sample_time_survives_the_wire() {
        for ts in [0.0005, 0.001, 0.0001, 5e-5, 1e-6, 0.25, 1.0] {
            assert_eq!(f64::from(ts_ns(ts)) / 1e9, ts, "{ts}");
        }
        // Not a whole number of ns: served at the nearest ns.
        assert_ne!(f64::from(ts_ns(1.0 / 3000.0)) / 1e9, 1.0 / 3000.0);
    }

    /// The limits: the file's range else the PS1H80's, the sim's safe
    /// value, the PS1H80's slew and travel, as the ps1h80 sim stage has them.
    #[test]
    fn limits_follow_the_sim_preset() {
        let cfg = StageConfig::default();
        let sim = piezolab_core::stage::build(&cfg, 0.0005).unwrap().info();
        let ours = stage_limits(&cfg);
        assert_eq!(ours.limits, sim.limits);
        let wide = StageConfig {
            u_min_v: Some(5.0),
            u_max_v: Some(120.0),
            ..StageConfig::default()
        };
        let l = stage_limits(&wide).limits;
        assert_eq!((l.u_min_v, l.u_max_v, l.u_safe_v), (5.0, 120.0, 5.0));
    }

    /// A configuration the device's stage cannot take is a refused input
    /// that names the limits.
    #[test]
    fn a_refused_configuration_is_refused_input() {
        let mut f = piezolab_core::ExperimentFile::default();
        f.stage.u_max_v = Some(100.0);
        let exp = Experiment::new(f).unwrap();
        // The emulator's stage is the default one (0–65 V).
        let emu = Emulator::ps1h80();
        let e = SerialStage::open(&emu.path, &exp, &SerialOptions::default())
            .err()
            .unwrap();
        assert_eq!(e.exit_code(), 2, "{e}");
        assert!(e.to_string().contains("refused the configuration"), "{e}");
    }

    /// Streaming through the lock-step emulator (tick k + 1 waits for the
    /// output of tick k) gives the sim's bits as well.
    #[test]
    fn streaming_in_lock_step_gives_the_sim_digest() {
        let exp = example("sine-pid.toml");
        let emu = Emulator::ps1h80();
        let opts = SerialOptions {
            streaming: true,
            ..SerialOptions::default()
        };
        let stage = SerialStage::open(&emu.path, &exp, &opts).unwrap();
        assert_eq!(
            stage.info().timing,
            StageTiming::DevicePaced { ts_s: 0.0005 }
        );
        let mut l = MeasuredLoop::with_stage(&exp, Box::new(stage)).unwrap();
        l.run_to_end();
        l.stage_mut().park().unwrap();
        let out = l.finish();
        assert_eq!(out.stopped, None);
        assert_eq!(
            out.summary.digest,
            runner::run(&exp).unwrap().summary.digest
        );
    }

    /// Streaming against `emulate-stage --realtime` (ticks paced at Ts on
    /// the clock): every sample of the run arrives and is answered; the
    /// outputs the host answered after their tick are counted as held.
    #[test]
    fn streaming_paced_by_the_device_clock() {
        let mut f = piezolab_core::ExperimentFile::default();
        f.run.duration_s = 0.2;
        f.run.steady_state_from_s = 0.1;
        let exp = Experiment::new(f).unwrap();
        let emu = Emulator::spawn(crate::emulate::EmuOptions {
            stage: StageConfig::default(),
            file_ts: None,
            realtime: true,
            encoding: Encoding::F64,
            garbage_every: None,
            stay: false,
        });
        let opts = SerialOptions {
            streaming: true,
            ..SerialOptions::default()
        };
        let stage = SerialStage::open(&emu.path, &exp, &opts).unwrap();
        let link = stage.link();
        let mut l = MeasuredLoop::with_stage(&exp, Box::new(stage)).unwrap();
        l.run_to_end();
        l.stage_mut().park().unwrap();
        let out = l.finish();
        assert_eq!(out.stopped, None, "{:?}", out.summary.warnings);
        assert_eq!(out.summary.samples, exp.samples());
        assert!(out.summary.metrics.itae.is_finite());
        let c = link.lock().unwrap().counters();
        println!(
            "streaming at 2 kHz: {} samples, {} skipped, {} held, {} bad",
            exp.samples(),
            c.skipped,
            c.held,
            c.frames_bad
        );
        assert_eq!(c.frames_bad, 0);
    }

    /// With converter codes on the wire the examples still give the sim's
    /// digest: the emulated converters are the sim's own DAQ grid (16 bit
    /// over ±10 V, times the amplifier's 15 for u and the conditioner's
    /// 10 µm/V for y), so a reading converts to its code and back exactly,
    /// and an output's code is the one the sim's DAQ model rounds it to.
    #[test]
    fn converter_codes_on_the_sim_grid_keep_the_digest() {
        for name in ["sine-pid.toml", "step-ppf-dsmc.toml"] {
            let exp = example(name);
            let emu = Emulator::spawn(crate::emulate::EmuOptions {
                stage: StageConfig::default(),
                file_ts: None,
                realtime: false,
                encoding: Encoding::Codes,
                garbage_every: None,
                stay: false,
            });
            let serial = run_serial(&emu.path, &exp);
            assert_eq!(serial.stopped, None, "{name}");
            let sim = runner::run(&exp).unwrap();
            assert_eq!(serial.summary.digest, sim.summary.digest, "{name}");
        }
    }

    /// A path that is no device is a link error.
    #[test]
    fn a_missing_device_is_a_link_error() {
        let exp = Experiment::new(piezolab_core::ExperimentFile::default()).unwrap();
        let e = SerialStage::open(
            Path::new("/nonexistent/tty"),
            &exp,
            &SerialOptions::default(),
        )
        .err()
        .unwrap();
        assert!(
            e.to_string()
                .starts_with("serial:/nonexistent/tty: stage link:"),
            "{e}"
        );
    }

    /// The round trip of one sample (Read, Sample, SetOutput) over the pty,
    /// measured (a benchmark: printed, not asserted; `--nocapture`).
    #[test]
    fn round_trip_per_sample() {
        let emu = Emulator::ps1h80();
        let exp = Experiment::new(piezolab_core::ExperimentFile::default()).unwrap();
        let mut s = SerialStage::open(&emu.path, &exp, &SerialOptions::default()).unwrap();
        let n = 2000;
        let mut times: Vec<f64> = Vec::with_capacity(n);
        for _ in 0..n {
            let t = Instant::now();
            let y = s.read().unwrap();
            s.write(10.0 + 0.1 * y).unwrap();
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
        s.park().unwrap();
        times.sort_by(f64::total_cmp);
        let q = |p: f64| times[((n as f64 - 1.0) * p) as usize];
        println!(
            "pty round trip per sample: p50 {:.1} us, p99 {:.1} us, max {:.1} us ({n} samples)",
            q(0.5),
            q(0.99),
            q(1.0)
        );
        assert_eq!(s.counters().frames_bad, 0);
    }
}
