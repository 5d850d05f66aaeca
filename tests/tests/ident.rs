//! Identification (Sec. 2.3.2) across the stage, the CSV reader and the fit.

use piezolab_core::arx::ArxModel;
use piezolab_core::ident::{self, Excitation};
use piezolab_core::stage::{Preset, StageConfig};

const TS: f64 = 5e-4;

fn nominal() -> StageConfig {
    StageConfig {
        preset: Preset::Nominal,
        ..StageConfig::default()
    }
}

/// On the `nominal` preset (the stage IS (2.2), no noise) the thesis's
/// identification returns (2.2) to 1e-9 and a 100 % simulated-output fit.
#[test]
fn nominal_preset_identifies_exactly() {
    let (fit, _) = ident::identify_sim(&nominal(), &Excitation::default(), TS, 2, 2).unwrap();
    let want = ArxModel::thesis();
    for (g, w) in fit
        .model
        .a
        .iter()
        .chain(&fit.model.b)
        .zip(want.a.iter().chain(&want.b))
    {
        assert!((g - w).abs() < 1e-9, "{g} vs {w}");
    }
    assert!(fit.fit_pct > 99.9999);
}

/// Data written as CSV and read back give the very same fit (the writer's
/// numbers round-trip exactly).
#[test]
fn csv_roundtrip_same_fit() {
    let exc = Excitation {
        duration_s: 1.0,
        ..Excitation::default()
    };
    let (fit, data) = ident::identify_sim(&StageConfig::default(), &exc, TS, 2, 2).unwrap();
    let back = ident::parse_csv(&data.to_csv()).unwrap();
    assert_eq!(back.u, data.u);
    assert_eq!(back.y, data.y);
    assert!((back.ts - TS).abs() < 1e-12);
    let again = ident::fit_arx(&back.u, &back.y, 2, 2).unwrap();
    assert_eq!(again.model, fit.model);
}

/// A measured file with a bad cell deep inside names that line and column.
#[test]
fn csv_error_names_line_and_column() {
    let mut text = String::from("# measured on the bench\nt_s,u_v,y_um\n");
    for k in 0..10 {
        let y = if k == 6 {
            "n/a".to_string()
        } else {
            format!("{}", 0.1 * k as f64)
        };
        text.push_str(&format!("{},{},{}\n", k as f64 * TS, 1.0, y));
    }
    let e = ident::parse_csv(&text).unwrap_err();
    assert_eq!(e.path(), "csv line 9, column 3 (y_um)", "{e}");
}

/// Too short a record is refused by the fit with a message saying so.
#[test]
fn too_little_measured_data_refused() {
    let d = ident::parse_csv("t_s,u_v,y_um\n0,0,0\n0.0005,1,0.4\n0.001,1,0.7\n").unwrap();
    let e = ident::fit_arx(&d.u, &d.y, 2, 2).unwrap_err();
    assert!(e.to_string().contains("too little data"), "{e}");
}

/// A constant excitation (low = high) cannot identify a second-order model.
#[test]
fn constant_excitation_refused() {
    let exc = Excitation {
        low_v: 3.0,
        high_v: 3.0,
        duration_s: 0.5,
        ..Excitation::default()
    };
    let e = ident::identify_sim(&nominal(), &exc, TS, 2, 2).unwrap_err();
    assert!(e.to_string().contains("rank-deficient"), "{e}");
}

/// Bad excitation settings name their key.
#[test]
fn bad_excitation_named() {
    let cases = [
        (
            Excitation {
                high_v: -1.0,
                ..Excitation::default()
            },
            "excitation.high_v",
        ),
        (
            Excitation {
                hold_min_s: 0.0,
                ..Excitation::default()
            },
            "excitation.hold_min_s",
        ),
        (
            Excitation {
                hold_max_s: 0.001,
                ..Excitation::default()
            },
            "excitation.hold_max_s",
        ),
        (
            Excitation {
                duration_s: f64::NAN,
                ..Excitation::default()
            },
            "excitation.duration_s",
        ),
    ];
    for (exc, path) in cases {
        let e = ident::identify_sim(&nominal(), &exc, TS, 2, 2).unwrap_err();
        assert_eq!(e.path(), path, "{e}");
    }
}
