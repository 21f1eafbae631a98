//! Calibrate the one-finger test rig on the simulator, then move the finger to its `fist`
//! pose through the control loop, and compare the estimate with the plant's true joints.
//! Everything runs in-process on the simulator's virtual clock: nothing needs to be attached.
//!
//!     cargo run --example calibrate_and_move

use std::path::Path;

use tendon::calib::procedure::{calibrate, CalibrateOptions};
use tendon::control::run::{Controller, LoopOptions};
use tendon::dynamixel::{Client, Protocol};
use tendon::hand::Hand;
use tendon::sim::Scenario;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let hand = Hand::load(root.join("hands/test-finger.ron"))?;
    // The scenario hides the rig's true spool radii and zero offsets in its tendon plant.
    let scenario = Scenario::load(&root.join("sim/test-finger.ron"))?;
    let mut client = Client::new(scenario.build_bus()?, Protocol::V2);

    // Calibration: each tendon's zero offset and spool radius, measured on the bus.
    let run = calibrate(&mut client, &hand, &CalibrateOptions::default(), &mut |_| {})?;
    let mut measured = vec![None; hand.tendon_count()];
    for tendon in &run.tendons {
        let spool = tendon
            .calib
            .measured()
            .ok_or_else(|| format!("{}: {:?}", tendon.calib.tendon, tendon.calib.status))?;
        println!(
            "{:<20} zero {:>7} ticks, radius {:.3} mm",
            tendon.calib.tendon, spool.zero_offset_ticks, spool.radius_mm
        );
        measured[hand.tendon_index(&tendon.calib.tendon).ok_or("a tendon the hand has")?] = Some(spool);
    }
    println!("calibration ended with the servos {}", run.safe);

    // The move: the runner is lent the client and gives the hand back in its safe state.
    let fist = hand.named_pose("fist")?.to_vec();
    let mut controller = Controller::start(&mut client, &hand, &measured, LoopOptions::default())?;
    let (trajectory, _clamps) = controller.plan_move(&fist, 1.5)?;
    let report = controller.run(&trajectory, &mut |_| Ok(()))?;
    let safe = controller.finish();
    println!("{} cycles at {:.0} Hz; {safe}", report.cycles, report.timing.achieved_rate_hz.unwrap_or(0.0));

    // The estimate (from the spools) against the plant's truth, which only a simulator has.
    let truth = client.transport().tendon_plant().ok_or("a tendon plant")?.joint_angles_rad();
    for (j, joint) in hand.joints.iter().enumerate() {
        println!(
            "{:<16} target {:6.1} deg  estimate {:6.1} deg  true {:6.1} deg",
            joint.name,
            fist[j].to_degrees(),
            report.estimated_rad[j].to_degrees(),
            truth[j].to_degrees()
        );
    }
    Ok(())
}
