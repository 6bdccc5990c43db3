//! Writing the CSV format: informative comments, the header, one row per sample.

use std::io::Write;
use std::path::Path;

use crate::output_file::OutputFile;

use super::*;

/// One line of free text for a `#` comment: line breaks and other controls become spaces.
fn comment_text(text: &str) -> String {
    text.chars().map(|c| if c.is_control() { ' ' } else { c }).collect()
}

/// Write a recording as CSV in the given form (SI units, the recording's axes), whole or not
/// at all ([`OutputFile`]).
pub fn write_csv(path: &Path, recording: &Recording, form: CsvForm) -> Result<(), RecordingError> {
    let origin = path.display().to_string();
    recording.validate(&origin)?; // before creating the file, so a bad recording leaves none
    let write_error = |source| RecordingError::Write { origin: origin.clone(), cause: source };
    let mut file = OutputFile::create(path).map_err(write_error)?;
    write_csv_to(&mut file, &origin, recording, form)?;
    file.commit().map_err(write_error)
}

/// Write a recording as CSV to any writer; `origin` names it in errors. Informative `#`
/// comments (source, rate, site, axes, units) precede the header; readers ignore them.
pub fn write_csv_to(writer: impl Write, origin: &str, recording: &Recording, form: CsvForm) -> Result<(), RecordingError> {
    recording.validate(origin)?;
    let mut w = writer;
    let write_error = |source| RecordingError::Write { origin: origin.to_string(), cause: source };
    let m = &recording.metadata;
    let optional = |v: Option<f64>| v.map_or(NOT_GIVEN.to_string(), |v| v.to_string());
    let units = match form {
        CsvForm::Rates => "time s; gyro rad/s; accel m/s^2 (means over the interval ending at time_s)",
        CsvForm::Increments => "time s; dtheta rad; dvel m/s (increments over the interval ending at time_s)",
    };
    let temperature_units = if m.has_temperature { format!("; {TEMPERATURE_COLUMN} deg C") } else { String::new() };
    let comments = format!(
        "# sinscal IMU recording, CSV {form} form: one row per sample; time_s is the END of the sample interval\n\
         # source: {}\n# sample_rate_hz: {}\n# latitude_deg: {}\n# height_m: {}\n# {CSV_GRAVITY_COMMENT} {}\n# axes: {}\n# units: {units}{temperature_units}\n",
        comment_text(&m.source),
        m.sample_rate_hz,
        optional(m.latitude_deg),
        optional(m.height_m),
        optional(m.gravity_m_s2),
        comment_text(&m.axes),
    );
    w.write_all(comments.as_bytes()).map_err(write_error)?;
    let temperature_column = if m.has_temperature { format!(",{TEMPERATURE_COLUMN}") } else { String::new() };
    writeln!(w, "{}{temperature_column}", form.columns().join(",")).map_err(write_error)?;
    for s in &recording.samples {
        let (g, a) = match form {
            CsvForm::Rates => (s.dtheta_rad.map(|v| v / s.dt_s), s.dvel_m_per_s.map(|v| v / s.dt_s)),
            CsvForm::Increments => (s.dtheta_rad, s.dvel_m_per_s),
        };
        // `{}` / `{:e}` print the shortest text that parses back to the same f64.
        write!(w, "{},{:e},{:e},{:e},{:e},{:e},{:e}", s.time_s, g[0], g[1], g[2], a[0], a[1], a[2]).map_err(write_error)?;
        if m.has_temperature {
            write!(w, ",{}", s.temperature_c).map_err(write_error)?;
        }
        writeln!(w).map_err(write_error)?;
    }
    w.flush().map_err(write_error)
}
