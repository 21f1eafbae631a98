//! SVG drawings of a hand at a pose, in two views side by side:
//!
//! - **palm side**: looking along the palm normal from the palmar side (+z into the page),
//!   distal up; for a right hand the thumb is on the right.
//! - **side**: looking from the radial side (+x into the page), distal up, dorsal to the right.
//!
//! Bones are thick lines with a circle at each joint, path-routed tendons (each slip of a
//! tendon that splits, in its colour) thin coloured lines
//! through their path points (a dashed stub shows the way to a far muscle), pulley-routed ones
//! lines along the bones offset to the side their radii put them on; an elastic link between
//! two strings is a dark dashed line between their last points fixed in the hand (the
//! nearest points of their lines when one has none). The [`Layout`] is fixed
//! for a hand (it does not depend on the pose), so frames of an animation line up:
//! [`draw_frame`] draws one pose into a `<g>`, [`document`] writes a whole drawing with labels,
//! a legend and a scale bar, [`animated_document`] plays a sequence of poses in a loop.
//! With a wrist the forearm stays still and the hand moves.

// Parallel fixed-size arrays are indexed together; index loops read clearer than zips.
#![allow(clippy::needless_range_loop)]

use std::fmt::Write as _;

use glam::{DAffine3, DVec2, DVec3};

use crate::hand::{Hand, Routing};
use crate::solve;

use super::RenderError;
use crate::xml::escape;

/// One of the two views.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// Looking at the palm (along the hand frame's z).
    PalmSide,
    /// Looking at the radial side (along the hand frame's x).
    Side,
}

impl View {
    /// Both views, in page order.
    pub const ALL: [View; 2] = [View::PalmSide, View::Side];

    fn title(self) -> &'static str {
        match self {
            View::PalmSide => "palm side",
            View::Side => "side (radial)",
        }
    }

    fn id(self) -> &'static str {
        match self {
            View::PalmSide => "palm",
            View::Side => "side",
        }
    }

    /// Distance from the viewer along the line of sight (mm, larger is farther).
    fn depth(self, p: DVec3) -> f64 {
        match self {
            View::PalmSide => p.z,
            View::Side => p.x,
        }
    }

    /// World (mm) -> drawing plane (mm, y up).
    fn project(self, p: DVec3) -> DVec2 {
        match self {
            View::PalmSide => DVec2::new(-p.x, p.y),
            View::Side => DVec2::new(p.z, p.y),
        }
    }
}

/// Where each view sits on the page; fixed for a hand so that every pose fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// The drawing's scale, in pixels per mm.
    pub px_per_mm: f64,
    /// Lower-left corner (drawing plane, mm) of each view's window.
    pub window_min_mm: [DVec2; 2],
    /// The size (drawing plane, mm) of each view's window.
    pub window_size_mm: [DVec2; 2],
    /// Top-left of each view on the page (px).
    pub panel_origin_px: [DVec2; 2],
    /// The page's width, in pixels.
    pub width_px: f64,
    /// The page's height, in pixels.
    pub height_px: f64,
}

const MARGIN_PX: f64 = 24.0;
const TITLE_PX: f64 = 22.0;
const FOOTER_PX: f64 = 30.0;

impl Layout {
    /// A layout in which the poses of `hand` fit: the bounding box, in each view, of every
    /// bone and tendon point over the rest pose, the named poses and, chain by chain, each
    /// joint at its lower limit, zero and upper limit in all combinations (the other chains at
    /// rest), plus a margin for labels. With a wrist the sampled chain poses ride on the
    /// wrist at rest, and the box grows by the wrist's reach.
    pub fn for_hand(hand: &Hand, px_per_mm: f64) -> Layout {
        let rest = hand.rest_pose();
        let mut samples: Vec<Vec<f64>> = vec![rest.clone()];
        samples.extend(hand.poses.iter().map(|p| p.joints_rad.clone()));
        for (ci, c) in hand.chains.iter().enumerate() {
            let range = hand.chain_joints(ci);
            let n = range.len();
            for code in 0..3usize.pow(n as u32) {
                let mut q = rest.clone();
                let mut k = code;
                for (local, g) in range.clone().enumerate() {
                    let j = &c.model.joints[local];
                    q[g] = [j.min_rad, 0.0f64.clamp(j.min_rad, j.max_rad), j.max_rad][k % 3];
                    k /= 3;
                }
                c.model.clamp(&mut q[range.clone()]);
                samples.push(q);
            }
        }
        let mut lo = [DVec2::splat(f64::INFINITY); 2];
        let mut hi = [DVec2::splat(f64::NEG_INFINITY); 2];
        for q in &samples {
            let Ok(sc) = scene(hand, q) else { continue };
            let pts =
                sc.bones.iter().flat_map(|b| b.1.iter().map(|p| p.0)).chain(
                    sc.tendons.iter().flat_map(|t| t.1.iter().copied().chain(t.2.into_iter().flatten())),
                );
            for p in pts {
                for (vi, view) in View::ALL.iter().enumerate() {
                    let v = view.project(p);
                    lo[vi] = lo[vi].min(v);
                    hi[vi] = hi[vi].max(v);
                }
            }
        }
        let wrist_reach = hand.wrist.map_or(0.0, |w| hand.chains[w].model.reach_mm());
        let margin = DVec2::splat(12.0 + wrist_reach);
        let mut window_min_mm = [DVec2::ZERO; 2];
        let mut window_size_mm = [DVec2::ZERO; 2];
        let mut panel_origin_px = [DVec2::ZERO; 2];
        let mut x_px = MARGIN_PX;
        let mut height_px: f64 = 0.0;
        for vi in 0..View::ALL.len() {
            // Room above for the finger labels.
            window_min_mm[vi] = lo[vi] - margin;
            window_size_mm[vi] = hi[vi] - lo[vi] + 2.0 * margin + DVec2::new(0.0, 16.0 / px_per_mm);
            panel_origin_px[vi] = DVec2::new(x_px, MARGIN_PX + TITLE_PX);
            x_px += window_size_mm[vi].x * px_per_mm + MARGIN_PX;
            height_px = height_px.max(window_size_mm[vi].y * px_per_mm);
        }
        Layout {
            px_per_mm,
            window_min_mm,
            window_size_mm,
            panel_origin_px,
            width_px: x_px.max(520.0),
            height_px: MARGIN_PX + TITLE_PX + height_px + FOOTER_PX + MARGIN_PX,
        }
    }

    /// Drawing-plane mm -> page px for view `vi`.
    fn px_of(&self, vi: usize, p: DVec2) -> DVec2 {
        let rel = p - self.window_min_mm[vi];
        self.panel_origin_px[vi] + DVec2::new(rel.x, self.window_size_mm[vi].y - rel.y) * self.px_per_mm
    }
}

/// Where each chain hangs in the drawing's world (the hand frame; the forearm frame with a
/// wrist).
struct World {
    world_from_hand: DAffine3,
    wrist: Option<usize>,
}

impl World {
    fn new(hand: &Hand, q: &[f64]) -> World {
        let world_from_hand = match hand.wrist {
            Some(w) => {
                let m = &hand.chains[w].model;
                let frames = solve::segment_frames(hand, w, q).unwrap_or_default();
                frames.last().copied().unwrap_or(DAffine3::IDENTITY)
                    * DAffine3::from_translation(DVec3::X * m.segments[m.segment_count - 1].length_mm)
            }
            None => DAffine3::IDENTITY,
        };
        World { world_from_hand, wrist: hand.wrist }
    }

    /// World from the frame the chain's `parent_from_base` is given in.
    fn parent(&self, chain: usize) -> DAffine3 {
        if Some(chain) == self.wrist {
            DAffine3::IDENTITY
        } else {
            self.world_from_hand
        }
    }
}

/// Tendon colours, by tendon index.
pub fn tendon_color(i: usize) -> &'static str {
    const COLORS: [&str; 10] = [
        "#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#17becf", "#e377c2", "#8c564b", "#bcbd22",
        "#7f7f7f",
    ];
    COLORS[i % COLORS.len()]
}

fn bone_width_mm(length_mm: f64) -> f64 {
    2.0 * (0.18 * length_mm).clamp(3.0, 8.0)
}

/// A chain's bone polyline: each point, the bone width there (mm), whether a joint sits there.
type BonePoints = Vec<(DVec3, f64, bool)>;

/// The 3-D lines of one pose, in the world frame.
struct Scene {
    /// Per chain: the joint positions and the tip (segment starts then the last end), with
    /// each point's bone width and whether a joint sits there.
    bones: Vec<(String, BonePoints)>,
    /// Per string (each tendon's slips in turn, one for a tendon that does not split): its
    /// tendon, its polyline, and a stub towards a far muscle.
    tendons: Vec<(usize, Vec<DVec3>, Option<[DVec3; 2]>)>,
    /// Per link: the nearest points of its two strings.
    links: Vec<[DVec3; 2]>,
}

fn scene(hand: &Hand, q: &[f64]) -> Result<Scene, RenderError> {
    let world = World::new(hand, q);
    let mut frames_by_chain = Vec::with_capacity(hand.chains.len());
    let mut bones = Vec::new();
    for (ci, c) in hand.chains.iter().enumerate() {
        let frames: Vec<DAffine3> =
            solve::segment_frames(hand, ci, q)?.into_iter().map(|f| world.parent(ci) * f).collect();
        let m = &c.model;
        let mut pts = Vec::new();
        for s in 0..m.segment_count {
            let seg = &m.segments[s];
            pts.push((frames[s].translation, bone_width_mm(seg.length_mm), seg.joint_count > 0));
        }
        let last = m.segment_count - 1;
        pts.push((
            frames[last].transform_point3(DVec3::X * m.segments[last].length_mm),
            bone_width_mm(m.segments[last].length_mm),
            false,
        ));
        bones.push((c.name.clone(), pts));
        frames_by_chain.push(frames);
    }
    let mut tendons = Vec::new();
    let mut string_at = Vec::new();
    let mut anchors: Vec<Option<usize>> = Vec::new();
    for (ti, td) in hand.tendons.iter().enumerate() {
        for (si, t) in td.slips.iter().enumerate() {
            string_at.push((ti, si));
            let c = &hand.chains[t.chain];
            let m = &c.model;
            let to_world = world.parent(t.chain);
            match m.tendons[t.local] {
                Routing::Path { muscle_toward, points, count } => {
                    // A link is drawn at the string's last point fixed in the hand (over the
                    // metacarpal head, where the juncturae lie).
                    anchors.push(points[..count].iter().rposition(|p| p.segment.is_none()));
                    let pts: Vec<DVec3> = solve::slip_path_points(hand, ti, si, q)?
                        .into_iter()
                        .map(|p| to_world.transform_point3(p))
                        .collect();
                    let stub = muscle_toward.and_then(|toward| {
                        let dir = (to_world * m.parent_from_base).transform_vector3(toward).normalize();
                        pts.first().map(|&p0| [p0, p0 + dir * 20.0])
                    });
                    tendons.push((ti, pts, stub));
                }
                Routing::Pulleys { radius_mm, .. } => {
                    // The side of the bones the radii put the tendon on: a radius r about axis a
                    // sits at r (a x X) from the bone.
                    let mut offset = DVec3::ZERO;
                    let mut r_max: f64 = 0.0;
                    for j in 0..m.joint_count {
                        offset += radius_mm[j] * m.joints[j].axis.cross(DVec3::X);
                        r_max = r_max.max(radius_mm[j].abs());
                    }
                    let offset = offset.normalize_or_zero() * r_max;
                    let crossed: Vec<usize> = (0..m.joint_count).filter(|&j| radius_mm[j] != 0.0).collect();
                    let first_seg = crossed.iter().map(|&j| m.joints[j].segment).min().unwrap_or(0);
                    let last_seg = crossed.iter().map(|&j| m.joints[j].segment).max().unwrap_or(0);
                    let frames = &frames_by_chain[t.chain];
                    let mut pts = Vec::new();
                    for s in first_seg.saturating_sub(1)..=last_seg {
                        let len = m.segments[s].length_mm;
                        pts.push(frames[s].transform_point3(offset));
                        pts.push(frames[s].transform_point3(DVec3::X * len + offset));
                    }
                    anchors.push(None);
                    tendons.push((ti, pts, None));
                }
            }
        }
    }
    // A string's anchor point, or its whole polyline to find the nearest points in.
    let points_of = |s: crate::hand::StringRef| {
        let k = string_at.iter().position(|&(t, si)| (t, si) == (s.tendon, s.slip)).unwrap_or(0);
        let pts = &tendons[k].1;
        match anchors[k].and_then(|i| pts.get(i)) {
            Some(p) => vec![*p],
            None => pts.clone(),
        }
    };
    let links = hand
        .links
        .iter()
        .filter_map(|l| {
            let (a, b) = (points_of(l.a), points_of(l.b));
            let pairs = a.iter().flat_map(|&p| b.iter().map(move |&r| [p, r]));
            pairs.min_by(|x, y| x[0].distance(x[1]).total_cmp(&y[0].distance(y[1])))
        })
        .collect();
    Ok(Scene { bones, tendons, links })
}

fn fmt_px(v: f64) -> String {
    format!("{:.2}", v + 0.0)
}

fn path_d(points: &[DVec2]) -> String {
    let mut d = String::new();
    for (i, p) in points.iter().enumerate() {
        let _ = write!(d, "{}{} {}", if i == 0 { "M" } else { " L" }, fmt_px(p.x), fmt_px(p.y));
    }
    d
}

/// One pose in both views, as a `<g class="frame">`: bones, joints, tendons and the finger
/// names. Identical layouts make frames that overlay exactly.
pub fn draw_frame(hand: &Hand, q: &[f64], layout: &Layout) -> Result<String, RenderError> {
    hand.check_pose(q).map_err(solve::SolveError::from)?;
    let sc = scene(hand, q)?;
    let px = layout.px_per_mm;
    let mut g = String::from("<g class=\"frame\">\n");
    for (vi, view) in View::ALL.iter().enumerate() {
        let to_px = |p: DVec3| layout.px_of(vi, view.project(p));
        let _ = writeln!(g, "  <g class=\"view\" data-view=\"{}\">", view.id());
        // The palm: lines from the hand origin to every chain base.
        let hand_origin = to_px(World::new(hand, q).world_from_hand.translation);
        for (ci, (_, pts)) in sc.bones.iter().enumerate() {
            if Some(ci) == hand.wrist {
                continue;
            }
            let base = to_px(pts[0].0);
            let _ = writeln!(
                g,
                "    <line class=\"palm\" x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#e6d8c8\" stroke-width=\"{}\" stroke-linecap=\"round\"/>",
                fmt_px(hand_origin.x),
                fmt_px(hand_origin.y),
                fmt_px(base.x),
                fmt_px(base.y),
                fmt_px(10.0 * px)
            );
        }
        // Painter's order: bone segments and tendons far from the viewer first, so the near
        // side covers the far side (bones are translucent, hidden tendons still show).
        let mut items: Vec<(f64, String)> = Vec::new();
        let mut labels = String::new();
        for (name, pts) in &sc.bones {
            for (k, w) in pts.windows(2).enumerate() {
                let (a, b) = (to_px(w[0].0), to_px(w[1].0));
                let mut el = format!(
                    "    <line class=\"bone\" data-chain=\"{}\" x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#d8c3a5\" stroke-opacity=\"0.8\" stroke-width=\"{}\" stroke-linecap=\"round\"/>\n",
                    escape(name),
                    fmt_px(a.x),
                    fmt_px(a.y),
                    fmt_px(b.x),
                    fmt_px(b.y),
                    fmt_px(w[0].1 * px)
                );
                // The joint at this segment's base, drawn with it.
                if pts[k].2 {
                    let _ = writeln!(
                        el,
                        "    <circle class=\"joint\" cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"#fff\" stroke=\"#555\" stroke-width=\"1\"/>",
                        fmt_px(a.x),
                        fmt_px(a.y),
                        fmt_px(0.3 * w[0].1 * px)
                    );
                }
                items.push((view.depth((w[0].0 + w[1].0) * 0.5), el));
            }
            if let Some(&(tip, _, _)) = pts.last() {
                let t = to_px(tip);
                let _ = writeln!(
                    labels,
                    "    <text class=\"label\" x=\"{}\" y=\"{}\" font-size=\"11\" text-anchor=\"middle\" fill=\"#333\">{}</text>",
                    fmt_px(t.x),
                    fmt_px(t.y - 9.0),
                    escape(name)
                );
            }
        }
        for (ti, pts, stub) in &sc.tendons {
            let ti = *ti;
            let color = tendon_color(ti);
            let name = escape(&hand.tendons[ti].name);
            let mut el = String::new();
            if let Some([a, b]) = stub {
                let (a, b) = (to_px(*a), to_px(*b));
                let _ = writeln!(
                    el,
                    "    <path class=\"muscle\" data-tendon=\"{name}\" d=\"{}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"1\" stroke-dasharray=\"3 2\"/>",
                    path_d(&[a, b])
                );
            }
            let d: Vec<DVec2> = pts.iter().map(|&p| to_px(p)).collect();
            let _ = writeln!(
                el,
                "    <path class=\"tendon\" data-tendon=\"{name}\" d=\"{}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"1.4\" stroke-linejoin=\"round\"><title>{name}</title></path>",
                path_d(&d)
            );
            let depth = pts.iter().map(|&p| view.depth(p)).sum::<f64>() / pts.len().max(1) as f64;
            items.push((depth, el));
        }
        for [a, b] in &sc.links {
            let (pa, pb) = (to_px(*a), to_px(*b));
            let el = format!(
                "    <path class=\"link\" d=\"{}\" fill=\"none\" stroke=\"#555\" stroke-width=\"2.2\" stroke-dasharray=\"2 1.5\"/>\n",
                path_d(&[pa, pb])
            );
            items.push((view.depth((*a + *b) * 0.5) - 1.0, el));
        }
        items.sort_by(|a, b| b.0.total_cmp(&a.0));
        for (_, el) in items {
            g.push_str(&el);
        }
        g.push_str(&labels);
        g.push_str("  </g>\n");
    }
    g.push_str("</g>\n");
    Ok(g)
}

/// The parts of a drawing that do not move: view titles, the tendon legend, a scale bar; and
/// the height (px) the legend needs below the layout's.
fn static_parts(hand: &Hand, layout: &Layout, title: &str) -> (String, f64) {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{}\" font-size=\"14\" font-weight=\"bold\" fill=\"#222\">{}</text>",
        MARGIN_PX,
        MARGIN_PX - 6.0,
        escape(title)
    );
    for (vi, view) in View::ALL.iter().enumerate() {
        let o = layout.panel_origin_px[vi];
        let size = layout.window_size_mm[vi] * layout.px_per_mm;
        let _ = writeln!(
            s,
            "<rect class=\"panel\" x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"#fbfaf7\" stroke=\"#ccc\"/>",
            fmt_px(o.x),
            fmt_px(o.y),
            fmt_px(size.x),
            fmt_px(size.y)
        );
        let _ = writeln!(
            s,
            "<text class=\"view-title\" x=\"{}\" y=\"{}\" font-size=\"12\" fill=\"#444\">{}</text>",
            fmt_px(o.x),
            fmt_px(o.y - 6.0),
            view.title()
        );
    }
    // Scale bar: a round number of mm near a fifth of the first panel's width.
    let target_mm = layout.window_size_mm[0].x / 5.0;
    let bar_mm = [5.0, 10.0, 20.0, 25.0, 50.0, 100.0, 200.0]
        .into_iter()
        .rev()
        .find(|&b| b <= target_mm)
        .unwrap_or(5.0);
    let y = layout.panel_origin_px[0].y + layout.window_size_mm[0].y * layout.px_per_mm + 18.0;
    let x0 = layout.panel_origin_px[0].x;
    let x1 = x0 + bar_mm * layout.px_per_mm;
    let _ = writeln!(
        s,
        "<g class=\"scale-bar\"><line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#222\" stroke-width=\"2\"/>\
         <text x=\"{}\" y=\"{}\" font-size=\"11\" fill=\"#222\">{} mm</text></g>",
        fmt_px(x0),
        fmt_px(y),
        fmt_px(x1),
        fmt_px(y),
        fmt_px(x1 + 6.0),
        fmt_px(y + 4.0),
        bar_mm
    );
    // Legend: tendon colours, in rows along the bottom.
    let mut x = x1 + 70.0;
    let mut ly = y;
    for (ti, t) in hand.tendons.iter().enumerate() {
        let w = 22.0 + 6.5 * t.name.len() as f64;
        if x + w > layout.width_px - MARGIN_PX {
            x = x1 + 70.0;
            ly += 14.0;
        }
        let _ = writeln!(
            s,
            "<g class=\"legend\"><line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{}\" stroke-width=\"2\"/>\
             <text x=\"{}\" y=\"{}\" font-size=\"10\" fill=\"#333\">{}</text></g>",
            fmt_px(x),
            fmt_px(ly),
            fmt_px(x + 14.0),
            fmt_px(ly),
            tendon_color(ti),
            fmt_px(x + 17.0),
            fmt_px(ly + 3.5),
            escape(&t.name)
        );
        x += w;
    }
    (s, ly - y)
}

fn open_svg(layout: &Layout, extra_height_px: f64) -> String {
    let h = layout.height_px + extra_height_px;
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">\n<rect width=\"100%\" height=\"100%\" fill=\"#fff\"/>\n",
        w = fmt_px(layout.width_px),
        h = fmt_px(h),
    )
}

/// A whole SVG document of one pose, with view titles, a legend and a scale bar.
pub fn document(hand: &Hand, q: &[f64], layout: &Layout, title: &str) -> Result<String, RenderError> {
    let (fixed, extra_px) = static_parts(hand, layout, title);
    let mut s = open_svg(layout, extra_px);
    s.push_str(&fixed);
    s.push_str(&draw_frame(hand, q, layout)?);
    s.push_str("</svg>\n");
    Ok(s)
}

/// An SVG that shows `frames` (joint vectors) one after another, `frame_time_s` each, looping.
pub fn animated_document(
    hand: &Hand,
    frames: &[Vec<f64>],
    frame_time_s: f64,
    layout: &Layout,
    title: &str,
) -> Result<String, RenderError> {
    if frames.is_empty() || !frame_time_s.is_finite() || frame_time_s <= 0.0 {
        return Err(RenderError::EmptyAnimation { frames: frames.len(), frame_time_s });
    }
    let n = frames.len();
    let total = frame_time_s * n as f64;
    let (fixed, extra_px) = static_parts(hand, layout, title);
    let mut s = open_svg(layout, extra_px);
    s.push_str(&fixed);
    for (i, q) in frames.iter().enumerate() {
        let frame = draw_frame(hand, q, layout)?;
        let k = |i: usize| format!("{:.6}", i as f64 / n as f64);
        let (values, times) = match (i, n) {
            (_, 1) => ("visible".to_string(), "0".to_string()),
            (0, _) => ("visible;hidden".to_string(), format!("0;{}", k(1))),
            (i, n) if i == n - 1 => ("hidden;visible".to_string(), format!("0;{}", k(i))),
            (i, _) => ("hidden;visible;hidden".to_string(), format!("0;{};{}", k(i), k(i + 1))),
        };
        let _ = writeln!(
            s,
            "<g visibility=\"{}\"><animate attributeName=\"visibility\" values=\"{values}\" keyTimes=\"{times}\" dur=\"{total}s\" calcMode=\"discrete\" repeatCount=\"indefinite\"/>",
            if i == 0 { "visible" } else { "hidden" }
        );
        s.push_str(&frame);
        s.push_str("</g>\n");
    }
    s.push_str("</svg>\n");
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::hand::tests::shipped_hands as shipped;

    #[test]
    fn the_drawing_is_well_formed_with_both_views_and_one_path_per_tendon_in_each() {
        for hand in shipped() {
            let layout = Layout::for_hand(&hand, 2.0);
            let q = hand.poses.last().map_or_else(|| hand.rest_pose(), |p| p.joints_rad.clone());
            let svg = document(&hand, &q, &layout, &hand.name).unwrap();
            let doc = roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{}: {e}", hand.name));
            let views: Vec<_> = doc.descendants().filter(|n| n.attribute("class") == Some("view")).collect();
            let ids: Vec<_> = views.iter().filter_map(|v| v.attribute("data-view")).collect();
            assert_eq!(ids, ["palm", "side"], "{}", hand.name);
            for v in &views {
                for t in &hand.tendons {
                    let paths = v
                        .descendants()
                        .filter(|n| {
                            n.has_tag_name("path")
                                && n.attribute("class") == Some("tendon")
                                && n.attribute("data-tendon") == Some(&t.name)
                        })
                        .count();
                    assert_eq!(
                        paths,
                        t.slips.len(),
                        "{}: tendon {} in view {:?}",
                        hand.name,
                        t.name,
                        v.attribute("data-view")
                    );
                }
                let bones = v.descendants().filter(|n| n.attribute("class") == Some("bone")).count();
                let segments: usize = hand.chains.iter().map(|c| c.model.segment_count).sum();
                assert_eq!(bones, segments, "{}", hand.name);
                let joints = v.descendants().filter(|n| n.attribute("class") == Some("joint")).count();
                let moving: usize = hand
                    .chains
                    .iter()
                    .map(|c| {
                        c.model.segments[..c.model.segment_count].iter().filter(|s| s.joint_count > 0).count()
                    })
                    .sum();
                assert_eq!(joints, moving, "{}", hand.name);
            }
            assert!(doc.descendants().any(|n| n.attribute("class") == Some("scale-bar")));
            for c in &hand.chains {
                assert!(svg.contains(&format!(">{}</text>", c.name)), "{}: no label {}", hand.name, c.name);
            }
        }
    }

    #[test]
    fn every_point_of_every_pose_lies_inside_its_panel() {
        for hand in shipped() {
            let layout = Layout::for_hand(&hand, 1.0);
            for pose in hand.poses.iter().map(|p| p.joints_rad.clone()).chain([hand.rest_pose()]) {
                let sc = scene(&hand, &pose).unwrap();
                for (vi, view) in View::ALL.iter().enumerate() {
                    let pts = sc
                        .bones
                        .iter()
                        .flat_map(|b| b.1.iter().map(|p| p.0))
                        .chain(sc.tendons.iter().flat_map(|t| t.1.clone()));
                    for p in pts {
                        let px = layout.px_of(vi, view.project(p));
                        let o = layout.panel_origin_px[vi];
                        let size = layout.window_size_mm[vi] * layout.px_per_mm;
                        assert!(
                            px.x >= o.x && px.y >= o.y && px.x <= o.x + size.x && px.y <= o.y + size.y,
                            "{}: {p} outside view {vi}",
                            hand.name
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn flexing_a_finger_moves_its_tip_palmar_in_the_side_view_only_and_up_the_page_is_distal() {
        let hand = Hand::load(format!("{}/hands/test-finger.ron", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let open = hand
            .pose_from_degrees(&[("index.mcp_flex", 0.0), ("index.pip", 0.0), ("index.dip", 0.0)])
            .unwrap();
        let bent = hand
            .pose_from_degrees(&[("index.mcp_flex", 60.0), ("index.pip", 0.0), ("index.dip", 0.0)])
            .unwrap();
        let tip = |q: &[f64]| scene(&hand, q).unwrap().bones[0].1.last().unwrap().0;
        let (a, b) = (tip(&open), tip(&bent));
        // Side view: dorsal (+z) is to the right, so flexion moves the tip left.
        assert!(View::Side.project(b).x < View::Side.project(a).x - 10.0);
        // Palm view: the flexion is along the line of sight; x does not change.
        assert!((View::PalmSide.project(b).x - View::PalmSide.project(a).x).abs() < 1e-9);
        assert!(View::PalmSide.project(a).y > 100.0, "the open finger points up the page");
    }

    #[test]
    fn an_animation_shows_each_frame_in_turn_and_refuses_an_empty_one() {
        let hand = Hand::load(format!("{}/hands/robot-hand.ron", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let layout = Layout::for_hand(&hand, 1.5);
        let frames: Vec<Vec<f64>> = hand.poses.iter().map(|p| p.joints_rad.clone()).collect();
        let svg = animated_document(&hand, &frames, 0.25, &layout, "poses").unwrap();
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let anims: Vec<_> = doc.descendants().filter(|n| n.has_tag_name("animate")).collect();
        assert_eq!(anims.len(), frames.len());
        assert_eq!(doc.descendants().filter(|n| n.attribute("class") == Some("frame")).count(), frames.len());
        assert!(anims
            .iter()
            .all(|a| a.attribute("dur") == Some(&*format!("{}s", 0.25 * frames.len() as f64))));
        assert_eq!(
            animated_document(&hand, &[], 0.25, &layout, "x").unwrap_err(),
            RenderError::EmptyAnimation { frames: 0, frame_time_s: 0.25 }
        );
    }
}
