//! Where a recording was made (`--latitude`, `--height`, `--gravity`), when it does not say.

use clap::Args;

/// Where a recording was made, when it does not say (a CSV never does).
#[derive(Args, Clone, Copy)]
pub struct SiteArgs {
    /// Site latitude, deg (default: a recording's header; a simulation: the config's `[site]`).
    #[arg(long)]
    pub latitude: Option<f64>,
    /// Site height, m (default: a recording's header; a simulation: the config's `[site]`).
    #[arg(long)]
    pub height: Option<f64>,
    /// The site's measured gravity, m/s^2 (default: the recording's header, else the
    /// config's `[site] gravity_m_s2`, else WGS-84 normal gravity). Simulated runs too.
    #[arg(long)]
    pub gravity: Option<f64>,
}
