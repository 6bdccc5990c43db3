//! What the plots of a calibration show, as plain data (the services draw them): the
//! motion through the scheme (the paper's Fig. 3), the IMU outputs (Fig. 4), every
//! parameter's estimate with its +-3 sigma band in every pass, and the velocity the
//! filter measured and its residuals. Every series comes from an [`Envelope`], so a plot
//! of any length of data is built from bounded memory and shows every excursion.

use crate::calibration::history::{Envelope, HistorySummary, ATTITUDE_AT, INNOVATION_AT, SIGMA_AT, VELOCITY_AT};
use crate::maths::units::DEG;
use crate::model::errors::{ParameterSet, PARAMETER_NAMES};
use crate::stages::messages::ImuSample;

/// A figure: panels stacked vertically over one time axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// File stem (`gyro_bias` -> `gyro_bias.svg`, `gyro_bias.png`).
    pub name: String,
    pub title: String,
    pub x_label: String,
    pub panels: Vec<Panel>,
    /// Vertical lines with a label at the top (the start of each pass).
    pub markers: Vec<(f64, String)>,
}

/// One panel: lines and bands against one y axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    pub y_label: String,
    pub lines: Vec<Line>,
    pub bands: Vec<Band>,
    /// The y range to show; `None`: everything drawn.
    pub y_range: Option<(f64, f64)>,
}

/// A polyline; `color` indexes the renderer's palette.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    pub label: String,
    pub color: usize,
    pub dashed: bool,
    pub points: Vec<(f64, f64)>,
}

/// A filled band between two curves over the same times.
#[derive(Clone, Debug, PartialEq)]
pub struct Band {
    pub label: String,
    pub color: usize,
    pub lower: Vec<(f64, f64)>,
    pub upper: Vec<(f64, f64)>,
}

/// The part of each pass left out of a parameter panel's y range: the first updates,
/// where the band is still the prior's and would squash the converged estimate to a line.
pub const SETTLING_FRACTION: f64 = 0.1;

/// Parameter groups of the figures: (file stem, title, first index, count) in [`PARAMETER_NAMES`].
pub const PARAMETER_GROUPS: [(&str, &str, usize, usize); 7] = [
    ("gyro_bias", "Gyro bias", 0, 3),
    ("gyro_scale", "Gyro scale factor", 3, 3),
    ("gyro_misalignment", "Gyro misalignment", 6, 6),
    ("accel_bias", "Accelerometer bias", 12, 3),
    ("accel_scale", "Accelerometer scale factor", 15, 3),
    ("accel_misalignment", "Accelerometer misalignment", 18, 3),
    ("accel_quadratic", "Accelerometer quadratic", 21, 3),
];

const AXES: [&str; 3] = ["x", "y", "z"];
const ENU: [&str; 3] = ["east", "north", "up"];

/// The time offset of each pass when the passes are drawn one after another: pass `k`
/// starts where pass `k - 1`'s last row was.
fn pass_offsets(history: &HistorySummary) -> Vec<f64> {
    let mut offset = 0.0;
    history
        .passes
        .iter()
        .map(|(_, envelope)| {
            let this = offset;
            offset += envelope.buckets().last().map_or(0.0, |b| b.time_s);
            this
        })
        .collect()
}

fn pass_markers(history: &HistorySummary, offsets: &[f64]) -> Vec<(f64, String)> {
    history.passes.iter().zip(offsets).map(|((pass, _), offset)| (*offset, format!("pass {pass}"))).collect()
}

const PASSES_X_LABEL: &str = "data time, passes one after another (s)";

/// One figure per parameter group: each parameter's estimate (what the result would be if
/// the pass ended there) and its +-3 sigma band through every pass, and the preset value
/// when the run was simulated (`truth`).
pub fn parameter_figures(history: &HistorySummary, truth: Option<&ParameterSet>) -> Vec<Figure> {
    let offsets = pass_offsets(history);
    let truth = truth.map(ParameterSet::to_array);
    PARAMETER_GROUPS
        .iter()
        .map(|&(name, title, first, count)| {
            let panels = (first..first + count).map(|index| parameter_panel(history, &offsets, index, truth.map(|t| t[index]))).collect();
            Figure {
                name: name.to_string(),
                title: format!("{title}: estimate (line) and +-3 sigma (band) in every pass"),
                x_label: PASSES_X_LABEL.to_string(),
                panels,
                markers: pass_markers(history, &offsets),
            }
        })
        .collect()
}

fn parameter_panel(history: &HistorySummary, offsets: &[f64], index: usize, truth: Option<f64>) -> Panel {
    let (name, unit) = PARAMETER_NAMES[index];
    let mut lines = Vec::new();
    let mut bands = Vec::new();
    let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
    for ((pass, envelope), offset) in history.passes.iter().zip(offsets) {
        let color = *pass as usize - 1;
        let first_s = envelope.buckets().first().map_or(0.0, |b| b.time_s);
        let last_s = envelope.buckets().last().map_or(0.0, |b| b.time_s);
        let settled_s = first_s + SETTLING_FRACTION * (last_s - first_s);
        let (mut lower, mut upper) = (Vec::new(), Vec::new());
        for bucket in envelope.buckets() {
            let three_sigma = 3.0 * bucket.max[SIGMA_AT + index];
            let (l, u) = (bucket.min[index] - three_sigma, bucket.max[index] + three_sigma);
            lower.push((bucket.time_s + offset, l));
            upper.push((bucket.time_s + offset, u));
            if bucket.time_s >= settled_s {
                (low, high) = (low.min(l), high.max(u));
            }
        }
        bands.push(Band { label: format!("pass {pass} +-3 sigma"), color, lower, upper });
        lines.push(Line { label: format!("pass {pass}"), color, dashed: false, points: envelope.zigzag(index, *offset, 1.0) });
    }
    if let Some(t) = truth {
        let end = offsets.last().copied().unwrap_or(0.0) + history.passes.last().and_then(|(_, e)| e.buckets().last()).map_or(0.0, |b| b.time_s);
        // Under the estimates, which converge onto it.
        lines.insert(0, Line { label: "preset (simulated truth)".into(), color: PRESET_COLOR, dashed: true, points: vec![(0.0, t), (end, t)] });
        (low, high) = (low.min(t), high.max(t));
    }
    Panel { y_label: format!("{name} ({unit})"), lines, bands, y_range: padded(low, high) }
}

/// The palette index of a preset (truth) line: after the passes' colours.
pub const PRESET_COLOR: usize = 9;

/// `[low, high]` widened by 5 % each side (and made non-empty); `None` if not finite.
fn padded(low: f64, high: f64) -> Option<(f64, f64)> {
    if !(low.is_finite() && high.is_finite()) {
        return None;
    }
    let span = (high - low).max(1e-12 * low.abs().max(high.abs())).max(f64::MIN_POSITIVE);
    Some((low - 0.05 * span, high + 0.05 * span))
}

/// Three panels (one per axis) of columns `first..first + 3` of every pass, one colour per pass.
fn axes_by_pass(history: &HistorySummary, first: usize, axis_names: [&str; 3], what: &str, unit: &str) -> Vec<Panel> {
    let offsets = pass_offsets(history);
    (0..3)
        .map(|axis| Panel {
            y_label: format!("{what} {} ({unit})", axis_names[axis]),
            lines: history
                .passes
                .iter()
                .zip(&offsets)
                .map(|((pass, envelope), offset)| Line {
                    label: format!("pass {pass}"),
                    color: *pass as usize - 1,
                    dashed: false,
                    points: envelope.zigzag(first + axis, *offset, 1.0),
                })
                .collect(),
            bands: Vec::new(),
            y_range: None,
        })
        .collect()
}

/// The velocity the navigator reported at each update, every pass (the filter's
/// measurement: the true velocity is zero, so this is the velocity error that the sensor
/// errors left uncompensated in that pass).
pub fn velocity_error_figure(history: &HistorySummary) -> Figure {
    let offsets = pass_offsets(history);
    Figure {
        name: "velocity_error".into(),
        title: "Navigated velocity (the filter's measurement; true velocity zero)".into(),
        x_label: PASSES_X_LABEL.into(),
        panels: axes_by_pass(history, VELOCITY_AT, ENU, "v", "m/s"),
        markers: pass_markers(history, &offsets),
    }
}

/// The velocity residuals: the innovation `z - H x` of every update, every pass.
pub fn velocity_residual_figure(history: &HistorySummary) -> Figure {
    let offsets = pass_offsets(history);
    Figure {
        name: "velocity_residuals".into(),
        title: "Velocity residuals (innovation z - Hx at each update)".into(),
        x_label: PASSES_X_LABEL.into(),
        panels: axes_by_pass(history, INNOVATION_AT, ENU, "residual", "m/s"),
        markers: pass_markers(history, &offsets),
    }
}

/// The motion through the scheme (the paper's Fig. 3): the navigated attitude and
/// velocity of the last pass (the best-compensated one), from the end of the alignment.
pub fn motion_figures(history: &HistorySummary) -> Vec<Figure> {
    let Some((pass, envelope)) = history.passes.last() else { return Vec::new() };
    let line = |column: usize, label: &str, color: usize| Line { label: label.into(), color, dashed: false, points: envelope.zigzag(column, 0.0, 1.0) };
    let attitude = ["heading", "pitch", "roll"]
        .iter()
        .enumerate()
        .map(|(i, name)| Panel { y_label: format!("{name} (deg)"), lines: vec![line(ATTITUDE_AT + i, name, i)], bands: Vec::new(), y_range: None })
        .collect();
    let velocity = Panel { y_label: "velocity (m/s)".into(), lines: (0..3).map(|i| line(VELOCITY_AT + i, ENU[i], i)).collect(), bands: Vec::new(), y_range: None };
    vec![
        Figure {
            name: "motion_attitude".into(),
            title: format!("Attitude through the scheme (navigated, pass {pass})"),
            x_label: "data time (s)".into(),
            panels: attitude,
            markers: Vec::new(),
        },
        Figure {
            name: "motion_velocity".into(),
            title: format!("Velocity through the scheme (navigated, pass {pass}; true velocity zero)"),
            x_label: "data time (s)".into(),
            panels: vec![velocity],
            markers: Vec::new(),
        },
    ]
}

/// The IMU outputs summarised over one pass: columns 0..3 the rates (deg/s), 3..6 the
/// specific forces (m/s^2), each the mean over its sample interval.
pub fn imu_envelope(samples: impl IntoIterator<Item = ImuSample>, buckets: usize) -> Envelope {
    let mut envelope = Envelope::new(6, buckets);
    for s in samples {
        let values: [f64; 6] = std::array::from_fn(|i| if i < 3 { s.dtheta_rad[i] / s.dt_s / DEG } else { s.dvel_m_per_s[i - 3] / s.dt_s });
        envelope.push(s.time_s, &values);
    }
    envelope
}

/// The IMU outputs (the paper's Fig. 4): gyro rates and specific forces, raw.
pub fn imu_figures(envelope: &Envelope) -> Vec<Figure> {
    let figure = |name: &str, title: &str, first: usize, what: &str, unit: &str| Figure {
        name: name.into(),
        title: title.into(),
        x_label: "data time (s)".into(),
        panels: (0..3)
            .map(|axis| Panel {
                y_label: format!("{what} {} ({unit})", AXES[axis]),
                lines: vec![Line { label: AXES[axis].into(), color: axis, dashed: false, points: envelope.zigzag(first + axis, 0.0, 1.0) }],
                bands: Vec::new(),
                y_range: None,
            })
            .collect(),
        markers: Vec::new(),
    };
    vec![figure("imu_gyro", "Gyro outputs (raw angular rate)", 0, "rate", "deg/s"), figure("imu_accel", "Accelerometer outputs (raw specific force)", 3, "f", "m/s^2")]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::history::{HistoryRow, ROW_VALUES};

    /// The envelope keeps every excursion however many rows it summarises, in bounded memory.
    #[test]
    fn envelope_keeps_the_extremes_in_bounded_memory() {
        let mut envelope = Envelope::new(1, 50);
        for k in 0..100_000u32 {
            let spike = if k == 77_777 { 1e6 } else { (f64::from(k) * 0.1).sin() };
            envelope.push(f64::from(k), &[spike]);
        }
        assert!(envelope.buckets().len() <= 100, "{}", envelope.buckets().len());
        let max = envelope.buckets().iter().map(|b| b.max[0]).fold(f64::MIN, f64::max);
        let min = envelope.buckets().iter().map(|b| b.min[0]).fold(f64::MAX, f64::min);
        assert_eq!(max, 1e6);
        assert!(min < -0.999);
        assert_eq!(envelope.rows(), 100_000);
    }

    /// A parameter panel's band is +-3 sigma about the estimate, and its y range leaves out
    /// the settling start of each pass but keeps the preset.
    #[test]
    fn parameter_band_is_three_sigma_and_the_range_skips_the_settling() {
        let mut history = HistorySummary::default();
        for k in 0..100 {
            let mut values = [0.0; ROW_VALUES];
            values[0] = 1.0;
            values[SIGMA_AT] = if k < 5 { 1e3 } else { 0.1 };
            history.push(&HistoryRow { pass: 1, time_s: f64::from(k), values });
        }
        let truth = ParameterSet::from_array(&[1.2; 24]);
        let figures = parameter_figures(&history, Some(&truth));
        assert_eq!(figures.len(), PARAMETER_GROUPS.len());
        let panel = &figures[0].panels[0];
        assert_eq!(panel.bands[0].upper[50], (50.0, 1.3));
        assert_eq!(panel.bands[0].lower[50], (50.0, 0.7));
        let (low, high) = panel.y_range.unwrap();
        assert!(low > 0.6 && low < 0.7 && high > 1.3 && high < 1.4, "{low} {high}");
        assert_eq!(figures.iter().map(|f| f.panels.len()).sum::<usize>(), 24);
    }

    #[test]
    fn a_history_row_survives_its_csv_line() {
        let values: [f64; ROW_VALUES] = std::array::from_fn(|i| (i as f64 - 20.0) * 1.234567e-3);
        let row = HistoryRow { pass: 2, time_s: 612.34, values };
        let mut line = String::new();
        row.write_csv(&mut line);
        let back = HistoryRow::parse_csv(&line, 3).unwrap();
        assert_eq!(back.pass, 2);
        for (a, b) in back.values.iter().zip(values) {
            assert!((a - b).abs() <= 1e-9 * b.abs(), "{a} {b}");
        }
        assert_eq!(HistoryRow::header().split(',').count(), ROW_VALUES + 2);
        assert!(HistoryRow::header().starts_with("pass,time_s,Bg_x,Bg_y,Bg_z,Kg_x"));
        assert!(HistoryRow::header().contains(",Da_z,Bg_x_sigma,Bg_y_sigma,"));
        let short = line.rsplit_once(',').unwrap().0;
        assert!(HistoryRow::parse_csv(short, 3).unwrap_err().to_string().starts_with("line 3: too few fields"));
    }
}
