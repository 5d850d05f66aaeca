//! README's "Adding a control law": the law it shows, built and checked.
//! The code between the two markers below is the README's block, byte for
//! byte (a test compares them), so the README cannot go stale.

// README: begin
use piezolab_core::control::linear::{Form, Linear, LinearContext};
use piezolab_core::control::{BuildContext, Controller, LawInfo, Sample};
use piezolab_core::error::ConfigError;
use piezolab_core::params::{Bound, ParamReader, ParamSpec};
use piezolab_core::poly::Poly;

/// u_k = K_P e_k.
#[derive(Clone)]
pub struct Proportional {
    kp: f64,
    /// What the lab plots beside u, in the order of `INFO.signals`.
    signals: [f64; 1],
}

impl Controller for Proportional {
    fn step(&mut self, s: &Sample<'_>) -> f64 {
        let u = self.kp * s.e();
        self.signals = [u];
        u
    }

    fn signals(&self) -> &[f64] {
        &self.signals
    }

    fn reset(&mut self) {
        self.signals = [0.0];
    }
}

/// The parameter, once: default, range, unit, equation, doc. The reader
/// refuses a value outside the range, naming the key, the value and the
/// range; the lab's panel and `hw-bridge tune` read the same spec.
const KP: ParamSpec = ParamSpec::real(
    "kp",
    "K_P",
    0.5,
    Bound::Open(0.0),
    Bound::Closed(10.0),
    "V/µm",
    "",
    "proportional gain",
);

fn build(
    r: &mut ParamReader<'_>,
    _: &mut BuildContext<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    let kp = r.real(&KP)?;
    Ok(Box::new(Proportional { kp, signals: [0.0] }))
}

/// The linear form the analysis draws the closed loop from:
/// R u = T y_d − S y with R = 1, S = T = K_P.
fn linear(r: &mut ParamReader<'_>, _: &LinearContext<'_>) -> Result<Linear, ConfigError> {
    let kp = Poly::constant(r.real(&KP)?);
    let form = Form::Rst {
        r: Poly::constant(1.0),
        s: kp.clone(),
        t: kp,
    };
    Ok(Linear::new("u = K_P e", form))
}

/// The registry entry: what `LAWS` lists.
pub static INFO: LawInfo = LawInfo {
    kind: "proportional",
    title: "Proportional",
    equations: "",
    params: &[KP],
    // `p_term` means the same in every law: its spec is the shared one
    // (control::signals). A signal whose meaning is this law's own gets a
    // SignalSpec in `signal_specs`.
    signals: &["p_term"],
    signal_specs: &[],
    build,
    linear,
};
// README: end

use piezolab_core::arx::ArxModel;
use piezolab_core::control::linear::RunEnd;
use piezolab_core::control::signals::law_signal_spec;
use piezolab_core::params::{Params, Value};

fn table(kp: Option<f64>) -> Params {
    let mut t = Params::new();
    t.insert("kind".into(), Value::Str("proportional".into()));
    if let Some(kp) = kp {
        t.insert("kp".into(), Value::Float(kp));
    }
    t
}

fn build_with(t: &Params) -> Result<Box<dyn Controller>, ConfigError> {
    let mut warnings = Vec::new();
    let mut cx = BuildContext {
        ts: 0.0005,
        u_min: -30.0,
        u_max: 150.0,
        y_d0: 0.0,
        warnings: &mut warnings,
    };
    let mut r = ParamReader::new(t, "controller", &["kind"]);
    let law = (INFO.build)(&mut r, &mut cx)?;
    r.finish()?;
    Ok(law)
}

/// The README's block is this file's, between the markers.
#[test]
fn readme_shows_this_law() {
    let readme = include_str!("../../README.md");
    let section = readme
        .split("## Adding a control law")
        .nth(1)
        .expect("README has the section");
    let block = section
        .split("```rust\n")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("the section shows a rust block");
    let me = include_str!("adding_a_law.rs");
    let ours = me
        .split("// README: begin\n")
        .nth(1)
        .and_then(|b| b.split("// README: end").next())
        .expect("markers");
    assert_eq!(
        block.trim_end(),
        ours.trim_end(),
        "README.md and this file differ"
    );
}

/// Built at its default gain, the law steps: u_0 = K_P e_0, and on the
/// nominal plant (2.2) y settles at the proportional loop's static value
/// K_P g / (1 + K_P g) of the set-point.
#[test]
fn the_law_builds_and_steps() {
    let mut law = build_with(&table(None)).expect("the default builds");
    let plant = ArxModel::thesis();
    let g = plant.static_gain();
    let (mut y, mut y1, mut u1) = (0.0, 0.0, 0.0);
    let y_d = [5.0, 5.0];
    for k in 0..2000 {
        let u = law.step(&Sample {
            k,
            y,
            u_prev: u1,
            y_d: &y_d,
        });
        if k == 0 {
            assert_eq!(u, 0.5 * 5.0);
        }
        assert_eq!(law.signals(), &[u]);
        let next = -plant.a[0] * y - plant.a[1] * y1 + plant.b[0] * u + plant.b[1] * u1;
        (y1, y, u1) = (y, next, u);
    }
    let want = 5.0 * 0.5 * g / (1.0 + 0.5 * g);
    assert!((y - want).abs() < 1e-9, "y = {y}, want {want}");
}

/// A gain outside the spec's range is refused with its key; an unknown key
/// too.
#[test]
fn out_of_range_and_unknown_keys_are_refused() {
    let e = build_with(&table(Some(-1.0)))
        .err()
        .expect("kp = -1 refused");
    assert_eq!(e.path(), "controller.kp", "{e}");
    let mut t = table(None);
    t.insert("kd".into(), Value::Float(1.0));
    let e = build_with(&t).err().expect("an unknown key refused");
    assert_eq!(e.path(), "controller.kd", "{e}");
}

/// Its linear form is the RST it states, and its one signal has the
/// shared spec.
#[test]
fn its_linear_form_and_signal_spec() {
    let t = table(Some(2.0));
    let mut r = ParamReader::new(&t, "controller", &["kind"]);
    let no_run = || -> Result<RunEnd, ConfigError> { unreachable!("a P law needs no run") };
    let cx = LinearContext {
        kind: INFO.kind,
        ts: 0.0005,
        y_d0: 0.0,
        epsilon_um: 0.0,
        model: &ArxModel::thesis(),
        end_of_run: Some(&no_run),
    };
    let l = (INFO.linear)(&mut r, &cx).expect("linear form");
    assert_eq!(
        l.form,
        Form::Rst {
            r: Poly::constant(1.0),
            s: Poly::constant(2.0),
            t: Poly::constant(2.0),
        }
    );
    let s = law_signal_spec(&INFO, "p_term").expect("p_term has a spec");
    assert_eq!(s.unit, "V");
}
