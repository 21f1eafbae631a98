//! Simulator speed: servo packets answered per second in-process (a Read of Present
//! Position round-tripped through the SimBus transport, and a Fast Sync Read of 16
//! servos), and physics steps per second for the 16-servo robot hand.

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use tendon::bus::Transport;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::packet;
use tendon::sim::{Scenario, SimBus, VirtualServo};

fn robot_hand() -> SimBus {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sim/robot-hand.ron");
    Scenario::load(&path).expect("robot-hand scenario").build_bus().expect("bus")
}

/// Writes `request`, reads until `reply_len` bytes are in.
fn round_trip(bus: &mut SimBus, request: &[u8], reply_len: usize, buf: &mut [u8]) -> usize {
    bus.write_all(request).expect("write");
    let deadline = bus.now() + Duration::from_millis(10);
    let mut got = 0;
    while got < reply_len {
        let n = bus.read(&mut buf[got..], deadline).expect("read");
        if n == 0 {
            break;
        }
        got += n;
    }
    got
}

fn answered_packets(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim");
    group.throughput(Throughput::Elements(1));

    let mut bus = SimBus::new(4_000_000);
    let mut servo = VirtualServo::new(Model::Xc330T288, 1);
    servo.configure("baud_rate", 6).expect("baud");
    servo.configure("return_delay_time", 0).expect("delay");
    bus.add_servo(servo).expect("servo");
    let mut read = Vec::new();
    packet::encode_instruction(1, 0x02, &[132, 0, 4, 0], &mut read);
    let mut buf = [0u8; 512];
    assert_eq!(round_trip(&mut bus, &read, 15, &mut buf), 15);
    group.bench_function("read_present_position_round_trip", |b| {
        b.iter(|| black_box(round_trip(&mut bus, black_box(&read), 15, &mut buf)))
    });

    let mut hand = robot_hand();
    let mut fast = Vec::new();
    let mut params = vec![126, 0, 10, 0];
    params.extend(1..=16u8);
    packet::encode_instruction(0xFE, 0x8A, &params, &mut fast);
    let reply_len = 8 + 16 * (10 + 4);
    assert_eq!(round_trip(&mut hand, &fast, reply_len, &mut buf), reply_len);
    group.throughput(Throughput::Elements(16));
    group.bench_function("fast_sync_read_16_servos_10_bytes", |b| {
        b.iter(|| black_box(round_trip(&mut hand, black_box(&fast), reply_len, &mut buf)))
    });
    group.finish();
}

fn physics(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim_physics");
    group.throughput(Throughput::Elements(1));
    let mut hand = robot_hand();
    for id in 1..=16 {
        let servo = hand.servo_mut(id).expect("servo");
        servo.configure("torque_enable", 1).expect("torque");
    }
    group.bench_function("robot_hand_16_servos_step", |b| b.iter(|| hand.step_physics()));
    group.finish();
}

criterion_group!(benches, answered_packets, physics);
criterion_main!(benches);
