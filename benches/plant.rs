//! Tendon plant speed: plant steps per second for the robot hand (20 pulley-routed
//! tendons, five chains) and the path-routed one-finger rig, with the spools moving
//! (every step a fresh equilibrium) and held (warm start already converged); and whole
//! simulator physics steps (20 servos plus the plant) for the robot hand.

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use tendon::dynamixel::control_table::RAD_PER_PULSE;
use tendon::sim::bus::PHYSICS_STEP_NS;
use tendon::sim::{Plant, Scenario, SimBus, SpoolState, TendonPlant};

fn scenario(file: &str) -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("sim").join(file)).expect("scenario")
}

fn plant(file: &str) -> TendonPlant {
    TendonPlant::for_scenario(&scenario(file)).expect("plant").expect("a hand")
}

/// Spools of `plant` with each tendon wound `wound_mm(i)` past taut.
fn spools(plant: &TendonPlant, wound_mm: impl Fn(usize) -> f64) -> Vec<SpoolState> {
    plant
        .tendons()
        .iter()
        .enumerate()
        .map(|(i, t)| SpoolState {
            id: t.servo_id,
            angle_rad: t.taut_ticks() * RAD_PER_PULSE + t.direction() * wound_mm(i) / t.radius_mm,
            velocity_rad_s: 0.0,
        })
        .collect()
}

fn bench_plant(c: &mut Criterion, file: &str, name: &str) {
    let dt = PHYSICS_STEP_NS as f64 * 1e-9;
    let mut group = c.benchmark_group("plant");
    group.throughput(Throughput::Elements(1));

    // Moving: every tendon winds from 3 mm slack to 3 mm past taut and back at its own
    // phase, about 1 Hz: each taut half the time, antagonists pulling against each other.
    let mut moving = plant(file);
    let mut torques = vec![0.0; moving.tendons().len()];
    let mut k = 0u64;
    let mut state = spools(&moving, |_| 0.0);
    group.bench_function(format!("{name}_step_moving"), |b| {
        b.iter(|| {
            k += 1;
            let t = k as f64 * dt;
            for (i, (s, tendon)) in state.iter_mut().zip(moving.tendons()).enumerate() {
                let wound = 3.0 * (6.0 * t + i as f64).sin();
                s.angle_rad =
                    tendon.taut_ticks() * RAD_PER_PULSE + tendon.direction() * wound / tendon.radius_mm;
            }
            moving.step(dt, black_box(&state), &mut torques);
            black_box(torques[0])
        })
    });

    // Held: the flexors wound 4 mm, the rest 1 mm, after the finger has settled.
    let mut held = plant(file);
    let still = spools(&held, |i| if i % 4 == 0 { 4.0 } else { 1.0 });
    for _ in 0..2000 {
        held.step(dt, &still, &mut torques);
    }
    group.bench_function(format!("{name}_step_held"), |b| {
        b.iter(|| {
            held.step(dt, black_box(&still), &mut torques);
            black_box(torques[0])
        })
    });
    group.finish();
}

fn plants(c: &mut Criterion) {
    bench_plant(c, "robot-hand.ron", "robot_hand");
    bench_plant(c, "test-finger.ron", "test_finger");
}

fn bus_physics(c: &mut Criterion) {
    let mut group = c.benchmark_group("plant_bus");
    group.throughput(Throughput::Elements(1));
    let mut bus: SimBus = scenario("robot-hand.ron").build_bus().expect("bus");
    for id in 1..=20 {
        let servo = bus.servo_mut(id).expect("servo");
        servo.configure("goal_current", 100).expect("goal current");
        servo.configure("torque_enable", 1).expect("torque");
    }
    group.bench_function("robot_hand_20_servos_and_plant_step", |b| b.iter(|| bus.step_physics()));
    group.finish();
}

criterion_group!(benches, plants, bus_physics);
criterion_main!(benches);
