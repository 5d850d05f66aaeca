//! `hw-bridge emulate-stage [--preset ps1h80|nominal] [--stage FILE]
//! [--realtime] [--codes]`: plays the DAQ microcontroller of the device
//! protocol over a pseudo-terminal, with the simulated stage behind it.
//!
//! The device logic is the firmware's own, `piezolab-device-side`, over an
//! [`EmuStage`]: the simulated stage of `--stage FILE`'s `[stage]` table
//! (exactly the stage that file's sim run uses) or of the preset's
//! defaults. The first stdout line is the device path (`/dev/pts/N`),
//! flushed; every log line goes to stderr. It exits, parking the stage, on
//! SIGINT, SIGTERM, or when the host that opened the path closes it; with
//! `--stay` a closing host only parks it, and it waits for the next host
//! (`serve`, which opens the device for each run) until SIGINT or SIGTERM.
//!
//! Time:
//! - Lock-step (default): virtual time. The model advances by one Ts in
//!   each applied `SetOutput`, as the sim stage does in `write`, so a
//!   host-paced run (`Read`, then `SetOutput`, each sample) gives the sim
//!   backend's bits with `f64` values (the default). `--codes` sends
//!   16-bit converter codes instead: the emulated converters are the sim's
//!   own DAQ grid ([`caps`]), so the examples keep their digest even so.
//!   Streaming is
//!   lock-step too: tick k + 1 waits for `SetOutput { k }`. Ramps (park,
//!   trip) run at once, one tick per step. The host watchdog runs on the
//!   wall clock.
//! - `--realtime`: while streaming, ticks are paced at Ts on the monotonic
//!   clock and the model advances one Ts per tick with the output held
//!   then (late outputs are held, as on a board).
//!
//! The sim stage is rebuilt at every `Configure`, at rest, with the
//! configured Ts: `ts_ns as f64 / 1e9`, or `--stage FILE`'s own
//! `sample_time_s` when it rounds to the same ns (so a Ts that is not a
//! whole number of ns still gives the file's f64). A fresh stage holds
//! 0 V; a configuration whose range excludes 0 V makes the device ramp to
//! its safe output first, which the sim backend does not do (its stage
//! starts at 0 V below the clamp).

use std::io::{Read, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use piezolab_core::Experiment;
use piezolab_core::protocol::device::{Caps, Config, Encoding, NakCode};
use piezolab_core::stage::{self, Preset, Stage, StageConfig, StageError, StageInfo};
use piezolab_device_side::DeviceSide;
use serialport::{SerialPort, TTYPort};

use crate::BridgeError;
use crate::backend::serial::ts_ns;

/// Options of `hw-bridge emulate-stage`.
#[derive(clap::Args, Debug)]
pub struct EmulateArgs {
    /// The simulated stage's preset, at its defaults (read by core's
    /// `Preset::parse`, which words the refusal).
    #[arg(long, value_name = "ps1h80 | nominal", conflicts_with = "stage")]
    pub preset: Option<String>,
    /// Emulate the stage of this experiment file's `[stage]` table (TOML or
    /// JSON): exactly the stage its sim run uses.
    #[arg(long, value_name = "FILE")]
    pub stage: Option<PathBuf>,
    /// Pace streaming ticks at Ts on the clock (default: lock-step, virtual time).
    #[arg(long)]
    pub realtime: bool,
    /// Send values as 16-bit converter codes (default: f64, bit-identical runs).
    #[arg(long)]
    pub codes: bool,
    /// Keep playing the device after the host closes it, for the next host
    /// (`serve` opens the device for every run); exit on SIGINT or SIGTERM only.
    #[arg(long)]
    pub stay: bool,
    /// Test knob: write a garbage burst before every Nth batch of replies.
    #[arg(long, hide = true, value_name = "N")]
    pub inject_garbage: Option<u32>,
}

/// What the emulator plays.
#[derive(Clone, Debug)]
pub struct EmuOptions {
    /// The simulated stage's `[stage]` table.
    pub stage: StageConfig,
    /// The sample time of the file the table came from, s (carried as f64).
    pub file_ts: Option<f64>,
    /// Pace streaming ticks on the clock.
    pub realtime: bool,
    /// How values travel.
    pub encoding: Encoding,
    /// Write a garbage burst before every Nth batch of replies.
    pub garbage_every: Option<u32>,
    /// Keep serving after a host closes the device, for the next one.
    pub stay: bool,
}

/// The Ts the stage is built with before the first `Configure`, s: the
/// experiment format's default.
const DEFAULT_TS: f64 = piezolab_core::experiment::DEFAULT_RUN.sample_time_s;

/// The emulated DAQ's converters (`piezolab_device_side::sim_caps`): lock-step
/// serves any Ts the experiment format allows (≥ 1 µs); paced on a PC's
/// clock, 20 kHz.
pub fn caps(encoding: Encoding, realtime: bool) -> Caps {
    piezolab_device_side::sim_caps(encoding, if realtime { 50_000 } else { 1_000 })
}

/// The stage behind the emulated device: a simulated stage, rebuilt at rest
/// at every `Configure`. Lock-step, `write` advances it (as the sim stage);
/// paced, `write` only holds the output and each `read` after the first
/// advances the model one Ts with the output held.
pub struct EmuStage {
    cfg: StageConfig,
    file_ts: Option<f64>,
    inner: Box<dyn Stage>,
    paced: bool,
    /// Paced: a read happened, so the next read first advances the model.
    pending: bool,
    held: f64,
}

impl EmuStage {
    /// The stage of `cfg`, at rest (validated by core).
    pub fn new(cfg: StageConfig, file_ts: Option<f64>) -> Result<Self, BridgeError> {
        let inner = stage::build(&cfg, file_ts.unwrap_or(DEFAULT_TS))?;
        Ok(Self {
            cfg,
            file_ts,
            inner,
            paced: false,
            pending: false,
            held: 0.0,
        })
    }

    fn set_paced(&mut self, on: bool) {
        if self.paced != on {
            self.paced = on;
            self.pending = false;
        }
    }

    /// The device's [`piezolab_device_side::ConfigureHook`]: rebuilds the sim at
    /// rest at the configured Ts (the file's f64 when it rounds to the same ns).
    fn configure(&mut self, c: &Config) -> Result<Option<f64>, NakCode> {
        let ts = match self.file_ts {
            Some(t) if ts_ns(t) == c.ts_ns => t,
            _ => f64::from(c.ts_ns) / 1e9,
        };
        self.inner = stage::build(&self.cfg, ts).map_err(|_| NakCode::Refused)?;
        self.pending = false;
        self.held = 0.0;
        Ok(Some(0.0))
    }
}

impl Stage for EmuStage {
    fn info(&self) -> StageInfo {
        self.inner.info()
    }

    fn read(&mut self) -> Result<f64, StageError> {
        if self.paced {
            if self.pending {
                self.inner.write(self.held)?;
            }
            self.pending = true;
        }
        self.inner.read()
    }

    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        self.held = u_v;
        if self.paced {
            Ok(())
        } else {
            self.inner.write(u_v)
        }
    }
}

/// Bursts that never decode: a COBS group cut short, a frame whose CRC
/// fails, a frame longer than any (each ends with its 0x00).
fn garbage(i: u64) -> &'static [u8] {
    static CUT: [u8; 5] = [0x13, 0x37, 0xDE, 0xAD, 0x00];
    static BAD_CRC: [u8; 6] = [0x05, 0x01, 0x82, 0x55, 0x55, 0x00];
    static LONG: [u8; 601] = {
        let mut b = [0xFF; 601];
        b[600] = 0;
        b
    };
    match i % 3 {
        0 => &CUT,
        1 => &BAD_CRC,
        _ => &LONG,
    }
}

/// How an emulation ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    /// The host closed the device.
    HostClosed,
    /// SIGINT, SIGTERM (or the caller's stop flag).
    Stopped,
}

/// Parks the device at once (virtual time: the ramp's ticks in a row).
fn park_now(dev: &mut DeviceSide<EmuStage>, now_us: u64) {
    dev.park();
    dev.stage_mut().set_paced(false);
    let mut n = 0;
    while dev.is_ramping() && n < 1_000_000 {
        dev.tick(now_us);
        n += 1;
    }
}

/// Our own handle on the slave end while no host has it open: the master
/// sees no hang-up while it is held. Opened without a lock, so the next
/// host's exclusive open succeeds; what the last host left unread is dropped.
fn hold_slave(path: &str) -> Result<std::os::fd::OwnedFd, BridgeError> {
    use nix::fcntl::{OFlag, open};
    let fd = open(
        path,
        OFlag::O_RDWR | OFlag::O_NOCTTY | OFlag::O_CLOEXEC,
        nix::sys::stat::Mode::empty(),
    )
    .map_err(|e| BridgeError::Other(format!("emulate-stage: {path}: {e}")))?;
    let _ = nix::sys::termios::tcflush(&fd, nix::sys::termios::FlushArg::TCIFLUSH);
    Ok(fd)
}

/// Plays the device on the master end of a pseudo-terminal until the host
/// closes the slave end (after it opened it) or `stop` is set; with
/// [`EmuOptions::stay`], a closing host parks the device and the next host
/// is awaited, until `stop`. `slave` is our own handle on the slave end,
/// kept until the host's first byte so that the master does not see a
/// hang-up before the host opens it.
pub fn serve(
    master: &mut TTYPort,
    slave: Option<TTYPort>,
    opts: &EmuOptions,
    stop: &AtomicBool,
) -> Result<Ended, BridgeError> {
    let path = slave.as_ref().and_then(|s| s.name());
    let mut hold: Option<Box<dyn std::any::Any>> =
        slave.map(|s| Box::new(s) as Box<dyn std::any::Any>);
    let stage = EmuStage::new(opts.stage.clone(), opts.file_ts)?;
    let mut dev = DeviceSide::new(stage, caps(opts.encoding, opts.realtime))
        .with_configure_hook(EmuStage::configure);
    let start = Instant::now();
    let now_us = || start.elapsed().as_micros() as u64;
    let mut buf = [0u8; 4096];
    let mut next_tick: Option<Instant> = None;
    let mut batches = 0u64;
    let io = |e: std::io::Error| BridgeError::Other(format!("emulate-stage: pty: {e}"));
    let ended = loop {
        if stop.load(Ordering::Relaxed) {
            break Ended::Stopped;
        }
        let wait = match next_tick {
            Some(t) => t.saturating_duration_since(Instant::now()),
            None => Duration::from_millis(5),
        };
        master
            .set_timeout(wait.max(Duration::from_micros(1)))
            .map_err(|e| BridgeError::Other(format!("emulate-stage: pty: {e}")))?;
        let closed = match master.read(&mut buf) {
            Ok(0) => true,
            Ok(n) => {
                // The host has the slave open: let its close be a hang-up.
                hold = None;
                dev.receive(buf.get(..n).unwrap_or_default(), now_us());
                false
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => false,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => false,
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe && hold.is_none() => true,
            Err(e) => return Err(io(e)),
        };
        if closed {
            let Some(path) = path.as_deref().filter(|_| opts.stay) else {
                break Ended::HostClosed;
            };
            park_now(&mut dev, now_us());
            let _ = flush(master, &mut dev, None, &mut batches);
            hold = Some(Box::new(hold_slave(path)?));
            next_tick = None;
            eprintln!(
                "hw-bridge: emulate-stage: the host closed the device (output parked at {} V); waiting for the next",
                dev.output_v()
            );
            continue;
        }
        let now = now_us();
        dev.poll(now);
        let streaming = dev.is_streaming();
        dev.stage_mut().set_paced(opts.realtime && streaming);
        if opts.realtime && (streaming || dev.is_ramping()) {
            let period = Duration::from_nanos(u64::from(dev.tick_period_ns().unwrap_or(1_000_000)));
            let t = Instant::now();
            let due = *next_tick.get_or_insert(t);
            if t >= due {
                dev.tick(now);
                let mut next = due + period;
                if t > next + period {
                    // Woke more than a period late: count it, start afresh.
                    dev.note_overrun();
                    next = t + period;
                }
                next_tick = Some(next);
            }
        } else {
            next_tick = None;
            // Virtual time: a ramp at once, the stream one tick per output.
            let mut n = 0;
            while dev.is_ramping() && n < 1_000_000 {
                dev.tick(now);
                n += 1;
            }
            if dev.is_streaming() && !dev.awaits_output() {
                dev.tick(now);
            }
        }
        flush(master, &mut dev, opts.garbage_every, &mut batches).map_err(io)?;
    };
    // Park before leaving (virtual time: at once).
    park_now(&mut dev, now_us());
    let _ = flush(master, &mut dev, None, &mut batches);
    let s = dev.stats();
    eprintln!(
        "hw-bridge: emulate-stage: {}: {} frames in, {} bad, {} lost, {} late, {} stale, {} overruns; output parked at {} V",
        match ended {
            Ended::HostClosed => "the host closed the device",
            Ended::Stopped => "stopped",
        },
        s.frames_rx,
        s.frames_bad,
        s.seq_gaps,
        s.late,
        s.stale,
        s.overruns,
        dev.output_v()
    );
    Ok(ended)
}

/// Writes what the device has to send (as much as the pty takes now).
fn flush(
    master: &mut TTYPort,
    dev: &mut DeviceSide<EmuStage>,
    garbage_every: Option<u32>,
    batches: &mut u64,
) -> std::io::Result<()> {
    if dev.outgoing().is_empty() {
        return Ok(());
    }
    *batches += 1;
    if let Some(n) = garbage_every
        && n > 0
        && (*batches).is_multiple_of(u64::from(n))
    {
        master.write_all(garbage(*batches / u64::from(n)))?;
    }
    while !dev.outgoing().is_empty() {
        match master.write(dev.outgoing()) {
            Ok(n) => dev.consume(n),
            // The host is not reading: keep the rest for the next round.
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => return Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// A pseudo-terminal: (master, our slave handle, the slave's path).
pub fn open_pty() -> Result<(TTYPort, TTYPort, String), BridgeError> {
    let (master, slave) = TTYPort::pair()
        .map_err(|e| BridgeError::Other(format!("emulate-stage: cannot open a pty: {e}")))?;
    let name = slave
        .name()
        .ok_or_else(|| BridgeError::Other("emulate-stage: the pty has no path".into()))?;
    Ok((master, slave, name))
}

/// Runs `hw-bridge emulate-stage`.
pub fn main(args: EmulateArgs) -> Result<(), BridgeError> {
    let (stage, file_ts) = match &args.stage {
        Some(path) => {
            let exp = Experiment::new(crate::run::load(path)?)?;
            (exp.file().stage.clone(), Some(exp.ts()))
        }
        None => (
            StageConfig {
                preset: match &args.preset {
                    Some(name) => Preset::parse(name, "--preset")?,
                    None => Preset::default(),
                },
                ..StageConfig::default()
            },
            None,
        ),
    };
    let opts = EmuOptions {
        stage,
        file_ts,
        realtime: args.realtime,
        encoding: if args.codes {
            Encoding::Codes
        } else {
            Encoding::F64
        },
        garbage_every: args.inject_garbage,
        stay: args.stay,
    };
    // Refuse a bad stage before printing a path.
    EmuStage::new(opts.stage.clone(), opts.file_ts)?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| BridgeError::Other(format!("emulate-stage: signal: {e}")))?;
    }
    let (mut master, slave, path) = open_pty()?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{path}")
        .and_then(|()| out.flush())
        .map_err(|source| BridgeError::Write {
            path: "stdout".into(),
            source,
        })?;
    drop(out);
    let preset = opts.stage.preset.name();
    eprintln!(
        "hw-bridge: emulate-stage: sim:{preset} on {path}, {} values, {}",
        match opts.encoding {
            Encoding::F64 => "f64",
            Encoding::Codes => "code",
        },
        if opts.realtime {
            "streaming paced at Ts"
        } else {
            "lock-step (virtual time)"
        }
    );
    serve(&mut master, Some(slave), &opts, &stop).map(|_| ())
}

/// An emulator on a pty in a thread of this process (for tests): stopped
/// and joined on drop.
#[cfg(test)]
pub struct Emulator {
    /// The device path a host opens.
    pub path: PathBuf,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Result<Ended, BridgeError>>>,
}

#[cfg(test)]
impl Emulator {
    /// Starts one.
    pub fn spawn(opts: EmuOptions) -> Self {
        let (mut master, slave, path) = open_pty().expect("pty");
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::spawn(move || serve(&mut master, Some(slave), &opts, &flag));
        Self {
            path: PathBuf::from(path),
            stop,
            thread: Some(thread),
        }
    }

    /// The default emulator: ps1h80 at its defaults, f64, lock-step.
    pub fn ps1h80() -> Self {
        Self::spawn(EmuOptions {
            stage: StageConfig::default(),
            file_ts: None,
            realtime: false,
            encoding: Encoding::F64,
            garbage_every: None,
            stay: false,
        })
    }

    /// Waits for the emulator to end by itself (the host closed).
    pub fn join(mut self) -> Result<Ended, BridgeError> {
        let t = self.thread.take().expect("joined once");
        t.join().expect("emulator thread")
    }
}

#[cfg(test)]
impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
