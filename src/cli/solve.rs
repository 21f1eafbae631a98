//! `tendon solve lengths|joints|reach`: the tendon solver on the command line. Degrees and
//! millimetres in, tables for people out, `--json` for programs.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use glam::DVec3;
use serde::Serialize;
use tendon::control::keyboard::KeyboardLayout;
use tendon::control::loss;
use tendon::hand::Hand;
use tendon::solve::{self, Equilibrium, Forward, SimultaneousMode, SimultaneousOptions, SolveError};

use super::common::{emit, pairs, parse_assignment, parse_vec3, HandArg};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub what: What,
}

#[derive(Debug, clap::Subcommand)]
pub enum What {
    /// Joint angles -> every tendon's length and the moment-arm matrix.
    Lengths(LengthsArgs),
    /// Tendon lengths -> joint angles, taut/slack tendons and tensions.
    Joints(JointsArgs),
    /// A fingertip target -> joint angles and tendon lengths.
    Reach(ReachArgs),
}

#[derive(Debug, clap::Args)]
pub struct LengthsArgs {
    #[command(flatten)]
    pub hand: HandArg,
    /// Joint angles in degrees, `chain.joint=deg` separated by commas; unnamed joints stay at
    /// rest, coupled followers follow their leader.
    #[arg(long, value_delimiter = ',', value_parser = parse_assignment)]
    pub joints: Vec<(String, f64)>,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// How `solve joints` turns lengths into a pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// One string pulled at a time: the joints it crosses flex one after another, each until
    /// its limit (several tendons: applied in the order given).
    Puppet,
    /// All lengths at once, tendons as one-sided springs: the lowest-energy pose.
    Simultaneous,
    /// All lengths at once as hard constraints on taut tendons (least squares).
    Exact,
}

impl Mode {
    /// As `--mode` takes it (and the output names it).
    fn name(self) -> String {
        clap::ValueEnum::to_possible_value(&self).map_or_else(String::new, |v| v.get_name().to_owned())
    }
}

#[derive(Debug, clap::Args)]
pub struct JointsArgs {
    #[command(flatten)]
    pub hand: HandArg,
    /// Tendon lengths in mm, `tendon=mm` separated by commas. An unnamed tendon is paid out
    /// to its maximum length in simultaneous mode and keeps its length at rest in exact mode.
    #[arg(long, value_delimiter = ',', value_parser = parse_assignment, required = true)]
    pub lengths: Vec<(String, f64)>,
    #[arg(long, value_enum, default_value_t = Mode::Simultaneous)]
    pub mode: Mode,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct ReachArgs {
    #[command(flatten)]
    pub hand: HandArg,
    /// The finger (chain) whose tip should reach the target.
    #[arg(long, required_unless_present = "without", conflicts_with = "without")]
    pub finger: Option<String>,
    /// Target fingertip position `x,y,z` in mm, hand frame.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, required_unless_present = "without", conflicts_with = "without")]
    pub target: Option<DVec3>,
    /// Wanted direction of the distal segment `x,y,z`, hand frame (optional).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, conflicts_with = "without")]
    pub direction: Option<DVec3>,
    /// Muscle loss: these tendons pull nothing (names separated by commas); prints each
    /// joint's range still held, each pose's nearest held pose and, with --layout, each key
    /// still reached (by the nearest finger that reaches it).
    #[arg(long, value_delimiter = ',')]
    pub without: Vec<String>,
    /// With --without: the keyboard layout (RON) whose keys are checked.
    #[arg(long, requires = "without")]
    pub layout: Option<PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.what {
        What::Lengths(a) => lengths(a),
        What::Joints(a) => joints(a),
        What::Reach(a) => reach(a),
    }
}

/// The pose named on the command line (degrees), checked against limits and constraints.
fn pose(hand: &Hand, joints_deg: &[(String, f64)]) -> anyhow::Result<Vec<f64>> {
    Ok(hand.pose_from_degrees(&pairs(joints_deg))?)
}

// `--json` output. Fields are in alphabetical order, the order the output has always had
// (a `serde_json::Value` sorts its keys): programs reading it see the same bytes.

/// By joint (or tendon) name.
type ByName = BTreeMap<String, f64>;

/// One JSON object and a newline on standard output.
fn print_json(value: &impl Serialize) -> anyhow::Result<()> {
    emit(&format!("{}\n", serde_json::to_string_pretty(value)?))
}

fn joints_deg(hand: &Hand, q: &[f64]) -> ByName {
    hand.joints.iter().zip(q).map(|(j, v)| (j.name.clone(), v.to_degrees())).collect()
}

/// `solve lengths --json`.
#[derive(Serialize)]
struct LengthsJson {
    hand: String,
    joints_deg: ByName,
    tendons: Vec<TendonLengthJson>,
}

#[derive(Serialize)]
struct TendonLengthJson {
    length_mm: f64,
    limits_mm: [f64; 2],
    moment_arms_mm: ByName,
    name: String,
    within_limits: bool,
}

/// `solve joints --mode puppet --json`.
#[derive(Serialize)]
struct PuppetJson {
    hand: String,
    joints_deg: ByName,
    mode: String,
    tendons: Vec<PulledJson>,
}

#[derive(Serialize)]
struct PulledJson {
    commanded_mm: f64,
    fully_flexed: bool,
    joints_at_limit: Vec<String>,
    moving_joint: Option<String>,
    name: String,
    path_length_mm: f64,
    taut: bool,
}

/// `solve joints --json` (simultaneous and exact modes).
#[derive(Serialize)]
struct SimultaneousJson {
    error: Option<String>,
    hand: String,
    joints_deg: ByName,
    mode: String,
    solved: bool,
    tendons: Vec<TendonStateJson>,
}

#[derive(Serialize)]
struct TendonStateJson {
    commanded_mm: f64,
    given: bool,
    name: String,
    path_length_mm: f64,
    taut: bool,
    tension_n: f64,
}

/// `solve reach --json`.
#[derive(Serialize)]
struct ReachJson {
    direction_error_deg: Option<f64>,
    error_mm: f64,
    finger: String,
    fingertip_mm: [f64; 3],
    hand: String,
    joints_at_limit: Option<Vec<String>>,
    joints_deg: ByName,
    reached: bool,
    target_mm: [f64; 3],
    tendon_lengths_mm: ByName,
}

fn lengths(a: LengthsArgs) -> anyhow::Result<ExitCode> {
    let hand = a.hand.load()?;
    let q = pose(&hand, &a.joints)?;
    let mut f = Forward::new(&hand);
    solve::forward(&hand, &q, &mut f)?;
    if a.json {
        let tendons = hand
            .tendons
            .iter()
            .enumerate()
            .map(|(t, td)| TendonLengthJson {
                length_mm: f.lengths_mm[t],
                limits_mm: [td.min_length_mm, td.max_length_mm],
                // Over every chain the tendon's slips reach.
                moment_arms_mm: td
                    .slips
                    .iter()
                    .flat_map(|s| hand.chain_joints(s.chain))
                    .map(|j| (hand.joints[j].name.clone(), f.moment_arms.get(t, j)))
                    .collect(),
                name: td.name.clone(),
                within_limits: td.within_length_limits(f.lengths_mm[t]),
            })
            .collect();
        print_json(&LengthsJson { hand: hand.name.clone(), joints_deg: joints_deg(&hand, &q), tendons })?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut s = String::new();
    let _ = writeln!(s, "hand `{}`", hand.name);
    s.push_str(&joint_table(&hand, &q));
    let _ = writeln!(s, "\n{:<18} {:>11} {:>21}", "tendon", "length mm", "limits mm");
    for (t, td) in hand.tendons.iter().enumerate() {
        let l = f.lengths_mm[t];
        let mark = if td.within_length_limits(l) { "" } else { "  OUTSIDE LIMITS" };
        let _ = writeln!(
            s,
            "{:<18} {:>11.4} {:>10.2}..{:<10.2}{mark}",
            td.name, l, td.min_length_mm, td.max_length_mm
        );
    }
    s.push_str("\nmoment arms, mm (-dl/dq; positive: pulling drives the joint to larger angles)\n");
    for (ci, c) in hand.chains.iter().enumerate() {
        if c.tendon_ids.is_empty() {
            continue;
        }
        let cols: Vec<usize> = hand.chain_joints(ci).collect();
        let _ = write!(s, "\n{:<18}", c.name);
        for &j in &cols {
            let short = hand.joints[j].name.split_once('.').map_or(hand.joints[j].name.as_str(), |x| x.1);
            let _ = write!(s, " {short:>9}");
        }
        s.push('\n');
        for &t in &c.tendon_ids {
            let _ = write!(s, "{:<18}", hand.tendons[t].name);
            for &j in &cols {
                // `+ 0.0` prints -0 as 0.
                let _ = write!(s, " {:>9.4}", f.moment_arms.get(t, j) + 0.0);
            }
            s.push('\n');
        }
    }
    emit(&s)?;
    Ok(ExitCode::SUCCESS)
}

/// Joint name, angle and limits (degrees), marking joints at a limit.
fn joint_table(hand: &Hand, q: &[f64]) -> String {
    let mut s = format!("{:<18} {:>10} {:>19}\n", "joint", "deg", "limits deg");
    for (ci, c) in hand.chains.iter().enumerate() {
        let r = hand.chain_joints(ci);
        let qc = &q[r.clone()];
        for (local, g) in r.enumerate() {
            let (lo, hi) = c.model.bounds(local, qc);
            let v = q[g];
            let mark = if v <= lo + 1e-9 || v >= hi - 1e-9 { "  at limit" } else { "" };
            let _ = writeln!(
                s,
                "{:<18} {:>10.4} {:>9.2}..{:<9.2}{mark}",
                hand.joints[g].name,
                v.to_degrees(),
                lo.to_degrees(),
                hi.to_degrees()
            );
        }
    }
    s
}

fn joints(a: JointsArgs) -> anyhow::Result<ExitCode> {
    let hand = a.hand.load()?;
    let given = solve::commanded_lengths(&hand, &a.lengths)?;
    match a.mode {
        Mode::Puppet => puppet(&hand, &a, &given),
        Mode::Simultaneous | Mode::Exact => simultaneous(&hand, &a, &given),
    }
}

fn puppet(hand: &Hand, a: &JointsArgs, given: &[Option<f64>]) -> anyhow::Result<ExitCode> {
    let mut q = hand.rest_pose();
    let mut next = q.clone();
    let mut pulled = Vec::new();
    for (name, _) in &a.lengths {
        let t = hand.tendon_index(name).unwrap_or(0);
        let Some(mm) = given[t] else { continue };
        let r = solve::puppet(hand, t, mm, &q, &mut next)?;
        q.copy_from_slice(&next);
        pulled.push((t, mm, r));
    }
    let mut lengths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, &q, &mut lengths)?;
    if a.json {
        let tendons = pulled
            .iter()
            .map(|(t, mm, r)| PulledJson {
                commanded_mm: *mm,
                fully_flexed: r.fully_flexed,
                joints_at_limit: r.at_limit.iter().map(|&j| hand.joints[j].name.clone()).collect(),
                moving_joint: r.moving_joint.map(|j| hand.joints[j].name.clone()),
                name: hand.tendons[*t].name.clone(),
                path_length_mm: lengths[*t],
                taut: !r.slack,
            })
            .collect();
        let joints_deg = joints_deg(hand, &q);
        print_json(&PuppetJson { hand: hand.name.clone(), joints_deg, mode: a.mode.name(), tendons })?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut s =
        format!("hand `{}`, puppet mode (from the rest pose; tensions are not modelled)\n", hand.name);
    s.push_str(&joint_table(hand, &q));
    let _ = writeln!(s, "\n{:<18} {:>12} {:>12}  state", "tendon", "commanded mm", "path mm");
    for (t, mm, r) in &pulled {
        let state = if r.slack {
            "slack (already shorter: nothing moved)".to_string()
        } else if r.fully_flexed {
            "taut, every joint it crosses at its limit: the path is still longer".to_string()
        } else {
            let moving = r.moving_joint.map_or("-".to_string(), |j| hand.joints[j].name.clone());
            let limits: Vec<&str> = r.at_limit.iter().map(|&j| hand.joints[j].name.as_str()).collect();
            if limits.is_empty() {
                format!("taut, `{moving}` took up the string")
            } else {
                let verb = if limits.len() == 1 { "reached its limit" } else { "reached their limits" };
                format!("taut, `{moving}` took up the string after {} {verb}", limits.join(", "))
            }
        };
        let _ = writeln!(s, "{:<18} {:>12.4} {:>12.4}  {state}", hand.tendons[*t].name, mm, lengths[*t]);
    }
    emit(&s)?;
    Ok(ExitCode::SUCCESS)
}

fn simultaneous(hand: &Hand, a: &JointsArgs, given: &[Option<f64>]) -> anyhow::Result<ExitCode> {
    // An unnamed tendon: spring mode pays it out to its maximum length (it pulls only if the
    // pose needs more string than that); exact mode, where every tendon is taut, keeps its
    // path length at rest (a chain with no tendon named stays at rest).
    let mut at_rest = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, &hand.rest_pose(), &mut at_rest)?;
    let default_mm =
        |t: usize| if a.mode == Mode::Exact { at_rest[t] } else { hand.tendons[t].max_length_mm };
    let commanded: Vec<f64> =
        given.iter().enumerate().map(|(t, g)| g.unwrap_or_else(|| default_mm(t))).collect();
    let mode = if a.mode == Mode::Exact { SimultaneousMode::Exact } else { SimultaneousMode::Spring };
    let options = SimultaneousOptions { mode, ..SimultaneousOptions::default() };
    let mut eq = Equilibrium::new(hand);
    let outcome = solve::solve_lengths(hand, &commanded, &options, &mut eq);
    let failure = match &outcome {
        Ok(()) => None,
        Err(e @ (SolveError::Unsatisfiable { .. } | SolveError::NoConvergence { .. })) => Some(e.to_string()),
        Err(e) => return Err(e.clone().into()),
    };
    let mode_name = a.mode.name();
    if a.json {
        let tendons = hand
            .tendons
            .iter()
            .enumerate()
            .map(|(t, td)| TendonStateJson {
                commanded_mm: commanded[t],
                given: given[t].is_some(),
                name: td.name.clone(),
                path_length_mm: eq.path_lengths_mm[t],
                taut: eq.taut[t],
                tension_n: eq.tensions_n[t],
            })
            .collect();
        print_json(&SimultaneousJson {
            solved: failure.is_none(),
            error: failure.clone(),
            hand: hand.name.clone(),
            joints_deg: joints_deg(hand, &eq.joints_rad),
            mode: mode_name,
            tendons,
        })?;
    } else {
        let mut s = format!("hand `{}`, {mode_name} mode\n", hand.name);
        if let Some(e) = &failure {
            let _ = writeln!(s, "NOT SOLVED: {e}\nthe closest pose:");
        }
        s.push_str(&joint_table(hand, &eq.joints_rad));
        let _ = writeln!(
            s,
            "\n{:<18} {:>12} {:>12} {:>6} {:>10}",
            "tendon", "commanded mm", "path mm", "state", "tension N"
        );
        for (t, td) in hand.tendons.iter().enumerate() {
            let note = match (given[t], a.mode) {
                (Some(_), _) => "",
                (None, Mode::Exact) => "  (not given: its length at rest)",
                (None, _) => "  (not given: paid out to its maximum)",
            };
            let _ = writeln!(
                s,
                "{:<18} {:>12.4} {:>12.4} {:>6} {:>10.4}{note}",
                td.name,
                commanded[t],
                eq.path_lengths_mm[t],
                if eq.taut[t] { "taut" } else { "slack" },
                eq.tensions_n[t]
            );
        }
        emit(&s)?;
    }
    Ok(if failure.is_none() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

fn reach(a: ReachArgs) -> anyhow::Result<ExitCode> {
    let hand = a.hand.load()?;
    if !a.without.is_empty() {
        return muscle_loss(&hand, &a);
    }
    // Both given: clap requires them without --without.
    let (Some(finger), Some(target_mm)) = (a.finger.clone(), a.target) else {
        bail!("--finger and --target are required (or --without for muscle loss)");
    };
    let chain = hand.chain_named(&finger)?;
    let mut target = solve::ReachTarget::position(target_mm);
    if let Some(d) = a.direction {
        if d.length() < 1e-9 {
            bail!("--direction must be a nonzero vector");
        }
        target = target.with_direction(d);
    }
    let mut q = hand.rest_pose();
    let (result, miss) = match solve::reach(&hand, chain, &target, &mut q) {
        Ok(r) => (Some(r), None),
        Err(SolveError::OutOfReach(o)) => {
            q.copy_from_slice(&o.nearest_pose_rad);
            (None, Some(o))
        }
        Err(e) => return Err(e.into()),
    };
    let tip = solve::fingertip(&hand, chain, &q)?;
    let mut lengths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &q, &mut lengths)?;
    let chain_tendons = &hand.chains[chain].tendon_ids;
    let chain_joints: Vec<usize> = hand.chain_joints(chain).collect();
    if a.json {
        print_json(&ReachJson {
            direction_error_deg: result.map(|r| r.direction_error_rad.to_degrees()),
            error_mm: (tip - target_mm).length(),
            finger: finger.clone(),
            fingertip_mm: tip.to_array(),
            hand: hand.name.clone(),
            joints_at_limit: miss.as_ref().map(|o| o.joints_at_limit.clone()),
            joints_deg: chain_joints
                .iter()
                .map(|&j| (hand.joints[j].name.clone(), q[j].to_degrees()))
                .collect(),
            reached: miss.is_none(),
            target_mm: target_mm.to_array(),
            tendon_lengths_mm: chain_tendons
                .iter()
                .map(|&t| (hand.tendons[t].name.clone(), lengths[t]))
                .collect(),
        })?;
    } else {
        let mut s = format!("hand `{}`, finger `{}`\n", hand.name, finger);
        match &miss {
            None => {
                let _ = writeln!(
                    s,
                    "reached ({}, {}, {}) mm: error {:.3e} mm",
                    target_mm.x,
                    target_mm.y,
                    target_mm.z,
                    (tip - target_mm).length()
                );
                if let Some(r) = result.filter(|_| a.direction.is_some()) {
                    let _ =
                        writeln!(s, "distal direction error {:.4} deg", r.direction_error_rad.to_degrees());
                }
            }
            Some(o) => {
                let _ = writeln!(s, "OUT OF REACH: {o}");
            }
        }
        let _ = writeln!(s, "fingertip ({:.4}, {:.4}, {:.4}) mm", tip.x, tip.y, tip.z);
        let _ = writeln!(s, "\n{:<18} {:>10}", "joint", "deg");
        for &j in &chain_joints {
            let _ = writeln!(s, "{:<18} {:>10.4}", hand.joints[j].name, q[j].to_degrees());
        }
        let _ = writeln!(s, "\n{:<18} {:>11}", "tendon", "path mm");
        for &t in chain_tendons {
            let _ = writeln!(s, "{:<18} {:>11.4}", hand.tendons[t].name, lengths[t]);
        }
        emit(&s)?;
    }
    Ok(if miss.is_none() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// `solve reach --without`: the muscle-loss report of the library, as tables or JSON.
fn muscle_loss(hand: &Hand, a: &ReachArgs) -> anyhow::Result<ExitCode> {
    // The names are checked (by the library) before the layout is read.
    loss::lost_named(hand, &a.without)?;
    let layout = match &a.layout {
        Some(path) => {
            Some(KeyboardLayout::load(path).with_context(|| format!("loading {}", path.display()))?)
        }
        None => None,
    };
    let r = loss::muscle_loss(hand, layout.as_ref(), &a.without)?;
    if a.json {
        print_json(&r)?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut s = format!("hand `{}` without {}\n", hand.name, r.without.join(", "));
    let _ = writeln!(s, "\n{:<18} {:>19} {:>9}", "joint", "held deg", "lost deg");
    for j in &r.joints {
        let mark = if j.lost_deg > 0.0 { "  LOST" } else { "" };
        let range = format!("{:.2}..{:.2}", j.min_deg, j.max_deg);
        let _ = writeln!(s, "{:<18} {range:>19} {:>9.2}{mark}", j.joint, j.lost_deg);
    }
    let _ = writeln!(s, "\n{:<12} {:<5} {:>9}  nearest held pose", "pose", "held", "error deg");
    for p in &r.poses {
        let held = if p.reachable { "yes" } else { "no" };
        let nearest = if p.reachable {
            "the pose".to_string()
        } else if !p.reachable_intact {
            "(not held by the intact hand either)".to_string()
        } else {
            let off: Vec<String> = p
                .off
                .iter()
                .map(|o| format!("{} {:.2} (pose {:.2})", o.joint, o.held_deg, o.pose_deg))
                .collect();
            off.join(", ")
        };
        let _ = writeln!(s, "{:<12} {held:<5} {:>9.2}  {nearest}", p.pose, p.error_deg);
    }
    if !r.keys.is_empty() {
        let _ = writeln!(s, "\n{:<14} {:<8} reach", "key", "finger");
        for k in &r.keys {
            let finger = k.finger.as_deref().unwrap_or("-");
            let reach = match (k.reachable, k.error_mm) {
                (true, _) => "reached".to_string(),
                (false, Some(e)) => format!("out of reach by {e:.2} mm"),
                (false, None) => "no finger takes it".to_string(),
            };
            let mark = match (k.reachable, k.reachable_intact) {
                (false, true) => "  LOST",
                (false, false) => "  (out of reach intact too)",
                _ => "",
            };
            let _ = writeln!(s, "{:<14} {finger:<8} {reach}{mark}", k.label);
        }
        let lost = r.keys.iter().filter(|k| k.reachable_intact && !k.reachable).count();
        let reached = r.keys.iter().filter(|k| k.reachable).count();
        let _ = writeln!(s, "\n{reached} of {} keys reached; {lost} lost with the muscles", r.keys.len());
    }
    emit(&s)?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::test_support::*;
    use tendon::hand::PoseError;

    fn parse(args: &[&str]) -> What {
        let cli = Cli::try_parse_from(args).unwrap_or_else(|e| panic!("{args:?}: {e}"));
        let Command::Solve(a) = cli.command else { panic!("not solve") };
        a.what
    }

    #[test]
    fn solve_lengths_parses_joint_angles() {
        let What::Lengths(a) = parse(&[
            "tendon",
            "solve",
            "lengths",
            "--hand",
            "hands/robot-hand.ron",
            "--joints",
            "index.mcp_flex=30,index.pip=-5.5",
            "--json",
        ]) else {
            panic!("not lengths")
        };
        assert_eq!(a.joints, vec![("index.mcp_flex".to_string(), 30.0), ("index.pip".to_string(), -5.5)]);
        assert!(a.json);
        assert!(
            Cli::try_parse_from(["tendon", "solve", "lengths", "--hand", "h", "--joints", "pip:30"]).is_err()
        );
        assert!(
            Cli::try_parse_from(["tendon", "solve", "lengths", "--hand", "h", "--joints", "pip=x"]).is_err()
        );
    }

    #[test]
    fn solve_joints_parses_lengths_and_mode() {
        let What::Joints(a) = parse(&[
            "tendon",
            "solve",
            "joints",
            "--hand",
            "h.ron",
            "--lengths",
            "fdp=120.5,ext=99",
            "--mode",
            "puppet",
        ]) else {
            panic!("not joints")
        };
        assert_eq!(a.mode, Mode::Puppet);
        assert_eq!(a.lengths.len(), 2);
        let What::Joints(a) = parse(&["tendon", "solve", "joints", "--hand", "h.ron", "--lengths", "fdp=1"])
        else {
            panic!("not joints")
        };
        assert_eq!(a.mode, Mode::Simultaneous);
        assert!(Cli::try_parse_from([
            "tendon",
            "solve",
            "joints",
            "--hand",
            "h",
            "--lengths",
            "a=1",
            "--mode",
            "x"
        ])
        .is_err());
        assert!(
            Cli::try_parse_from(["tendon", "solve", "joints", "--hand", "h"]).is_err(),
            "--lengths is required"
        );
    }

    #[test]
    fn solve_reach_parses_a_target_with_negative_coordinates() {
        let What::Reach(a) = parse(&[
            "tendon",
            "solve",
            "reach",
            "--hand",
            "h.ron",
            "--finger",
            "index",
            "--target",
            "-20,150.5,-30",
        ]) else {
            panic!("not reach")
        };
        assert_eq!(a.target, Some(DVec3::new(-20.0, 150.5, -30.0)));
        assert_eq!(a.finger.as_deref(), Some("index"));
        assert!(Cli::try_parse_from([
            "tendon", "solve", "reach", "--hand", "h", "--finger", "i", "--target", "1,2"
        ])
        .is_err());
    }

    #[test]
    fn solve_reach_without_takes_tendons_instead_of_a_target() {
        let What::Reach(a) = parse(&["tendon", "solve", "reach", "--hand", "h.ron", "--without", "fdp,fds"])
        else {
            panic!("not reach")
        };
        assert_eq!(a.without, ["fdp", "fds"]);
        assert_eq!((a.finger, a.target, a.layout), (None, None, None));
        let both = ["tendon", "solve", "reach", "--hand", "h", "--without", "fdp", "--finger", "index"];
        assert!(Cli::try_parse_from(both).is_err(), "a target and a muscle loss at once");
        assert!(
            Cli::try_parse_from(["tendon", "solve", "reach", "--hand", "h", "--finger", "index"]).is_err()
        );
        assert!(
            Cli::try_parse_from(["tendon", "solve", "reach", "--hand", "h", "--layout", "k.ron"]).is_err()
        );
    }

    #[test]
    fn an_angle_outside_its_limits_names_the_joint_and_the_limits() {
        let h = shipped_hand("robot-hand");
        let err = pose(&h, &[("index.pip".into(), 130.0)]).unwrap_err();
        assert!(
            matches!(err.downcast_ref::<PoseError>(), Some(PoseError::OutOfLimits { joint, value_deg, max_deg, .. })
            if joint == "index.pip" && *value_deg == 130.0 && *max_deg == 100.0),
            "{err}"
        );
        let err = pose(&h, &[("index.knuckle".into(), 10.0)]).unwrap_err();
        assert!(
            matches!(err.downcast_ref::<PoseError>(), Some(PoseError::UnknownJoint { joint, known })
            if joint == "index.knuckle" && known.split(", ").any(|j| j == "index.mcp_flex")),
            "{err}"
        );
    }

    #[test]
    fn a_length_outside_its_limits_or_an_unknown_tendon_is_refused_with_the_name() {
        let h = shipped_hand("robot-hand");
        let err = solve::commanded_lengths(&h, &[("flex_index", 10.0)]).unwrap_err();
        assert_eq!(
            err,
            SolveError::LengthOutOfLimits {
                tendon: "flex_index".into(),
                length_mm: 10.0,
                min_mm: 200.0,
                max_mm: 300.0
            }
        );
        let err = solve::commanded_lengths(&h, &[("flex_pinky", 250.0)]).unwrap_err();
        assert!(
            matches!(&err, SolveError::UnknownTendon { tendon, known }
            if tendon == "flex_pinky" && known.split(", ").any(|t| t == "flex_index")),
            "{err}"
        );
        let err = solve::commanded_lengths(&h, &[("flex_index", 250.0), ("flex_index", 260.0)]).unwrap_err();
        assert_eq!(err, SolveError::TendonGivenTwice { tendon: "flex_index".into() });
        let err = solve::commanded_lengths(&h, &[("flex_index", f64::NAN)]).unwrap_err();
        assert!(matches!(err, SolveError::LengthOutOfLimits { .. }), "{err}");
        let ok = solve::commanded_lengths(&h, &[("flex_index", 250.0)]).unwrap();
        assert_eq!(ok[h.tendon_index("flex_index").unwrap()], Some(250.0));
    }
}
