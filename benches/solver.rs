//! Solver benchmarks on `hands/robot-hand.ron` (20 tendons, 5 chains): the forward solve
//! (every length and the moment-arm matrix), the simultaneous inverse (spring equilibrium,
//! from the rest pose and warm-started from the answer as the control loop does) and
//! fingertip IK for one finger. Buffers are made once; the solves do not allocate.
//! Then the muscle-loss report the console computes on a click (held ranges, poses, the
//! qwerty keys), which allocates and takes a fraction of a second.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use tendon::control::keyboard::KeyboardLayout;
use tendon::control::loss;
use tendon::hand::Hand;
use tendon::solve::{self, Equilibrium, Forward, PretensionedLengths, ReachTarget, SimultaneousOptions};

fn robot_hand() -> Hand {
    Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/robot-hand.ron")).expect("robot-hand.ron loads")
}

fn benches(c: &mut Criterion) {
    let hand = robot_hand();
    let pose = hand.pose("pinch").expect("pinch pose").to_vec();

    let mut forward = Forward::new(&hand);
    c.bench_function("forward: lengths + moment arms (robot hand)", |b| {
        b.iter(|| solve::forward(&hand, black_box(&pose), &mut forward).expect("forward"))
    });

    let human = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/human.ron")).expect("human.ron loads");
    let human_pose = human.pose("pinch").expect("pinch pose").to_vec();
    let mut human_forward = Forward::new(&human);
    c.bench_function("forward: lengths + moment arms (human hand, 30 path tendons)", |b| {
        b.iter(|| solve::forward(&human, black_box(&human_pose), &mut human_forward).expect("forward"))
    });

    let mut cmd = PretensionedLengths::new(&hand);
    solve::lengths_for_pose(&hand, &pose, 5.0, &mut cmd).expect("pretensioned lengths");
    let options = SimultaneousOptions::default();
    let rest = hand.rest_pose();
    let mut eq = Equilibrium::new(&hand);
    c.bench_function("simultaneous inverse, spring, from rest (robot hand)", |b| {
        b.iter(|| {
            eq.joints_rad.copy_from_slice(&rest);
            solve::solve_lengths(&hand, black_box(&cmd.lengths_mm), &options, &mut eq).expect("solve")
        })
    });
    c.bench_function("simultaneous inverse, spring, warm start (robot hand)", |b| {
        b.iter(|| solve::solve_lengths(&hand, black_box(&cmd.lengths_mm), &options, &mut eq).expect("solve"))
    });
    let exact = SimultaneousOptions { mode: solve::SimultaneousMode::Exact, ..options };
    let mut paths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &pose, &mut paths).expect("path lengths");
    c.bench_function("simultaneous inverse, exact, from rest (robot hand)", |b| {
        b.iter(|| {
            eq.joints_rad.copy_from_slice(&rest);
            solve::solve_lengths(&hand, black_box(&paths), &exact, &mut eq).expect("solve")
        })
    });

    let index = hand.chain_index("index").expect("index finger");
    let target = ReachTarget::position(solve::fingertip(&hand, index, &pose).expect("fingertip"));
    let mut q = rest.clone();
    c.bench_function("fingertip IK, index, from rest (robot hand)", |b| {
        b.iter(|| {
            q.copy_from_slice(&rest);
            solve::reach(&hand, index, black_box(&target), &mut q).expect("reach")
        })
    });
}

fn muscle_loss(c: &mut Criterion) {
    let hand = robot_hand();
    let layout = KeyboardLayout::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/keyboards/qwerty.ron"
    )))
    .expect("qwerty.ron loads");
    let mut group = c.benchmark_group("muscle loss (robot hand, qwerty)");
    group.sample_size(10);
    for without in [&["flex_index"][..], &["ext_thumb"], &["flex_index", "flex_middle"]] {
        group.bench_function(format!("without {}", without.join(",")), |b| {
            b.iter(|| loss::muscle_loss(&hand, Some(&layout), black_box(without)).expect("muscle loss"))
        });
    }
    group.finish();
}

criterion_group!(solver, benches, muscle_loss);
criterion_main!(solver);
