//! What consumes the closed loop's rows: the streaming metrics, the full
//! trace. Each is a [`Sink`]; none allocates per row (the trace
//! reserves its rows up front, see [`Trace::with_capacity`]).

use alloc::string::{String, ToString};
use alloc::vec::Vec;

use super::closed::{Phase, Row};
use crate::metrics::StreamMetrics;

/// Takes the closed loop's rows, one a sample, in order.
pub trait Sink {
    /// One row ([`Phase::Run`] rows first, then the ramp's, if any).
    fn push(&mut self, row: &Row<'_>);
}

impl<S: Sink + ?Sized> Sink for &mut S {
    fn push(&mut self, row: &Row<'_>) {
        (**self).push(row);
    }
}

/// The metrics of the run: only [`Phase::Run`] rows count (the ramp after a
/// trip or a stop is recorded, but it is not the experiment).
impl Sink for StreamMetrics {
    #[inline]
    fn push(&mut self, row: &Row<'_>) {
        if row.phase == Phase::Run {
            self.push_sample(row.e, row.y, row.u);
        }
    }
}

/// The CSV header of `hw-bridge run --csv`: `t_s,y_d_um,y_um,u_v,e_um`, then
/// the controller's signals.
pub fn csv_header<S: AsRef<str>>(signal_names: &[S]) -> String {
    let mut h = String::from("t_s,y_d_um,y_um,u_v,e_um");
    for n in signal_names {
        h.push(',');
        h.push_str(n.as_ref());
    }
    h
}

/// The recorded run, one column a signal, one row a sample: every row the
/// loop produced, the [`Phase::Run`] rows first (`run_len` of them), then
/// the ramp to the safe output after a trip or a stop, if any (whose
/// controller signals are NaN: the law did not run).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    /// Ts, s (row k is at t = kTs).
    pub ts: f64,
    /// y_{d,k}, µm.
    pub y_d: Vec<f64>,
    /// y_k as measured, µm.
    pub y: Vec<f64>,
    /// u_k as applied (clamped and slew-limited), V.
    pub u: Vec<f64>,
    /// e_k = y_{d,k} − y_k, µm.
    pub e: Vec<f64>,
    /// Names of the controller's own signals (snake_case).
    pub signal_names: Vec<String>,
    /// The controller's signals, one column each.
    pub signals: Vec<Vec<f64>>,
    /// How many rows (from the first) are the run itself; the rest are the
    /// ramp after a trip or a stop.
    pub run_len: usize,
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
            run_len: 0,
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

    /// A 64-bit FNV-1a digest of every column's bits over the run's rows
    /// (the first `run_len`): the determinism golden.
    pub fn digest(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let n = self.run_len.min(self.len());
        let mut eat = |col: &[f64]| {
            for x in &col[..n] {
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
        csv_header(&self.signal_names)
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

impl Sink for Trace {
    /// Appends the row (every phase). Never allocates while within the
    /// reserved capacity.
    #[inline]
    fn push(&mut self, row: &Row<'_>) {
        if row.phase == Phase::Run && self.run_len == self.y.len() {
            self.run_len += 1;
        }
        self.y_d.push(row.y_d);
        self.y.push(row.y);
        self.u.push(row.u);
        self.e.push(row.e);
        for (col, v) in self.signals.iter_mut().zip(row.signals) {
            col.push(*v);
        }
    }
}

impl Row<'_> {
    /// Writes the row as one CSV line (no newline) in the columns of
    /// [`csv_header`], t = k·`ts`: what [`Trace::write_csv`] writes for it.
    pub fn write_csv<W: core::fmt::Write>(&self, w: &mut W, ts: f64) -> core::fmt::Result {
        write!(
            w,
            "{},{},{},{},{}",
            self.k as f64 * ts,
            self.y_d,
            self.y,
            self.u,
            self.e
        )?;
        for s in self.signals {
            write!(w, ",{s}")?;
        }
        Ok(())
    }
}
