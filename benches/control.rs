//! The pure per-cycle cost of the control layer for the five-finger robot hand's size
//! (17 servos, 20 joints): trajectory sample, joint limits, fault check, log row.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use tendon::control::fault::{
    FaultMonitor, FaultPolicy, HardwareErrorStatus, ServoGuard, ServoReading, ServoStatus,
};
use tendon::control::log::{CycleLog, CycleView, LogColumns};
use tendon::control::safety::{AbductionConstraint, Coupling, JointLimiter, Limiter, NamedRange};
use tendon::control::trajectory::{JointSample, Trajectory};

const SERVOS: u8 = 17;
const JOINTS: usize = 20;

fn joint_limiter() -> JointLimiter {
    // Four fingers of (abduction, MCP, PIP, DIP) and a four-joint thumb.
    let ranges = (0..JOINTS).map(|j| NamedRange { name: format!("j{j}"), min: -0.3, max: 1.6 }).collect();
    let couplings = (0..4)
        .map(|f| Coupling { follower: 4 * f + 3, leader: 4 * f + 2, ratio: 0.7, offset_rad: 0.0 })
        .collect();
    let abduction =
        (0..4).map(|f| AbductionConstraint::linear(4 * f, 4 * f + 1, -0.3, 0.3, 1.5, 0.2)).collect();
    JointLimiter::new(ranges, couplings, abduction).unwrap()
}

fn readings(t: Duration) -> Vec<ServoReading> {
    (1..=SERVOS)
        .map(|id| ServoReading {
            id,
            status: Some(ServoStatus {
                read_at: t,
                hardware_error: HardwareErrorStatus(0),
                present_current_ma: 100.0,
                temperature_c: 40.0,
                tension_n: 3.0,
                slack: false,
                expected_taut: true,
                following_error_mm: Some(0.3),
            }),
        })
        .collect()
}

fn per_cycle(c: &mut Criterion) {
    let mut traj = Trajectory::new(vec![0.0; JOINTS]).unwrap();
    traj.move_to(vec![1.2; JOINTS], 2.0, "close").unwrap();
    let limiter = joint_limiter();
    let guards = (1..=SERVOS)
        .map(|id| ServoGuard { id, max_current_ma: 900.0, max_tension_n: 20.0, temperature_limit_c: 70.0 })
        .collect();
    let mut monitor = FaultMonitor::new(FaultPolicy::default(), guards).unwrap();
    let columns = LogColumns {
        joints: (0..JOINTS).map(|j| format!("j{j}")).collect(),
        servo_ids: (1..=SERVOS).collect(),
        tendons: (0..SERVOS).map(|t| format!("t{t}")).collect(),
    };
    let mut log = CycleLog::new(std::io::sink(), columns).unwrap();
    let mut sample = JointSample::default();
    let mut joints = vec![0.0; JOINTS];
    let ticks = vec![2048i32; usize::from(SERVOS)];
    let measured = vec![Some(2040i32); usize::from(SERVOS)];
    let current = vec![Some(101.5f64); usize::from(SERVOS)];
    let tension = vec![3.25f64; usize::from(SERVOS)];
    let mut k = 0u64;

    c.bench_function("control cycle (sample + limits + fault check + log row), 20 joints 17 servos", |b| {
        b.iter(|| {
            k += 1;
            let t = Duration::from_micros(1000 * (k % 2000));
            traj.sample_into(t.as_secs_f64(), &mut sample);
            joints.copy_from_slice(&sample.position_rad);
            let clamped = limiter.limit(&mut joints).unwrap();
            let decision = monitor.check(t, &readings(t)).unwrap();
            log.write(&CycleView {
                time_s: t.as_secs_f64(),
                trajectory_s: t.as_secs_f64(),
                sent: true,
                target_rad: &joints,
                commanded_ticks: &ticks,
                measured_ticks: &measured,
                current_ma: &current,
                estimated_rad: &joints,
                tension_n: &tension,
            })
            .unwrap();
            black_box((clamped, decision));
        })
    });
}

criterion_group!(benches, per_cycle);
criterion_main!(benches);
