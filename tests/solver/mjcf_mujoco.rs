//! The exported MJCF against MuJoCo itself, for every shipped hand, the test finger on a
//! wrist and two variants of the coupled hand (a link between the middle and ring extensors;
//! the shared flexor's little slip as a path, so its slips mix routings): MuJoCo's tendon and
//! slip lengths and moment arms (`-ten_J`) at random poses within the limits must equal ours,
//! the narrowing abduction ranges and couplings must hold against joints pushed as hard as a
//! tendon can (and the export without the narrowing limits must let the finger out), and the
//! hands with slips or links must settle on tendon springs where our spring equilibrium does.
//! Runs `tests/python/check_mjcf.py` (needs python3 with `mujoco` and `numpy`, installed by
//! `scripts/test.sh`); without them the test fails under CI (env `CI` set) and is skipped
//! with a loud message otherwise.

use crate::support::paths::repo_path;

use std::fmt::Write as _;

use std::process::Command;

use tendon::export::MJCF_METRES_PER_MM;
use tendon::hand::{Hand, Routing};
use tendon::solve::{self, solve_lengths, Equilibrium, Forward, SimultaneousOptions};

use crate::support::finger_on_a_wrist::finger_on_a_wrist;

const SHIPPED: [&str; 5] =
    ["test-finger.ron", "robot-hand.ron", "robot-hand-wrist.ron", "robot-hand-coupled.ron", "human.ron"];
/// How far (degrees) MuJoCo's settled pose may be from our spring equilibrium, joint by
/// joint: its tendons are ours as one-sided springs (position actuators), its links soft only
/// through the equalities tying their excursion joints to the strings (0.01 deg measured).
const EQUILIBRIUM_TOLERANCE_DEG: f64 = 0.05;

const POSES: usize = 8;
/// Tendons MuJoCo measures exactly as we do (straight segments, fixed tendons).
const EXACT_TOLERANCE_MM: f64 = 1e-6;
/// Tendons whose far muscle is a site 1e6 m away: the straight segment from it differs from
/// our projection by lateral² / (2 distance), under 2e-6 mm, plus rounding at that distance.
const FAR_MUSCLE_TOLERANCE_MM: f64 = 1e-5;

/// How far (degrees) MuJoCo's soft constraints may let a joint pushed as hard as its strongest
/// tendon can past the narrowing abduction bound or a coupling: the export's limit and
/// equality constraints (`solref` 0.002 s, `solimp` 0.99-0.999 within 1e-4 rad) give up to
/// 0.015 deg there.
const PUSHED_TOLERANCE_DEG: f64 = 0.03;
/// Flexion samples of each narrowing abduction range (besides 0 and the flexion limits).
const BOUND_SAMPLES: usize = 16;

/// xorshift64*: the same poses on every run.
struct Rng(u64);
impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Random poses within the joint limits, the abduction limit and the couplings.
fn poses(hand: &Hand, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng(seed);
    let mut out = vec![hand.rest_pose()];
    while out.len() < POSES {
        let mut q: Vec<f64> = hand
            .joints
            .iter()
            .map(|info| {
                let j = hand.joint(info);
                j.min_rad + rng.unit() * (j.max_rad - j.min_rad)
            })
            .collect();
        for (ci, c) in hand.chains.iter().enumerate() {
            c.model.clamp(&mut q[hand.chain_joints(ci)]);
        }
        hand.check_pose(&q).unwrap();
        out.push(q);
    }
    out
}

fn json_str(s: &str) -> String {
    let mut o = String::from("\"");
    for ch in s.chars() {
        match ch {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            c if (c as u32) < 0x20 => {
                let _ = write!(o, "\\u{:04x}", c as u32);
            }
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

fn json_list<T>(items: impl IntoIterator<Item = T>, f: impl Fn(T) -> String) -> String {
    format!("[{}]", items.into_iter().map(f).collect::<Vec<_>>().join(", "))
}

/// EXPECTED.json for `check_mjcf.py`: names, limits, and our lengths and moment arms.
fn expected_json(hand: &Hand, seed: u64) -> String {
    let mut f = Forward::new(hand);
    let tolerance: Vec<f64> = hand
        .tendons
        .iter()
        .map(|t| match hand.chains[t.chain].model.tendons[t.local] {
            Routing::Path { muscle_toward: Some(_), .. } => FAR_MUSCLE_TOLERANCE_MM,
            _ => EXACT_TOLERANCE_MM,
        })
        .collect();
    let mut poses_json = Vec::new();
    for q in poses(hand, seed) {
        solve::forward(hand, &q, &mut f).unwrap();
        let arms = json_list(0..hand.tendon_count(), |t| {
            json_list(f.moment_arms.row(t).iter(), |v| format!("{v:e}"))
        });
        poses_json.push(format!(
            "{{\"q_rad\": {}, \"lengths_mm\": {}, \"arms_mm\": {arms}}}",
            json_list(q.iter(), |v| format!("{v:e}")),
            json_list(f.lengths_mm.iter(), |v| format!("{v:e}")),
        ));
    }
    format!(
        "{{\"hand\": {}, \"model_unit_mm\": {:e}, \"joints\": {}, \"limits_rad\": {}, \"tendons\": {}, \
         \"tolerance_length_mm\": {}, \"tolerance_arm_mm\": {}, \"couplings\": {}, \"keyframes\": {}, \
         \"tolerance_narrowing_rad\": {:e}, \"push_nm\": {}, \"abduction_limits\": {}, \"strings\": {}, \
         \"tendon_stiffness_n_per_mm\": {}, \"tolerance_equilibrium_rad\": {:e}, \"equilibria\": {}, \"poses\": [{}]}}\n",
        json_str(&hand.name),
        1.0 / MJCF_METRES_PER_MM,
        json_list(&hand.joints, |j| json_str(&j.name)),
        json_list(&hand.joints, |j| {
            let m = hand.joint(j);
            format!("[{:e}, {:e}]", m.min_rad, m.max_rad)
        }),
        json_list(&hand.tendons, |t| json_str(&t.name)),
        json_list(&tolerance, |v| format!("{v:e}")),
        json_list(&tolerance, |v| format!("{v:e}")),
        json_list(hand.chains.iter().filter_map(|c| c.model.coupling.map(|cp| (c, cp))), |(c, cp)| {
            format!(
                "[{}, {}, {:e}]",
                json_str(&hand.joints[c.first_joint + cp.follower].name),
                json_str(&hand.joints[c.first_joint + cp.leader].name),
                cp.ratio
            )
        }),
        json_list(&hand.poses, |p| format!(
            "{{\"name\": {}, \"q_rad\": {}}}",
            json_str(&p.name),
            json_list(p.joints_rad.iter(), |v| format!("{v:e}"))
        )),
        PUSHED_TOLERANCE_DEG.to_radians(),
        push_nm_json(hand),
        abduction_limits_json(hand),
        strings_json(hand, &poses(hand, seed)),
        json_list(&hand.tendons, |t| format!("{:e}", t.stiffness_n_per_mm)),
        EQUILIBRIUM_TOLERANCE_DEG.to_radians(),
        json_list(equilibria(hand), |(name, commanded, eq)| format!(
            "{{\"name\": {}, \"dragged\": {}, \"rest_rad\": {}, \"commanded_mm\": {}, \"joints_rad\": {}}}",
            json_str(&name),
            dragged(&name).map_or("null".to_string(), json_str),
            json_list(hand.rest_pose(), |v| format!("{v:e}")),
            json_list(commanded, |v| format!("{v:e}")),
            json_list(eq.joints_rad, |v| format!("{v:e}"))
        )),
        poses_json.join(",\n  "),
    )
}

/// Per joint, the largest torque (N m) one tendon at its maximum tension applies there at
/// rest: how hard `check_mjcf.py` pushes a joint against a constraint.
fn push_nm_json(hand: &Hand) -> String {
    let mut f = Forward::new(hand);
    solve::forward(hand, &hand.rest_pose(), &mut f).unwrap();
    let per_joint = hand.joints.iter().enumerate().map(|(j, info)| {
        let nmm = (0..hand.tendon_count())
            .map(|t| hand.tendons[t].max_tension_n * f.moment_arms.get(t, j).abs())
            .fold(0.0, f64::max);
        format!("{}: {:e}", json_str(&info.name), nmm * MJCF_METRES_PER_MM)
    });
    format!("{{{}}}", per_joint.collect::<Vec<_>>().join(", "))
}

/// Each chain's narrowing abduction range as our own bounds (`ChainModel::bounds`) sampled over
/// the flexion joint's range, the kinks (0 and the limits) included, so that interpolating the
/// table is exact.
fn abduction_limits_json(hand: &Hand) -> String {
    json_list(hand.chains.iter().filter_map(|c| c.model.abduction_limit.map(|a| (c, a))), |(c, a)| {
        let flex = &c.model.joints[a.flexion];
        let mut samples: Vec<f64> = (0..=BOUND_SAMPLES)
            .map(|i| flex.min_rad + (flex.max_rad - flex.min_rad) * i as f64 / BOUND_SAMPLES as f64)
            .collect();
        if flex.min_rad < 0.0 && flex.max_rad > 0.0 {
            samples.push(0.0);
        }
        samples.sort_by(f64::total_cmp);
        samples.dedup();
        let rest: Vec<f64> = c.model.joints[..c.model.joint_count].iter().map(|j| j.rest_rad).collect();
        let table = json_list(samples, |flex_rad| {
            let mut q = rest.clone();
            q[a.flexion] = flex_rad;
            let (lo, hi) = c.model.bounds(a.abduction, &q);
            format!("[{flex_rad:e}, {lo:e}, {hi:e}]")
        });
        format!(
            "{{\"abduction\": {}, \"flexion\": {}, \"table\": {table}}}",
            json_str(&hand.joints[c.first_joint + a.abduction].name),
            json_str(&hand.joints[c.first_joint + a.flexion].name),
        )
    })
}

/// The slips of every tendon that splits: our length of each at every pose (the tendon itself,
/// the slips' weighted mean, is among the tendons).
fn strings_json(hand: &Hand, poses: &[Vec<f64>]) -> String {
    let at_poses: Vec<Vec<Vec<f64>>> =
        poses.iter().map(|q| solve::string_lengths(hand, q).unwrap()).collect();
    let slips = hand
        .tendons
        .iter()
        .enumerate()
        .filter(|(_, t)| t.splits())
        .flat_map(|(ti, t)| t.slips.iter().enumerate().map(move |(si, s)| (ti, si, s)));
    json_list(slips, |(ti, si, s)| {
        let far = matches!(
            hand.chains[s.chain].model.tendons[s.local],
            Routing::Path { muscle_toward: Some(_), .. }
        );
        format!(
            "{{\"name\": {}, \"tolerance_mm\": {:e}, \"lengths_mm\": {}}}",
            json_str(&s.name),
            if far { FAR_MUSCLE_TOLERANCE_MM } else { EXACT_TOLERANCE_MM },
            json_list(at_poses.iter(), |l| format!("{:e}", l[ti][si]))
        )
    })
}

/// Our spring equilibria for the hands whose fingers depend on each other, one flexor wound
/// in from the rest paths. Robot hands: the abductors and extensors let out 30 mm, the flexor
/// 15 mm; the shared flexor of the coupled hand flexes both its fingers, the middle flexor of
/// the linked hand the middle finger, whose extensor drags the ring's through the link. The
/// human hand: every string let out 40 mm, `fds_middle` wound in 12 mm (the middle drags the
/// ring through the juncturae between the EDC's slips) or the common `fdp` 8 mm.
fn equilibria(hand: &Hand) -> Vec<(String, Vec<f64>, Equilibrium)> {
    let (pulled, let_out_mm, pull_mm): (Vec<&str>, f64, f64) = match hand.name.as_str() {
        "robot-hand-coupled" | "robot-hand-mixed" => (vec!["flex_ring_little"], 30.0, 15.0),
        "robot-hand-linked" => (vec!["flex_middle", "flex_ring_little"], 30.0, 15.0),
        "human" => (vec!["fds_middle", "fdp"], 40.0, 12.0),
        _ => return Vec::new(),
    };
    let mut rest = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, &hand.rest_pose(), &mut rest).unwrap();
    for (i, t) in hand.tendons.iter().enumerate() {
        if hand.name == "human" || t.name.starts_with("abd_") || t.name.starts_with("ext_") {
            rest[i] += let_out_mm;
        }
    }
    pulled
        .into_iter()
        .map(|name| {
            let t = hand.tendon_index(name).unwrap();
            let mut l = rest.clone();
            let wound_mm = if name == "fdp" { 8.0 } else { pull_mm };
            l[t] -= wound_mm + if hand.name == "human" { let_out_mm } else { 0.0 };
            let mut eq = Equilibrium::new(hand);
            solve_lengths(hand, &l, &SimultaneousOptions::default(), &mut eq).unwrap();
            (format!("{name} wound in {wound_mm} mm"), l, eq)
        })
        .collect()
}

/// The coupled robot hand with the little finger's slip of the shared flexor routed along a
/// path instead of over pulleys: a tendon whose slips mix the two (its MJCF runs over the
/// slips' excursion joints).
fn mixed_hand() -> Hand {
    let src = std::fs::read_to_string(repo_path("hands/robot-hand-coupled.ron")).unwrap();
    let pulleys = "routing: Pulleys((length_at_zero_mm: 250.0, radii_mm: [(\"little.mcp_flex\", 8.0), \
                   (\"little.pip\", 6.0), (\"little.dip\", 4.0)]))";
    assert!(src.contains(pulleys), "the little finger's flexor slip");
    let path = "routing: Path((muscle_toward: (0.0, -1.0, 0.0), points: [\
                (body: \"palm\", at_mm: (27.0, -10.0, -8.0)), (body: \"little.metacarpal\", at_mm: (50.0, 0.0, -8.0)), \
                (body: \"little.proximal\", at_mm: (6.0, 0.0, -7.0)), (body: \"little.proximal\", at_mm: (28.0, 0.0, -6.0)), \
                (body: \"little.middle\", at_mm: (5.0, 0.0, -5.0)), (body: \"little.middle\", at_mm: (18.0, 0.0, -4.0)), \
                (body: \"little.distal\", at_mm: (5.0, 0.0, -4.0))]))";
    let src = src.replacen(pulleys, path, 1).replacen(
        "name: \"robot-hand-coupled\"",
        "name: \"robot-hand-mixed\"",
        1,
    );
    Hand::from_ron_str(&src).unwrap()
}

/// The finger a scenario's link drags (by a pulled neighbour), if that is what it shows.
fn dragged(scenario: &str) -> Option<&'static str> {
    (scenario.starts_with("flex_middle ") || scenario.starts_with("fds_middle ")).then_some("ring")
}

/// The coupled robot hand with a link between the middle and ring extensors.
fn linked_hand() -> Hand {
    let src = std::fs::read_to_string(repo_path("hands/robot-hand-coupled.ron")).unwrap();
    let link = "    links: [(between: (\"ext_middle\", \"ext_ring\"), stiffness_n_per_mm: 2.0, slack_mm: 0.5)],\n    poses: [";
    let src = src.replacen("    poses: [", link, 1).replacen(
        "name: \"robot-hand-coupled\"",
        "name: \"robot-hand-linked\"",
        1,
    );
    Hand::from_ron_str(&src).unwrap()
}

#[test]
fn mujoco_computes_our_tendon_lengths_and_moment_arms_for_every_shipped_hand_and_a_wrist() {
    let dir = std::env::temp_dir().join(format!("tendon-mjcf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let script = repo_path("tests/python/check_mjcf.py");
    let mut failures = Vec::new();
    let mut hands: Vec<Hand> =
        SHIPPED.iter().map(|file| Hand::load(repo_path(&format!("hands/{file}"))).unwrap()).collect();
    let mut on_wrist = finger_on_a_wrist();
    on_wrist.name = "test-finger-on-a-wrist".into();
    hands.push(on_wrist);
    hands.push(linked_hand());
    hands.push(mixed_hand());
    for (i, hand) in hands.iter().enumerate() {
        let xml = dir.join(format!("{}.xml", hand.name));
        let expected = dir.join(format!("{}.json", hand.name));
        std::fs::write(&xml, tendon::export::mjcf(hand)).unwrap();
        std::fs::write(&expected, expected_json(hand, 0x9e37_79b9_7f4a_7c15 ^ (i as u64 + 1))).unwrap();
        let out = match Command::new("python3").arg(&script).arg(&xml).arg(&expected).output() {
            Ok(out) => out,
            Err(e) => {
                skip_or_fail(&format!("cannot run python3: {e}"));
                return;
            }
        };
        print!("{}", String::from_utf8_lossy(&out.stdout));
        let stderr = String::from_utf8_lossy(&out.stderr);
        match out.status.code() {
            Some(0) => {}
            Some(3) => {
                skip_or_fail(stderr.trim());
                return;
            }
            _ => failures.push(format!("{}: {}\n{stderr}", hand.name, out.status)),
        }
    }
    if failures.is_empty() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(failures.is_empty(), "MuJoCo disagrees with the forward solve:\n{}", failures.join("\n"));
}

fn skip_or_fail(why: &str) {
    if std::env::var_os("CI").is_some() {
        panic!("the MuJoCo comparison cannot run under CI: {why} (scripts/test.sh installs tests/python/requirements.txt)");
    }
    // Straight to the stderr stream: the test harness captures `eprintln!`, and a skip must
    // be seen.
    use std::io::Write as _;
    let _ = write!(
        std::io::stderr(),
        "\n*** SKIPPED the MuJoCo comparison of the MJCF export: {why}\n\
         *** install with: python3 -m pip install -r tests/python/requirements.txt\n\n"
    );
}
