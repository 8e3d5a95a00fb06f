//! Damage events during one recording: the damage column switches at the event time,
//! the recording before the event is the recording of the intact HSA (motion, memory
//! and sensors carry on, nothing restarts), and the lattice after the event loads the
//! hand differently.

use leap_data::{MemorySink, RowSink};
use leap_hsa::{HsaSpec, Specimen};
use leap_sim::{
    record_segment, record_with_events, DamageSchedule, NoProgress, RecordSpec, BURN_RAMP_S,
};

fn record_events(spec: &RecordSpec, schedule: &str) -> Vec<leap_data::Segment> {
    let schedule = DamageSchedule::parse(schedule).unwrap();
    let mut sink = MemorySink::new();
    record_with_events(spec, &schedule, &mut sink, &NoProgress).unwrap();
    let segs = sink.take_segments();
    Box::new(sink).finish().unwrap();
    segs
}

#[test]
fn a_cut_switches_the_damage_column_and_carries_the_recording_on() {
    let spec = RecordSpec::new(HsaSpec::intact(Specimen::Seeded(7)), "ev", 8.0, 11);
    let segs = record_events(&spec, "4s: cut VC A1");
    assert_eq!(segs.len(), 2, "one segment per damage state");
    assert_eq!(segs[0].damage, "");
    assert_eq!(segs[1].damage, "VC A1");
    assert_eq!(
        segs[1].t_s[0], 4.0,
        "the damage column switches at the event time"
    );
    assert_eq!(segs[0].len() + segs[1].len(), 800);
    // Before the event (minus the filter's reach) the rows are those of the intact HSA.
    let intact = record_segment(&spec).unwrap();
    let before = (0..segs[0].len())
        .filter(|&k| segs[0].t_s[k] < 3.8)
        .collect::<Vec<_>>();
    for &k in &before {
        assert_eq!(segs[0].poses[k], intact.poses[k]);
        for c in 0..6 {
            assert!(
                (segs[0].wrenches[k][c] - intact.wrenches[k][c]).abs() < 1e-12,
                "row {k} differs before the event"
            );
        }
    }
    // The same hand motion after the event, but the cut lattice pushes back
    // differently; the top's turn in the compliant hand settles against the new
    // lattice's axial torque, so only the hand's position is the intact run's.
    let off = segs[0].len();
    let mut diff = 0.0f64;
    for k in 0..segs[1].len() {
        assert_eq!(
            segs[1].poses[k].translation,
            intact.poses[off + k].translation
        );
        diff = diff.max((segs[1].wrenches[k][5] - intact.wrenches[off + k][5]).abs());
    }
    assert!(diff > 1e-3, "a vertical cut barely changed Tz: {diff} N m");
}

#[test]
fn a_burn_ramps_in_and_a_repair_restores_the_label() {
    let spec = RecordSpec::new(HsaSpec::intact(Specimen::Seeded(2)), "ev2", 10.0, 3);
    let segs = record_events(&spec, "2s: cut VC B1; 4s: burn B C2; 8s: repair VC B1");
    let labels: Vec<&str> = segs.iter().map(|s| s.damage.as_str()).collect();
    assert_eq!(labels, ["", "VC B1", "VC B1, B C2", "B C2"]);
    assert_eq!(segs[3].t_s[0], 8.0);
}

#[test]
fn a_burn_takes_effect_gradually_over_its_ramp() {
    // The same HSA, hand and sensors with and without a burn at 4 s: the
    // difference the burn makes, relative to the load, grows over BURN_RAMP_S
    // (a linear blend of the two lattices' wrenches) and then stays.
    let spec = RecordSpec::new(HsaSpec::intact(Specimen::Seeded(2)), "ev3", 10.0, 3);
    let rows = |schedule: &str| {
        let segs = record_events(&spec, schedule);
        let mut t = Vec::new();
        let mut fz = Vec::new();
        for s in &segs {
            t.extend_from_slice(&s.t_s);
            fz.extend(s.wrenches.iter().map(|w| w[2]));
        }
        (t, fz)
    };
    let (t, cut) = rows("2s: cut VC B1");
    let (_, burned) = rows("2s: cut VC B1; 4s: burn B C2");
    let r = BURN_RAMP_S;
    assert!(
        4.0 + r + 0.5 < 9.0,
        "the ramp ({r} s) must end inside the recording"
    );
    // RMS of the difference over the RMS of the load, in a time bin
    let rel = |t0: f64, t1: f64| {
        let (mut d, mut l) = (0.0, 0.0);
        for k in 0..t.len() {
            if t[k] >= t0 && t[k] < t1 {
                d += (burned[k] - cut[k]).powi(2);
                l += cut[k].powi(2);
            }
        }
        (d / l).sqrt()
    };
    let (before, start, middle, full) = (
        rel(2.5, 3.8),
        rel(4.0, 4.0 + r / 6.0),
        rel(4.0 + r / 3.0, 4.0 + 2.0 * r / 3.0),
        rel(4.0 + r + 0.5, 10.0),
    );
    eprintln!("burn: before {before}, first sixth {start}, middle third {middle}, after {full}");
    assert!(before < 1e-9, "the burn acted before its time: {before}");
    assert!(full > 0.01, "the burn barely changed Fz: {full}");
    // linear blend: about 1/12 of the effect in the ramp's first sixth, 1/2 in
    // its middle third (generous bounds: the load's shape differs per bin)
    assert!(start < 0.35 * full, "{start} at the start against {full}");
    assert!(
        middle > 0.2 * full && middle < 0.8 * full,
        "{middle} against {full}"
    );
}
