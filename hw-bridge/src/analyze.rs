//! `hw-bridge analyze FILE [--json]`: closed-loop analysis of the file's
//! controller on its nominal model (core `analysis`): the characteristic
//! polynomial (2.52)/(2.56) and its roots with a stability verdict, W_c,
//! W_pin, W_pout (2.49)–(2.51) over a frequency grid up to Nyquist, the
//! tracking bandwidth, the impulse response of the error dynamics
//! (Fig. 4.16), and for DSMC/PPF-DSMC the numbers of Theorems 3.1 and 3.3.
//!
//! Pseudo MPC pole design: `--settling-s T --damping Z` (both together, for a
//! `pseudo-mpc` file) replace the file's `poles` by the poles of core
//! `tune::design::pseudo_mpc_poles` (dominant pair from ζ and ω_n with
//! t_s ≈ 4/(ζω_n), the other n + m − 2 poles real and four times faster),
//! analyse the result, and print the designed file (`design.file`, TOML in
//! `design.toml`; `--out FILE` writes it).

use std::path::PathBuf;

use piezolab_core::analysis::{self, Options, Report};
use piezolab_core::arx::ArxModel;
use piezolab_core::params::{ParamReader, Value};
use piezolab_core::tune::design::{self, Pole};
use piezolab_core::{ConfigError, Experiment, ExperimentFile};
use serde::Serialize;

use crate::BridgeError;
use crate::tune::{json_line, print, write_file};

/// Options of `hw-bridge analyze`.
#[derive(clap::Args, Debug)]
pub struct AnalyzeArgs {
    /// The experiment file (TOML or JSON).
    pub file: PathBuf,
    /// Print the report as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// ε of (3.6), the bound on |p̃_k| assumed by the DSMC and PPF-DSMC numbers, µm.
    #[arg(long, value_name = "UM", default_value_t = 0.0)]
    pub epsilon: f64,
    /// Points of the frequency grid.
    #[arg(long, default_value_t = 200)]
    pub points: usize,
    /// Lowest frequency of the grid, Hz.
    #[arg(long, value_name = "HZ", default_value_t = 1.0)]
    pub f_min: f64,
    /// Length of the impulse responses, samples.
    #[arg(long, value_name = "SAMPLES", default_value_t = 200)]
    pub impulse: usize,
    /// Pseudo MPC: analyse with the RLS estimate r̂ reached at the end of a
    /// run of the file (instead of r̂_0 = 0).
    #[arg(long)]
    pub adapted: bool,
    /// Pseudo MPC design: the wanted 2 % settling time, s (with --damping).
    #[arg(long, value_name = "SECONDS", requires = "damping")]
    pub settling_s: Option<f64>,
    /// Pseudo MPC design: the wanted damping ζ of the dominant pair (with --settling-s).
    #[arg(long, requires = "settling_s")]
    pub damping: Option<f64>,
    /// Write the designed experiment file (TOML) here (with --settling-s).
    #[arg(long, value_name = "OUT", requires = "settling_s")]
    pub out: Option<PathBuf>,
}

/// The pole design's output.
#[derive(Debug, Serialize)]
pub struct DesignOut {
    /// The asked settling time, s.
    pub settling_s: f64,
    /// The asked damping.
    pub damping: f64,
    /// The poles written into the file (a pair as [re, im]).
    pub poles: Value,
    /// The designed file.
    pub file: ExperimentFile,
    /// The designed file as TOML.
    pub toml: String,
}

/// What `analyze --json` prints.
#[derive(Debug, Serialize)]
pub struct AnalyzeReport {
    /// The analysis.
    #[serde(flatten)]
    pub report: Report,
    /// The pole design, when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub design: Option<DesignOut>,
}

/// The pseudo MPC file with poles designed for a settling time and a damping.
pub fn design_file(
    file: &ExperimentFile,
    settling_s: f64,
    damping: f64,
) -> Result<(ExperimentFile, Vec<Pole>), ConfigError> {
    if !matches!(file.controller.get("kind"), Some(Value::Str(k)) if k == "pseudo-mpc") {
        return Err(ConfigError::invalid(
            "--settling-s",
            "the pole design is for controller.kind = \"pseudo-mpc\"",
        ));
    }
    let mut r = ParamReader::new(&file.controller, "controller", &[]);
    let model = ArxModel::read(&mut r)?;
    let poles = design::pseudo_mpc_poles(
        settling_s,
        damping,
        file.run.sample_time_s,
        model.n() + model.m(),
    )
    .map_err(|e| match e {
        ConfigError::OutOfRange {
            path,
            value,
            range,
            equation,
        } => ConfigError::OutOfRange {
            path: path
                .replace("design.settling_s", "--settling-s")
                .replace("design.damping", "--damping"),
            value,
            range,
            equation,
        },
        ConfigError::Invalid { path, reason } => ConfigError::Invalid {
            path: path.replace("design.settling_s", "--settling-s"),
            reason,
        },
        other => other,
    })?;
    let mut out = file.clone();
    out.controller
        .insert("poles".into(), design::poles_value(&poles));
    Ok((out, poles))
}

fn human(r: &AnalyzeReport) -> String {
    let rep = &r.report;
    let mut s = format!(
        "{} on the nominal model {} (a = {:?}, b = {:?})\n",
        rep.controller, rep.model_source, rep.model.a, rep.model.b
    );
    let fmt_poles = |p: &[piezolab_core::poly::Complex]| {
        p.iter()
            .map(|z| {
                if z.im == 0.0 {
                    format!("{:.4}", z.re)
                } else {
                    format!("{:.4}{:+.4}j", z.re, z.im)
                }
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(cl) = &rep.closed_loop {
        s += &format!(
            "  closed loop {}: {} (spectral radius {:.4}); poles {}\n",
            cl.equation,
            if cl.stable { "stable" } else { "UNSTABLE" },
            cl.spectral_radius,
            fmt_poles(&cl.poles)
        );
        s += &format!(
            "  W_c(1) = {:.6}, bandwidth (-3 dB) {}\n",
            cl.dc_gain,
            cl.bandwidth_hz
                .map_or("beyond Nyquist".to_string(), |b| format!("{b:.1} Hz"))
        );
    }
    if let Some(ed) = &rep.error_dynamics {
        s += &format!(
            "  error dynamics {}: {} (spectral radius {:.4})\n",
            ed.equation,
            if ed.stable { "stable" } else { "UNSTABLE" },
            ed.spectral_radius
        );
    }
    if let Some(d) = &rep.dsmc {
        s += &format!(
            "  Theorem 3.1 (eps = {} um): band |S| < {:.4} um (3.11), sup|e| = {:.4} um (3.12){}\n",
            d.epsilon_um,
            d.band_um,
            d.error_bound_um,
            if d.theorem_applies {
                ""
            } else {
                " -- K_sw <= eps: the theorem does not apply"
            }
        );
    }
    if let Some(p) = &rep.ppf_dsmc {
        s += &format!(
            "  Theorem 3.3 ({} zone): K_sw window ({:.4}, {:.4}) um {}; K_sw = {} {}; e0 = {} um {} the initial zone ({:.3}, {:.3})\n",
            p.zone,
            p.k_sw_min,
            p.k_sw_max,
            if p.window_open { "open" } else { "EMPTY" },
            p.k_sw,
            if p.k_sw_in_window {
                "inside"
            } else {
                "outside"
            },
            p.e0_um,
            if p.initial_zone_ok {
                "inside"
            } else {
                "OUTSIDE"
            },
            p.initial_zone_um[0],
            p.initial_zone_um[1]
        );
    }
    for n in &rep.notes {
        s += &format!("  note: {n}\n");
    }
    if let Some(d) = &r.design {
        s += &format!(
            "  designed poles: {}\n",
            serde_json::to_string(&d.poles).unwrap_or_default()
        );
    }
    s
}

/// Runs `hw-bridge analyze`.
pub fn main(args: AnalyzeArgs) -> Result<(), BridgeError> {
    let file = crate::run::load(&args.file)?;
    let r = analyze_report(&args, file)?;
    if let (Some(out), Some(d)) = (&args.out, &r.design) {
        write_file(out, &d.toml)?;
    }
    let text = if args.json { json_line(&r)? } else { human(&r) };
    print(&text)
}

/// `hw-bridge analyze` of a loaded `file`, without printing or writing
/// (`args.file`, `json` and `out` are not read).
pub fn analyze_report(
    args: &AnalyzeArgs,
    mut file: ExperimentFile,
) -> Result<AnalyzeReport, BridgeError> {
    let mut design = None;
    if let (Some(ts), Some(z)) = (args.settling_s, args.damping) {
        let (designed, _) = design_file(&file, ts, z)?;
        design = Some(DesignOut {
            settling_s: ts,
            damping: z,
            poles: designed
                .controller
                .get("poles")
                .cloned()
                .unwrap_or(Value::List(Vec::new())),
            toml: designed.to_toml(),
            file: designed.clone(),
        });
        file = designed;
    }
    let exp = Experiment::new(file)?;
    let opts = Options {
        epsilon_um: args.epsilon,
        points: args.points,
        f_min_hz: args.f_min,
        impulse_samples: args.impulse,
        adapted: args.adapted,
    };
    let report = analysis::analyze(&exp, &opts).map_err(|e| match e {
        ConfigError::OutOfRange {
            path,
            value,
            range,
            equation,
        } if path.starts_with("analysis.") => ConfigError::OutOfRange {
            path: match path.as_str() {
                "analysis.epsilon_um" => "--epsilon".into(),
                "analysis.f_min_hz" => "--f-min".into(),
                "analysis.impulse_samples" => "--impulse".into(),
                _ => "--points".into(),
            },
            value,
            range,
            equation,
        },
        other => other,
    })?;
    Ok(AnalyzeReport { report, design })
}
