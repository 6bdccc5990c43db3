//! The figures of `sinscal montecarlo --plots DIR`: the spread of `e / sigma` over every
//! parameter of every run against the standard normal density, and each run's NEES against
//! the chi-square density of its degrees of freedom with the single-run 95 % band marked.

use sinscal::calibration::figures::{Figure, Line, Panel};
use sinscal::maths::chi_square::{chi_square_density, chi_square_quantile, BAND_95};

use crate::commands::montecarlo::PassSample;

/// Bins of each histogram.
const BINS: usize = 30;

/// The histogram of `values` over `[low, high]` as a density (each bin's count over the count
/// and the bin width), drawn as a staircase.
fn density_staircase(values: &[f64], low: f64, high: f64) -> Vec<(f64, f64)> {
    let width = (high - low) / BINS as f64;
    let mut counts = [0usize; BINS];
    for v in values.iter().filter(|v| v.is_finite() && **v >= low && **v <= high) {
        counts[(((v - low) / width) as usize).min(BINS - 1)] += 1;
    }
    let scale = 1.0 / (values.len().max(1) as f64 * width);
    counts.iter().enumerate().flat_map(|(i, &c)| [(low + i as f64 * width, c as f64 * scale), (low + (i + 1) as f64 * width, c as f64 * scale)]).collect()
}

/// A curve `f` sampled at `BINS * 4` points over `[low, high]`.
fn curve(low: f64, high: f64, f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
    let n = BINS * 4;
    (0..=n).map(|i| low + (high - low) * i as f64 / n as f64).map(|x| (x, f(x))).collect()
}

/// The two figures over the runs' final states.
pub fn figures(finals: &[&PassSample]) -> Vec<Figure> {
    let z: Vec<f64> = finals.iter().flat_map(|s| s.error.iter().zip(&s.sigma).filter(|(_, s)| **s > 0.0).map(|(e, s)| e / s)).collect();
    let normal = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let spread = Figure {
        name: "montecarlo_error_over_sigma".into(),
        title: format!("error / sigma, every parameter of {} runs", finals.len()),
        x_label: "error / sigma".into(),
        panels: vec![Panel {
            y_label: "density".into(),
            lines: vec![
                Line { label: "runs".into(), color: 0, dashed: false, points: density_staircase(&z, -4.0, 4.0) },
                Line { label: "standard normal (honest sigma)".into(), color: 1, dashed: true, points: curve(-4.0, 4.0, normal) },
            ],
            bands: vec![],
            y_range: None,
        }],
        markers: vec![],
    };
    let dof = finals.iter().map(|s| s.dof).min().unwrap_or(0) as f64;
    let nees: Vec<f64> = finals.iter().map(|s| s.nees).collect();
    let [lower, upper] = BAND_95.map(|p| chi_square_quantile(dof, p));
    let high = (2.0 * upper).max(nees.iter().copied().filter(|v| v.is_finite()).fold(0.0, f64::max) * 1.05);
    let nees_figure = Figure {
        name: "montecarlo_nees".into(),
        title: format!("NEES e^T P^-1 e of {} runs against chi-square({dof:.0})", finals.len()),
        x_label: "e^T P^-1 e".into(),
        panels: vec![Panel {
            y_label: "density".into(),
            lines: vec![
                Line { label: "runs".into(), color: 0, dashed: false, points: density_staircase(&nees, 0.0, high) },
                Line { label: format!("chi-square({dof:.0}) (honest sigma)"), color: 1, dashed: true, points: curve(0.0, high, |x| chi_square_density(dof, x)) },
            ],
            bands: vec![],
            y_range: None,
        }],
        markers: vec![(lower, "2.5 %".into()), (upper, "97.5 %".into())],
    };
    vec![spread, nees_figure]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A staircase integrates to the share of the values inside its range; the NEES figure
    /// marks its band's ends.
    #[test]
    fn histograms_are_densities_and_the_band_is_marked() {
        let samples: Vec<PassSample> = (0..50)
            .map(|i| PassSample { error: [(i as f64 - 25.0) / 10.0; 24], sigma: [1.0; 24], nees: 20.0 + i as f64 * 0.2, dof: 24, thermal_nees: None, joint_nees: None })
            .collect();
        let finals: Vec<&PassSample> = samples.iter().collect();
        let figures = figures(&finals);
        assert_eq!(figures.len(), 2);
        let stairs = &figures[0].panels[0].lines[0].points;
        let area: f64 = stairs.chunks(2).map(|pair| (pair[1].0 - pair[0].0) * pair[0].1).sum();
        assert!((area - 1.0).abs() < 1e-9, "area {area}");
        let marks: Vec<f64> = figures[1].markers.iter().map(|(x, _)| *x).collect();
        assert!((marks[0] - 12.401).abs() < 1e-3 && (marks[1] - 39.364).abs() < 1e-3, "{marks:?}");
    }
}
