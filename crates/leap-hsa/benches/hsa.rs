//! Speed of the HSA twin: building a model (lattice rebuilt and condensed at
//! every twist of the grid) and one sample (quasi-static and viscoelastic).
//! Target: a sample in <= 3 us so 1 h at 360 Hz (1.3 M samples) takes <= 10 s.

use criterion::{criterion_group, criterion_main, Criterion};
use leap_hsa::lattice::Params;
use leap_hsa::{DamageState, HsaModel, HsaSpec, Specimen};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use std::hint::black_box;

fn spec() -> HsaSpec {
    let mut s = HsaSpec::intact(Specimen::Seeded(1));
    s.damage = DamageState::parse("VC A1, HC B3").unwrap();
    s
}

fn bench(c: &mut Criterion) {
    let s = spec();
    // build_with: `build` returns a kept model for a spec it has built
    // before, and a benchmark builds the same spec every iteration
    c.bench_function("build (16 twist grid points)", |b| {
        b.iter(|| HsaModel::build_with(black_box(&s), &Params::default()).unwrap())
    });
    let m = HsaModel::build(&s).unwrap();
    let poses: Vec<Isometry3<f64>> = (0..360)
        .map(|i| {
            let t = i as f64 / 360.0 * std::f64::consts::TAU;
            Isometry3::from_parts(
                Translation3::new(
                    0.004 * t.sin(),
                    0.003 * (2.0 * t).cos(),
                    0.068 + 0.003 * t.sin(),
                ),
                UnitQuaternion::from_euler_angles(0.08 * t.cos(), 0.05 * t.sin(), 1.2 * t.sin()),
            )
        })
        .collect();
    c.bench_function("wrench_quasi_static", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % poses.len();
            m.wrench_quasi_static(black_box(&poses[i]), 0.0)
        })
    });
    c.bench_function("step (viscoelastic)", |b| {
        let mut st = m.new_state();
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % poses.len();
            m.step(&mut st, black_box(&poses[i]), 0.0, 1.0 / 360.0)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
