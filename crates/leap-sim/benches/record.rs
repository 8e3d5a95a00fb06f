//! Speed of a recording: one hour of 100 Hz output (360,000 rows, about 1.3
//! million physics steps at 360 Hz) for one specimen on one thread, against the
//! issue's budget of 10 s. Also the simulator's own share per physics step
//! (trajectory, sensor noise, resampling) without the physics.

use criterion::{criterion_group, criterion_main, Criterion};
use leap_data::{DataError, Row, RowSink};
use leap_hsa::lattice::Params;
use leap_hsa::{DamageState, Handedness, HsaModel, HsaSpec, Specimen};
use leap_sim::record::{hand_pose, trajectory_for};
use leap_sim::{record_on_model, NoProgress, RecordSpec, Resampler, SensorConfig, SensorState};
use std::hint::black_box;
use std::time::Duration;

/// Counts rows and keeps a checksum so nothing is optimised away.
struct CountSink(u64, f64);
impl RowSink for CountSink {
    fn push(&mut self, row: &Row) -> Result<(), DataError> {
        self.0 += 1;
        self.1 += row.wrench[2];
        Ok(())
    }
    fn finish(self: Box<Self>) -> Result<(), DataError> {
        Ok(())
    }
}

fn spec() -> HsaSpec {
    HsaSpec {
        specimen: Specimen::Seeded(7),
        damage: DamageState::parse("VC A1").unwrap(),
        repairs: vec![],
        handedness: Handedness::CounterClockwise,
    }
}

fn bench_record(c: &mut Criterion) {
    let hsa = spec();
    let model = HsaModel::build(&hsa).unwrap();
    let mut g = c.benchmark_group("record");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(60));
    g.warm_up_time(Duration::from_secs(1));
    g.bench_function("one_hour_100hz_one_specimen", |b| {
        let s = RecordSpec::new(hsa.clone(), "bench", 3600.0, 1);
        b.iter(|| {
            let mut sink = CountSink(0, 0.0);
            let st = record_on_model(&s, &model, &mut sink, &NoProgress).unwrap();
            assert_eq!(sink.0, 360_000);
            black_box((st.physics_steps, sink.1))
        })
    });
    // build_with: `build` returns a kept model for a spec it has built before
    g.bench_function("build_model", |b| {
        b.iter(|| black_box(HsaModel::build_with(&hsa, &Params::default()).unwrap()))
    });
    g.finish();

    // The simulator's own parts, per 360 Hz step, for one minute of data.
    let mut g = c.benchmark_group("per_step_one_minute");
    g.sample_size(20);
    let s = RecordSpec::new(hsa.clone(), "bench", 60.0, 1);
    let n = 60 * 360;
    g.bench_function("trajectory_and_pose", |b| {
        b.iter(|| {
            let mut traj = trajectory_for(&s, &model, 1.0).unwrap();
            let mut acc = 0.0;
            for i in 0..n {
                let q = traj.coords_at(i as f64 / 360.0);
                acc += hand_pose(&model, &q, 0.0, 1.0).translation.vector.z;
            }
            black_box(acc)
        })
    });
    g.bench_function("sensors", |b| {
        let p = model.rest_pose(0.0, 0.0);
        b.iter(|| {
            let mut st = SensorState::new(&SensorConfig::default(), 1.0 / 360.0, 3);
            let mut acc = 0.0;
            for _ in 0..n {
                acc += st.measure_pose(&p).translation.vector.z;
                acc += st.measure_wrench(&[0.1, 0.2, 0.3, 0.0, 0.0, 0.01])[2];
            }
            black_box(acc)
        })
    });
    g.bench_function("resample_13_channels", |b| {
        b.iter(|| {
            let mut r = Resampler::new(13, 360.0, 100.0);
            let mut acc = 0.0;
            let x = [0.5; 13];
            for _ in 0..n {
                r.push(&x, |_, v| acc += v[2]);
            }
            black_box(acc)
        })
    });
    g.bench_function("physics_step_only", |b| {
        let p = model.rest_pose(0.3, 0.0);
        b.iter(|| {
            let mut st = model.new_state();
            let mut acc = 0.0;
            for _ in 0..n {
                acc += model.step(&mut st, &p, 0.0, 1.0 / 360.0)[2];
            }
            black_box(acc)
        })
    });
    g.finish();
}

criterion_group!(benches, bench_record);
criterion_main!(benches);
