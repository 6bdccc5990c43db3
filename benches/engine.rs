//! Per-sample cost of each stage at the paper's configuration, the structured filter
//! against the naive dense `Phi P Phi^T` per sample, and the full in-process calibration.
//!
//! `cargo bench --bench engine` (figures in BENCHMARKS.md).

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::{Matrix3, SMatrix, Vector3};
use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::filter::{sensor_coupling, CalibrationFilter, Covariance};
use sinscal::model::layout::{ERROR_STATE_COUNT, NAV_STATE_COUNT, STATE_COUNT};
use sinscal::stages::messages::ImuSample;

fn swing_config() -> Config {
    Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/swing.toml")).unwrap()
}

/// A realistic stretch of raw samples: the start of the first rotation of the swing case.
fn raw_samples(config: &Config) -> Vec<ImuSample> {
    config.simulator().unwrap().skip(59_950).take(1_000).collect()
}

fn stages(c: &mut Criterion) {
    let config = swing_config();
    let raw = raw_samples(&config);
    let mut compensator = Calibration::from_config(&config).unwrap().compensator();
    let mut group = c.benchmark_group("per_sample");
    group.bench_function("compensate", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % raw.len();
            black_box(compensator.process(black_box(&raw[k])))
        })
    });
    let earth = config.earth();
    group.bench_function("mechanization_step", |b| {
        let mut strapdown = sinscal::navigation::mechanization::Strapdown::new(
            earth,
            sinscal::navigation::mechanization::CALIBRATION_FRAME,
            nalgebra::UnitQuaternion::identity(),
            Vector3::zeros(),
        );
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % raw.len();
            let s = &raw[k];
            strapdown.update(&s.dtheta_rad.into(), &s.dvel_m_per_s.into(), s.dt_s);
            black_box(strapdown.v_n())
        })
    });
    let tuning = config.estimator_settings().tuning;
    let c_bn = Matrix3::identity();
    let w = Vector3::new(0.17, 1e-5, 4e-5);
    let f = Vector3::new(0.1, 0.2, 9.79);
    group.bench_function("filter_accumulate", |b| {
        let mut filter = CalibrationFilter::new(earth, &tuning);
        b.iter(|| filter.accumulate(black_box(&c_bn), black_box(&w), black_box(&f), 0.01))
    });
    group.bench_function("filter_propagate_block_of_10", |b| {
        b.iter_batched_ref(
            || {
                let mut filter = CalibrationFilter::new(earth, &tuning);
                for _ in 0..10 {
                    filter.accumulate(&c_bn, &w, &f, 0.01);
                }
                filter
            },
            |filter| filter.propagate(),
            BatchSize::SmallInput,
        )
    });
    group.bench_function("filter_update", |b| {
        let mut filter = CalibrationFilter::new(earth, &tuning);
        b.iter(|| filter.update(black_box(&Vector3::new(1e-3, -2e-3, 5e-4))))
    });
    // The naive baseline: per sample, the dense 33x33 F, Phi = I + F dt + (F dt)^2 / 2,
    // P = Phi P Phi^T + Q.
    group.bench_function("dense_phi_p_phi_t_per_sample", |b| {
        let filter = CalibrationFilter::new(earth, &tuning);
        let mut p: Covariance = filter.p;
        b.iter(|| {
            let mut f_full = SMatrix::<f64, STATE_COUNT, STATE_COUNT>::zeros();
            f_full.fixed_view_mut::<6, 6>(0, 0).copy_from(&filter.nav_dynamics(&(c_bn * f)));
            f_full.fixed_view_mut::<NAV_STATE_COUNT, ERROR_STATE_COUNT>(0, NAV_STATE_COUNT).copy_from(&sensor_coupling(&c_bn, &w, &f));
            let f_dt = f_full * 0.01;
            let phi = Covariance::identity() + f_dt + 0.5 * f_dt * f_dt;
            p = phi * p * phi.transpose();
            black_box(&p);
        })
    });
    group.finish();
}

fn full_calibration(c: &mut Criterion) {
    let config = swing_config();
    let raw: Vec<_> = config.simulator().unwrap().collect();
    let mut group = c.benchmark_group("calibration");
    group.sample_size(10).measurement_time(Duration::from_secs(30));
    let mut extended = config.clone();
    extended.filter.model = sinscal::config::ModelName::Extended;
    for (name, config) in [("swing_3_passes_in_process", &config), ("swing_3_passes_in_process_extended_model", &extended)] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let calibration = sinscal_pipeline::host::in_process::calibrate(&raw, Calibration::from_config(config).unwrap()).unwrap();
                black_box(calibration.estimate())
            })
        });
    }
    group.bench_function("simulate_paper_scheme", |b| b.iter(|| black_box(config.simulator().unwrap().count())));
    group.finish();
}

criterion_group!(benches, stages, full_calibration);
criterion_main!(benches);
