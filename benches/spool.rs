//! The spool mapping as the control loop uses it every cycle: 20 tendon lengths to goal
//! ticks (with the length-limit and range checks), and 20 present positions back to
//! available string lengths.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use tendon::spool::{LengthLimits, SpoolMap, Winding};

fn spools() -> Vec<(String, SpoolMap, LengthLimits)> {
    (0..20)
        .map(|i| {
            let direction = if i % 2 == 0 { Winding::Positive } else { Winding::Negative };
            let map = SpoolMap::new(1000 * i - 7000, 5.0 + 0.1 * f64::from(i), direction, 150.0).unwrap();
            (format!("tendon_{i}"), map, LengthLimits::new(100.0, 200.0).unwrap())
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let spools = spools();
    let lengths: Vec<f64> = (0..20).map(|i| 140.0 + f64::from(i)).collect();
    let mut ticks = vec![0i32; 20];
    c.bench_function("spool: 20 lengths -> goal ticks", |b| {
        b.iter(|| {
            for ((name, map, limits), (&l, t)) in spools.iter().zip(lengths.iter().zip(ticks.iter_mut())) {
                *t = map.ticks_for_length(name, black_box(l), *limits).unwrap_or(0);
            }
            black_box(&ticks);
        })
    });
    let present: Vec<i32> = ticks.clone();
    let mut out = [0.0f64; 20];
    c.bench_function("spool: 20 present ticks -> lengths", |b| {
        b.iter(|| {
            for ((_, map, _), (&t, o)) in spools.iter().zip(present.iter().zip(out.iter_mut())) {
                *o = map.available_string_length_mm(black_box(t));
            }
            black_box(&out);
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
