//! `sinscal plan`: what a scheme can determine, before anyone runs it (see
//! [`sinscal::calibration::plan`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;

use sinscal::calibration::plan::{is_unobservable, SchemePlan, UNOBSERVABLE_RATIO};
use sinscal::model::errors::ParameterSet;
use sinscal::model::errors::PARAMETER_NAMES;

use crate::options::config_file::load_scheme;
use crate::options::overrides::ConfigOverrides;

/// Arguments of `sinscal plan`.
#[derive(Args)]
pub struct PlanArgs {
    /// The scheme to analyse (TOML, as in config/schemes/; a shipped one by name from anywhere,
    /// see `sinscal config list`).
    #[arg(long)]
    scheme: PathBuf,
    /// Site, base, swing, rate and filter noise (the scheme named in it is replaced).
    #[arg(long, default_value = "config/realistic.toml")]
    config: PathBuf,
    /// A second scheme, shown side by side.
    #[arg(long)]
    compare: Option<PathBuf>,
    /// Write the plan as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// The site's measured gravity, m/s^2 (default: the config's, else normal gravity).
    #[arg(long)]
    gravity: Option<f64>,
}

/// The JSON form of one plan.
#[derive(Serialize)]
struct PlanJson {
    scheme: String,
    sigma: ParameterSet,
    prior_sigma: ParameterSet,
    observability: std::collections::BTreeMap<&'static str, f64>,
    unobservable: Vec<&'static str>,
    duration_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    compare: Option<Box<PlanJson>>,
}

impl PlanJson {
    fn new(scheme: &std::path::Path, plan: &SchemePlan) -> Self {
        PlanJson {
            scheme: scheme.display().to_string(),
            sigma: plan.sigma,
            prior_sigma: plan.prior_sigma,
            observability: PARAMETER_NAMES.iter().map(|(name, _)| *name).zip(plan.observability).collect(),
            unobservable: plan.unobservable(),
            duration_s: plan.duration_s,
            compare: None,
        }
    }
}

fn plan_for(config_path: &std::path::Path, scheme_path: &std::path::Path, gravity: Option<f64>) -> Result<SchemePlan> {
    let mut config = ConfigOverrides { gravity, ..ConfigOverrides::default() }.load(config_path)?;
    let (scheme, origin) = load_scheme(scheme_path)?;
    config.scheme = scheme_path.to_path_buf();
    config.scheme_data = Some(scheme);
    config.scheme_origin = origin;
    SchemePlan::for_config(&config).with_context(|| format!("plan of {}", scheme_path.display()))
}

/// The table: per parameter the prior sigma, then the predicted sigma and the observability
/// ratio of each scheme, with `NOT CALIBRATED` where the ratio is above the threshold.
fn table(plans: &[(&std::path::Path, SchemePlan)]) -> String {
    let mut out = format!("{:<8} {:<11} {:>12}", "param", "unit", "prior sigma");
    for (path, _) in plans {
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        out += &format!("  {:>12} {:>8} {:<15}", format!("{name:.12}"), "ratio", "");
    }
    out.push('\n');
    let prior = plans[0].1.prior_sigma.to_array();
    let sigmas: Vec<[f64; 24]> = plans.iter().map(|(_, plan)| plan.sigma.to_array()).collect();
    for (index, (name, unit)) in PARAMETER_NAMES.iter().enumerate() {
        out += &format!("{name:<8} {unit:<11} {:>12.4e}", prior[index]);
        for ((_, plan), sigma) in plans.iter().zip(&sigmas) {
            let ratio = plan.observability[index];
            let flag = if is_unobservable(ratio) { "NOT CALIBRATED" } else { "" };
            out += &format!("  {:>12.4e} {:>8.2e} {flag:<15}", sigma[index], ratio);
        }
        out.push('\n');
    }
    for (path, plan) in plans {
        let unobservable = plan.unobservable();
        let verdict = if unobservable.is_empty() {
            "every parameter observable".to_string()
        } else {
            format!("NOT observable (ratio > {UNOBSERVABLE_RATIO}): {}", unobservable.join(", "))
        };
        out += &format!("\n{}: {:.0} s; {verdict}", path.display(), plan.duration_s);
    }
    out
}

/// Run `sinscal plan`.
pub fn run(args: PlanArgs) -> Result<()> {
    crate::outputs::tables::check_writable("--json", args.json.as_deref())?;
    let mut plans = vec![(args.scheme.as_path(), plan_for(&args.config, &args.scheme, args.gravity)?)];
    if let Some(other) = &args.compare {
        plans.push((other.as_path(), plan_for(&args.config, other, args.gravity)?));
    }
    println!("predicted 1-sigma after one pass (ratio = sigma / prior sigma), filter noise of {}\n", args.config.display());
    println!("{}", table(&plans));
    if let Some(path) = &args.json {
        let mut json = PlanJson::new(plans[0].0, &plans[0].1);
        json.compare = plans.get(1).map(|(path, plan)| Box::new(PlanJson::new(path, plan)));
        sinscal::output_file::write_output(path, serde_json::to_string_pretty(&json)?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
