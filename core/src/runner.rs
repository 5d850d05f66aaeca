//! The closed loop: stage, controller, reference with preview, actuator
//! clamp, and a trace recorded without allocation per step.

use alloc::boxed::Box;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

use serde::Serialize;

use crate::control::{self, Controller, Design, LawInfo, Sample};
use crate::error::{ConfigError, Warning};
use crate::experiment::Experiment;
use crate::metrics::{self, Metrics};
use crate::stage::{self, Stage, StageError};

/// The recorded run, one column a signal, one row a sample.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    /// Ts, s (row k is at t = kTs).
    pub ts: f64,
    /// y_{d,k}, µm.
    pub y_d: Vec<f64>,
    /// y_k as measured, µm.
    pub y: Vec<f64>,
    /// u_k as applied (clamped), V.
    pub u: Vec<f64>,
    /// e_k = y_{d,k} − y_k, µm.
    pub e: Vec<f64>,
    /// Names of the controller's own signals (snake_case).
    pub signal_names: Vec<String>,
    /// The controller's signals, one column each.
    pub signals: Vec<Vec<f64>>,
}

impl Trace {
    /// An empty trace with room for `n` rows, so that pushing never allocates.
    pub fn with_capacity(ts: f64, n: usize, names: &[&str]) -> Self {
        Self {
            ts,
            y_d: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            e: Vec::with_capacity(n),
            signal_names: names.iter().map(|s| s.to_string()).collect(),
            signals: names.iter().map(|_| Vec::with_capacity(n)).collect(),
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// True when no row was recorded.
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// A 64-bit FNV-1a digest of every column's bits: the determinism golden.
    pub fn digest(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |col: &[f64]| {
            for x in col {
                for b in x.to_bits().to_le_bytes() {
                    h ^= u64::from(b);
                    h = h.wrapping_mul(0x0000_0100_0000_01b3);
                }
            }
        };
        eat(&self.y_d);
        eat(&self.y);
        eat(&self.u);
        eat(&self.e);
        for s in &self.signals {
            eat(s);
        }
        h
    }

    /// The CSV header: `t_s,y_d_um,y_um,u_v,e_um` then the controller's signals.
    pub fn csv_header(&self) -> String {
        let mut h = String::from("t_s,y_d_um,y_um,u_v,e_um");
        for n in &self.signal_names {
            h.push(',');
            h.push_str(n);
        }
        h
    }

    /// Writes the trace as CSV (header first), one row a sample.
    pub fn write_csv<W: core::fmt::Write>(&self, w: &mut W) -> core::fmt::Result {
        writeln!(w, "{}", self.csv_header())?;
        for k in 0..self.len() {
            write!(
                w,
                "{},{},{},{},{}",
                k as f64 * self.ts,
                self.y_d[k],
                self.y[k],
                self.u[k],
                self.e[k]
            )?;
            for s in &self.signals {
                write!(w, ",{}", s[k])?;
            }
            writeln!(w)?;
        }
        Ok(())
    }
}

/// What `hw-bridge run --json` prints (the trace goes to `--csv`).
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// The controller's kind.
    pub controller: String,
    /// Rows recorded.
    pub samples: usize,
    /// The figures.
    pub metrics: Metrics,
    /// Guarantee conditions that failed, and run events (held samples).
    pub warnings: Vec<String>,
    /// The stage, e.g. `sim:ps1h80` (extension).
    pub stage: String,
    /// The trace digest as 16 hex digits (extension: the determinism golden).
    pub digest: String,
}

/// A finished run.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// The JSON summary.
    pub summary: Summary,
    /// Every sample.
    pub trace: Trace,
    /// The error that stopped the run early, if any (the trace keeps what was recorded).
    pub stopped: Option<StageError>,
}

/// The closed loop, one sample at a time: `hw-bridge` paces it in real time,
/// the lab animates it, [`run`] runs it to the end.
pub struct Loop {
    stage: Box<dyn Stage>,
    ctrl: Box<dyn Controller>,
    info: &'static LawInfo,
    /// y_d for k = 0..N + preview (the last value held past the end).
    yd: Vec<f64>,
    preview: usize,
    k: usize,
    n: usize,
    k_ss: usize,
    u_prev: f64,
    lo: f64,
    hi: f64,
    held: usize,
    step_ref: Option<(f64, f64, f64)>,
    warnings: Vec<Warning>,
    trace: Trace,
    stopped: Option<StageError>,
}

impl Loop {
    /// The loop of a validated experiment on its own (simulated) stage.
    pub fn new(exp: &Experiment) -> Result<Self, ConfigError> {
        let stage = stage::build(&exp.file.stage, exp.ts)?;
        Self::with_stage(exp, stage)
    }

    /// The loop of a validated experiment on the given stage (a real one).
    pub fn with_stage(exp: &Experiment, stage: Box<dyn Stage>) -> Result<Self, ConfigError> {
        let info = stage.info();
        let (lo, hi) = (info.u_min_v, info.u_max_v);
        let mut warnings = Vec::new();
        let mut design = Design {
            ts: exp.ts,
            u_min: lo,
            u_max: hi,
            y_d0: exp.file.reference.value(0, exp.ts),
            warnings: &mut warnings,
        };
        let built = control::build(&exp.file.controller, &mut design)?;
        let preview = built.controller.preview();
        let yd = exp
            .file
            .reference
            .samples(exp.samples + preview + 1, exp.ts);
        let trace = Trace::with_capacity(exp.ts, exp.samples, built.info.signals);
        Ok(Self {
            stage,
            ctrl: built.controller,
            info: built.info,
            yd,
            preview,
            k: 0,
            n: exp.samples,
            k_ss: exp.k_ss,
            u_prev: 0.0,
            lo,
            hi,
            held: 0,
            step_ref: exp.file.reference.as_step(),
            warnings,
            trace,
            stopped: None,
        })
    }

    /// The sample index of the next step.
    pub fn k(&self) -> usize {
        self.k
    }

    /// Total samples of the run.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True for a run of no sample (never: experiments have at least one).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// True once every sample ran (or the stage failed).
    pub fn done(&self) -> bool {
        self.k >= self.n || self.stopped.is_some()
    }

    /// The trace so far.
    pub fn trace(&self) -> &Trace {
        &self.trace
    }

    /// The stage (to hit it, in the lab).
    pub fn stage_mut(&mut self) -> &mut dyn Stage {
        &mut *self.stage
    }

    /// One sample: read y_k, compute u_k, clamp it, write it, record the row.
    /// Returns false when the run is over. Never allocates.
    pub fn step(&mut self) -> bool {
        if self.done() {
            return false;
        }
        let k = self.k;
        let y = match self.stage.read() {
            Ok(y) if y.is_finite() => y,
            Ok(_) => return self.stop(StageError::NotFinite),
            Err(e) => return self.stop(e),
        };
        let y_d = &self.yd[k..k + self.preview + 1];
        let s = Sample {
            k,
            y,
            u_prev: self.u_prev,
            y_d,
        };
        let raw = self.ctrl.step(&s);
        // Safety: the actuator only ever sees a finite value inside the
        // stage's safe range; a non-finite law output holds the last input.
        let u = if raw.is_finite() {
            raw.clamp(self.lo, self.hi)
        } else {
            self.held += 1;
            self.u_prev
        };
        if let Err(e) = self.stage.write(u) {
            return self.stop(e);
        }
        let t = &mut self.trace;
        t.y_d.push(y_d[0]);
        t.y.push(y);
        t.u.push(u);
        t.e.push(y_d[0] - y);
        for (col, v) in t.signals.iter_mut().zip(self.ctrl.signals()) {
            col.push(*v);
        }
        self.u_prev = u;
        self.k += 1;
        !self.done()
    }

    fn stop(&mut self, e: StageError) -> bool {
        self.stopped = Some(e);
        false
    }

    /// Runs every remaining sample.
    pub fn run_to_end(&mut self) {
        while self.step() {}
    }

    /// The summary and the trace (of what ran, if stopped early).
    pub fn finish(self) -> RunOutput {
        let t = &self.trace;
        let metrics = metrics::compute(&t.e, &t.y, &t.u, t.ts, self.k_ss, self.step_ref);
        let mut warnings: Vec<String> = self.warnings.iter().map(|w| w.message.clone()).collect();
        if self.held > 0 {
            warnings.push(alloc::format!(
                "the controller returned a non-finite u in {} samples; the last input was held",
                self.held
            ));
        }
        if let Some(e) = &self.stopped {
            warnings.push(alloc::format!(
                "the run stopped at sample {} of {}: {e}",
                self.k,
                self.n
            ));
        }
        RunOutput {
            summary: Summary {
                controller: self.info.kind.to_string(),
                samples: t.len(),
                metrics,
                warnings,
                stage: self.stage.info().name.to_string(),
                digest: alloc::format!("{:016x}", t.digest()),
            },
            trace: self.trace,
            stopped: self.stopped,
        }
    }
}

/// Runs a validated experiment on its simulated stage, to the end.
pub fn run(exp: &Experiment) -> Result<RunOutput, ConfigError> {
    let mut l = Loop::new(exp)?;
    l.run_to_end();
    Ok(l.finish())
}
