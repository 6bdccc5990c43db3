//! Units of recorded data: the gyro, accelerometer and time units a recording may declare,
//! raw counts with their offsets and scales, and their factors onto SI.

use std::fmt;
use std::str::FromStr;

use crate::maths::units::{ARCSEC, DEG, DEG_PER_H, STANDARD_GRAVITY_M_PER_S2};

use super::*;

/// Parse a pulse weight `pulses:<weight>`; `None` if `text` is not of that form.
fn pulse_weight(option: &str, text: &str) -> Option<Result<f64, RecordingError>> {
    let weight = text.strip_prefix("pulses:")?;
    Some(match weight.trim().parse::<f64>() {
        Ok(w) if w.is_finite() && w > 0.0 => Ok(w),
        _ => Err(option_error(option, text, "the pulse weight after `pulses:` must be a finite number > 0")),
    })
}

/// Units of the gyro columns. The rate units go with the rates form, the angle units
/// (including pulse counts) with the increments form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GyroUnit {
    /// `rad/s` (rates form, SI).
    RadPerS,
    /// `deg/s` (rates form).
    DegPerS,
    /// `deg/h` (rates form).
    DegPerH,
    /// `rad` (increments form, SI).
    Rad,
    /// `deg` (increments form).
    Deg,
    /// `pulses:<arcsec per pulse>` (increments form): pulse counts of a ring-laser gyro.
    Pulses { arcsec_per_pulse: f64 },
    /// `counts:OFFSET:COUNTS_PER_UNIT:UNIT` (rates form): raw counts of a MEMS gyro.
    Counts(Counts),
}

impl GyroUnit {
    /// The SI unit of a form.
    pub fn si(form: CsvForm) -> Self {
        match form {
            CsvForm::Rates => GyroUnit::RadPerS,
            CsvForm::Increments => GyroUnit::Rad,
        }
    }

    /// The form this unit belongs to.
    pub fn form(self) -> CsvForm {
        match self {
            GyroUnit::RadPerS | GyroUnit::DegPerS | GyroUnit::DegPerH | GyroUnit::Counts(_) => CsvForm::Rates,
            GyroUnit::Rad | GyroUnit::Deg | GyroUnit::Pulses { .. } => CsvForm::Increments,
        }
    }

    /// One unit in SI: rad/s (rates) or rad (increments); of counts, one count's mean over the axes.
    pub fn to_si(self) -> f64 {
        match self {
            GyroUnit::RadPerS | GyroUnit::Rad => 1.0,
            GyroUnit::DegPerS | GyroUnit::Deg => DEG,
            GyroUnit::DegPerH => DEG_PER_H,
            GyroUnit::Pulses { arcsec_per_pulse } => arcsec_per_pulse * ARCSEC,
            GyroUnit::Counts(counts) => counts.nominal_si(),
        }
    }

    /// Three values of the recording's axes in SI (counts less their offset, per axis).
    pub fn to_si_axes(self, values: [f64; 3]) -> [f64; 3] {
        match self {
            GyroUnit::Counts(counts) => counts.to_si(values),
            unit => values.map(|v| v * unit.to_si()),
        }
    }
}

impl fmt::Display for GyroUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GyroUnit::RadPerS => f.write_str("rad/s"),
            GyroUnit::DegPerS => f.write_str("deg/s"),
            GyroUnit::DegPerH => f.write_str("deg/h"),
            GyroUnit::Rad => f.write_str("rad"),
            GyroUnit::Deg => f.write_str("deg"),
            GyroUnit::Pulses { arcsec_per_pulse } => write!(f, "pulses:{arcsec_per_pulse}"),
            GyroUnit::Counts(counts) => counts.fmt(f),
        }
    }
}

impl FromStr for GyroUnit {
    type Err = RecordingError;

    /// `rad/s`, `deg/s`, `deg/h`, `rad`, `deg`, `pulses:<arcsec per pulse>` or
    /// `counts:OFFSET:COUNTS_PER_UNIT:UNIT` (UNIT rad/s, deg/s or deg/h).
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        const OPTION: &str = "gyro units";
        let lower = text.trim().to_ascii_lowercase();
        if let Some(counts) = Counts::parse(OPTION, &lower, &[("rad/s", 1.0), ("deg/s", DEG), ("deg/h", DEG_PER_H)]) {
            return counts.map(GyroUnit::Counts);
        }
        if let Some(weight) = pulse_weight(OPTION, &lower) {
            return weight.map(|arcsec_per_pulse| GyroUnit::Pulses { arcsec_per_pulse });
        }
        match lower.as_str() {
            "rad/s" => Ok(GyroUnit::RadPerS),
            "deg/s" => Ok(GyroUnit::DegPerS),
            "deg/h" => Ok(GyroUnit::DegPerH),
            "rad" => Ok(GyroUnit::Rad),
            "deg" => Ok(GyroUnit::Deg),
            _ => Err(option_error(
                OPTION,
                text,
                "expected rad/s, deg/s, deg/h, counts:OFFSET:COUNTS_PER_UNIT:UNIT (rates form) or rad, deg, pulses:<arcsec per pulse> (increments form)",
            )),
        }
    }
}

/// Units of the accelerometer columns. The specific-force units go with the rates form,
/// the velocity units (including pulse counts) with the increments form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AccelUnit {
    /// `m/s2` or `m/s^2` (rates form, SI).
    MPerS2,
    /// `g`, standard gravity 9.80665 m/s^2 (rates form).
    G,
    /// `m/s` (increments form, SI).
    MPerS,
    /// `pulses:<m/s per pulse>` (increments form).
    Pulses { m_per_s_per_pulse: f64 },
    /// `counts:OFFSET:COUNTS_PER_UNIT:UNIT` (rates form): raw counts of a MEMS accelerometer.
    Counts(Counts),
}

impl AccelUnit {
    /// The SI unit of a form.
    pub fn si(form: CsvForm) -> Self {
        match form {
            CsvForm::Rates => AccelUnit::MPerS2,
            CsvForm::Increments => AccelUnit::MPerS,
        }
    }

    /// The form this unit belongs to.
    pub fn form(self) -> CsvForm {
        match self {
            AccelUnit::MPerS2 | AccelUnit::G | AccelUnit::Counts(_) => CsvForm::Rates,
            AccelUnit::MPerS | AccelUnit::Pulses { .. } => CsvForm::Increments,
        }
    }

    /// One unit in SI: m/s^2 (rates) or m/s (increments); of counts, one count's mean over the axes.
    pub fn to_si(self) -> f64 {
        match self {
            AccelUnit::MPerS2 | AccelUnit::MPerS => 1.0,
            AccelUnit::G => STANDARD_GRAVITY_M_PER_S2,
            AccelUnit::Pulses { m_per_s_per_pulse } => m_per_s_per_pulse,
            AccelUnit::Counts(counts) => counts.nominal_si(),
        }
    }

    /// Three values of the recording's axes in SI (counts less their offset, per axis).
    pub fn to_si_axes(self, values: [f64; 3]) -> [f64; 3] {
        match self {
            AccelUnit::Counts(counts) => counts.to_si(values),
            unit => values.map(|v| v * unit.to_si()),
        }
    }
}

impl fmt::Display for AccelUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AccelUnit::MPerS2 => f.write_str("m/s2"),
            AccelUnit::G => f.write_str("g"),
            AccelUnit::MPerS => f.write_str("m/s"),
            AccelUnit::Pulses { m_per_s_per_pulse } => write!(f, "pulses:{m_per_s_per_pulse}"),
            AccelUnit::Counts(counts) => counts.fmt(f),
        }
    }
}

impl FromStr for AccelUnit {
    type Err = RecordingError;

    /// `m/s2` (or `m/s^2`), `g`, `m/s` or `pulses:<m/s per pulse>`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        const OPTION: &str = "accel units";
        let lower = text.trim().to_ascii_lowercase();
        if let Some(weight) = pulse_weight(OPTION, &lower) {
            return weight.map(|m_per_s_per_pulse| AccelUnit::Pulses { m_per_s_per_pulse });
        }
        if let Some(counts) = Counts::parse(OPTION, &lower, &[("m/s2", 1.0), ("m/s^2", 1.0), ("g", STANDARD_GRAVITY_M_PER_S2)]) {
            return counts.map(AccelUnit::Counts);
        }
        match lower.as_str() {
            "m/s2" | "m/s^2" => Ok(AccelUnit::MPerS2),
            "g" => Ok(AccelUnit::G),
            "m/s" => Ok(AccelUnit::MPerS),
            _ => Err(option_error(OPTION, text, "expected m/s2, g, counts:OFFSET:COUNTS_PER_UNIT:UNIT (rates form) or m/s, pulses:<m/s per pulse> (increments form)")),
        }
    }
}

/// Raw counts of a sensor triad: `SI = (count - offset) / counts_per_unit x unit`, per axis of
/// the recording (before any axis map). Written `counts:OFFSET:COUNTS_PER_UNIT:UNIT`, OFFSET
/// and COUNTS_PER_UNIT one number for all axes or three separated by commas.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Counts {
    /// The count that reads zero, per axis.
    pub offset: [f64; 3],
    /// Counts per unit, per axis (the sensor's scale at its range).
    pub counts_per_unit: [f64; 3],
    /// The unit the counts are scaled to, in SI (rad/s or m/s^2).
    pub unit_si: f64,
    /// That unit's name.
    pub unit: &'static str,
}

impl Counts {
    /// The values in SI.
    pub fn to_si(&self, counts: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|axis| (counts[axis] - self.offset[axis]) / self.counts_per_unit[axis] * self.unit_si)
    }

    /// One count in SI, averaged over the axes (the nominal resolution).
    pub fn nominal_si(&self) -> f64 {
        self.unit_si * 3.0 / self.counts_per_unit.iter().sum::<f64>()
    }

    /// Parse `counts:OFFSET:COUNTS_PER_UNIT:UNIT`, the unit one of `units`; `None` if `text`
    /// does not start with `counts:`.
    fn parse(option: &str, text: &str, units: &[(&'static str, f64)]) -> Option<Result<Self, RecordingError>> {
        let rest = text.strip_prefix("counts:")?;
        let names: Vec<&str> = units.iter().map(|(name, _)| *name).collect();
        let usage =
            format!("expected counts:OFFSET:COUNTS_PER_UNIT:UNIT (OFFSET and COUNTS_PER_UNIT one number or three separated by commas; UNIT one of {})", names.join(", "));
        let triple = |field: &str, positive: bool| -> Option<[f64; 3]> {
            let values: Vec<f64> = field.split(',').map(|v| v.trim().parse::<f64>().ok().filter(|v| v.is_finite() && (!positive || *v > 0.0))).collect::<Option<_>>()?;
            match values[..] {
                [v] => Some([v; 3]),
                [x, y, z] => Some([x, y, z]),
                _ => None,
            }
        };
        let parts: Vec<&str> = rest.split(':').collect();
        let [offset, scale, unit] = parts[..] else { return Some(Err(option_error(option, text, &usage))) };
        let Some(offset) = triple(offset, false) else {
            return Some(Err(option_error(option, text, &format!("OFFSET `{offset}` is not one or three finite numbers; {usage}"))));
        };
        let Some(counts_per_unit) = triple(scale, true) else {
            return Some(Err(option_error(option, text, &format!("COUNTS_PER_UNIT `{scale}` is not one or three numbers > 0; {usage}"))));
        };
        let Some(&(unit, unit_si)) = units.iter().find(|(name, _)| *name == unit.trim()) else {
            return Some(Err(option_error(option, text, &format!("unknown UNIT `{unit}`; {usage}"))));
        };
        Some(Ok(Counts { offset, counts_per_unit, unit_si, unit }))
    }
}

impl fmt::Display for Counts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let list = |v: [f64; 3]| if v[0] == v[1] && v[1] == v[2] { v[0].to_string() } else { format!("{},{},{}", v[0], v[1], v[2]) };
        write!(f, "counts:{}:{}:{}", list(self.offset), list(self.counts_per_unit), self.unit)
    }
}

/// Units of the time column: the header's `time_s`, `time_ms`, `time_us` or `time_ns`, or
/// stated (`--time-units`, which overrides the header).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeUnit {
    S,
    Ms,
    Us,
    Ns,
}

impl TimeUnit {
    /// Every time unit, largest first.
    pub const ALL: [TimeUnit; 4] = [TimeUnit::S, TimeUnit::Ms, TimeUnit::Us, TimeUnit::Ns];

    /// One unit in seconds.
    pub fn to_s(self) -> f64 {
        match self {
            TimeUnit::S => 1.0,
            TimeUnit::Ms => 1e-3,
            TimeUnit::Us => 1e-6,
            TimeUnit::Ns => 1e-9,
        }
    }

    /// The header column of time stamps in this unit.
    pub fn column(self) -> &'static str {
        match self {
            TimeUnit::S => "time_s",
            TimeUnit::Ms => "time_ms",
            TimeUnit::Us => "time_us",
            TimeUnit::Ns => "time_ns",
        }
    }
}

impl fmt::Display for TimeUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.column()[5..])
    }
}

impl FromStr for TimeUnit {
    type Err = RecordingError;

    /// `s`, `ms`, `us` or `ns`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let lower = text.trim().to_ascii_lowercase();
        TimeUnit::ALL.into_iter().find(|unit| unit.to_string() == lower).ok_or_else(|| option_error("time units", text, "expected s, ms, us or ns"))
    }
}
