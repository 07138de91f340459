//! Data-side throughput: ILC text parsing (MB/s), gravity + features + windows (samples/s),
//! and generating a synthetic preset. Run: `cargo bench --bench pipeline`.
use std::path::{Path, PathBuf};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use magloc::magcore::io::{ReadOptions, ilc};
use magloc::magcore::pipeline::Pipeline;
use magloc::magcore::rotation::RotationSpec;
use magloc::magcore::synth::{self, Preset};
use magloc::magcore::window::WindowConfig;

fn ilc_floor() -> Option<PathBuf> {
    let p =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/ilc20/site1/B1/path_data_files");
    p.is_dir().then_some(p)
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("pipeline");
    g.sample_size(10);

    // ILC parsing: every trace file of one floor, already in memory, one thread.
    if let Some(dir) = ilc_floor() {
        let files: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(&dir)
            .expect("floor folder")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "txt"))
            .map(|p| {
                let b = std::fs::read(&p).expect("trace file");
                (p, b)
            })
            .collect();
        let bytes: u64 = files.iter().map(|f| f.1.len() as u64).sum();
        let opts = ReadOptions::default();
        g.throughput(Throughput::Bytes(bytes));
        g.bench_function("ilc_parse_site1_b1", |b| {
            b.iter(|| {
                for (p, bytes) in &files {
                    ilc::parse_bytes(bytes, p, &opts).expect("real trace parses");
                }
            })
        });
    } else {
        eprintln!("note: ../shared/data/ilc20 is absent; skipping the ILC parsing bench");
    }

    // Features + windows: a simulated building's traces, gravity precomputed (as training
    // does once per trace), then inv features and the window list, no rotation and random.
    let data = synth::generate(&Preset::SimCsl.config(), Preset::SimCsl.default_seed())
        .expect("preset generates");
    let pipeline = Pipeline::default();
    let prepared: Vec<_> = data
        .traces
        .iter()
        .map(|t| pipeline.prepare(t).expect("prepare"))
        .collect();
    let samples: u64 = prepared.iter().map(|p| p.len() as u64).sum();
    g.throughput(Throughput::Elements(samples));
    g.bench_function("features_windows_inv", |b| {
        b.iter(|| {
            let set = pipeline
                .sequences(&prepared, &RotationSpec::None, 0)
                .expect("features");
            set.windows(WindowConfig::default(), None).len()
        })
    });
    let random: RotationSpec = "random:10".parse().expect("spec");
    g.bench_function("features_windows_inv_random10", |b| {
        b.iter(|| {
            let set = pipeline.sequences(&prepared, &random, 0).expect("features");
            set.windows(WindowConfig::default(), None).len()
        })
    });
    g.bench_function("gravity_prepare_zero_phase", |b| {
        b.iter(|| {
            data.traces
                .iter()
                .map(|t| pipeline.prepare(t).expect("prepare").len())
                .sum::<usize>()
        })
    });

    // The whole sim-csl preset (about 30 minutes of walks).
    g.throughput(Throughput::Elements(1));
    g.bench_function("synth_generate_sim_csl", |b| {
        b.iter(|| {
            synth::generate(&Preset::SimCsl.config(), Preset::SimCsl.default_seed())
                .expect("preset")
                .traces
                .len()
        })
    });
    g.finish();
}

criterion_group!(pipeline, benches);
criterion_main!(pipeline);
