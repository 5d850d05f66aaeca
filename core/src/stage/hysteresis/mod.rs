//! Hysteresis models of the simulated stage: Prandtl-Ishlinskii (1.2)–(1.5),
//! Bouc-Wen (1.8), Preisach (1.1), Maxwell slip (1.6)–(1.7).
//!
//! Contract of every model: input v is the actuator voltage (V, within
//! `[0, v_max]` in normal use), output H\[v\] is an "effective voltage" (V)
//! normalised so that the major loop 0 → v_max → 0 spans about [0, v_max]:
//! the stage's static gain stays in the mechanical part.
//!
//! Common choices (the thesis is silent on them):
//! - **Loop width.** Every default gives a widest gap between ascending and
//!   descending branch of the major loop of about 12 % of v_max (10–15 % is
//!   typical of open-loop piezo stacks, e.g. the survey \[59\] of Fig. 1.2a).
//! - **Loop orientation.** Counter-clockwise, as the displacement of a piezo
//!   stack: the ascending branch lies below the descending one.
//! - **Virgin state.** The demagnetised state at the centre v_max/2 of the
//!   range, where the classical operators are symmetric. The first input is
//!   reached as if by a monotone path from there, as (1.2) prescribes for the
//!   play operator (w(0) = f_r(u(0), 0)). A path that starts at v_max/2 shows
//!   the initial loading curve of Fig. 1.2a between the branches; a stage
//!   that starts at 0 V starts at the lower corner of the major loop.
//! - **Rate independence.** All four models are rate independent as the
//!   thesis states them: the output depends on the input path only through
//!   its turning points, not on how finely it is sampled.
//!
//! [`Hysteresis::update`] is called once per integration sub-step of the
//! simulated stage and never allocates.

use alloc::string::String;

use super::HysteresisKind;
use crate::error::ConfigError;
use crate::params::FieldSpec;

pub mod bouc_wen;
pub mod maxwell_slip;
pub mod prandtl_ishlinskii;
pub mod preisach;

pub use bouc_wen::{BoucWen, BoucWenParams};
pub use maxwell_slip::{MaxwellSlip, MaxwellSlipParams};
pub use prandtl_ishlinskii::{InversePi, PiParams, PrandtlIshlinskii};
pub use preisach::{Preisach, PreisachParams};

/// What takes the outputs of a sub-step path, in order
/// ([`Hysteresis::update_path`]). A trait with an always-inlined method
/// rather than a closure: in the lab's wasm (opt-level "s") a closure
/// passed on was a call an output.
pub trait PathSink {
    /// The next output, V.
    fn put(&mut self, h: f64);

    /// The next `N` outputs, in order: what `put` of each gives (a sink
    /// may take them in one go: the stage's fold).
    #[inline(always)]
    fn put_all<const N: usize>(&mut self, h: &[f64; N]) {
        for &h in h {
            self.put(h);
        }
    }
}

/// The factors e^{−tᵢ/τₐ} of a sample's sub-step ends
/// ([`Hysteresis::update_path`]), checked once when built: whether every
/// factor lies in [0, 1] and none is larger than the one before. On such
/// a path `target + dv·eᵢ` moves one way only (rounding is monotone) and
/// stays within |target| + |dv|, which the play bank's branch-free path
/// relies on instead of checking every point of every sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Decay {
    e: alloc::vec::Vec<f64>,
    monotone: bool,
}

impl Decay {
    /// The factors `e`, in order.
    pub fn new(e: alloc::vec::Vec<f64>) -> Self {
        let monotone =
            e.iter().all(|x| (0.0..=1.0).contains(x)) && e.windows(2).all(|w| w[1] <= w[0]);
        Self { e, monotone }
    }

    /// The factors.
    #[inline(always)]
    pub fn as_slice(&self) -> &[f64] {
        &self.e
    }

    /// Every factor in [0, 1], non-increasing.
    #[inline(always)]
    pub fn is_monotone(&self) -> bool {
        self.monotone
    }
}

/// A hysteresis model with its state, chosen by [`HysteresisKind`].
#[derive(Clone, Debug)]
pub enum Hysteresis {
    /// H\[v\] = v.
    None,
    /// Prandtl-Ishlinskii (1.2)–(1.5).
    PrandtlIshlinskii(PrandtlIshlinskii),
    /// Bouc-Wen (1.8).
    BoucWen(BoucWen),
    /// Preisach (1.1).
    Preisach(Preisach),
    /// Maxwell slip (1.6)–(1.7).
    MaxwellSlip(MaxwellSlip),
}

impl Hysteresis {
    /// The model of `kind` with parameters from the stage table (its
    /// `[stage.<model>]` sub-table, defaults if absent), for inputs in
    /// `[0, v_max]`. Errors name the key, e.g. `stage.prandtl_ishlinskii.operators`.
    pub fn new(
        kind: HysteresisKind,
        stage: &super::StageConfig,
        v_max: f64,
    ) -> Result<Self, ConfigError> {
        match kind {
            HysteresisKind::None => Ok(Self::None),
            HysteresisKind::PrandtlIshlinskii => {
                let d = PiParams::default();
                let p = stage.prandtl_ishlinskii.as_ref().unwrap_or(&d);
                Ok(Self::PrandtlIshlinskii(PrandtlIshlinskii::new(p, v_max)?))
            }
            HysteresisKind::BoucWen => {
                let d = BoucWenParams::default();
                let p = stage.bouc_wen.as_ref().unwrap_or(&d);
                Ok(Self::BoucWen(BoucWen::new(p, v_max)?))
            }
            HysteresisKind::Preisach => {
                let d = PreisachParams::default();
                let p = stage.preisach.as_ref().unwrap_or(&d);
                Ok(Self::Preisach(Preisach::new(p, v_max)?))
            }
            HysteresisKind::MaxwellSlip => {
                let d = MaxwellSlipParams::default();
                let p = stage.maxwell_slip.as_ref().unwrap_or(&d);
                Ok(Self::MaxwellSlip(MaxwellSlip::new(p, v_max)?))
            }
        }
    }

    /// Advances the model to input `v` (V) and returns H\[v\] (V). No allocation.
    #[inline]
    pub fn update(&mut self, v: f64) -> f64 {
        match self {
            Self::None => v,
            Self::PrandtlIshlinskii(m) => m.update(v),
            Self::BoucWen(m) => m.update(v),
            Self::Preisach(m) => m.update(v),
            Self::MaxwellSlip(m) => m.update(v),
        }
    }

    /// Moves the input along `target + dv·eᵢ` for each `eᵢ` of `decay`, in
    /// order, handing each output to `out` in that order ([`PathSink::put`]): the same calls
    /// of [`Hysteresis::update`], with the model chosen once per path
    /// instead of once per point (the simulated stage's sub-steps, where
    /// the amplifier output follows its exponential towards `target`, and
    /// `out` folds each output into the mechanics as it comes).
    #[inline]
    pub fn update_path(&mut self, target: f64, dv: f64, decay: &Decay, out: &mut impl PathSink) {
        #[inline(always)]
        fn each(
            decay: &[f64],
            target: f64,
            dv: f64,
            out: &mut impl PathSink,
            mut f: impl FnMut(f64) -> f64,
        ) {
            for &e in decay {
                out.put(f(target + dv * e));
            }
        }
        let (monotone, decay) = (decay.is_monotone(), decay.as_slice());
        match self {
            Self::None => each(decay, target, dv, out, |v| v),
            // Its own loop: the same updates with the bank's state in locals.
            Self::PrandtlIshlinskii(m) => m.update_path_on(target, dv, decay, monotone, out),
            Self::BoucWen(m) => each(decay, target, dv, out, |v| m.update(v)),
            Self::Preisach(m) => each(decay, target, dv, out, |v| m.update(v)),
            Self::MaxwellSlip(m) => each(decay, target, dv, out, |v| m.update(v)),
        }
    }

    /// Back to the virgin state (before the initial loading curve).
    pub fn reset(&mut self) {
        match self {
            Self::None => {}
            Self::PrandtlIshlinskii(m) => m.reset(),
            Self::BoucWen(m) => m.reset(),
            Self::Preisach(m) => m.reset(),
            Self::MaxwellSlip(m) => m.reset(),
        }
    }

    /// The model's name as the `stage.hysteresis` key spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::None => "none",
            Self::PrandtlIshlinskii(_) => "prandtl-ishlinskii",
            Self::BoucWen(_) => "bouc-wen",
            Self::Preisach(_) => "preisach",
            Self::MaxwellSlip(_) => "maxwell-slip",
        }
    }
}

/// The default `loop_width` of every model with one: the widest gap
/// between the major loop's branches, as a fraction of the range.
pub const DEFAULT_LOOP_WIDTH: f64 = 0.12;

/// An [`ConfigError::OutOfRange`] with its parts.
pub(crate) fn out_of_range(
    path: impl Into<String>,
    value: f64,
    range: impl Into<String>,
    equation: &'static str,
) -> ConfigError {
    ConfigError::OutOfRange {
        path: path.into(),
        value,
        range: range.into(),
        equation,
    }
}

/// Checks `x`, the value of `f`'s key in the table at `path`, against the
/// key's spec (`stage::fields`): the one statement of its range.
pub(crate) fn check(path: &str, f: &FieldSpec, x: f64) -> Result<f64, ConfigError> {
    f.spec
        .check_real(alloc::format!("{path}.{}", f.spec.name), x)
}

/// Checks the count `n` of `f`'s key in the table at `path` against the
/// key's integer spec, refused as `[min, max]` with the spec's equation.
pub(crate) fn check_count(path: &str, f: &FieldSpec, n: usize) -> Result<usize, ConfigError> {
    let (lo, hi) = f.spec.int_limits();
    if i64::try_from(n).is_ok_and(|m| (lo..=hi).contains(&m)) {
        return Ok(n);
    }
    Err(out_of_range(
        alloc::format!("{path}.{}", f.spec.name),
        n as f64,
        alloc::format!("[{lo}, {hi}]"),
        f.spec.equation,
    ))
}

/// Checks the range end every model is normalised to.
pub(crate) fn check_v_max(v_max: f64) -> Result<(), ConfigError> {
    if v_max.is_finite() && v_max > 0.0 {
        Ok(())
    } else {
        Err(out_of_range(
            "stage.u_max_v",
            v_max,
            "(0, inf): the hysteresis is normalised to [0, u_max_v]",
            "",
        ))
    }
}

/// Input paths and loop checks shared by the models' tests.
#[cfg(test)]
pub(crate) mod testutil {
    use alloc::vec::Vec;

    /// Primes the model with `cycles` major cycles 0 → v_max → 0, then records
    /// the ascending and descending branch on the grid v_i = i v_max/n.
    pub fn major_loop_cycles(
        mut f: impl FnMut(f64) -> f64,
        v_max: f64,
        n: usize,
        cycles: usize,
    ) -> (Vec<f64>, Vec<f64>) {
        let g = |i: usize| v_max * (i as f64 / n as f64);
        f(0.0);
        for _ in 0..cycles {
            for i in 0..=n {
                f(g(i));
            }
            for i in (0..=n).rev() {
                f(g(i));
            }
        }
        let up: Vec<f64> = (0..=n).map(|i| f(g(i))).collect();
        let mut down: Vec<f64> = (0..=n).rev().map(|i| f(g(i))).collect();
        down.reverse();
        (up, down)
    }

    /// [`major_loop_cycles`] with one priming cycle.
    pub fn major_loop(f: impl FnMut(f64) -> f64, v_max: f64, n: usize) -> (Vec<f64>, Vec<f64>) {
        major_loop_cycles(f, v_max, n, 1)
    }

    /// The widest gap between the branches.
    pub fn max_gap(up: &[f64], down: &[f64]) -> f64 {
        up.iter()
            .zip(down)
            .map(|(u, d)| d - u)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Runs minor loops (after various histories, continuing from the major
    /// loop just recorded, which ended at 0 V) and checks every point on the
    /// grid lies between the major branches `up` ≤ h ≤ `down` (within `tol` V).
    pub fn minor_inside_major_tol(
        f: impl FnMut(f64) -> f64,
        up: &[f64],
        down: &[f64],
        v_max: f64,
        n: usize,
        tol: f64,
    ) {
        let plans: [&[usize]; 4] = [
            &[0, 160, 60, 140, 80, 120, 100],
            &[200, 40, 150, 70, 120, 90],
            &[0, 100, 20, 80, 30, 60, 40, 50],
            &[200, 100, 180, 120, 160, 140, 30, 190, 10],
        ];
        let (worst, at) = minor_loops(f, up, down, v_max, n, &plans);
        assert!(
            worst <= tol,
            "a minor loop leaves the major loop by {worst} V at v = {at} V"
        );
    }

    /// Follows `plans` (turning points in steps of v_max/200, starting from
    /// 0 V) and returns how far the output leaves the major loop at worst (V)
    /// and where (V).
    pub fn minor_loops(
        mut f: impl FnMut(f64) -> f64,
        up: &[f64],
        down: &[f64],
        v_max: f64,
        n: usize,
        plans: &[&[usize]],
    ) -> (f64, f64) {
        let mut at = 0usize;
        let mut checked = 0;
        let mut worst = (0.0, 0.0);
        for plan in plans {
            for &target in plan.iter() {
                let target = target * n / 200;
                while at != target {
                    at = if target > at { at + 1 } else { at - 1 };
                    let h = f(v_max * (at as f64 / n as f64));
                    let out = f64::max(up[at] - h, h - down[at]);
                    if out > worst.0 {
                        worst = (out, v_max * at as f64 / n as f64);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 200);
        worst
    }

    /// [`minor_inside_major_tol`] with a tolerance of 1e-9 V.
    pub fn minor_inside_major(
        f: impl FnMut(f64) -> f64,
        up: &[f64],
        down: &[f64],
        v_max: f64,
        n: usize,
    ) {
        minor_inside_major_tol(f, up, down, v_max, n, 1e-9);
    }

    /// From the virgin state, runs v_max/2 → v_max → 0 (n even) and checks the
    /// initial loading curve lies between the major branches and strictly
    /// inside somewhere.
    pub fn initial_curve_between(
        mut f: impl FnMut(f64) -> f64,
        up: &[f64],
        down: &[f64],
        v_max: f64,
        n: usize,
    ) {
        let mut strictly = false;
        for i in n / 2..=n {
            let h = f(v_max * (i as f64 / n as f64));
            assert!(
                h >= up[i] - 1e-9 && h <= down[i] + 1e-9,
                "initial curve at {i}: {h} not in [{}, {}]",
                up[i],
                down[i]
            );
            let margin = 0.1 * (down[i] - up[i]);
            if h > up[i] + margin && h < down[i] - margin {
                strictly = true;
            }
        }
        assert!(
            strictly,
            "the initial loading curve coincides with a branch"
        );
    }

    /// Feeds the same turning points to `a` in coarse steps and to `b` in
    /// 50× finer ones; the outputs must agree within `tol` at the common inputs.
    pub fn rate_independence(
        mut a: impl FnMut(f64) -> f64,
        mut b: impl FnMut(f64) -> f64,
        v_max: f64,
        tol: f64,
    ) {
        let turning = [0.0, 0.8, 0.3, 0.6, 0.1, 1.0, 0.5, 0.55, 0.2, 0.9];
        let mut worst: f64 = 0.0;
        let m = 20usize;
        let fine = 50usize;
        a(turning[0] * v_max);
        b(turning[0] * v_max);
        for w in turning.windows(2) {
            let (x0, x1) = (w[0] * v_max, w[1] * v_max);
            for i in 1..=m {
                let ha = a(x0 + (x1 - x0) * (i as f64 / m as f64));
                let mut hb = 0.0;
                for k in 1..=fine {
                    let j = (i - 1) * fine + k;
                    hb = b(x0 + (x1 - x0) * (j as f64 / (m * fine) as f64));
                }
                worst = worst.max((ha - hb).abs());
            }
        }
        assert!(worst <= tol, "rate dependent: {worst} V");
    }

    /// A pseudo-random path of `n` inputs in [0, v_max]: random turning points,
    /// random step sizes (xorshift, deterministic in `seed`).
    pub fn wander_path(v_max: f64, n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut out = Vec::with_capacity(n);
        let mut v = v_max * next();
        let mut target = v_max * next();
        while out.len() < n {
            let step = v_max * 0.05 * next() * next();
            if (target - v).abs() <= step {
                v = target;
                target = v_max * next();
            } else {
                v += step * (target - v).signum();
            }
            out.push(v);
        }
        out
    }

    /// Output finite and within [−v_max/2, 1.5 v_max] along wandering paths.
    pub fn bounded(mut f: impl FnMut(f64) -> f64, v_max: f64) {
        for seed in 0..4 {
            for v in wander_path(v_max, 2000, seed) {
                let h = f(v);
                assert!(
                    h.is_finite() && h > -0.5 * v_max && h < 1.5 * v_max,
                    "{v} -> {h}"
                );
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::stage::StageConfig;

    const KINDS: [HysteresisKind; 5] = [
        HysteresisKind::None,
        HysteresisKind::PrandtlIshlinskii,
        HysteresisKind::BoucWen,
        HysteresisKind::Preisach,
        HysteresisKind::MaxwellSlip,
    ];

    /// Every kind builds from a default stage table, names itself as the key
    /// spells it, and its default major loop spans [0, v_max] with a 10–15 % gap.
    #[test]
    fn every_kind_builds_and_spans_range() {
        let names = [
            "none",
            "prandtl-ishlinskii",
            "bouc-wen",
            "preisach",
            "maxwell-slip",
        ];
        for (kind, name) in KINDS.into_iter().zip(names) {
            let mut h = Hysteresis::new(kind, &StageConfig::default(), 65.0).unwrap();
            assert_eq!(h.name(), name);
            let (up, down) = testutil::major_loop_cycles(|v| h.update(v), 65.0, 200, 3);
            assert!(
                up[0].abs() < 1e-6 && (up[200] - 65.0).abs() < 1e-6,
                "{name}"
            );
            let gap = testutil::max_gap(&up, &down) / 65.0;
            if kind == HysteresisKind::None {
                assert_eq!(gap, 0.0);
            } else {
                assert!((0.10..=0.15).contains(&gap), "{name}: {gap}");
            }
        }
    }

    /// Right after a turning point every default model still moves: the
    /// small-signal slope (1 V back from the top of the major loop) is between
    /// 0.3 and 1, and for PI it is exactly K (1.5).
    #[test]
    fn small_signal_slope_after_turning() {
        for kind in &KINDS[1..] {
            let mut h = Hysteresis::new(*kind, &StageConfig::default(), 65.0).unwrap();
            testutil::major_loop_cycles(|v| h.update(v), 65.0, 100, 2);
            let top = h.update(65.0);
            let slope = top - h.update(64.0);
            assert!((0.3..1.0).contains(&slope), "{}: {slope}", h.name());
            if let Hysteresis::PrandtlIshlinskii(m) = &h {
                assert!((slope - m.linear_gain()).abs() < 1e-12);
            }
        }
    }

    /// reset() returns to the virgin state: the same path gives the same outputs.
    #[test]
    fn reset_restores_virgin_state() {
        for kind in KINDS {
            let mut h = Hysteresis::new(kind, &StageConfig::default(), 65.0).unwrap();
            let path = testutil::wander_path(65.0, 300, 1);
            let a: alloc::vec::Vec<f64> = path.iter().map(|&v| h.update(v)).collect();
            h.reset();
            let b: alloc::vec::Vec<f64> = path.iter().map(|&v| h.update(v)).collect();
            assert_eq!(a, b, "{}", h.name());
        }
    }

    /// Errors from a model's table name its key under `stage.`; a bad range names u_max_v.
    #[test]
    fn errors_name_the_key() {
        let stage = StageConfig {
            prandtl_ishlinskii: Some(PiParams {
                operators: 0,
                ..PiParams::default()
            }),
            ..StageConfig::default()
        };
        let e = Hysteresis::new(HysteresisKind::PrandtlIshlinskii, &stage, 65.0).unwrap_err();
        assert_eq!(e.path(), "stage.prandtl_ishlinskii.operators");
        for kind in &KINDS[1..] {
            let e = Hysteresis::new(*kind, &StageConfig::default(), f64::NAN).unwrap_err();
            assert_eq!(e.path(), "stage.u_max_v");
        }
    }

    /// A non-finite input neither poisons the state nor the output.
    #[test]
    fn non_finite_input_holds() {
        for kind in &KINDS[1..] {
            let mut h = Hysteresis::new(*kind, &StageConfig::default(), 65.0).unwrap();
            let y = h.update(20.0);
            assert_eq!(h.update(f64::NAN), y);
            assert_eq!(h.update(f64::INFINITY), y);
            let mut fresh = Hysteresis::new(*kind, &StageConfig::default(), 65.0).unwrap();
            fresh.update(20.0);
            assert_eq!(h.update(30.0), fresh.update(30.0), "{}", h.name());
        }
    }

    /// The model tables parse from TOML, and unknown keys are refused.
    #[cfg(feature = "text")]
    #[test]
    fn tables_parse() {
        let s: StageConfig = toml::from_str(
            "hysteresis = \"bouc-wen\"\n[prandtl_ishlinskii]\noperators = 12\nloop_width = 0.1\n\
             [bouc_wen]\nbeta = 0.2\n[preisach]\ngrid = 10\nsmooth = false\n\
             [maxwell_slip]\nstiffness = [0.1, 0.2]\nbreak_force_v = [1.0, 3.0]\n",
        )
        .unwrap();
        assert_eq!(s.prandtl_ishlinskii.as_ref().unwrap().operators, 12);
        assert_eq!(s.bouc_wen.as_ref().unwrap().beta, 0.2);
        assert_eq!(s.bouc_wen.as_ref().unwrap().alpha, 0.6);
        assert!(!s.preisach.as_ref().unwrap().smooth);
        assert_eq!(s.maxwell_slip.as_ref().unwrap().stiffness.len(), 2);
        assert!(toml::from_str::<StageConfig>("[bouc_wen]\nbetta = 0.2\n").is_err());
        for kind in &KINDS[1..] {
            Hysteresis::new(*kind, &s, 65.0).unwrap();
        }
    }
}
