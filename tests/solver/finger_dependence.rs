//! Finger dependence: a tendon that splits into slips to several fingers (one spool, a
//! whiffletree) and elastic links between strings. The coupled robot hand
//! (`hands/robot-hand-coupled.ron`: ring and little flexors on servo 9) and the human hand
//! (`hands/human.ron`: the common FDP belly of middle, ring and little, the EDC's four slips
//! and the juncturae between them).

use crate::support::hands::load;

use tendon::hand::Hand;
use tendon::solve::{
    self, lengths_for_pose, puppet, solve_lengths, Equilibrium, PretensionedLengths, SimultaneousMode,
    SimultaneousOptions,
};

fn joint(hand: &Hand, name: &str) -> usize {
    hand.joint_index(name).unwrap_or_else(|| panic!("no joint {name}"))
}

fn tendon(hand: &Hand, name: &str) -> usize {
    hand.tendon_index(name).unwrap_or_else(|| panic!("no tendon {name}"))
}

/// The sum of a finger's flexion angles (MCP, PIP, DIP), degrees.
fn flexion_deg(hand: &Hand, q: &[f64], finger: &str) -> f64 {
    ["mcp_flex", "pip", "dip"].iter().map(|j| q[joint(hand, &format!("{finger}.{j}"))].to_degrees()).sum()
}

#[test]
fn a_split_tendon_is_the_mean_of_its_slips_with_half_the_arms_in_each_finger() {
    let hand = load("robot-hand-coupled.ron");
    let t = tendon(&hand, "flex_ring_little");
    assert!(hand.tendons[t].splits());
    assert_eq!(hand.tendon_count(), 19, "servo 13 is not fitted");
    let ring = hand.chain_index("ring").unwrap();
    let little = hand.chain_index("little").unwrap();
    assert_eq!(hand.groups.len(), 1);
    assert_eq!(hand.groups[0].chains, vec![ring, little]);
    let mut q = hand.rest_pose();
    q[joint(&hand, "ring.mcp_flex")] = 30f64.to_radians();
    let mut f = solve::Forward::new(&hand);
    solve::forward(&hand, &q, &mut f).unwrap();
    // Ring path 250 - 8 * 30 deg, little path 250: the spool sees the mean.
    let expected = 250.0 - 0.5 * 8.0 * 30f64.to_radians();
    assert!((f.lengths_mm[t] - expected).abs() < 1e-9, "{} vs {expected}", f.lengths_mm[t]);
    assert!((f.moment_arms.get(t, joint(&hand, "ring.mcp_flex")) - 4.0).abs() < 1e-12);
    assert!((f.moment_arms.get(t, joint(&hand, "little.pip")) - 3.0).abs() < 1e-12);
    assert_eq!(f.moment_arms.get(t, joint(&hand, "middle.pip")), 0.0);
    let strings = solve::string_lengths(&hand, &q).unwrap();
    assert!((strings[t][0] - (250.0 - 8.0 * 30f64.to_radians())).abs() < 1e-9);
    assert!((strings[t][1] - 250.0).abs() < 1e-9);
}

#[test]
fn pulling_the_shared_spool_flexes_both_fingers_and_a_blocked_one_leaves_the_rest_to_the_other() {
    let hand = load("robot-hand-coupled.ron");
    let t = tendon(&hand, "flex_ring_little");
    let rest = hand.rest_pose();
    let mut out = rest.clone();
    // 10 mm of spool: each slip shortens 10 mm (the whiffletree's mean), each finger flexes.
    let r = puppet(&hand, t, 240.0, &rest, &mut out).unwrap();
    assert!(!r.slack && !r.fully_flexed);
    let strings = solve::string_lengths(&hand, &out).unwrap();
    assert!((strings[t][0] - 240.0).abs() < 1e-6 && (strings[t][1] - 240.0).abs() < 1e-6, "{:?}", strings[t]);
    assert!(flexion_deg(&hand, &out, "ring") > 10.0 && flexion_deg(&hand, &out, "little") > 10.0);
    // The ring finger already curled to its limits: the little finger takes all of it, its
    // path shortening twice the spool's pull.
    let mut curled = rest.clone();
    for (j, deg) in [("ring.mcp_flex", 95.0f64), ("ring.pip", 100.0), ("ring.dip", 80.0)] {
        curled[joint(&hand, j)] = deg.to_radians();
    }
    let before = solve::string_lengths(&hand, &curled).unwrap();
    let mut l = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &curled, &mut l).unwrap();
    let r = puppet(&hand, t, l[t] - 5.0, &curled, &mut out).unwrap();
    assert!(!r.fully_flexed, "{r:?}");
    let after = solve::string_lengths(&hand, &out).unwrap();
    assert!((after[t][0] - before[t][0]).abs() < 1e-9, "the ring is at its stops");
    assert!((before[t][1] - after[t][1] - 10.0).abs() < 1e-6, "little: {} -> {}", before[t][1], after[t][1]);
}

/// The spring equilibrium with every tendon at its rest path but the shared flexor, wound in
/// by `pull_mm` (the extensors held, the abductors' strings let out by 30 mm).
fn spring_pose(hand: &Hand, pull_mm: f64) -> Equilibrium {
    let t = tendon(hand, "flex_ring_little");
    let mut l = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, &hand.rest_pose(), &mut l).unwrap();
    for (i, td) in hand.tendons.iter().enumerate() {
        if td.name.starts_with("abd_") || td.name.starts_with("ext_") {
            l[i] += 30.0;
        }
    }
    l[t] -= pull_mm;
    let mut eq = Equilibrium::new(hand);
    solve_lengths(hand, &l, &SimultaneousOptions::default(), &mut eq).unwrap();
    eq
}

#[test]
fn the_spring_equilibrium_shares_the_spool_and_a_finger_at_its_stop_leaves_the_pull_to_the_other() {
    let hand = load("robot-hand-coupled.ron");
    let t = tendon(&hand, "flex_ring_little");
    let eq = spring_pose(&hand, 15.0);
    let (ring, little) =
        (flexion_deg(&hand, &eq.joints_rad, "ring"), flexion_deg(&hand, &eq.joints_rad, "little"));
    // Same radii and stiffnesses: both flex alike.
    assert!(ring > 20.0 && (ring - little).abs() < 0.5, "ring {ring} little {little}");
    assert!(eq.taut[t] && eq.tensions_n[t] > 0.0);
    // Torque balance in each finger with half the spool's tension: K q = (T / 2) r.
    let m = &hand.chains[hand.chain_index("ring").unwrap()].model;
    let k_mcp = m.joints[1].stiffness_nmm_per_rad;
    let q_mcp = eq.joints_rad[joint(&hand, "ring.mcp_flex")];
    assert!(
        (k_mcp * q_mcp - 0.5 * eq.tensions_n[t] * 8.0).abs() < 1e-3 * k_mcp,
        "{} vs {}",
        k_mcp * q_mcp,
        eq.tensions_n[t]
    );
    // Block the ring finger at 20 deg of MCP, 15 of PIP: the little finger goes on.
    let mut blocked = hand.clone();
    let ring_chain = blocked.chain_index("ring").unwrap();
    let rm = &mut blocked.chains[ring_chain].model;
    rm.joints[1].max_rad = 20f64.to_radians();
    rm.joints[2].max_rad = 15f64.to_radians();
    let eq_b = spring_pose(&blocked, 15.0);
    let (ring_b, little_b) =
        (flexion_deg(&blocked, &eq_b.joints_rad, "ring"), flexion_deg(&blocked, &eq_b.joints_rad, "little"));
    assert!(ring_b < 20.0 + 15.0 + 12.0 + 1e-6, "the ring stops: {ring_b}");
    assert!(little_b > little + 10.0, "the little finger takes the rest: {little_b} vs {little}");
}

#[test]
fn a_pose_of_the_coupled_pair_round_trips_through_pretensioned_lengths() {
    let hand = load("robot-hand-coupled.ron");
    let q = hand
        .pose_from_degrees(&[
            ("ring.mcp_flex", 30.0),
            ("ring.pip", 20.0),
            ("little.mcp_flex", 10.0),
            ("little.pip", 45.0),
            ("little.mcp_abd", -5.0),
        ])
        .unwrap();
    let mut pre = PretensionedLengths::new(&hand);
    lengths_for_pose(&hand, &q, 5.0, &mut pre).unwrap();
    let t = tendon(&hand, "flex_ring_little");
    assert!(pre.tensions_n[t] > 0.0);
    let mut eq = Equilibrium::new(&hand);
    solve_lengths(&hand, &pre.lengths_mm, &SimultaneousOptions::default(), &mut eq).unwrap();
    for (j, info) in hand.joints.iter().enumerate() {
        assert!((eq.joints_rad[j] - q[j]).abs() < 1e-4, "{}: {} vs {}", info.name, eq.joints_rad[j], q[j]);
    }
    for (i, td) in hand.tendons.iter().enumerate() {
        assert!((eq.tensions_n[i] - pre.tensions_n[i]).abs() < 1e-2, "{}", td.name);
    }
    // The exact solve of the bare paths finds the pose too.
    let mut paths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &q, &mut paths).unwrap();
    let options = SimultaneousOptions { mode: SimultaneousMode::Exact, ..Default::default() };
    let mut eq = Equilibrium::new(&hand);
    solve_lengths(&hand, &paths, &options, &mut eq).unwrap();
    for (j, info) in hand.joints.iter().enumerate() {
        assert!((eq.joints_rad[j] - q[j]).abs() < 1e-4, "{}: {} vs {}", info.name, eq.joints_rad[j], q[j]);
    }
}

/// The human hand with every tendon's string let out `slack_mm` past its rest path, but
/// `pulled` wound in by `pull_mm`: the spring equilibrium.
fn human_pulling(hand: &Hand, pulled: &str, pull_mm: f64) -> Equilibrium {
    let mut l = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, &hand.rest_pose(), &mut l).unwrap();
    for v in l.iter_mut() {
        *v += 40.0;
    }
    let t = tendon(hand, pulled);
    l[t] -= 40.0 + pull_mm;
    let mut eq = Equilibrium::new(hand);
    solve_lengths(hand, &l, &SimultaneousOptions::default(), &mut eq).unwrap();
    eq
}

/// The human hand with its juncturae set to `stiffness_n_per_mm`.
fn human_with_juncturae(stiffness_n_per_mm: f64) -> Hand {
    let mut hand = load("human.ron");
    assert_eq!(hand.links.len(), 2);
    for l in &mut hand.links {
        l.stiffness_n_per_mm = stiffness_n_per_mm;
    }
    hand
}

#[test]
fn flexing_the_middle_finger_drags_the_ring_finger_through_the_juncturae() {
    let hand = human_with_juncturae(1.0);
    let rest = hand.rest_pose();
    // The middle finger's own superficial flexor, 12 mm: the middle curls, its EDC slip is
    // drawn distally and the junctura drags the ring's slip along.
    let eq = human_pulling(&hand, "fds_middle", 12.0);
    let middle = flexion_deg(&hand, &eq.joints_rad, "middle") - flexion_deg(&hand, &rest, "middle");
    let ring = flexion_deg(&hand, &eq.joints_rad, "ring") - flexion_deg(&hand, &rest, "ring");
    let little = flexion_deg(&hand, &eq.joints_rad, "little") - flexion_deg(&hand, &rest, "little");
    let index = flexion_deg(&hand, &eq.joints_rad, "index") - flexion_deg(&hand, &rest, "index");
    println!(
        "fds_middle 12 mm: middle +{middle:.2} deg, ring +{ring:.2}, little +{little:.2}, index +{index:.2}"
    );
    // As measured at 1 N/mm: middle +38.8 deg, ring +14.0, little +3.7 (the sum of MCP, PIP
    // and DIP flexion; a third of the middle's goes to the ring).
    assert!(middle > 30.0, "the middle curls: {middle}");
    assert!((12.0..16.0).contains(&ring), "the ring is dragged: {ring}");
    assert!(little > 0.5 && little < ring, "the little, by the ring-little band, less: {little}");
    assert!(index.abs() < 1e-6, "no band to the index: {index}");
    // Without the juncturae the ring does not move.
    let free = human_with_juncturae(0.0);
    let eq0 = human_pulling(&free, "fds_middle", 12.0);
    let ring0 = flexion_deg(&free, &eq0.joints_rad, "ring") - flexion_deg(&free, &rest, "ring");
    let middle0 = flexion_deg(&free, &eq0.joints_rad, "middle") - flexion_deg(&free, &rest, "middle");
    assert!(ring0.abs() < 1e-6, "ring without juncturae: {ring0}");
    assert!(middle0 > middle, "the middle, no longer held back by its neighbour, curls more");
}

#[test]
fn the_common_fdp_belly_flexes_middle_ring_and_little_together() {
    let hand = load("human.ron");
    let fdp = tendon(&hand, "fdp");
    assert_eq!(hand.tendons[fdp].slips.len(), 3);
    assert!(hand.string_named("fdp_ring").is_some() && hand.tendon_index("fdp_ring").is_none());
    let rest = hand.rest_pose();
    let eq = human_pulling(&hand, "fdp", 8.0);
    for finger in ["middle", "ring", "little"] {
        let d = flexion_deg(&hand, &eq.joints_rad, finger) - flexion_deg(&hand, &rest, finger);
        assert!(d > 10.0, "{finger} flexes: {d}");
    }
    let d = flexion_deg(&hand, &eq.joints_rad, "index") - flexion_deg(&hand, &rest, "index");
    assert!(d.abs() < 1e-6, "the index has its own FDP: {d}");
    // Puppet mode: the belly's pull shared by the three slips.
    let mut out = rest.clone();
    let mut l = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &rest, &mut l).unwrap();
    let r = puppet(&hand, fdp, l[fdp] - 6.0, &rest, &mut out).unwrap();
    assert!(!r.slack && !r.fully_flexed);
    let before = solve::string_lengths(&hand, &rest).unwrap();
    let after = solve::string_lengths(&hand, &out).unwrap();
    for s in 0..3 {
        assert!((before[fdp][s] - after[fdp][s] - 6.0).abs() < 1e-6, "slip {s}");
    }
}

#[test]
fn the_exact_solve_of_the_human_hand_finds_a_pose_with_every_tendon_length_of_its_named_poses() {
    let hand = load("human.ron");
    let options = SimultaneousOptions { mode: SimultaneousMode::Exact, ..Default::default() };
    for pose in &hand.poses {
        let mut paths = vec![0.0; hand.tendon_count()];
        solve::tendon_lengths(&hand, &pose.joints_rad, &mut paths).unwrap();
        let mut eq = Equilibrium::new(&hand);
        solve_lengths(&hand, &paths, &options, &mut eq).unwrap_or_else(|e| panic!("{}: {e}", pose.name));
        assert!(eq.residual_mm.iter().all(|r| r.abs() < 1e-6), "{}", pose.name);
    }
}

/// The figure of the README (`docs/img/ring-dragged-by-middle.svg`): the human hand with the
/// middle finger's superficial flexor wound in 12 mm, the ring finger dragged along by the
/// juncturae (dashed), drawn from the palm side and the radial side. Written when
/// `TENDON_FIGURES` is set; otherwise the committed file must be what this draws.
#[test]
fn the_figure_of_the_ring_finger_dragged_by_the_middle_is_what_the_solver_draws() {
    let hand = human_with_juncturae(1.0);
    let eq = human_pulling(&hand, "fds_middle", 12.0);
    let rest = hand.rest_pose();
    let ring = flexion_deg(&hand, &eq.joints_rad, "ring") - flexion_deg(&hand, &rest, "ring");
    let middle = flexion_deg(&hand, &eq.joints_rad, "middle") - flexion_deg(&hand, &rest, "middle");
    let title = format!(
        "human — fds_middle wound in 12 mm: middle +{middle:.1}°, ring dragged +{ring:.1}° by the juncturae (dashed)"
    );
    let layout = tendon::render::Layout::for_hand(&hand, 2.0);
    let svg = tendon::render::document(&hand, &eq.joints_rad, &layout, &title).unwrap();
    assert_eq!(svg.matches("class=\"link\"").count(), 4, "two links in two views");
    assert_eq!(svg.matches("class=\"tendon\" data-tendon=\"edc\"").count(), 8, "four EDC slips in two views");
    let path = crate::support::paths::repo_path("docs/img/ring-dragged-by-middle.svg");
    if std::env::var_os("TENDON_FIGURES").is_some() {
        std::fs::write(&path, &svg).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(committed == svg, "{} is not what the solver draws: run with TENDON_FIGURES=1", path.display());
}
