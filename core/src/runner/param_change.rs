//! A live parameter change: validated and built off the real-time thread
//! ([`prepare_param`]), taken by [`ClosedLoop::apply`](super::ClosedLoop::apply) between two samples
//! without allocating.

use alloc::boxed::Box;
use alloc::string::String;
use alloc::vec::Vec;

use crate::control::{self, BuildContext, Controller};
use crate::error::{ConfigError, Warning};
use crate::experiment::Experiment;
use crate::params::{ParamKind, Params, Value};
use crate::stage::StageInfo;

/// How [`ClosedLoop::apply`](super::ClosedLoop::apply) took a [`ParamChange`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Applied {
    /// The running law changed the value in place, keeping its state
    /// ([`Controller::set_param`]).
    Live,
    /// The law was replaced by the rebuilt one, whose state starts at rest.
    Rebuilt,
    /// Not taken: the change was prepared for another law or preview, or
    /// was applied already. The loop is unchanged.
    Refused,
}

/// A controller parameter change, validated and built off the real-time
/// thread by [`prepare_param`], taken by [`ClosedLoop::apply`](super::ClosedLoop::apply) between
/// samples without allocating. After `apply` it holds the controller that
/// is no longer used (the old one, or the unused rebuilt one): drop it off
/// the real-time thread too.
pub struct ParamChange {
    pub(super) name: String,
    pub(super) live_value: Option<f64>,
    pub(super) kind: &'static str,
    pub(super) preview: usize,
    pub(super) controller: Box<dyn Controller>,
    pub(super) table: Params,
    pub(super) warnings: Vec<Warning>,
    pub(super) spent: bool,
}

impl core::fmt::Debug for ParamChange {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ParamChange")
            .field("name", &self.name)
            .field("live_value", &self.live_value)
            .field("kind", &self.kind)
            .field("spent", &self.spent)
            .finish()
    }
}

impl ParamChange {
    /// The key changed, e.g. `kp`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The whole `[controller]` table with the new value: the caller's
    /// experiment takes it once the change is applied.
    pub fn table(&self) -> &Params {
        &self.table
    }

    /// Guarantee conditions that fail with the new value (the change goes on).
    pub fn warnings(&self) -> &[Warning] {
        &self.warnings
    }

    /// True once [`ClosedLoop::apply`](super::ClosedLoop::apply) took it.
    pub fn is_spent(&self) -> bool {
        self.spent
    }
}

/// Validates a change of the running law's parameter `name` to `value`
/// through the law's [`crate::params::ParamSpec`]s (the same build as the
/// experiment's, so a refusal names the key, e.g. `controller.kp`, with its
/// range and equation), and builds the law with it. Allocates: call it off
/// the real-time thread, then hand the result to [`ClosedLoop::apply`](super::ClosedLoop::apply).
/// `stage` gives the actuator range the law is designed for.
///
/// Refused: `kind` (another law is another experiment), an unknown key, a
/// value out of range, and a change of the law's preview (e.g. an MPC
/// horizon): the loop's reference window has a fixed size.
pub fn prepare_param(
    exp: &Experiment,
    stage: &StageInfo,
    name: &str,
    value: Value,
) -> Result<ParamChange, ConfigError> {
    if name == "kind" {
        return Err(ConfigError::invalid(
            "controller.kind",
            "the law cannot change during a run (load another experiment)",
        ));
    }
    let build = |warnings: &mut Vec<Warning>, table: &Params| {
        let mut d = BuildContext {
            ts: exp.ts(),
            u_min: stage.limits.u_min_v,
            u_max: stage.limits.u_max_v,
            y_d0: exp.file().reference.value(0, exp.ts()),
            warnings,
        };
        control::build(table, &mut d)
    };
    // The law now running: the experiment's own on a stage of its range,
    // else the one designed for this stage's range.
    let (law, _) = exp.law();
    let old_preview = if same_range(exp, stage) {
        law.controller.preview()
    } else {
        build(&mut Vec::new(), &exp.file().controller)?
            .controller
            .preview()
    };
    let mut table = exp.file().controller.clone();
    let live_value = match law.info.params.iter().find(|p| p.name == name) {
        Some(p) if matches!(p.kind, ParamKind::Real { .. } | ParamKind::Int { .. }) => {
            value.as_f64()
        }
        _ => None,
    };
    table.insert(name.into(), value);
    let mut warnings = Vec::new();
    let new = build(&mut warnings, &table)?;
    let preview = new.controller.preview();
    if preview != old_preview {
        return Err(ConfigError::invalid(
            alloc::format!("controller.{name}"),
            alloc::format!(
                "changes the law's preview from {old_preview} to {preview} samples, which cannot change during a run",
            ),
        ));
    }
    Ok(ParamChange {
        name: name.into(),
        live_value,
        kind: new.info.kind,
        preview,
        controller: new.controller,
        table,
        warnings,
        spent: false,
    })
}

/// True if `stage` has the actuator range of the experiment's simulated
/// stage, the range its law was built for.
pub(super) fn same_range(exp: &Experiment, stage: &StageInfo) -> bool {
    let sim = exp.stage_info();
    (stage.limits.u_min_v, stage.limits.u_max_v) == (sim.limits.u_min_v, sim.limits.u_max_v)
}
