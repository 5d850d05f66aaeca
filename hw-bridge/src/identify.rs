//! `hw-bridge identify [--sim PRESET | --csv FILE] [--json]`: least-squares
//! ARX identification (Sec. 2.3.2) of the simulated stage, excited by the
//! thesis's random-step signal, or of measured `t_s,u_v,y_um` data. The
//! report is core's [`IdentReport`], the one the lab shows.

use std::fmt::Write as _;
use std::io::Write;
use std::path::PathBuf;

use piezolab_core::ConfigError;
use piezolab_core::ident::{self, ArxFit, Excitation, IdentReport, MeasuredData};
use piezolab_core::stage::{Preset, StageConfig};

use crate::BridgeError;

/// Options of `hw-bridge identify`.
#[derive(clap::Args, Debug)]
pub struct IdentifyArgs {
    /// Identify the simulated stage of this preset (`ps1h80`, the default, or
    /// `nominal`), excited by the random-step signal of Sec. 2.3.2.
    #[arg(long, value_name = "PRESET", conflicts_with = "csv")]
    pub sim: Option<String>,
    /// Identify measured data instead: a CSV with the columns `t_s,u_v,y_um`.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Orders n (of A) and m (of B), 1 ≤ m ≤ n ≤ 8.
    #[arg(long, value_name = "N,M", default_value = "2,2")]
    pub order: String,
    /// Seed of the excitation and of the stage's noise (simulated stage only).
    #[arg(long, default_value_t = 1, conflicts_with = "csv")]
    pub seed: u64,
    /// Length of the excitation record, s (simulated stage only; default 5).
    #[arg(long, value_name = "SECONDS", conflicts_with = "csv")]
    pub duration: Option<f64>,
    /// Sample time of the simulated stage, s (default the thesis's 0.0005).
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = piezolab_core::experiment::DEFAULT_RUN.sample_time_s,
        conflicts_with = "csv"
    )]
    pub ts: f64,
    /// Write the identification data (`t_s,u_v,y_um`) to this CSV.
    #[arg(long, value_name = "OUT")]
    pub out_csv: Option<PathBuf>,
    /// Print the result as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Parses `--order N,M` (shared by the subcommands that take model orders).
pub fn parse_order(s: &str) -> Result<(usize, usize), ConfigError> {
    let bad = || ConfigError::invalid("--order", format!("\"{s}\": expected N,M such as 2,2"));
    let (n, m) = s.split_once(',').ok_or_else(bad)?;
    let n = n.trim().parse().map_err(|_| bad())?;
    let m = m.trim().parse().map_err(|_| bad())?;
    Ok((n, m))
}

/// Runs `hw-bridge identify`.
pub fn main(args: IdentifyArgs) -> Result<(), BridgeError> {
    let (n, m) = parse_order(&args.order)?;
    let (source, fit, data) = match &args.csv {
        Some(path) => {
            let text = crate::input::read_text(path, "--csv", crate::input::MAX_CSV_BYTES)?;
            let (fit, data) = fit_csv(&text, &path.display().to_string(), n, m)?;
            (
                format!("csv:{}", crate::input::echo(&path.display().to_string())),
                fit,
                data,
            )
        }
        None => {
            let name = args.sim.as_deref().unwrap_or("ps1h80");
            let preset = Preset::parse(name, "--sim")?;
            let stage = StageConfig {
                preset,
                seed: args.seed,
                ..StageConfig::default()
            };
            let mut exc = Excitation {
                seed: args.seed,
                ..Excitation::default()
            };
            if let Some(d) = args.duration {
                exc.duration_s = d;
            }
            let (fit, data) = ident::identify_sim(&stage, &exc, args.ts, n, m)?;
            (format!("sim:{name}"), fit, data)
        }
    };
    if let Some(out) = &args.out_csv {
        std::fs::write(out, data.to_csv()).map_err(|source| BridgeError::Write {
            path: out.display().to_string(),
            source,
        })?;
    }
    let report = IdentReport::new(source, &fit, &data);
    let text = if args.json {
        serde_json::to_string(&report).map_err(|e| BridgeError::Other(e.to_string()))? + "\n"
    } else {
        human(&report)
    };
    let mut w = std::io::stdout().lock();
    w.write_all(text.as_bytes())
        .and_then(|()| w.flush())
        .map_err(|source| BridgeError::Write {
            path: "stdout".into(),
            source,
        })
}

/// The fit of measured data given as CSV text (`t_s,u_v,y_um`, core's
/// [`ident::parse_csv`]); `name` is the file, shown in a refusal, which
/// names the option `--csv`.
pub fn fit_csv(
    text: &str,
    name: &str,
    n: usize,
    m: usize,
) -> Result<(ArxFit, MeasuredData), BridgeError> {
    let data = ident::parse_csv(text)
        .map_err(|e| ConfigError::invalid("--csv", format!("{}: {e}", crate::input::echo(name))))?;
    let fit = ident::fit_arx(&data.u, &data.y, n, m)?;
    Ok((fit, data))
}

fn human(r: &IdentReport) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{}: ARX({}, {}) from {} equations at Ts = {} ms",
        r.source,
        r.order[0],
        r.order[1],
        r.samples,
        r.sample_time_s * 1e3
    );
    let _ = writeln!(o, "  a = {:?}", r.model.a);
    let _ = writeln!(o, "  b = {:?}", r.model.b);
    let _ = writeln!(
        o,
        "  fit {:.2} % (simulated), {:.2} % (one step), residual RMS {:.4} µm",
        r.fit_pct, r.one_step_fit_pct, r.residual_rms_um
    );
    let _ = writeln!(o, "  static gain {:.4} µm/V", r.static_gain_um_per_v);
    for p in &r.poles {
        let _ = writeln!(o, "  pole {:.4} {:+.4}j  |z| = {:.4}", p.re, p.im, p.abs);
    }
    let _ = writeln!(o, "  {}", if r.stable { "stable" } else { "NOT stable" });
    o
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// `--order` parses `N,M` and refuses anything else with its name.
    #[test]
    fn order_option() {
        assert_eq!(parse_order("3, 1").unwrap(), (3, 1));
        let e = parse_order("2").unwrap_err();
        assert_eq!(e.path(), "--order");
    }
}
