//! Reading a calibration result written by `sinscal calibrate --json` (or `sinscal thermal`)
//! for the commands that apply or fit it (`compensate`, `navigate`, `export`, `thermal`): the
//! 24 parameters of `estimate`, each field checked by name ([`parameters`], which `thermal`
//! also reads `sigma` with); the extended parameters (`inner_lever_arm_m`, `accel_delay_s`,
//! `rotation_centre_offset_m`) checked for shape; the thermal model `estimate.thermal` checked
//! when present; every other field ignored, so results of newer versions with more fields
//! still read.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde_json::Value;

use sinscal::model::errors::{InnerLeverArms, ParameterSet, SensorErrors};
use sinscal::model::geometry::ImuGeometry;
use sinscal::model::thermal::{ThermalModel, ThermalTerms};
use sinscal::stages::compensator::Compensator;
use sinscal::stages::messages::ImuSample;

/// The fields of `estimate` that make up the 24 parameters, and the shape each has.
const PARAMETER_FIELDS: [(&str, &str); 7] = [
    ("gyro_bias_deg_per_h", "[x, y, z]"),
    ("gyro_scale_ppm", "[x, y, z]"),
    ("gyro_misalignment_arcsec", "{xy, xz, yx, yz, zx, zy}"),
    ("accel_bias_ug", "[x, y, z]"),
    ("accel_scale_ppm", "[x, y, z]"),
    ("accel_misalignment_arcsec", "{yx, zx, zy}"),
    ("accel_quadratic_micro_s2_per_m", "[x, y, z]"),
];

/// The extended-model fields of the result's `estimate` (`docs/result.schema.json`), with their shapes.
const EXTENDED_FIELDS: [(&str, &str); 3] = [("inner_lever_arm_m", "{x: [3], y: [3]}"), ("accel_delay_s", "a number"), ("rotation_centre_offset_m", "[3]")];

/// A calibration result as the applying commands need it.
#[derive(Clone, Debug)]
pub struct CalibrationFile {
    /// The 24 parameters of `estimate`.
    pub estimate: ParameterSet,
    /// The extended parameters present in the file (names): see [`CalibrationFile::not_applied_note`].
    pub extended: Vec<&'static str>,
    /// The accelerometers' inner lever arms and time offset of the file (zero where absent),
    /// which a streaming compensator undoes (`Compensator::with_geometry`); the
    /// rotation-centre offset is the turntable's, not the IMU's, and is left at zero.
    pub geometry: ImuGeometry,
    /// How the 24 change with temperature (`estimate.thermal`; the 24 are then at its reference).
    pub thermal: Option<ThermalModel>,
}

/// The extended field that describes the turntable, not the IMU: no command applies it to samples.
const TURNTABLE_FIELD: &str = "rotation_centre_offset_m";

impl CalibrationFile {
    /// Read and check `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read the calibration {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("{}: not a calibration result (as `sinscal calibrate --json` writes)", path.display()))
    }

    /// Parse the text of a result.
    pub fn parse(text: &str) -> Result<Self> {
        let root: Value = serde_json::from_str(text).context("not valid JSON")?;
        let estimate_value = root.get("estimate").context("no field `estimate`")?;
        let object = estimate_value.as_object().context("`estimate`: expected an object of parameters")?;
        let estimate = parameters(estimate_value, "estimate")?;
        if let Some((name, unit, value, limit)) = estimate.out_of_bounds() {
            bail!("estimate {name} = {value} {unit}: must be a finite number below {limit:e} in magnitude");
        }
        let thermal = match object.get("thermal") {
            None => None,
            Some(value) => {
                let terms: ThermalTerms = serde_json::from_value(value.clone()).map_err(|error| anyhow::anyhow!("`estimate.thermal`: {error}"))?;
                Some(terms.to_model().map_err(|error| anyhow::anyhow!("{}", error.to_string().replace("`thermal.", "`estimate.thermal.")))?)
            }
        };
        let mut extended = Vec::new();
        for (name, shape) in EXTENDED_FIELDS {
            let Some(value) = object.get(name) else { continue };
            let ok = match name {
                "accel_delay_s" => value.as_f64().is_some_and(f64::is_finite),
                "rotation_centre_offset_m" => serde_json::from_value::<[f64; 3]>(value.clone()).is_ok(),
                _ => value.as_object().is_some_and(|arms| {
                    arms.len() == 2 && ["x", "y"].iter().all(|axis| arms.get(*axis).is_some_and(|v| serde_json::from_value::<[f64; 3]>(v.clone()).is_ok()))
                }),
            };
            if !ok {
                bail!("`estimate.{name}`: expected {shape}, found {value}");
            }
            extended.push(name);
        }
        let arms: Option<InnerLeverArms> =
            object.get("inner_lever_arm_m").map(|v| serde_json::from_value(v.clone())).transpose().context("`estimate.inner_lever_arm_m`")?;
        let geometry = ImuGeometry {
            inner_lever_arm_x_m: arms.map_or([0.0; 3], |a| a.x).into(),
            inner_lever_arm_y_m: arms.map_or([0.0; 3], |a| a.y).into(),
            accel_delay_s: object.get("accel_delay_s").and_then(Value::as_f64).unwrap_or(0.0),
            ..ImuGeometry::default()
        };
        Ok(CalibrationFile { estimate, extended, geometry, thermal })
    }

    /// The streaming compensator of this calibration: the 24 (at the thermal model's
    /// reference), the gyros' g-sensitivity, the geometry and the thermal model, as the file has them.
    pub fn compensator(&self) -> Compensator {
        let compensator =
            Compensator::new(SensorErrors::from_parameters(&self.estimate)).with_geometry(self.geometry).with_gyro_g_sensitivity(self.estimate.gyro_g_sensitivity());
        match &self.thermal {
            Some(thermal) => compensator.with_thermal(thermal.clone()),
            None => compensator,
        }
    }

    /// Refuses a recording without temperature (its first sample `first`) for a calibration
    /// with a thermal model: its parameters at the reference would be applied at an unknown
    /// temperature. `recording` names it.
    pub fn check_temperature(&self, first: &ImuSample, recording: &Path) -> Result<()> {
        if self.thermal.is_some() && !first.temperature_c.is_finite() {
            bail!("the calibration has a thermal model (estimate.thermal) but {} has no temperature_c column", recording.display());
        }
        Ok(())
    }

    /// What is not applied, for the user; `None` when everything is. `with_geometry`: the
    /// command undoes the lever arms and the time offset (a streaming compensator, as
    /// `navigate` and `compensate` run); a per-sample formula (the C export) cannot.
    pub fn not_applied_note(&self, with_geometry: bool) -> Option<String> {
        let left: Vec<&str> = self.extended.iter().copied().filter(|name| !with_geometry || *name == TURNTABLE_FIELD).collect();
        (!left.is_empty()).then(|| {
            let why = match with_geometry {
                true => "it describes the turntable (the point it rotates about), not the IMU: it changes no sample",
                false => {
                    "the per-sample formula applies the 24 parameters of the paper's model; undoing the lever arms and the time offset needs the \
                          neighbouring samples (sinscal compensate and navigate do it)"
                }
            };
            format!("not applied: {} ({why})", left.join(", "))
        })
    }
}

/// The 24 parameters of `value`, the object `field` of the result (`estimate` or `sigma`),
/// each checked on its own so that an error names it; its other fields are left to the caller.
pub fn parameters(value: &Value, field: &str) -> Result<ParameterSet> {
    let object = value.as_object().with_context(|| format!("`{field}`: expected an object of parameters"))?;
    let mut known = serde_json::Map::new();
    for (name, shape) in PARAMETER_FIELDS {
        let value = object.get(name).with_context(|| format!("`{field}.{name}`: missing ({shape})"))?;
        known.insert(name.to_string(), value.clone());
        if let Err(error) = check_field(name, value) {
            bail!("`{field}.{name}`: expected {shape} of numbers: {error}");
        }
    }
    let g_field = "gyro_g_sensitivity_deg_per_h_per_g";
    if let Some(value) = object.get(g_field) {
        if serde_json::from_value::<[[f64; 3]; 3]>(value.clone()).map_or(true, |rows| rows.iter().flatten().any(|v| !v.is_finite())) {
            bail!("`{field}.{g_field}`: expected 3 rows of 3 numbers (row i gyro i, column j specific force j), found {value}");
        }
        known.insert(g_field.to_string(), value.clone());
    }
    serde_json::from_value(Value::Object(known)).with_context(|| format!("`{field}`"))
}

/// One of the 24's fields on its own, to name it in the error.
fn check_field(name: &str, value: &Value) -> Result<(), serde_json::Error> {
    match name {
        "gyro_misalignment_arcsec" => serde_json::from_value::<sinscal::model::errors::GyroMisalignment>(value.clone()).map(|_| ()),
        "accel_misalignment_arcsec" => serde_json::from_value::<sinscal::model::errors::AccelMisalignment>(value.clone()).map(|_| ()),
        _ => serde_json::from_value::<[f64; 3]>(value.clone()).map(|_| ()),
    }
}

/// SHA-256 of a file's bytes, lower-case hex, read in 64 KiB blocks (any size in constant memory).
pub fn sha256_file(path: &Path) -> Result<String> {
    use sha2::Digest;
    use std::io::Read;
    let mut file = std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut hasher = sha2::Sha256::new();
    let mut buffer = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buffer).with_context(|| format!("reading {}", path.display()))?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Ok(hasher.finalize().iter().map(|byte| format!("{byte:02x}")).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimate_json() -> Value {
        serde_json::to_value(ParameterSet::paper_preset()).unwrap()
    }

    #[test]
    fn extra_fields_are_read_and_a_malformed_field_is_named() {
        let mut root = serde_json::json!({ "estimate": estimate_json(), "some_future_field": [1, 2] });
        root["estimate"]["inner_lever_arm_m"] = serde_json::json!({ "x": [0.03, 0.01, -0.01], "y": [-0.01, 0.03, 0.01] });
        root["estimate"]["accel_delay_s"] = serde_json::json!(5e-4);
        let file = CalibrationFile::parse(&root.to_string()).unwrap();
        assert_eq!(file.estimate, ParameterSet::paper_preset());
        assert_eq!(file.extended, ["inner_lever_arm_m", "accel_delay_s"]);
        assert_eq!((file.geometry.inner_lever_arm_x_m.x, file.geometry.accel_delay_s), (0.03, 5e-4));
        assert!(file.not_applied_note(false).is_some() && file.not_applied_note(true).is_none());
        root["estimate"]["accel_scale_ppm"] = serde_json::json!([1.0, "two", 3.0]);
        let error = format!("{:#}", CalibrationFile::parse(&root.to_string()).unwrap_err());
        assert!(error.contains("estimate.accel_scale_ppm"), "{error}");
        root["estimate"]["accel_scale_ppm"] = serde_json::json!([1.0, 2.0, 3.0]);
        root["estimate"]["accel_delay_s"] = serde_json::json!("late");
        let error = format!("{:#}", CalibrationFile::parse(&root.to_string()).unwrap_err());
        assert!(error.contains("estimate.accel_delay_s"), "{error}");
        let error = format!("{:#}", CalibrationFile::parse(r#"{"estimate": {"gyro_bias_deg_per_h": [0, 0, 0]}}"#).unwrap_err());
        assert!(error.contains("estimate.gyro_scale_ppm"), "{error}");
    }

    /// `estimate.thermal` reads into the model (SI per C), and a malformed one is named by
    /// its field: a gap in the powers, a group of the wrong shape, a missing reference.
    #[test]
    fn the_thermal_model_is_read_and_its_errors_name_the_field() {
        let mut root = serde_json::json!({ "estimate": estimate_json() });
        root["estimate"]["thermal"] = serde_json::json!({ "reference_c": 20, "per_c": { "gyro_bias_deg_per_h": [0.01, 0, 0] } });
        let file = CalibrationFile::parse(&root.to_string()).unwrap();
        let thermal = file.thermal.expect("a thermal model");
        assert_eq!((thermal.reference_c, thermal.terms.len()), (20.0, 1));
        assert!((thermal.terms[0][0] - 0.01 * sinscal::maths::units::DEG_PER_H).abs() < 1e-22);
        let first = ImuSample::default();
        let error = file_error(&root, |r| r["estimate"]["thermal"]["per_c3"] = serde_json::json!({ "accel_bias_ug": [1, 2, 3] }));
        assert!(error.contains("`estimate.thermal.per_c3` is given but `estimate.thermal.per_c2` is not"), "{error}");
        let error = file_error(&root, |r| r["estimate"]["thermal"]["per_c"]["accel_bias_ug"] = serde_json::json!([1, 2]));
        assert!(error.contains("`estimate.thermal`: invalid length 2"), "{error}");
        let error = file_error(&root, |r| r["estimate"]["thermal"].as_object_mut().unwrap().remove("reference_c").map(|_| ()).unwrap());
        assert!(error.contains("`estimate.thermal.reference_c` is missing"), "{error}");
        let with_model = CalibrationFile::parse(&root.to_string()).unwrap();
        let refused = format!("{:#}", with_model.check_temperature(&first, Path::new("raw.csv")).unwrap_err());
        assert_eq!(refused, "the calibration has a thermal model (estimate.thermal) but raw.csv has no temperature_c column");
        assert!(with_model.check_temperature(&ImuSample { temperature_c: 21.0, ..first }, Path::new("raw.csv")).is_ok());
    }

    /// The error of parsing `root` changed by `change`.
    fn file_error(root: &Value, change: impl FnOnce(&mut Value)) -> String {
        let mut changed = root.clone();
        change(&mut changed);
        format!("{:#}", CalibrationFile::parse(&changed.to_string()).unwrap_err())
    }

    #[test]
    fn sha256_of_a_known_text() {
        let path = std::env::temp_dir().join(format!("sinscal-sha-{}.txt", std::process::id()));
        std::fs::write(&path, b"abc").unwrap();
        assert_eq!(sha256_file(&path).unwrap(), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
        let _ = std::fs::remove_file(path);
    }
}
