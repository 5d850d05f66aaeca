//! The serial backend from outside: `hw-bridge emulate-stage` started as a
//! process (killed by a guard), spoken to over its pseudo-terminal by this
//! test in core's device protocol, and driven by `hw-bridge tune` and `run`
//! with `--backend serial:PATH`.
#![allow(clippy::unwrap_used)]

mod common;

use std::io::{Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use piezolab_core::protocol::device::{
    Config, DeviceMsg, FaultCode, FrameDecoder, HostMsg, SeqCounter, VERSION, encode_frame,
};
use piezolab_core::stage::StageLimits;
use serialport::TTYPort;

use common::emulator::Emulator;
use common::examples_dir;

/// This test as the host: frames out, frames in, with a deadline.
struct Host {
    port: TTYPort,
    seq: SeqCounter,
    rx: FrameDecoder<DeviceMsg>,
    pending: Vec<DeviceMsg>,
}

impl Host {
    fn open(path: &Path) -> Self {
        let port = serialport::new(path.to_str().unwrap(), 115_200)
            .timeout(Duration::from_millis(50))
            .open_native()
            .unwrap();
        Self {
            port,
            seq: SeqCounter::new(),
            rx: FrameDecoder::new(),
            pending: Vec::new(),
        }
    }

    fn send(&mut self, m: HostMsg) -> u8 {
        let seq = self.seq.next_seq();
        let mut f = Vec::new();
        encode_frame(seq, &m, &mut f);
        self.port.write_all(&f).unwrap();
        seq
    }

    /// The next frame that `want` accepts, within 10 s; the others are skipped.
    fn until(&mut self, mut want: impl FnMut(&DeviceMsg) -> bool) -> DeviceMsg {
        let end = Instant::now() + Duration::from_secs(10);
        loop {
            while !self.pending.is_empty() {
                let m = self.pending.remove(0);
                if want(&m) {
                    return m;
                }
            }
            assert!(Instant::now() < end, "no awaited frame within 10 s");
            let mut buf = [0u8; 512];
            match self.port.read(&mut buf) {
                Ok(n) => {
                    let p = &mut self.pending;
                    self.rx.feed(&buf[..n], |r| {
                        if let Ok((_, m)) = r {
                            p.push(m);
                        }
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) => panic!("{e}"),
            }
        }
    }

    fn hello(&mut self) {
        self.send(HostMsg::Hello { version: VERSION });
        let m = self.until(|m| matches!(m, DeviceMsg::HelloAck { .. }));
        assert!(matches!(
            m,
            DeviceMsg::HelloAck {
                version: VERSION,
                ..
            }
        ));
    }

    fn configure(&mut self, watchdog_ms: u16) {
        let stage = StageLimits {
            u_min_v: 0.0,
            u_max_v: 65.0,
            u_safe_v: 0.0,
            slew_v_per_s: f64::NAN, // the step's
            y_min_um: -3.0,
            y_max_um: 33.0,
        };
        let seq = self.send(HostMsg::Configure(Config::per_sample(
            500_000,
            watchdog_ms,
            stage,
            75.0,
        )));
        assert_eq!(
            self.until(|m| matches!(m, DeviceMsg::Ack { .. } | DeviceMsg::Nak { .. })),
            DeviceMsg::Ack { seq }
        );
    }
}

/// The first stdout line is a pseudo-terminal's path, and it exists.
#[test]
fn emulate_stage_prints_a_pts_path() {
    let emu = Emulator::start(&[]);
    let p = emu.path.to_str().unwrap();
    let n = p.strip_prefix("/dev/pts/").unwrap_or_else(|| panic!("{p}"));
    assert!(n.parse::<u32>().is_ok(), "{p}");
    assert!(emu.path.exists(), "{p}");
}

/// SIGTERM parks and ends the emulator with status 0; so does the host
/// closing the device.
#[test]
fn emulate_stage_exits_cleanly() {
    let emu = Emulator::start(&[]);
    let pid = nix::unistd::Pid::from_raw(emu.child.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
    let (code, err) = emu.wait();
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("stopped"), "{err}");
    assert!(err.contains("output parked at 0 V"), "{err}");

    let emu = Emulator::start(&[]);
    let mut h = Host::open(&emu.path);
    h.hello();
    drop(h);
    let (code, err) = emu.wait();
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("the host closed the device"), "{err}");
}

/// Garbage into the device (a cut COBS group, random bytes, a frame far
/// too long) is dropped and counted; the next valid frame is answered.
#[test]
fn the_device_survives_garbage() {
    let emu = Emulator::start(&[]);
    let mut h = Host::open(&emu.path);
    h.hello();
    let mut junk: Vec<u8> = vec![0x13, 0x37, 0xDE, 0xAD, 0x00];
    junk.extend((0..3000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8 | 1));
    junk.push(0);
    h.port.write_all(&junk).unwrap();
    let seq = h.send(HostMsg::Heartbeat);
    assert_eq!(
        h.until(|m| matches!(m, DeviceMsg::Ack { .. })),
        DeviceMsg::Ack { seq }
    );
    h.send(HostMsg::GetStats);
    match h.until(|m| matches!(m, DeviceMsg::Stats(_))) {
        DeviceMsg::Stats(s) => assert!(s.frames_bad >= 2, "{s:?}"),
        m => panic!("{m:?}"),
    }
}

/// Streaming, then silence: the device's watchdog trips (never before
/// watchdog_ms), sends Fault(Watchdog) and stops streaming. Lock-step (the
/// stream waits for the host's outputs) and paced on the clock.
#[test]
fn the_watchdog_fires_when_the_host_goes_silent_while_streaming() {
    for args in [&[][..], &["--realtime"][..]] {
        let emu = Emulator::start(args);
        let mut h = Host::open(&emu.path);
        h.hello();
        h.configure(200);
        let seq = h.send(HostMsg::StreamStart);
        assert_eq!(
            h.until(|m| matches!(m, DeviceMsg::Ack { .. })),
            DeviceMsg::Ack { seq }
        );
        assert!(matches!(
            h.until(|m| matches!(m, DeviceMsg::Sample { .. })),
            DeviceMsg::Sample { k: 0, .. }
        ));
        let silent = Instant::now();
        let mut samples = 1;
        let fault = h.until(|m| {
            samples += usize::from(matches!(m, DeviceMsg::Sample { .. }));
            matches!(m, DeviceMsg::Fault { .. })
        });
        assert!(silent.elapsed() >= Duration::from_millis(190), "{args:?}");
        assert_eq!(
            fault,
            DeviceMsg::Fault {
                code: FaultCode::Watchdog
            },
            "{args:?}"
        );
        if args.is_empty() {
            assert_eq!(samples, 1, "lock-step: no tick without an output");
        } else {
            assert!(samples > 10, "paced: {samples} samples before the trip");
        }
        // The stream has stopped: the device answers, and sends no sample.
        let seq = h.send(HostMsg::Heartbeat);
        let mut late_samples = 0;
        h.until(|m| {
            late_samples += usize::from(matches!(m, DeviceMsg::Sample { .. }));
            *m == DeviceMsg::Ack { seq }
        });
        assert!(late_samples <= 2, "{late_samples}");
    }
}

/// `tune --json` of `ki` over `ki` (`LO:HI`) with the given extra arguments.
fn tune(file: &Path, ki: &str, extra: &[&str]) -> (serde_json::Value, String) {
    let ki = format!("ki={ki}");
    let mut args = vec![
        "tune",
        file.to_str().unwrap(),
        "--json",
        "--population",
        "3",
        "--iterations",
        "1",
        "--param",
        &ki,
    ];
    args.extend_from_slice(extra);
    let out = common::run(&args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
    (serde_json::from_slice(&out.stdout).unwrap(), err)
}

/// A step to 25 µm on a stage allowed 0–140 V: a large integral gain
/// drives it past the travel, a small one does not.
const STEP: &str = r#"
[run]
sample_time_s = 0.0005
duration_s = 0.05
steady_state_from_s = 0.025
[stage]
u_max_v = 140.0
[reference]
kind = "step"
to_um = 25.0
[controller]
kind = "pid"
kp = 0.05
ki = 0.01
kd = 0.0
"#;

/// `tune --backend serial:PATH` with a tiny swarm runs through the
/// emulator, particles that trip get the failure cost (one stderr line
/// each) and the tuning goes on; where no particle trips on the sim either,
/// the result is the sim backend's, to the bit, even with garbage injected
/// into the device's replies.
#[test]
fn tune_through_the_emulator() {
    let file = common::file("step.toml", STEP);
    let stage = file.to_str().unwrap();
    let emu = Emulator::start(&["--stage", stage]);
    let (serial, err) = tune(
        &file,
        "0.001:1",
        &["--backend", &emu.backend(), "--seed", "3"],
    );
    let fails = err.lines().filter(|l| l.contains("it costs 1e12")).count();
    assert!(fails >= 1, "no particle tripped: {err}");
    assert!(
        err.lines()
            .filter(|l| l.contains("it costs 1e12"))
            .all(|l| l.contains("is outside the stage's travel")),
        "{err}"
    );
    assert_eq!(serial["evaluations"], 6);
    assert!(serial["best_cost"].as_f64().unwrap() < 1e12);
    let (code, _) = emu.wait();
    assert_eq!(code, Some(0));

    // Gentle gains only: no trip anywhere, the same costs as on the sim.
    let gentle = ["--seed", "5"];
    let (sim, _) = tune(&file, "0.001:0.02", &gentle);
    for extra in [&[][..], &["--inject-garbage", "3"][..]] {
        let mut args = vec!["--stage", stage];
        args.extend_from_slice(extra);
        let emu = Emulator::start(&args);
        let backend = emu.backend();
        let mut t = gentle.to_vec();
        t.extend_from_slice(&["--backend", &backend]);
        let (serial, err) = tune(&file, "0.001:0.02", &t);
        assert!(!err.contains("it costs 1e12"), "{err}");
        for key in ["best", "best_cost", "history", "metrics"] {
            assert_eq!(serial[key], sim[key], "{key} with {extra:?}");
        }
        // The host counted the garbage (and lost no frame); the device saw none.
        let bad = |text: &str| -> u64 {
            let (head, _) = text.split_once(" bad").unwrap();
            head.rsplit(' ').next().unwrap().parse().unwrap()
        };
        let link = err
            .lines()
            .find(|l| l.contains("frames from the device"))
            .unwrap();
        assert!(link.ends_with(", 0 lost"), "{link}");
        assert_eq!(bad(link) > 0, !extra.is_empty(), "{link}");
        let (_, emu_err) = emu.wait();
        assert_eq!(bad(&emu_err), 0, "{emu_err}");
    }
}

/// Every particle trips: each costs FAIL_COST, and the tuning still ends.
#[test]
fn tune_where_every_particle_trips() {
    // A proportional and a derivative kick on top: any ki overshoots.
    let hard = STEP
        .replace("kp = 0.05", "kp = 0.5")
        .replace("kd = 0.0", "kd = 1.0");
    let file = common::file("step.toml", &hard);
    let emu = Emulator::start(&["--stage", file.to_str().unwrap()]);
    let (r, err) = tune(&file, "0.5:1", &["--backend", &emu.backend()]);
    assert_eq!(r["best_cost"], 1e12);
    assert_eq!(
        err.lines().filter(|l| l.contains("it costs 1e12")).count(),
        6
    );
}

/// `run --backend serial:PATH --json` through the emulator gives the sim
/// backend's digest.
#[test]
fn run_through_the_emulator_gives_the_sim_digest() {
    let dir = examples_dir();
    for name in ["sine-pid.toml", "step-ppf-dsmc.toml"] {
        let f = dir.join(name);
        let f = f.to_str().unwrap();
        let sim = common::json(&["run", f, "--json"]);
        let emu = Emulator::start(&[]);
        let serial = common::json(&["run", f, "--backend", &emu.backend(), "--json"]);
        assert_eq!(serial["digest"], sim["digest"], "{name}");
        assert_eq!(serial["samples"], sim["samples"], "{name}");
    }
}

/// A real device, when `PIEZOLAB_SERIAL` names one: the handshake and its
/// counters (nothing is driven). Skipped otherwise.
#[test]
fn a_real_device_answers() {
    let Some(dev) = std::env::var_os("PIEZOLAB_SERIAL") else {
        eprintln!("skipped: set PIEZOLAB_SERIAL=/dev/ttyACM0 to test a connected device");
        return;
    };
    let mut h = Host::open(Path::new(&dev));
    h.port.write_all(&[0]).unwrap();
    h.hello();
    h.send(HostMsg::GetStats);
    assert!(matches!(
        h.until(|m| matches!(m, DeviceMsg::Stats(_))),
        DeviceMsg::Stats(_)
    ));
}

/// A bad preset, a missing or invalid stage file are refused input (status
/// 2, one line), before any device path is printed.
#[test]
fn emulate_stage_refuses_bad_input() {
    let line = common::refused(&["emulate-stage", "--preset", "ps2"]);
    assert!(
        line.contains("--preset: unknown preset \"ps2\" (expected one of: ps1h80, nominal)"),
        "{line}"
    );
    let line = common::refused(&["emulate-stage", "--stage", "/nonexistent/x.toml"]);
    assert!(line.contains("/nonexistent/x.toml"), "{line}");
    let bad = common::file("bad.toml", "[stage]\nnoise_um = -1.0\n");
    let line = common::refused(&["emulate-stage", "--stage", bad.to_str().unwrap()]);
    assert!(line.contains("stage.noise_um"), "{line}");
    let line = common::refused(&["emulate-stage", "--preset", "nominal", "--stage", "x"]);
    assert!(line.contains("cannot be used with"), "{line}");
}

/// With `--stay`, host after host: two runs on one emulator (as `serve`
/// opens the device for each run), both with the sim's digest; SIGTERM ends it.
#[test]
fn emulate_stage_stays_for_the_next_host() {
    let dir = examples_dir();
    let f = dir.join("step-ppf-dsmc.toml");
    let f = f.to_str().unwrap();
    let sim = common::json(&["run", f, "--json"]);
    let emu = Emulator::start(&["--stay"]);
    for _ in 0..2 {
        let serial = common::json(&["run", f, "--backend", &emu.backend(), "--json"]);
        assert_eq!(serial["digest"], sim["digest"]);
    }
    let pid = nix::unistd::Pid::from_raw(emu.child.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
    let (code, err) = emu.wait();
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(err.matches("waiting for the next").count(), 2, "{err}");
}
