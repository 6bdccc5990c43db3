//! Reading recordings: a 600,000-row CSV (increments and rates) and the same data in the
//! binary format. `cargo bench --bench recording` (figures in BENCHMARKS.md).

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use sinscal::config::Config;
use sinscal::recording::{read_binary, read_csv, write_binary, write_csv, CsvForm, ReadOptions, Recording, RecordingMetadata};

const ROWS: usize = 600_000;

fn recording() -> Recording {
    let config = Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/realistic.toml")).unwrap();
    Recording { metadata: RecordingMetadata::for_config(&config, "bench".into()), samples: config.simulator().unwrap().take(ROWS).collect() }
}

fn reading(c: &mut Criterion) {
    let recording = recording();
    let dir = std::env::temp_dir().join(format!("sinscal-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (increments, rates, binary) = (dir.join("increments.csv"), dir.join("rates.csv"), dir.join("data.bin"));
    write_csv(&increments, &recording, CsvForm::Increments).unwrap();
    write_csv(&rates, &recording, CsvForm::Rates).unwrap();
    write_binary(&binary, &recording).unwrap();
    let options = ReadOptions::default();
    let mut group = c.benchmark_group("read_600k_rows");
    group.sample_size(10).measurement_time(Duration::from_secs(10));
    group.bench_function("csv_increments", |b| b.iter(|| black_box(read_csv(&increments, &options).unwrap().samples.len())));
    group.bench_function("csv_rates", |b| b.iter(|| black_box(read_csv(&rates, &options).unwrap().samples.len())));
    group.bench_function("binary", |b| b.iter(|| black_box(read_binary(&binary).unwrap().samples.len())));
    group.finish();
    let _ = std::fs::remove_dir_all(dir);
}

criterion_group!(benches, reading);
criterion_main!(benches);
