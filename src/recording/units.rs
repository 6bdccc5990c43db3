//! Units of recorded data: the gyro and accelerometer units a recording may declare, and
//! their factors onto SI increments.

use std::fmt;
use std::str::FromStr;

use crate::units::{ARCSEC, DEG, DEG_PER_H, STANDARD_GRAVITY_M_PER_S2};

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
            GyroUnit::RadPerS | GyroUnit::DegPerS | GyroUnit::DegPerH => CsvForm::Rates,
            GyroUnit::Rad | GyroUnit::Deg | GyroUnit::Pulses { .. } => CsvForm::Increments,
        }
    }

    /// One unit in SI: rad/s (rates) or rad (increments).
    pub fn to_si(self) -> f64 {
        match self {
            GyroUnit::RadPerS | GyroUnit::Rad => 1.0,
            GyroUnit::DegPerS | GyroUnit::Deg => DEG,
            GyroUnit::DegPerH => DEG_PER_H,
            GyroUnit::Pulses { arcsec_per_pulse } => arcsec_per_pulse * ARCSEC,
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
        }
    }
}

impl FromStr for GyroUnit {
    type Err = RecordingError;

    /// `rad/s`, `deg/s`, `deg/h`, `rad`, `deg` or `pulses:<arcsec per pulse>`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        const OPTION: &str = "gyro units";
        let lower = text.trim().to_ascii_lowercase();
        if let Some(weight) = pulse_weight(OPTION, &lower) {
            return weight.map(|arcsec_per_pulse| GyroUnit::Pulses { arcsec_per_pulse });
        }
        match lower.as_str() {
            "rad/s" => Ok(GyroUnit::RadPerS),
            "deg/s" => Ok(GyroUnit::DegPerS),
            "deg/h" => Ok(GyroUnit::DegPerH),
            "rad" => Ok(GyroUnit::Rad),
            "deg" => Ok(GyroUnit::Deg),
            _ => Err(option_error(OPTION, text, "expected rad/s, deg/s, deg/h (rates form) or rad, deg, pulses:<arcsec per pulse> (increments form)")),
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
            AccelUnit::MPerS2 | AccelUnit::G => CsvForm::Rates,
            AccelUnit::MPerS | AccelUnit::Pulses { .. } => CsvForm::Increments,
        }
    }

    /// One unit in SI: m/s^2 (rates) or m/s (increments).
    pub fn to_si(self) -> f64 {
        match self {
            AccelUnit::MPerS2 | AccelUnit::MPerS => 1.0,
            AccelUnit::G => STANDARD_GRAVITY_M_PER_S2,
            AccelUnit::Pulses { m_per_s_per_pulse } => m_per_s_per_pulse,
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
        match lower.as_str() {
            "m/s2" | "m/s^2" => Ok(AccelUnit::MPerS2),
            "g" => Ok(AccelUnit::G),
            "m/s" => Ok(AccelUnit::MPerS),
            _ => Err(option_error(OPTION, text, "expected m/s2, g (rates form) or m/s, pulses:<m/s per pulse> (increments form)")),
        }
    }
}
