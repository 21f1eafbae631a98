//! The pure calibration pipeline end to end, without a bus: synthetic spools with a
//! hidden truth (zero offset, radius, winding, tendon stiffness), a winding sweep read as
//! present current, taut detection, poses with predicted length changes, the fit, the
//! guards, saving per tendon, resolving spool maps from the file, and the plot. The
//! procedure on the bus makes the same calls in the same order.

use std::path::PathBuf;
use std::time::{Duration, UNIX_EPOCH};
use tendon::calib::file::{self, upsert_tendon};
use tendon::calib::fit::{detect_taut, fit_radius_with_zero, fit_spool, taut_tick, Guards};
use tendon::calib::svg::plot_svg;
use tendon::calib::{CalibPoint, SaveOptions, ServoInfo, TendonCalib};
use tendon::spool::{LengthLimits, NominalSpool, SpoolMap, SpoolSource, Winding, RAD_PER_TICK};

// Fixed-seed Gaussian noise.
use tendon::sim::faults::SplitMix64 as Noise;

/// What the test knows and the pipeline does not.
#[derive(Clone, Copy)]
struct Truth {
    zero_ticks: i32,
    radius_mm: f64,
    direction: Winding,
    /// Present current per mm of tendon stretch past taut.
    ma_per_mm: f64,
    snapped: bool,
}

impl Truth {
    fn current_ma(&self, ticks: i32, noise: &mut Noise) -> f64 {
        let wound_mm =
            self.direction.sign() * f64::from(ticks - self.zero_ticks) * self.radius_mm * RAD_PER_TICK;
        let stretch_mm = if self.snapped { 0.0 } else { wound_mm.max(0.0) };
        // The current's sign follows the winding; magnitude is what detection uses.
        self.direction.sign() * (12.0 + self.ma_per_mm * stretch_mm + noise.gaussian(2.0))
    }

    /// Where the spool settles, held taut, when the pose changes the path by `dl_mm`.
    fn ticks_at(&self, dl_mm: f64, noise: &mut Noise) -> i32 {
        let ticks =
            f64::from(self.zero_ticks) - dl_mm / (self.direction.sign() * self.radius_mm * RAD_PER_TICK);
        (ticks + noise.gaussian(3.0)).round() as i32
    }
}

/// One tendon through the procedure; `Err` is a guard's reason.
fn calibrate(
    truth: &Truth,
    nominal: NominalSpool,
    noise: &mut Noise,
) -> Result<(i32, Vec<CalibPoint>, f64), String> {
    let guards = Guards::default();
    // Start well slack of the (unknown) taut point, wind in the nominal direction.
    let start = truth.zero_ticks - (nominal.direction.sign() * 1500.0) as i32;
    let step = (nominal.direction.sign() * 4.0) as i32;
    let (mut ticks, mut currents) = (Vec::new(), Vec::new());
    let mut t = start;
    let onset = loop {
        ticks.push(t);
        currents.push(truth.current_ma(t, noise));
        if let Some(onset) = detect_taut(&currents, 45.0, 3) {
            // Keep winding a little so the rise is well sampled.
            if ticks.len() > onset.confirmed_index + 30 {
                break onset;
            }
        }
        guards.check_taut_search(i64::from(t - start), false).map_err(|e| e.to_string())?;
        t += step;
    };
    let zero_exact = taut_tick(&ticks, &currents, onset).ok_or("no taut knee")?;
    let zero = zero_exact.round() as i32;

    // Poses the hand file names, with the model's predicted path change at each.
    let mut points = vec![CalibPoint { ticks: zero, length_change_mm: 0.0 }];
    for dl in [-4.0, -9.0, -15.0, -21.0, -27.0] {
        points.push(CalibPoint { ticks: truth.ticks_at(dl, noise), length_change_mm: dl });
    }
    guards
        .check_spool_moved(1000, points[0].ticks, points[points.len() - 1].ticks)
        .map_err(|e| e.to_string())?;
    guards.check_limit_span(points[0].ticks, points[points.len() - 1].ticks).map_err(|e| e.to_string())?;
    Ok((zero, points, zero_exact))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tendon-pipeline-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn calibration_recovers_hidden_spools_and_reports_a_snapped_tendon() {
    for seed in [11u64, 23, 97] {
        let mut noise = Noise::new(seed);
        let truths: Vec<Truth> = (0..4)
            .map(|i| Truth {
                zero_ticks: (noise.next_open_f64() * 200_000.0 - 100_000.0) as i32,
                radius_mm: 4.0 + 4.0 * noise.next_open_f64(),
                direction: if i % 2 == 0 { Winding::Positive } else { Winding::Negative },
                ma_per_mm: 40.0 + 40.0 * noise.next_open_f64(),
                snapped: i == 2,
            })
            .collect();
        let names = ["fdp", "edc", "radial_interosseous", "ulnar_interosseous"];
        let dir = scratch(&seed.to_string());
        let path = dir.join("test-finger.ron");

        for (i, truth) in truths.iter().enumerate() {
            // The hand file's nominal radius is off by a few percent; direction is right.
            let nominal = NominalSpool { radius_mm: truth.radius_mm * 1.04, direction: truth.direction };
            let servo = ServoInfo { servo_id: i as u8 + 1, model_number: 1220, firmware_version: 52 };
            let now = UNIX_EPOCH + Duration::from_secs(1_797_000_000 + i as u64);
            let record = match calibrate(truth, nominal, &mut noise) {
                Ok((zero, points, _)) => {
                    let fit = fit_radius_with_zero(&points, zero).unwrap();
                    let free = fit_spool(&points).unwrap();
                    assert!(
                        (free.radius_mm / truth.radius_mm - 1.0).abs() < 0.01,
                        "seed {seed} {}",
                        names[i]
                    );
                    TendonCalib::calibrated(names[i], servo, &fit, points)
                }
                Err(reason) => TendonCalib::failed(names[i], servo, reason, vec![]),
            };
            // Saved after each tendon.
            upsert_tendon(&path, "test-finger", record, now, SaveOptions::default()).unwrap();
        }

        let saved = file::load(&path).unwrap();
        assert_eq!(saved.tendons.len(), 4);
        for (truth, name) in truths.iter().zip(names) {
            let t = saved.tendon(name).unwrap();
            if truth.snapped {
                assert!(t.measured().is_none(), "seed {seed}: {name} should have failed");
                let reason = format!("{:?}", t.status);
                assert!(reason.contains("never taut"), "seed {seed}: {reason}");
                continue;
            }
            let m = t.measured().unwrap_or_else(|| panic!("seed {seed}: {name} failed: {:?}", t.status));
            let zero_err_mm =
                f64::from(m.zero_offset_ticks - truth.zero_ticks).abs() * truth.radius_mm * RAD_PER_TICK;
            assert!(zero_err_mm < 0.2, "seed {seed} {name}: zero off by {zero_err_mm:.3} mm");
            let radius_err = (m.radius_mm / truth.radius_mm - 1.0).abs();
            assert!(radius_err < 0.01, "seed {seed} {name}: radius off by {:.2} %", radius_err * 100.0);
            assert_eq!(m.direction, truth.direction);

            // Measured values win; lengths then map to the true spool positions.
            let nominal = NominalSpool { radius_mm: truth.radius_mm * 1.04, direction: truth.direction };
            let resolved = SpoolMap::resolve(nominal, Some(m), 120.0).unwrap();
            assert_eq!(resolved.source, SpoolSource::Measured);
            let limits = LengthLimits::new(80.0, 130.0).unwrap();
            let ticks = resolved.map.ticks_for_length(name, 100.0, limits).unwrap();
            let true_length = 120.0
                - truth.direction.sign()
                    * truth.radius_mm
                    * RAD_PER_TICK
                    * f64::from(ticks - truth.zero_ticks);
            assert!(
                (true_length - 100.0).abs() < 0.5,
                "seed {seed} {name}: 100 mm commanded, {true_length:.3} mm real"
            );
        }

        let svg = plot_svg(&saved);
        assert_eq!(svg.matches("<polyline").count(), 3, "one per tendon with points");
        assert!(svg.contains("never taut"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
