//! A MuJoCo (MJCF) model of a hand that loads as it is and computes the same tendon lengths
//! and moment arms as [`crate::solve::forward()`].
//!
//! What maps to what:
//! - Units: metres, radians (`<compiler angle="radian"/>`), kg, N. Our millimetres are
//!   multiplied by [`MJCF_METRES_PER_MM`].
//! - Bodies: `palm` (the hand frame) at the world origin (`forearm` with a wrist, the palm then
//!   hanging off the wrist's last segment), and one body per segment named `chain.segment`,
//!   each with a capsule along its +x so the model renders. Geoms do not collide.
//! - Joints: hinges named as in the hand file, axis in the body frame, `range` = the file's
//!   limits with `limited="true"`, passive `stiffness` about `springref` = the rest angle.
//!   DIP-PIP style couplings are `<equality><joint polycoef="0 ratio 0 0 0"/>` (the wrist has
//!   none).
//! - The abduction range that narrows with flexion, `min·s ≤ abd ≤ max·s` with
//!   `s = 1 − k·clamp(flex, 0, flex_max)/flex_max`: for flexion in `[0, flex_max]` each side
//!   is linear in the joints, `abd + (k·max/flex_max)·flex ≤ max` and
//!   `abd + (k·min/flex_max)·flex ≥ min`, so each is a `<fixed>` tendon
//!   `ABDUCTION.limit_max` / `.limit_min` over the two joints with `limited="true"`. MuJoCo
//!   limits a tendon on both ends of its `range`, so the other end is put out of the joints'
//!   reach. In hyperextension (flex < 0, our scale 1) the linear bound moves outward, by
//!   `k·max·|flex|/flex_max` (5.3° for the human hand's 20° range at −30° flexion), while the
//!   joint's own range still binds: the exported range is ours exactly whenever the abduction
//!   range contains 0 (every shipped hand); otherwise that side is tighter than ours in
//!   hyperextension and the document says by how much.
//! - Path-routed tendons: `<spatial>` tendons through one `<site>` per path point, in the
//!   body the file names (or, for a point on a fixed body MJCF does not have, the body it is
//!   rigidly fixed to). MuJoCo's spatial length is the sum of straight segments, as ours.
//! - A path whose muscle lies far away (`muscle_toward`) measures its first segment as a
//!   projection. MJCF has no projection, so the tendon starts at a site
//!   [`MUSCLE_SITE_DISTANCE_M`] away along that direction instead of at the first point; the
//!   MuJoCo length is then ours plus that distance, up to `lateral² / (2 distance)` (under
//!   2e-6 mm for points within 60 mm of the line) and the moment arms agree to
//!   `lateral / distance` relative (under 1e-7).
//! - Pulley-routed tendons: `<fixed>` tendons with `coef = -radius` per joint, so their length
//!   is ours minus `length_at_zero_mm`.
//! - A tendon that splits into slips (one spool, a whiffletree): each slip is a tendon of its
//!   own, named as the slip; the tendon (the spool's string, `Σ weight·slip`) is a `<spatial>`
//!   tendon with one branch per slip behind a `<pulley divisor="1/weight">` (path slips), a
//!   `<fixed>` tendon of the weighted coefficients (pulley slips), or, for slips that mix the
//!   two, a `<fixed>` tendon over the slips' excursion joints. Its motor pulls the spool's
//!   string, so each slip carries its weight's share of the tension.
//! - A link `k/2·band(Δl_a − Δl_b)²` between two strings: a passive spring (`stiffness` in
//!   N/m, `springlength` the two ends of the slack) on a `<fixed>` tendon over the two strings'
//!   excursion joints. An excursion joint (`STRING.excursion`, a slide joint on a body of
//!   `EXCURSION_MASS_KG` off the hand) is held to its string's length minus the length at
//!   zero joints by a tendon equality. Not a soft `<equality><tendon>` between the strings: a
//!   direct `solref` stiffness is an acceleration, so the force it gives depends on the masses
//!   (checked on two hinges and a 0.2 N/mm link: the dragged one at 8.6°, 16.7° and 18.8° as
//!   the armature went 1e-5, 1e-4, 1e-3 kg·m², against 8.8° from the spring at each).
//!   Keyframes give the excursion joints their values at the pose.
//! - Each tendon's offset (ours = MuJoCo's + offset, metres) is stored as a custom numeric
//!   `TENDON.length_offset`, readable as `model.numeric("fdp.length_offset").data`.
//! - A motor per tendon (`ctrlrange = -max_tension..0` N): a tendon only pulls.
//! - Named poses become keyframes.
//! - Not in the hand file, chosen so the exported model simulates well: joint armature
//!   1e-5 kg·m², damping 0.02 s × stiffness, and stiff joint-limit, tendon-limit and equality
//!   constraints (`SOLREF`, `SOLIMP`), so limits, the narrowing abduction range and
//!   couplings hold to about 0.015° against a joint pushed as hard as its strongest tendon can
//!   (the fingers' own inertia is tiny).
//!
//! MuJoCo's `ten_J` is `dl/dq`, so our moment arm is `-ten_J` (times 1000 for mm).

use std::fmt::Write as _;

use glam::{DAffine3, DQuat, DVec3};

use crate::hand::{Hand, Routing};
use crate::xml::escape;

/// Model units per mm: the MJCF is in metres.
pub const MJCF_METRES_PER_MM: f64 = 1e-3;

/// How far away (metres) the site standing in for a far muscle is placed. Large enough that
/// the straight segment from it is the projection to ~1e-6 mm, small enough that doubles keep
/// ~1e-7 mm of resolution at that distance.
pub const MUSCLE_SITE_DISTANCE_M: f64 = 1e6;

/// MuJoCo's `solref` of every joint limit, tendon limit and equality: a 2 ms time constant
/// (the least MuJoCo keeps at a 1 ms step), critically damped.
const SOLREF: &str = "0.002 1";
/// MuJoCo's `solimp` of the same constraints: impedance 0.99 at the boundary rising to 0.999
/// within 1e-4 rad, so a joint pushed as hard as its strongest tendon can stays within about
/// 0.015 deg of a limit or a coupling (0.95 to 0.99 over 1e-3 rad gave 0.15 deg).
const SOLIMP: &str = "0.99 0.999 0.0001";

/// Rigid frames tendon points are resolved in.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Frame {
    Forearm,
    Palm,
    Segment { chain: usize, segment: usize },
}

/// One MJCF body and the rigid frames it is fixed in (`frame_from_body`).
struct BodyInfo {
    name: String,
    frames: Vec<(Frame, DAffine3)>,
}

/// The MJCF document of a hand.
pub fn mjcf(hand: &Hand) -> String {
    let m = |v: f64| v * MJCF_METRES_PER_MM;
    let bodies = body_frames(hand);

    // Sites and tendon bodies first: each body's sites are written inside it.
    let mut sites: Vec<(usize, String)> = Vec::new(); // (body index, element)
    let mut tendon_xml = String::new();
    let mut offsets_m: Vec<(String, f64)> = Vec::new();
    let lengths_at_zero_mm = string_lengths_mm(hand, &vec![0.0; hand.joint_count()]);
    let excursions = excursion_strings(hand);
    let mut color_index = 0;
    for (ti, t) in hand.tendons.iter().enumerate() {
        let runs: Vec<StringRun> =
            t.slips.iter().map(|slip| string_run(hand, slip, &bodies, &mut sites, ti)).collect();
        for (slip, run) in t.slips.iter().zip(&runs) {
            tendon_xml.push_str(&run.element(hand, &slip.name, tendon_color(color_index)));
            offsets_m.push((slip.name.clone(), run.offset_m()));
            color_index += 1;
        }
        if !t.splits() {
            continue;
        }
        // The spool's string: the slips' weighted mean (the whiffletree).
        let weights: Vec<f64> = t.slips.iter().map(|s| s.weight).collect();
        let offset_m: f64;
        if runs.iter().all(|r| matches!(r, StringRun::Sites { .. })) {
            // A spatial tendon with one branch per slip, each divided by 1 / weight.
            // Drawn by its slips: transparent (MuJoCo wants a positive width).
            let _ = writeln!(
                tendon_xml,
                "    <spatial name=\"{}\" width=\"0.0006\" rgba=\"0 0 0 0\">",
                escape(&t.name)
            );
            for (run, w) in runs.iter().zip(&weights) {
                let StringRun::Sites { refs, .. } = run else { continue };
                let _ = writeln!(tendon_xml, "      <pulley divisor=\"{}\"/>", 1.0 / w);
                for r in refs {
                    let _ = writeln!(tendon_xml, "      <site site=\"{}\"/>", escape(r));
                }
            }
            tendon_xml.push_str("    </spatial>\n");
            offset_m = runs.iter().zip(&weights).map(|(r, w)| w * r.offset_m()).sum();
        } else if runs.iter().all(|r| matches!(r, StringRun::Joints { .. })) {
            let mut coefs: Vec<(usize, f64)> = Vec::new();
            for (run, w) in runs.iter().zip(&weights) {
                let StringRun::Joints { coefs: c, .. } = run else { continue };
                coefs.extend(c.iter().map(|&(j, coef)| (j, w * coef)));
            }
            let run = StringRun::Joints { coefs, offset_m: 0.0 };
            tendon_xml.push_str(&run.element(hand, &t.name, ""));
            offset_m = runs.iter().zip(&weights).map(|(r, w)| w * r.offset_m()).sum();
        } else {
            // Path and pulley slips do not mix in one MuJoCo tendon: the mean of the slips'
            // excursion joints instead, each tied to its slip by a tendon equality.
            let _ = writeln!(tendon_xml, "    <fixed name=\"{}\">", escape(&t.name));
            for (slip, w) in t.slips.iter().zip(&weights) {
                let _ = writeln!(
                    tendon_xml,
                    "      <joint joint=\"{}\" coef=\"{w}\"/>",
                    escape(&excursion_name(&slip.name))
                );
            }
            tendon_xml.push_str("    </fixed>\n");
            // An excursion is the slip's length minus its length with every joint at zero.
            offset_m = (0..t.slips.len()).map(|s| weights[s] * m(lengths_at_zero_mm[ti][s])).sum();
        }
        offsets_m.push((t.name.clone(), offset_m));
    }
    for &(ti, si) in &excursions {
        let name = excursion_name(&hand.tendons[ti].slips[si].name);
        let _ = writeln!(
            tendon_xml,
            "    <fixed name=\"{}\">\n      <joint joint=\"{}\" coef=\"1\"/>\n    </fixed>",
            escape(&name),
            escape(&name)
        );
    }
    for link in &hand.links {
        tendon_xml.push_str(&link_xml(hand, link, &lengths_at_zero_mm));
    }

    for side in narrowing_limits(hand) {
        tendon_xml.push_str(&side.xml(hand));
    }

    let mut x = String::new();
    let _ = writeln!(x, "<mujoco model=\"{}\">", escape(&hand.name));
    x.push_str(
        "  <!-- Exported by `tendon export mjcf`. Units: metres, radians, kg, N. Tendon lengths:\n\
         \x20      ours = MuJoCo's + the custom numeric TENDON.length_offset (metres); moment arm =\n\
         \x20      -ten_J. Far muscles are sites 1e6 m away (length offset -1e6 m). The abduction\n\
         \x20      range that shrinks with MCP flexion is two limited fixed tendons per finger,\n\
         \x20      JOINT.limit_max and JOINT.limit_min (abduction + c * flexion, in radians). -->\n",
    );
    x.push_str("  <compiler angle=\"radian\" autolimits=\"true\"/>\n");
    x.push_str("  <option gravity=\"0 0 -9.81\" timestep=\"0.001\"/>\n");
    let (center, extent) = bounds_m(hand);
    let _ = writeln!(x, "  <statistic center=\"{}\" extent=\"{extent}\"/>", v3(center));
    x.push_str(
        "  <visual>\n    <global azimuth=\"90\" elevation=\"-20\"/>\n  </visual>\n\
         \x20 <default>\n    <geom type=\"capsule\" contype=\"0\" conaffinity=\"0\" rgba=\"0.85 0.75 0.65 1\"/>\n\
         \x20   <site size=\"0.0012\"/>\n",
    );
    let _ = writeln!(
        x,
        "    <joint armature=\"0.00001\" solreflimit=\"{SOLREF}\" solimplimit=\"{SOLIMP}\"/>\n\
         \x20   <tendon solreflimit=\"{SOLREF}\" solimplimit=\"{SOLIMP}\"/>\n\
         \x20   <equality solref=\"{SOLREF}\" solimp=\"{SOLIMP}\"/>\n  </default>"
    );
    x.push_str("  <custom>\n");
    for (name, off) in &offsets_m {
        let _ = writeln!(x, "    <numeric name=\"{}.length_offset\" data=\"{off}\"/>", escape(name));
    }
    x.push_str("  </custom>\n");

    x.push_str("  <worldbody>\n");
    x.push_str("    <light pos=\"0 0.3 0.6\" dir=\"0 -0.3 -0.6\" directional=\"true\"/>\n");
    let mut joint_order: Vec<usize> = Vec::new();
    let mut depth = 2;
    let body_index = |name: &str| bodies.iter().position(|b| b.name == name).unwrap_or(usize::MAX);
    let mut emit_sites = |x: &mut String, bi: usize, depth: usize| {
        for (b, s) in &sites {
            if *b == bi {
                let _ = writeln!(x, "{}{s}", indent(depth + 1));
            }
        }
    };
    // Opens a chain's segment bodies (left open: the caller closes them).
    let open_chain = |x: &mut String,
                      ci: usize,
                      depth: &mut usize,
                      joint_order: &mut Vec<usize>,
                      emit_sites: &mut dyn FnMut(&mut String, usize, usize)| {
        let c = &hand.chains[ci];
        let model = &c.model;
        for s in 0..model.segment_count {
            let seg = &model.segments[s];
            let name = format!("{}.{}", c.name, c.segment_names[s]);
            let pose = if s == 0 {
                let (_, rot, tr) = model.parent_from_base.to_scale_rotation_translation();
                format!(" pos=\"{}\" quat=\"{}\"", v3(tr * MJCF_METRES_PER_MM), quat(rot))
            } else {
                format!(" pos=\"{} 0 0\"", m(model.segments[s - 1].length_mm))
            };
            let _ = writeln!(x, "{}<body name=\"{}\"{pose}>", indent(*depth), escape(&name));
            for j in seg.first_joint..seg.first_joint + seg.joint_count {
                let joint = &model.joints[j];
                let g = c.first_joint + j;
                joint_order.push(g);
                let _ = writeln!(
                    x,
                    "{}<joint name=\"{}\" type=\"hinge\" axis=\"{}\" limited=\"true\" range=\"{} {}\" \
                     stiffness=\"{}\" springref=\"{}\" damping=\"{}\"/>",
                    indent(*depth + 1),
                    escape(&hand.joints[g].name),
                    v3(joint.axis),
                    joint.min_rad,
                    joint.max_rad,
                    joint.stiffness_nmm_per_rad * MJCF_METRES_PER_MM,
                    joint.rest_rad,
                    // Not in the hand file: enough damping that the exported model settles.
                    joint.stiffness_nmm_per_rad * MJCF_METRES_PER_MM * 0.02,
                );
            }
            let radius = capsule_radius_mm(seg.length_mm);
            // A capsule needs a length; a zero-length segment (a carpus) is a sphere.
            let shape = if seg.length_mm.abs() > 1e-6 {
                format!("fromto=\"0 0 0 {} 0 0\"", m(seg.length_mm))
            } else {
                "type=\"sphere\"".to_string()
            };
            let _ = writeln!(
                x,
                "{}<geom name=\"{}\" {shape} size=\"{}\"/>",
                indent(*depth + 1),
                escape(&name),
                m(radius)
            );
            emit_sites(x, body_index(&name), *depth);
            *depth += 1;
        }
    };

    if let Some(wi) = hand.wrist {
        let _ = writeln!(x, "{}<body name=\"forearm\">", indent(depth));
        let _ = writeln!(
            x,
            "{}<geom name=\"forearm\" fromto=\"0 {} 0 0 0 0\" size=\"{}\"/>",
            indent(depth + 1),
            m(-60.0),
            m(14.0)
        );
        emit_sites(&mut x, body_index("forearm"), depth);
        depth += 1;
        open_chain(&mut x, wi, &mut depth, &mut joint_order, &mut emit_sites);
        let last = &hand.chains[wi].model.segments[hand.chains[wi].model.segment_count - 1];
        let _ = writeln!(x, "{}<body name=\"palm\" pos=\"{} 0 0\">", indent(depth), m(last.length_mm));
    } else {
        let _ = writeln!(x, "{}<body name=\"palm\">", indent(depth));
    }
    let _ = writeln!(x, "{}<geom name=\"palm\" type=\"sphere\" size=\"{}\"/>", indent(depth + 1), m(10.0));
    emit_sites(&mut x, body_index("palm"), depth);
    let palm_depth = depth;
    for ci in 0..hand.chains.len() {
        if Some(ci) == hand.wrist {
            continue;
        }
        let mut d = palm_depth + 1;
        open_chain(&mut x, ci, &mut d, &mut joint_order, &mut emit_sites);
        while d > palm_depth + 1 {
            d -= 1;
            let _ = writeln!(x, "{}</body>", indent(d));
        }
    }
    while depth >= 2 {
        let _ = writeln!(x, "{}</body>", indent(depth));
        depth -= 1;
    }
    // Excursion joints: abstract (no geometry), sliding across gravity so it does not load them.
    for &(ti, si) in &excursions {
        let name = excursion_name(&hand.tendons[ti].slips[si].name);
        let _ = writeln!(
            x,
            "    <body name=\"{0}\">\n      <inertial pos=\"0 0 0\" mass=\"{EXCURSION_MASS_KG}\" \
             diaginertia=\"1e-9 1e-9 1e-9\"/>\n      <joint name=\"{0}\" type=\"slide\" axis=\"1 0 0\"/>\n    </body>",
            escape(&name)
        );
    }
    x.push_str("  </worldbody>\n");

    let mut couplings: Vec<String> = hand
        .chains
        .iter()
        .filter_map(|c| {
            c.model.coupling.map(|cp| {
                let follower = &hand.joints[c.first_joint + cp.follower].name;
                let leader = &hand.joints[c.first_joint + cp.leader].name;
                format!(
                    "    <joint name=\"{}.coupling\" joint1=\"{}\" joint2=\"{}\" polycoef=\"0 {} 0 0 0\"/>\n",
                    escape(follower),
                    escape(follower),
                    escape(leader),
                    cp.ratio
                )
            })
        })
        .collect();
    for &(ti, si) in &excursions {
        let name = excursion_name(&hand.tendons[ti].slips[si].name);
        couplings.push(format!(
            "    <tendon name=\"{0}\" tendon1=\"{0}\" tendon2=\"{1}\" polycoef=\"0 1 0 0 0\"/>\n",
            escape(&name),
            escape(&hand.tendons[ti].slips[si].name)
        ));
    }
    if !couplings.is_empty() {
        x.push_str("  <equality>\n");
        couplings.iter().for_each(|c| x.push_str(c));
        x.push_str("  </equality>\n");
    }

    x.push_str("  <tendon>\n");
    x.push_str(&tendon_xml);
    x.push_str("  </tendon>\n");

    x.push_str("  <actuator>\n");
    for t in &hand.tendons {
        let _ = writeln!(
            x,
            "    <motor name=\"{}\" tendon=\"{}\" ctrllimited=\"true\" ctrlrange=\"{} 0\"/>",
            escape(&t.name),
            escape(&t.name),
            -t.max_tension_n
        );
    }
    x.push_str("  </actuator>\n");

    if !hand.poses.is_empty() {
        x.push_str("  <keyframe>\n");
        for p in &hand.poses {
            let mut qpos: Vec<String> = joint_order.iter().map(|&g| p.joints_rad[g].to_string()).collect();
            let at_pose_mm = string_lengths_mm(hand, &p.joints_rad);
            for &(ti, si) in &excursions {
                qpos.push(m(at_pose_mm[ti][si] - lengths_at_zero_mm[ti][si]).to_string());
            }
            let _ = writeln!(x, "    <key name=\"{}\" qpos=\"{}\"/>", escape(&p.name), qpos.join(" "));
        }
        x.push_str("  </keyframe>\n");
    }
    x.push_str("</mujoco>\n");
    x
}

/// The mass (kg) of an excursion joint's body. A soft equality gives way in proportion to the
/// acceleration the force would cause, so the body is heavy enough that a link's pull leaves
/// its equality ~1e-6 m off (1e-3 kg: 5e-5 m, 0.36° at the ring finger a link drags); it only
/// adds inertia (0.1 kg at an 8 mm moment arm: 6.4e-6 kg·m², a fifth of a finger's).
const EXCURSION_MASS_KG: f64 = 0.1;

/// How one string runs in MJCF.
enum StringRun {
    /// Through these sites (a `<spatial>` tendon); ours = MuJoCo's + `offset_m`.
    Sites { refs: Vec<String>, offset_m: f64, width: bool },
    /// Over these global joints with these coefficients (m/rad; a `<fixed>` tendon).
    Joints { coefs: Vec<(usize, f64)>, offset_m: f64 },
}

impl StringRun {
    fn offset_m(&self) -> f64 {
        match self {
            StringRun::Sites { offset_m, .. } | StringRun::Joints { offset_m, .. } => *offset_m,
        }
    }

    /// The string as a tendon of its own called `name`.
    fn element(&self, hand: &Hand, name: &str, color: &str) -> String {
        let mut x = String::new();
        match self {
            StringRun::Sites { refs, width, .. } => {
                let look =
                    if *width { format!(" width=\"0.0006\" rgba=\"{color} 1\"") } else { String::new() };
                let _ = writeln!(x, "    <spatial name=\"{}\"{look}>", escape(name));
                for r in refs {
                    let _ = writeln!(x, "      <site site=\"{}\"/>", escape(r));
                }
                x.push_str("    </spatial>\n");
            }
            StringRun::Joints { coefs, .. } => {
                let _ = writeln!(x, "    <fixed name=\"{}\">", escape(name));
                for &(j, coef) in coefs {
                    let _ = writeln!(
                        x,
                        "      <joint joint=\"{}\" coef=\"{coef}\"/>",
                        escape(&hand.joints[j].name)
                    );
                }
                x.push_str("    </fixed>\n");
            }
        }
        x
    }
}

/// A string's run, its sites added to `sites` (named after the string).
fn string_run(
    hand: &Hand,
    slip: &crate::hand::Slip,
    bodies: &[BodyInfo],
    sites: &mut Vec<(usize, String)>,
    tendon_index: usize,
) -> StringRun {
    let chain = &hand.chains[slip.chain];
    let model = &chain.model;
    let is_wrist = hand.wrist == Some(slip.chain);
    match model.tendons[slip.local] {
        Routing::Pulleys { length_at_zero_mm, radius_mm } => StringRun::Joints {
            coefs: (0..model.joint_count)
                .filter(|&j| radius_mm[j] != 0.0)
                .map(|j| (chain.first_joint + j, -radius_mm[j] * MJCF_METRES_PER_MM))
                .collect(),
            offset_m: length_at_zero_mm * MJCF_METRES_PER_MM,
        },
        Routing::Path { points, count, muscle_toward } => {
            let color = tendon_color(tendon_index);
            let mut refs = Vec::new();
            let mut offset_m = 0.0;
            for (k, &pt) in points[..count].iter().enumerate() {
                let (frame, in_frame_mm) = match pt.segment {
                    Some(segment) => (Frame::Segment { chain: slip.chain, segment }, pt.point_mm),
                    None => (
                        if is_wrist { Frame::Forearm } else { Frame::Palm },
                        model.parent_from_base.transform_point3(pt.point_mm),
                    ),
                };
                let preferred = slip.point_bodies.get(k).map(String::as_str).unwrap_or("");
                let (bi, frame_from_body) = place(bodies, frame, preferred);
                let body_from_frame = frame_from_body.inverse();
                let site = format!("{}.p{k}", slip.name);
                let at = body_from_frame.transform_point3(in_frame_mm) * MJCF_METRES_PER_MM;
                sites.push((
                    bi,
                    format!("<site name=\"{}\" pos=\"{}\" rgba=\"{color} 1\"/>", escape(&site), v3(at)),
                ));
                if k == 0 {
                    if let Some(toward) = muscle_toward {
                        // The first point is fixed; `toward` is in the chain base frame.
                        let toward_in_frame = model.parent_from_base.transform_vector3(toward);
                        let dir = body_from_frame.transform_vector3(toward_in_frame).normalize();
                        let far = at + dir * MUSCLE_SITE_DISTANCE_M;
                        let muscle = format!("{}.muscle", slip.name);
                        sites.push((
                            bi,
                            format!(
                                "<site name=\"{}\" pos=\"{}\" group=\"4\" rgba=\"{color} 1\"/>",
                                escape(&muscle),
                                v3(far)
                            ),
                        ));
                        refs.push(muscle);
                        offset_m = -MUSCLE_SITE_DISTANCE_M;
                        continue;
                    }
                }
                refs.push(site);
            }
            StringRun::Sites { refs, offset_m, width: true }
        }
    }
}

/// Every string's length (mm) at `q`, by tendon and slip (zeros for a pose the solve refuses,
/// which a checked hand's joint vector is not).
fn string_lengths_mm(hand: &Hand, q: &[f64]) -> Vec<Vec<f64>> {
    crate::solve::string_lengths(hand, q)
        .unwrap_or_else(|_| hand.tendons.iter().map(|t| vec![0.0; t.slips.len()]).collect())
}

/// The strings (tendon, slip) that get an excursion joint: the ends of every link, and the
/// slips of a tendon whose slips mix path and pulley routing.
fn excursion_strings(hand: &Hand) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    let mut add = |s: (usize, usize)| {
        if !out.contains(&s) {
            out.push(s);
        }
    };
    for l in &hand.links {
        add((l.a.tendon, l.a.slip));
        add((l.b.tendon, l.b.slip));
    }
    for (ti, t) in hand.tendons.iter().enumerate() {
        let path = |s: &crate::hand::Slip| {
            matches!(hand.chains[s.chain].model.tendons[s.local], Routing::Path { .. })
        };
        if t.splits() && t.slips.iter().any(path) && !t.slips.iter().all(path) {
            (0..t.slips.len()).for_each(|si| add((ti, si)));
        }
    }
    out
}

/// The excursion joint (and its body and fixed tendon) of string `name`: its length minus its
/// length with every joint at zero, in metres.
fn excursion_name(name: &str) -> String {
    format!("{name}.excursion")
}

/// A link as a spring on the difference of its strings' excursion joints: MuJoCo's passive
/// tendon spring is a force in N per metre (unlike a soft equality's `solref`, whose direct
/// stiffness is an acceleration and so depends on the masses), and its two-value
/// `springlength` is the slack either way. Ours measures excursions from the rest pose, the
/// excursion joints from every joint at zero: the spring's centre is the difference at rest.
fn link_xml(hand: &Hand, link: &crate::hand::Link, at_zero_mm: &[Vec<f64>]) -> String {
    let m = |v: f64| v * MJCF_METRES_PER_MM;
    let at_rest_mm = string_lengths_mm(hand, &hand.rest_pose());
    let excursion = |s: crate::hand::StringRef| at_rest_mm[s.tendon][s.slip] - at_zero_mm[s.tendon][s.slip];
    let centre_m = m(excursion(link.a) - excursion(link.b));
    let (a, b) = (&hand.slip(link.a).name, &hand.slip(link.b).name);
    let stiffness_n_per_m = link.stiffness_n_per_mm / MJCF_METRES_PER_MM;
    format!(
        "    <fixed name=\"{}\" stiffness=\"{stiffness_n_per_m}\" damping=\"{}\" springlength=\"{} {}\">\n\
         \x20     <joint joint=\"{}\" coef=\"1\"/>\n      <joint joint=\"{}\" coef=\"-1\"/>\n    </fixed>\n",
        escape(&link_name(a, b)),
        // Not in the hand file: enough damping that the exported model settles.
        stiffness_n_per_m * 0.02,
        centre_m - m(link.slack_mm),
        centre_m + m(link.slack_mm),
        escape(&excursion_name(a)),
        escape(&excursion_name(b)),
    )
}

/// A link's tendon: `a-b.link`.
fn link_name(a: &str, b: &str) -> String {
    format!("{a}-{b}.link")
}

/// One side of an abduction range that narrows with flexion, as a limited fixed tendon:
/// `abduction + flex_coef * flexion` held on the `bound_rad` side. Our bound on that side is
/// `bound * (1 - k * clamp(flexion, 0, flex_max) / flex_max)`, so with `flex_coef =
/// k * bound / flex_max` the tendon's limit is that bound exactly for flexion in
/// `[0, flex_max]`; flexion above `flex_max` is outside the joint's range.
struct NarrowingLimit {
    /// The tendon's name (`index.mcp_abd.limit_max`).
    name: String,
    /// Global joint indices.
    abduction: usize,
    flexion: usize,
    flex_coef: f64,
    /// The abduction joint's limit on this side (radians).
    bound_rad: f64,
    /// Whether the bound is the upper one (the tendon's length must stay at or below it).
    upper: bool,
    /// The far end of the tendon's range: out of reach of the joints' own ranges, because
    /// MuJoCo's tendon limits bind on both ends of `range`.
    far_rad: f64,
    /// How much tighter than ours the linear bound is in hyperextension (radians, at the
    /// flexion joint's lower limit): 0 when the abduction range contains 0, as in every
    /// shipped hand.
    hyperextension_excess_rad: f64,
}

/// How far beyond the reachable lengths the unused end of a narrowing tendon's range is put
/// (radians): the joint limits are soft by well under a degree.
const NARROWING_FAR_MARGIN_RAD: f64 = 1.0;

/// The two sides of every chain's narrowing abduction range (none where the range does not
/// narrow: `k = 0`, a side whose bound is 0, or a flexion joint that cannot flex).
///
/// In hyperextension (flexion < 0) our scale is 1, while the linear bound moves by
/// `-flex_coef * flexion`: outward (looser than the joint's own range, which then binds, so the
/// exported range is ours exactly) when the bound's sign and `flex_coef`'s agree, i.e. when the
/// abduction range contains 0; inward otherwise, by `hyperextension_excess_rad` at most, noted
/// in the document.
fn narrowing_limits(hand: &Hand) -> Vec<NarrowingLimit> {
    let mut out = Vec::new();
    for c in &hand.chains {
        let Some(a) = c.model.abduction_limit else { continue };
        let abd = &c.model.joints[a.abduction];
        let flex = &c.model.joints[a.flexion];
        if a.k == 0.0 || flex.max_rad <= 0.0 {
            continue;
        }
        for (bound_rad, upper) in [(abd.max_rad, true), (abd.min_rad, false)] {
            if bound_rad == 0.0 {
                continue;
            }
            let flex_coef = a.k * bound_rad / flex.max_rad;
            // The tendon's reachable lengths over the joints' boxes.
            let at_flex = [flex_coef * flex.min_rad, flex_coef * flex.max_rad];
            let far_rad = if upper {
                abd.min_rad + at_flex[0].min(at_flex[1]) - NARROWING_FAR_MARGIN_RAD
            } else {
                abd.max_rad + at_flex[0].max(at_flex[1]) + NARROWING_FAR_MARGIN_RAD
            };
            // At flexion f < 0 the tendon bound is `bound - flex_coef * f`, ours `bound`.
            let shift = -flex_coef * flex.min_rad.min(0.0);
            let hyperextension_excess_rad = if upper { (-shift).max(0.0) } else { shift.max(0.0) };
            let abduction = c.first_joint + a.abduction;
            let base = format!("{}.limit_{}", hand.joints[abduction].name, if upper { "max" } else { "min" });
            // Tendon names are free text: keep the constraint's name off every tendon's.
            let mut name = base.clone();
            while hand.tendons.iter().any(|t| t.name == name) {
                name.push('_');
            }
            out.push(NarrowingLimit {
                name,
                abduction,
                flexion: c.first_joint + a.flexion,
                flex_coef,
                bound_rad,
                upper,
                far_rad,
                hyperextension_excess_rad,
            });
        }
    }
    out
}

impl NarrowingLimit {
    fn xml(&self, hand: &Hand) -> String {
        let (lo, hi) =
            if self.upper { (self.far_rad, self.bound_rad) } else { (self.bound_rad, self.far_rad) };
        let mut x = String::new();
        if self.hyperextension_excess_rad > 0.0 {
            let _ = writeln!(
                x,
                "    <!-- In hyperextension this bound is up to {} rad tighter than the hand file's. -->",
                self.hyperextension_excess_rad
            );
        }
        let _ =
            writeln!(x, "    <fixed name=\"{}\" limited=\"true\" range=\"{lo} {hi}\">", escape(&self.name));
        let _ =
            writeln!(x, "      <joint joint=\"{}\" coef=\"1\"/>", escape(&hand.joints[self.abduction].name));
        let _ = writeln!(
            x,
            "      <joint joint=\"{}\" coef=\"{}\"/>",
            escape(&hand.joints[self.flexion].name),
            self.flex_coef
        );
        x.push_str("    </fixed>\n");
        x
    }
}

/// Every MJCF body with the rigid frames it is fixed in. Canonical bodies of a frame come
/// first (the palm before the fixed metacarpals).
fn body_frames(hand: &Hand) -> Vec<BodyInfo> {
    let mut bodies = Vec::new();
    if let Some(wi) = hand.wrist {
        let w = &hand.chains[wi];
        bodies.push(BodyInfo { name: "forearm".into(), frames: vec![(Frame::Forearm, DAffine3::IDENTITY)] });
        for s in 0..w.model.segment_count {
            bodies.push(BodyInfo {
                name: format!("{}.{}", w.name, w.segment_names[s]),
                frames: vec![(Frame::Segment { chain: wi, segment: s }, DAffine3::IDENTITY)],
            });
        }
        let last = w.model.segment_count - 1;
        let seg_from_palm = DAffine3::from_translation(DVec3::X * w.model.segments[last].length_mm);
        bodies.push(BodyInfo {
            name: "palm".into(),
            frames: vec![
                (Frame::Palm, DAffine3::IDENTITY),
                (Frame::Segment { chain: wi, segment: last }, seg_from_palm),
            ],
        });
    } else {
        bodies.push(BodyInfo { name: "palm".into(), frames: vec![(Frame::Palm, DAffine3::IDENTITY)] });
    }
    for (ci, c) in hand.chains.iter().enumerate() {
        if Some(ci) == hand.wrist {
            continue;
        }
        let mut offset_mm = 0.0;
        let mut fixed = true;
        for s in 0..c.model.segment_count {
            let seg = &c.model.segments[s];
            fixed &= seg.joint_count == 0;
            let mut frames = vec![(Frame::Segment { chain: ci, segment: s }, DAffine3::IDENTITY)];
            if fixed {
                let hand_from_seg =
                    c.model.parent_from_base * DAffine3::from_translation(DVec3::X * offset_mm);
                frames.push((Frame::Palm, hand_from_seg));
            }
            bodies.push(BodyInfo { name: format!("{}.{}", c.name, c.segment_names[s]), frames });
            offset_mm += seg.length_mm;
        }
    }
    bodies
}

/// The body a point resolved in `frame` goes in: the one the file names if it is fixed in that
/// frame, else the frame's canonical body. Returns the body index and `frame_from_body`.
fn place(bodies: &[BodyInfo], frame: Frame, preferred: &str) -> (usize, DAffine3) {
    let find = |want: Option<&str>| {
        bodies.iter().enumerate().find_map(|(i, b)| {
            if want.is_some_and(|w| w != b.name) {
                return None;
            }
            b.frames.iter().find(|(f, _)| *f == frame).map(|(_, t)| (i, *t))
        })
    };
    // Every frame has a canonical body by construction.
    find(Some(preferred)).or_else(|| find(None)).unwrap_or((0, DAffine3::IDENTITY))
}

/// Centre and size (metres) of the hand at rest, for MuJoCo's default camera (the far muscle
/// sites would otherwise make the model look a million metres wide).
fn bounds_m(hand: &Hand) -> (DVec3, f64) {
    let q = hand.rest_pose();
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    let mut add = |p: DVec3| {
        lo = lo.min(p);
        hi = hi.max(p);
    };
    add(DVec3::ZERO);
    for ci in 0..hand.chains.len() {
        let Ok(frames) = crate::solve::segment_frames(hand, ci, &q) else { continue };
        let c = &hand.chains[ci].model;
        // The wrist's frames are in the forearm frame, the others in the hand frame; with a
        // wrist the world is the forearm, so bring the fingers there at rest.
        let world_from_parent = match hand.wrist {
            Some(wi) if wi != ci => {
                let wf = crate::solve::segment_frames(hand, wi, &q).unwrap_or_default();
                let wm = &hand.chains[wi].model;
                wf.last().copied().unwrap_or(DAffine3::IDENTITY)
                    * DAffine3::from_translation(DVec3::X * wm.segments[wm.segment_count - 1].length_mm)
            }
            _ => DAffine3::IDENTITY,
        };
        for (s, f) in frames.iter().enumerate() {
            let w = world_from_parent * *f;
            add(w.translation);
            add(w.transform_point3(DVec3::X * c.segments[s].length_mm));
        }
    }
    let center = (lo + hi) * 0.5 * MJCF_METRES_PER_MM;
    let extent = ((hi - lo).length() * 0.5 * MJCF_METRES_PER_MM).max(0.01);
    (center, extent)
}

fn capsule_radius_mm(length_mm: f64) -> f64 {
    (0.18 * length_mm).clamp(3.0, 8.0)
}

/// A distinct colour per tendon ("r g b").
fn tendon_color(i: usize) -> &'static str {
    const COLORS: [&str; 8] = [
        "0.85 0.2 0.2",
        "0.2 0.45 0.85",
        "0.2 0.65 0.3",
        "0.85 0.55 0.1",
        "0.55 0.25 0.75",
        "0.1 0.65 0.7",
        "0.75 0.35 0.55",
        "0.45 0.45 0.45",
    ];
    COLORS[i % COLORS.len()]
}

fn indent(depth: usize) -> String {
    "  ".repeat(depth)
}

fn v3(v: DVec3) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

/// MuJoCo's quaternion order: w x y z.
fn quat(q: DQuat) -> String {
    format!("{} {} {} {}", q.w, q.x, q.y, q.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::hand::tests::shipped_hands as shipped;

    fn attr<'a>(n: &roxmltree::Node<'a, 'a>, name: &str) -> &'a str {
        n.attribute(name).unwrap_or_else(|| panic!("<{}> has no `{name}`", n.tag_name().name()))
    }

    #[test]
    fn the_model_is_well_formed_xml_with_every_joint_and_tendon_of_the_hand() {
        for hand in shipped() {
            let xml = mjcf(&hand);
            let doc = roxmltree::Document::parse(&xml).unwrap_or_else(|e| panic!("{}: {e}", hand.name));
            let root = doc.root_element();
            assert_eq!(root.tag_name().name(), "mujoco");
            assert_eq!(root.attribute("model"), Some(hand.name.as_str()));
            let compiler = root.descendants().find(|n| n.has_tag_name("compiler")).unwrap();
            assert_eq!(compiler.attribute("angle"), Some("radian"));

            let joints: Vec<_> = root
                .descendants()
                .filter(|n| n.has_tag_name("joint") && n.attribute("type") == Some("hinge"))
                .collect();
            assert_eq!(joints.len(), hand.joint_count(), "{}", hand.name);
            for info in &hand.joints {
                let j = joints.iter().find(|n| n.attribute("name") == Some(&info.name)).unwrap();
                assert_eq!(attr(j, "type"), "hinge");
                assert_eq!(attr(j, "limited"), "true");
                let range: Vec<f64> = attr(j, "range").split(' ').map(|v| v.parse().unwrap()).collect();
                let model = hand.joint(info);
                assert_eq!(range, vec![model.min_rad, model.max_rad], "{}", info.name);
            }

            let sites: Vec<&str> = root
                .descendants()
                .filter(|n| n.has_tag_name("site"))
                .filter_map(|n| n.attribute("name"))
                .collect();
            for t in &hand.tendons {
                assert!(
                    root.descendants().any(|n| (n.has_tag_name("spatial") || n.has_tag_name("fixed"))
                        && n.attribute("name") == Some(&t.name)),
                    "{}: no tendon `{}`",
                    hand.name,
                    t.name
                );
                assert!(root
                    .descendants()
                    .any(|n| n.has_tag_name("motor") && n.attribute("tendon") == Some(&t.name)));
            }
            // Every string (a tendon that does not split, or a slip) runs as the file says.
            for t in hand.tendons.iter().flat_map(|t| &t.slips) {
                let el = root
                    .descendants()
                    .find(|n| {
                        (n.has_tag_name("spatial") || n.has_tag_name("fixed"))
                            && n.attribute("name") == Some(&t.name)
                    })
                    .unwrap_or_else(|| panic!("{}: no tendon `{}`", hand.name, t.name));
                match hand.chains[t.chain].model.tendons[t.local] {
                    Routing::Path { count, .. } => {
                        assert!(el.has_tag_name("spatial"), "{}", t.name);
                        let through: Vec<&str> = el
                            .children()
                            .filter(|c| c.has_tag_name("site"))
                            .map(|c| attr(&c, "site"))
                            .collect();
                        assert_eq!(through.len(), count, "{}", t.name);
                        for s in through {
                            assert!(sites.contains(&s), "{}: site `{s}` is not defined", t.name);
                        }
                    }
                    Routing::Pulleys { radius_mm, .. } => {
                        assert!(el.has_tag_name("fixed"), "{}", t.name);
                        for c in el.children().filter(|c| c.has_tag_name("joint")) {
                            let g = hand.joint_index(attr(&c, "joint")).unwrap();
                            let coef: f64 = attr(&c, "coef").parse().unwrap();
                            let r = radius_mm[hand.joints[g].local];
                            assert!(
                                (coef + r * MJCF_METRES_PER_MM).abs() < 1e-15,
                                "{}: {coef} vs {r}",
                                t.name
                            );
                        }
                    }
                }
                let numeric = format!("{}.length_offset", t.name);
                assert!(
                    root.descendants()
                        .any(|n| n.has_tag_name("numeric") && n.attribute("name") == Some(&numeric)),
                    "{numeric}"
                );
            }

            let keys: Vec<_> = root.descendants().filter(|n| n.has_tag_name("key")).collect();
            assert_eq!(keys.len(), hand.poses.len());
            let excursions = excursion_strings(&hand).len();
            for k in keys {
                assert_eq!(attr(&k, "qpos").split(' ').count(), hand.joint_count() + excursions);
            }
        }
    }

    #[test]
    fn couplings_become_joint_equalities_with_the_ratio() {
        let hand = shipped().into_iter().find(|h| h.name == "robot-hand").unwrap();
        let xml = mjcf(&hand);
        let doc = roxmltree::Document::parse(&xml).unwrap();
        let eqs: Vec<_> = doc
            .root_element()
            .descendants()
            .filter(|n| n.has_tag_name("joint") && n.parent().is_some_and(|p| p.has_tag_name("equality")))
            .collect();
        let coupled: Vec<_> = hand.chains.iter().filter(|c| c.model.coupling.is_some()).collect();
        assert_eq!(eqs.len(), coupled.len());
        for c in coupled {
            let cp = c.model.coupling.unwrap();
            let follower = &hand.joints[c.first_joint + cp.follower].name;
            let leader = &hand.joints[c.first_joint + cp.leader].name;
            let e = eqs.iter().find(|e| e.attribute("joint1") == Some(follower)).unwrap();
            assert_eq!(e.attribute("joint2"), Some(leader.as_str()));
            assert_eq!(attr(e, "polycoef"), format!("0 {} 0 0 0", cp.ratio));
        }
    }

    /// The narrowing abduction range as limited fixed tendons: each one's length at the
    /// joints' pose is at its limit exactly where our bound is, the far end of its range out of
    /// the joints' reach, and no tendon limited other than these.
    #[test]
    fn the_narrowing_abduction_range_is_two_limited_fixed_tendons_that_bind_on_our_bound() {
        for hand in shipped() {
            let xml = mjcf(&hand);
            let doc = roxmltree::Document::parse(&xml).unwrap();
            let limited: Vec<_> =
                doc.root_element().descendants().filter(|n| n.attribute("limited") == Some("true")).collect();
            let tendons: Vec<_> = limited.iter().filter(|n| n.has_tag_name("fixed")).collect();
            let with_limit = hand.chains.iter().filter(|c| c.model.abduction_limit.is_some()).count();
            assert_eq!(tendons.len(), 2 * with_limit, "{}", hand.name);
            assert_eq!(
                limited.len(),
                tendons.len() + hand.joint_count(),
                "{}: only joints and these",
                hand.name
            );
            for c in hand.chains.iter().filter(|c| c.model.abduction_limit.is_some()) {
                let a = c.model.abduction_limit.unwrap();
                let abd = &hand.joints[c.first_joint + a.abduction].name;
                let flex = &hand.joints[c.first_joint + a.flexion].name;
                let fj = &c.model.joints[a.flexion];
                let (abd_min, abd_max) =
                    (c.model.joints[a.abduction].min_rad, c.model.joints[a.abduction].max_rad);
                for (side, upper) in [("max", true), ("min", false)] {
                    let name = format!("{abd}.limit_{side}");
                    let t = tendons.iter().find(|n| n.attribute("name") == Some(&name)).unwrap();
                    let coef = |joint: &str| -> f64 {
                        let j = t.children().find(|j| j.attribute("joint") == Some(joint)).unwrap();
                        attr(&j, "coef").parse().unwrap()
                    };
                    let range: Vec<f64> = attr(t, "range").split(' ').map(|v| v.parse().unwrap()).collect();
                    let (limit, far) = if upper { (range[1], range[0]) } else { (range[0], range[1]) };
                    let length = |abd_rad: f64, flex_rad: f64| coef(abd) * abd_rad + coef(flex) * flex_rad;
                    for i in 0..=10 {
                        let flex_rad = fj.max_rad * i as f64 / 10.0;
                        let mut q = [0.0; crate::hand::MAX_JOINTS];
                        q[a.flexion] = flex_rad;
                        let (lo, hi) = c.model.bounds(a.abduction, &q);
                        let ours = if upper { hi } else { lo };
                        assert!((length(ours, flex_rad) - limit).abs() < 1e-12, "{name} at {flex_rad} rad");
                    }
                    for corner in [
                        (abd_min, fj.min_rad),
                        (abd_min, fj.max_rad),
                        (abd_max, fj.min_rad),
                        (abd_max, fj.max_rad),
                    ] {
                        let l = length(corner.0, corner.1);
                        assert!(
                            if upper { l > far + 0.5 } else { l < far - 0.5 },
                            "{name}: {far} within reach"
                        );
                    }
                }
            }
        }
    }

    /// A tendon that splits: each slip a tendon of its own, the spool's string their weighted
    /// mean (pulley slips: a fixed tendon of the weighted coefficients), one motor on it; a
    /// link: a spring in N/m on two excursion joints, each tied to its string by an equality.
    #[test]
    fn slips_are_tendons_their_spool_the_weighted_mean_and_a_link_a_spring_on_excursions() {
        let path = format!("{}/hands/robot-hand-coupled.ron", env!("CARGO_MANIFEST_DIR"));
        let src = std::fs::read_to_string(path).unwrap().replacen(
            "    poses: [",
            "    links: [(between: (\"ext_middle\", \"ext_ring\"), stiffness_n_per_mm: 2.0, slack_mm: 0.5)],\n    poses: [",
            1,
        );
        let hand = Hand::from_ron_str(&src).unwrap();
        let xml = mjcf(&hand);
        let doc = roxmltree::Document::parse(&xml).unwrap();
        let root = doc.root_element();
        let named = |tag: &str, name: &str| {
            root.descendants()
                .find(|n| n.has_tag_name(tag) && n.attribute("name") == Some(name))
                .unwrap_or_else(|| panic!("no <{tag}> `{name}`"))
        };
        let coefs = |n: roxmltree::Node| -> Vec<(String, f64)> {
            n.children()
                .filter(|c| c.has_tag_name("joint"))
                .map(|c| (attr(&c, "joint").to_string(), attr(&c, "coef").parse().unwrap()))
                .collect()
        };
        let muscle = coefs(named("fixed", "flex_ring_little"));
        let ring = coefs(named("fixed", "flex_ring"));
        let little = coefs(named("fixed", "flex_little"));
        assert_eq!(muscle.len(), ring.len() + little.len());
        for (joint, coef) in ring.iter().chain(&little) {
            let (_, c) = muscle.iter().find(|(j, _)| j == joint).unwrap();
            assert!((c - 0.5 * coef).abs() < 1e-15, "{joint}: {c} vs {coef}");
        }
        let motors: Vec<_> = root.descendants().filter(|n| n.has_tag_name("motor")).collect();
        assert_eq!(motors.len(), hand.tendon_count());
        assert!(motors.iter().any(|n| n.attribute("tendon") == Some("flex_ring_little")));
        assert!(!motors.iter().any(|n| n.attribute("tendon") == Some("flex_ring")));

        let link = named("fixed", "ext_middle-ext_ring.link");
        assert_eq!(attr(&link, "stiffness"), "2000");
        let spring: Vec<f64> = attr(&link, "springlength").split(' ').map(|v| v.parse().unwrap()).collect();
        // Every joint rests at zero, so the excursions do too: the spring is centred on 0.
        assert!((spring[0] + 0.0005).abs() < 1e-12 && (spring[1] - 0.0005).abs() < 1e-12, "{spring:?}");
        assert_eq!(
            coefs(link),
            vec![("ext_middle.excursion".to_string(), 1.0), ("ext_ring.excursion".to_string(), -1.0)]
        );
        for string in ["ext_middle", "ext_ring"] {
            let joint = named("joint", &format!("{string}.excursion"));
            assert_eq!(attr(&joint, "type"), "slide");
            let eq = named("tendon", &format!("{string}.excursion"));
            assert_eq!(attr(&eq, "tendon2"), string);
            assert_eq!(attr(&eq, "polycoef"), "0 1 0 0 0");
        }
        for key in root.descendants().filter(|n| n.has_tag_name("key")) {
            assert_eq!(attr(&key, "qpos").split(' ').count(), hand.joint_count() + 2);
        }
    }

    #[test]
    fn names_with_xml_characters_are_escaped() {
        assert_eq!(escape(r#"a<b>&"c'"#), "a&lt;b&gt;&amp;&quot;c&apos;");
    }
}
