//! Solve a pose of the five-finger robot hand, with no bus: the tendon lengths and moment
//! arms of a pose given in degrees, the pose back from those lengths (the simultaneous
//! solve), one tendon pulled alone (the paper's puppet mode), and the index fingertip moved
//! by fingertip IK.
//!
//!     cargo run --example solve_pose

use tendon::hand::Hand;
use tendon::solve::{self, Equilibrium, Forward, PretensionedLengths, ReachTarget, SimultaneousOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let hand = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/robot-hand.ron"))?;

    // A pose by joint name, in degrees (checked against the joint limits); every other
    // joint stays at rest.
    let pose = hand.pose_from_degrees(&[("index.mcp_flex", 45.0), ("index.pip", 60.0)])?;

    // Forward: every tendon's path length and its moment arm about every joint.
    let mut forward = Forward::new(&hand);
    solve::forward(&hand, &pose, &mut forward)?;
    let flex = hand.joint_index("index.mcp_flex").ok_or("no index.mcp_flex")?;
    for (t, tendon) in hand.tendons.iter().enumerate().filter(|(_, t)| t.name.ends_with("_index")) {
        println!(
            "{:<16} {:7.2} mm   moment arm about index.mcp_flex {:6.2} mm",
            tendon.name,
            forward.lengths_mm[t],
            forward.moment_arms.get(t, flex)
        );
    }

    // Inverse: the commanded lengths of that pose (with pretension) back to joint angles.
    let mut lengths = PretensionedLengths::new(&hand);
    solve::lengths_for_pose(&hand, &pose, 5.0, &mut lengths)?;
    let mut equilibrium = Equilibrium::new(&hand);
    solve::solve_lengths(&hand, &lengths.lengths_mm, &SimultaneousOptions::default(), &mut equilibrium)?;
    let worst_deg = equilibrium
        .joints_rad
        .iter()
        .zip(&pose)
        .map(|(solved, wanted)| (solved - wanted).abs().to_degrees())
        .fold(0.0, f64::max);
    println!("simultaneous solve: every joint within {worst_deg:.3} deg of the pose");

    // Puppet mode on the paper's human hand: the index FDP pulled 20 mm in from rest flexes
    // the joints it crosses in the hand file's order, each to its limit.
    let human = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/human.ron"))?;
    let fdp = human.tendon_index("fdp_index").ok_or("no fdp_index")?;
    let rest = human.rest_pose();
    let mut rest_lengths = vec![0.0; human.tendon_count()];
    solve::tendon_lengths(&human, &rest, &mut rest_lengths)?;
    let mut pulled = rest.clone();
    let puppet = solve::puppet(&human, fdp, rest_lengths[fdp] - 20.0, &rest, &mut pulled)?;
    let moved: Vec<String> = human
        .joints
        .iter()
        .zip(pulled.iter().zip(&rest))
        .filter(|(_, (p, r))| (*p - *r).abs() > 1e-9)
        .map(|(j, (p, _))| format!("{} {:.1} deg", j.name, p.to_degrees()))
        .collect();
    let at_limit: Vec<&str> = puppet.at_limit.iter().map(|&j| human.joints[j].name.as_str()).collect();
    let at_limit = if at_limit.is_empty() { "none".to_string() } else { at_limit.join(", ") };
    println!("fdp_index 20 mm in: {} (at their limit: {at_limit})", moved.join(", "));

    // Fingertip IK: move the index fingertip to where the pose above puts it.
    let index = hand.chain_index("index").ok_or("no index finger")?;
    let target = ReachTarget::position(solve::fingertip(&hand, index, &pose)?);
    let mut q = hand.rest_pose();
    let reached = solve::reach(&hand, index, &target, &mut q)?;
    println!(
        "fingertip IK: {:.3} mm from the target after {} iterations",
        reached.position_error_mm, reached.iterations
    );
    Ok(())
}
