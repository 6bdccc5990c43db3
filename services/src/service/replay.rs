//! Recorded data in place of the simulator: how a recording is read (axes, units), and
//! how the settings a recording does not carry are resolved from the data themselves:
//! the alignment window (the still stretch before the first rotation) and the filter's
//! process noise. Nothing about the scheme, the preset errors or the initial attitude is
//! assumed.
//!
//! Nothing here holds the recording: [`resolve`] reads it once, as a stream, before the
//! run (so every defect is found before the first pass), keeping only a bounded prefix of
//! the still stretch for the noise estimate; each pass then streams it again from disk.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use sinscal::calibration::noise::estimate_noise;
use sinscal::calibration::poses::{detect as detect_poses, DetectionSettings};
use sinscal::calibration::window::{check_units, detect_alignment_window, AlignmentWindowDetector, StillLevels, MIN_STILL_S};
use sinscal::config::{FILTER_ARW_FLOOR_DEG_PER_SQRT_H, FILTER_VRW_FLOOR_UG_PER_SQRT_HZ};
use sinscal::maths::earth::{height_in_range, latitude_in_range, HEIGHT_RANGE_REASON, LATITUDE_RANGE_REASON};
use sinscal::maths::earth::{normal_gravity_m_s2, GravitySource, EARTH_RATE_RAD_PER_S};
use sinscal::maths::units::{DEG, DEG_PER_SQRT_H, MICRO_G_PER_SQRT_HZ};
use sinscal::model::thermal::{TemperatureSpan, TemperatureTally, MAX_THERMAL_ALIGNMENT_S};
use sinscal::recording::{describe_temperature, read_recording, ClockCheck, ClockFit, ReadOptions, Recording, RecordingError, RecordingReader};
use sinscal::stages::messages::ImuSample;

use crate::options::overrides::{AlignmentArg, ConfigOverrides, ModelArg};
use crate::options::recording::ReadArgs;

/// Read a recording with these arguments.
pub fn load(path: &Path, read: &ReadArgs) -> Result<Recording> {
    Ok(read_recording(path, &read.options()?)?)
}

/// Open a recording for streaming with these arguments.
pub fn open(path: &Path, read: &ReadArgs) -> Result<RecordingReader> {
    Ok(RecordingReader::open(path, &read.options()?)?)
}

/// Most samples of the still stretch kept for the noise estimate and the units check
/// (2^18: 2621 s at 100 Hz, 262 s at 1 kHz, 19 MB): the third-difference estimate is then
/// good to about 0.3 %, and memory does not grow with a longer still stretch.
pub const NOISE_PREFIX_MAX_SAMPLES: usize = 1 << 18;

/// What one streaming pass over a recording finds.
struct Scan {
    samples: u64,
    duration_s: f64,
    /// The leading samples the noise estimate and the units check use (at most
    /// [`NOISE_PREFIX_MAX_SAMPLES`]).
    prefix: Vec<ImuSample>,
    alignment: AlignmentWindowDetector,
    /// The clock of the time stamps at the recording's rate, and the jitter about it.
    clock: ClockFit,
    /// The coldest and hottest temperature readings, if the recording has them.
    temperature: Option<TemperatureSpan>,
}

/// Read `reader` to the end (every sample checked), then rewind it. The prefix runs up to
/// `align_seconds` past the first sample's start, or (found in the data) up to the first
/// rotation.
fn scan(reader: &mut RecordingReader, align_seconds: Option<f64>, read: &ReadOptions) -> Result<Scan> {
    let mut alignment = AlignmentWindowDetector::new();
    let mut clock = ClockCheck::new(reader.metadata(), read);
    let (mut samples, mut start_s, mut end_s) = (0, None, 0.0);
    let mut prefix = Vec::new();
    let mut temperature = TemperatureTally::default();
    for sample in reader.by_ref() {
        let sample = sample?;
        temperature.add(sample.temperature_c);
        let start_s = *start_s.get_or_insert(sample.time_s - sample.dt_s);
        samples += 1;
        end_s = sample.time_s;
        let in_window = match align_seconds {
            // Past the window by up to a sample interval: estimate_noise picks its own.
            Some(seconds) => sample.time_s - start_s <= seconds + sample.dt_s,
            None => !alignment.is_decided(),
        };
        alignment.push(&sample);
        clock.push(sample.time_s).context("time stamps")?;
        if in_window && prefix.len() < NOISE_PREFIX_MAX_SAMPLES {
            prefix.push(sample);
        }
    }
    let clock = clock.finish().context("time stamps")?;
    reader.rewind()?;
    Ok(Scan { samples, duration_s: start_s.map_or(0.0, |start| end_s - start), prefix, alignment, clock, temperature: temperature.span() })
}

/// Settings resolved for calibrating one recording.
#[derive(Clone, Debug)]
pub struct ResolvedReplay {
    pub recording: PathBuf,
    /// Everything the services need beyond the base config.
    pub overrides: ConfigOverrides,
    /// What was resolved and how, one line each, for the user.
    pub report: Vec<String>,
    /// For a calibration of a recording with a temperature: the reference temperature the 24
    /// are reported at, and why.
    pub thermal_note: Option<String>,
    /// Samples in the recording (one pass).
    pub samples: u64,
}

/// What the user gave on the command line for a replay.
#[derive(Clone, Debug, Default)]
pub struct ReplayRequest {
    pub latitude: Option<f64>,
    pub height: Option<f64>,
    pub align_seconds: Option<f64>,
    pub arw: Option<f64>,
    pub vrw: Option<f64>,
    pub alignment: Option<AlignmentArg>,
    pub passes: Option<sinscal::calibration::passes::Passes>,
    /// How the recording was read (units for the units check, the jitter tolerance).
    pub read: ReadOptions,
    /// The site's measured gravity, m/s^2 (`--gravity`).
    pub gravity: Option<f64>,
    /// The filter's model (`--model`; default for a recording: extended).
    pub model: Option<ModelArg>,
    /// The temperature to report the 24 at (`--reference-temperature`), deg C.
    pub reference_temperature: Option<f64>,
    /// Estimate the change per C (`--thermal`).
    pub thermal: bool,
}

/// A recording whose temperature spans less than this, C, is taken as at one temperature:
/// the 24 are reported at its own (the middle of its range), not at a reference it never
/// reached, where they would rest on temperature coefficients the data cannot determine.
pub const STEADY_TEMPERATURE_SPAN_C: f64 = 2.0;

/// The reference temperature of a replay and the line that says why (module doc of
/// `sinscal::model::thermal`): given, the recording's own when it is steady, else the default.
fn reference_temperature(range: &TemperatureSpan, given: Option<f64>) -> (f64, String) {
    let span = range.span_c();
    let described = describe_temperature(Some(*range));
    let thermal = "the filter estimates how the biases and scale factors change per C";
    match given {
        Some(reference) => (reference, format!("{described}: {thermal}; the 24 at {reference} C (given)")),
        None if span < STEADY_TEMPERATURE_SPAN_C => {
            let own = (0.5 * (range.min_c + range.max_c) * 10.0).round() / 10.0;
            (
                own,
                format!(
                    "{described}, steady (under {STEADY_TEMPERATURE_SPAN_C} C): the 24 at {own} C, the recording's own; the change per C cannot be determined from it"
                ),
            )
        }
        None => {
            let reference = sinscal::model::thermal::DEFAULT_REFERENCE_TEMPERATURE_C;
            (reference, format!("{described}: {thermal}; the 24 at {reference} C (the default; --reference-temperature to choose)"))
        }
    }
}

/// Resolve site, alignment window and noise for the recording `reader` streams, in one
/// pass over it (left rewound for the run).
pub fn resolve(path: &Path, reader: &mut RecordingReader, request: &ReplayRequest) -> Result<ResolvedReplay> {
    let origin = path.display();
    let metadata = reader.metadata().clone();
    let scan = scan(reader, request.align_seconds, &request.read)?;
    let mut report = vec![format!("{origin}: {} samples at {}, {:.1} s, {}", scan.samples, scan.clock, scan.duration_s, describe_temperature(scan.temperature))];
    if let Some(latitude) = request.latitude.filter(|l| !latitude_in_range(*l)) {
        bail!("--latitude {latitude}: {LATITUDE_RANGE_REASON}");
    }
    if let Some(height) = request.height.filter(|h| !height_in_range(*h)) {
        bail!("--height {height}: {HEIGHT_RANGE_REASON}");
    }
    let latitude = request.latitude.or(metadata.latitude_deg).with_context(|| format!("{origin} does not say its latitude: give --latitude DEG"))?;
    let height = request.height.or(metadata.height_m).with_context(|| format!("{origin} does not say its height: give --height M"))?;
    let from = |given: bool| if given { "given" } else { "from the recording" };
    report.push(format!("site: latitude {latitude} deg ({}), height {height} m ({})", from(request.latitude.is_some()), from(request.height.is_some())));
    // A gravity given beats the recording's; without either the config's (or normal gravity) stands.
    let gravity = match (request.gravity, metadata.gravity_m_s2) {
        (Some(gravity), _) => Some((gravity, GravitySource::CommandLine)),
        (None, Some(gravity)) => Some((gravity, GravitySource::RecordingHeader)),
        (None, None) => None,
    };
    if let Some((gravity, source)) = gravity {
        report.push(format!("gravity: {gravity} m/s^2 ({})", if source == GravitySource::CommandLine { "given" } else { "from the recording" }));
    }
    // The units check holds the still |f| to the site's gravity: measured, else normal.
    let still_gravity = gravity.map_or_else(|| normal_gravity_m_s2(latitude * DEG, height), |(gravity, _)| gravity);
    let align_seconds = match request.align_seconds {
        Some(seconds) => {
            check_align_seconds(seconds, scan.duration_s)?;
            report.push(format!("alignment window: {seconds} s (given)"));
            seconds
        }
        None => {
            let window = units_if_not_still(path, scan.alignment.finish(), &scan.prefix, scan.duration_s, Some(still_gravity), &request.read)?;
            let seconds = window.with_context(|| format!("{origin}: finding the alignment window (or give --align-seconds)"))?;
            report.push(format!("alignment window: {seconds:.2} s (the still stretch before the first rotation, found in the data)"));
            let warming = scan.temperature.is_some_and(|t| t.span_c() >= STEADY_TEMPERATURE_SPAN_C);
            if request.thermal && warming && seconds > MAX_THERMAL_ALIGNMENT_S {
                report.push(format!(
                    "alignment window: cut to {MAX_THERMAL_ALIGNMENT_S} s with --thermal (the filter does not see the alignment's samples, so a long window leaves the warm-up's start to extrapolation)"
                ));
                MAX_THERMAL_ALIGNMENT_S
            } else {
                seconds
            }
        }
    };
    let levels = units_checked(path, &scan.prefix, align_seconds, Some(still_gravity), &request.read)?;
    report.push(format!(
        "units: still |f| {:.5} m/s^2 (gravity {still_gravity:.5}), |w| {:.3e} rad/s (Earth rate {EARTH_RATE_RAD_PER_S:e})",
        levels.specific_force_m_per_s2, levels.rate_rad_per_s
    ));
    report.extend(sinscal::calibration::frame_hints::frame_hints(&levels, still_gravity));
    let (arw, vrw) = match (request.arw, request.vrw) {
        (Some(arw), Some(vrw)) => {
            report.push(format!("filter noise: ARW {arw} deg/sqrt(h), VRW {vrw} ug/sqrt(Hz) (given)"));
            (arw, vrw)
        }
        (arw_given, vrw_given) => {
            let noise = estimate_noise(&scan.prefix, align_seconds).with_context(|| format!("{origin}: estimating the noise (or give --arw and --vrw)"))?;
            if arw_given.is_none() && !noise.arw_separable {
                let quantum = noise.gyro_quantum_rad.iter().flatten().next().map_or(0.0, |q| q / sinscal::maths::units::ARCSEC);
                bail!(
                    "{origin}: the gyro increments are {quantum:.4} arcsec pulses, whose quantization swamps the angle random walk \
                     in the still stretch ({:.2} s): it cannot be estimated from these data without inflating the sigma; give --arw DEG_PER_SQRT_H",
                    align_seconds
                );
            }
            let arw = arw_given.unwrap_or((noise.arw_rad_per_sqrt_s / DEG_PER_SQRT_H).max(FILTER_ARW_FLOOR_DEG_PER_SQRT_H));
            let vrw = vrw_given.unwrap_or((noise.vrw_m_per_s_per_sqrt_s / MICRO_G_PER_SQRT_HZ).max(FILTER_VRW_FLOOR_UG_PER_SQRT_HZ));
            report.push(format!(
                "filter noise: ARW {arw:.3e} deg/sqrt(h) ({}), VRW {vrw:.3e} ug/sqrt(Hz) ({}); estimated from {} still samples, floors {FILTER_ARW_FLOOR_DEG_PER_SQRT_H} and {FILTER_VRW_FLOOR_UG_PER_SQRT_HZ}",
                if arw_given.is_some() { "given" } else { "estimated" },
                if vrw_given.is_some() { "given" } else { "estimated" },
                noise.samples
            ));
            (arw, vrw)
        }
    };
    // The reference temperature (with --thermal only) and the line that says what is done with the temperature.
    let (reference, thermal_note) = match (scan.temperature, request.thermal) {
        (Some(range), true) => {
            let (reference, line) = reference_temperature(&range, request.reference_temperature);
            (Some(reference), Some(line))
        }
        (Some(range), false) => {
            (None, Some(format!("{}: carried, not modelled (--thermal estimates how the biases and scale factors change per C)", describe_temperature(Some(range)))))
        }
        (None, _) => (None, None),
    };
    let overrides = ConfigOverrides {
        passes: request.passes,
        reference_temperature: reference,
        recorded_temperature: scan.temperature.is_some(),
        thermal: request.thermal,
        sample_rate_hz: Some(metadata.sample_rate_hz),
        align_seconds: Some(align_seconds),
        // The inertial-frame alignment works on a still and a swinging base alike, and a
        // recording does not say which it is.
        alignment: Some(request.alignment.unwrap_or(AlignmentArg::Inertial)),
        latitude: Some(latitude),
        height: Some(height),
        arw: Some(arw),
        vrw: Some(vrw),
        gravity: gravity.map(|(gravity, _)| gravity),
        gravity_source: gravity.map(|(_, source)| source),
        // A real recording always has the turntable effects the paper's model leaves out.
        model: Some(request.model.unwrap_or(ModelArg::Extended)),
        ..ConfigOverrides::default()
    };
    Ok(ResolvedReplay { recording: path.to_path_buf(), overrides, report, thermal_note, samples: scan.samples })
}

/// A given alignment window must lie within the data and be at least [`MIN_STILL_S`]: the
/// inertial-frame alignment finds the heading from how gravity turns with the Earth in
/// inertial space, and in 60 s it turns by only 0.25 deg.
pub fn check_align_seconds(seconds: f64, duration_s: f64) -> Result<()> {
    if !(seconds.is_finite() && seconds >= MIN_STILL_S) {
        bail!("--align-seconds {seconds}: the still stretch must be at least {MIN_STILL_S} s (the alignment finds the heading from gravity turning with the Earth: 0.25 deg in 60 s)");
    }
    if seconds > duration_s {
        bail!("--align-seconds {seconds}: beyond the data ({duration_s:.2} s)");
    }
    Ok(())
}

/// The still stretch found in the data (the alignment window), or why none was found. A
/// unit error is the likeliest reason for finding none (deg/s read as rad/s is no still
/// start), so then the units are checked over the first [`MIN_STILL_S`] and a unit error,
/// if that is it, is the error; `gravity_m_per_s2` and `read` as [`check_units`]'s.
pub fn still_window(path: &Path, recording: &Recording, gravity_m_per_s2: Option<f64>, read: &ReadOptions) -> Result<Result<f64, RecordingError>> {
    units_if_not_still(path, detect_alignment_window(&recording.samples), &recording.samples, recording.duration_s(), gravity_m_per_s2, read)
}

/// [`still_window`] on a stream: `window` as the detector found it, `leading` the first
/// samples (the still stretch, or the first [`MIN_STILL_S`] if there is none), of a
/// recording `duration_s` long.
fn units_if_not_still(
    path: &Path,
    window: Result<f64, RecordingError>,
    leading: &[ImuSample],
    duration_s: f64,
    gravity_m_per_s2: Option<f64>,
    read: &ReadOptions,
) -> Result<Result<f64, RecordingError>> {
    if window.is_err() {
        let first_s = leading_pose_s(leading).unwrap_or(MIN_STILL_S.min(duration_s));
        units_checked(path, leading, first_s, gravity_m_per_s2, read)?;
    }
    Ok(window)
}

/// How far the first still pose may start after the first sample and still be the still
/// stretch the units are checked over, s: what a hand takes to let go of the IMU.
const LEADING_POSE_START_S: f64 = 1.0;

/// The end (s from the start of the data) of the still pose the data open with, if they open
/// with one: a hand-placed record's first pose of a few seconds, whose level the units check
/// reads where no still stretch is long enough to align. The accelerometers alone judge, as
/// their variance does not depend on the units the data were read in.
fn leading_pose_s(samples: &[ImuSample]) -> Option<f64> {
    let settings = DetectionSettings { gyros_judge: false, ..DetectionSettings::default() };
    let first = detect_poses(samples, &settings, "").ok()?.into_iter().next()?;
    let start_s = samples.first().map(|s| s.time_s - s.dt_s)?;
    let pose_start_s = samples[first.start].time_s - samples[first.start].dt_s;
    (pose_start_s - start_s <= LEADING_POSE_START_S).then(|| samples[first.end - 1].time_s - start_s)
}

/// The units check of the first `window_s` of `samples` with the user's word kept: a sensor
/// whose units were given (`--accel-units`, `--gyro-units`) is read in them, a level that
/// looks odd only a warning (a MEMS accelerometer's bias can move |f| by several per cent);
/// one read in the default SI units is refused, the error naming the unit the data fit, if
/// one does. `gravity_m_per_s2` as [`check_units`]'s.
pub fn units_checked(path: &Path, samples: &[ImuSample], window_s: f64, gravity_m_per_s2: Option<f64>, read: &ReadOptions) -> Result<StillLevels> {
    let check = check_units(samples, window_s, gravity_m_per_s2, read.gyro_units, read.accel_units).with_context(|| units_context(path))?;
    let sensors = [
        (&check.accel_mismatch, read.accel_units.map(|unit| unit.to_string()), "--accel-units"),
        (&check.gyro_mismatch, read.gyro_units.map(|unit| unit.to_string()), "--gyro-units"),
    ];
    for (mismatch, given, option) in sensors {
        match (mismatch, given) {
            (Some(reason), Some(unit)) => tracing::warn!("{}: {reason}; read as given ({option} {unit})", path.display()),
            (Some(reason), None) => return Err(anyhow::Error::new(RecordingError::Data { reason: reason.clone() }).context(units_context(path))),
            (None, _) => {}
        }
    }
    Ok(check.levels)
}

/// The context of a failed units check.
pub fn units_context(path: &Path) -> String {
    format!("{}: the still stretch does not look like an IMU at rest in these units", path.display())
}
