//! Drawing a hand with a wrist: the forearm stays still, the hand moves with the wrist, and
//! every line stays inside its panel.

use crate::support::finger_on_a_wrist::finger_on_a_wrist;
use tendon::render::{document, Layout};

/// The numbers of every `d="M x y L x y ..."` path and every line endpoint of one view.
fn view_points(svg: &str, view: &str) -> Vec<(f64, f64)> {
    let doc = roxmltree::Document::parse(svg).unwrap();
    let v = doc.descendants().find(|n| n.attribute("data-view") == Some(view)).unwrap();
    let mut pts = Vec::new();
    for n in v.descendants() {
        if let Some(d) = n.attribute("d") {
            let nums: Vec<f64> =
                d.split(['M', 'L', ' ']).filter(|s| !s.is_empty()).map(|s| s.parse().unwrap()).collect();
            pts.extend(nums.chunks(2).map(|c| (c[0], c[1])));
        }
        if n.has_tag_name("line") {
            for (x, y) in [("x1", "y1"), ("x2", "y2")] {
                pts.push((
                    n.attribute(x).unwrap().parse().unwrap(),
                    n.attribute(y).unwrap().parse().unwrap(),
                ));
            }
        }
    }
    pts
}

#[test]
fn a_wrist_hand_draws_inside_its_panels_and_the_fingertip_moves_with_the_wrist() {
    let hand = finger_on_a_wrist();
    let layout = Layout::for_hand(&hand, 2.0);
    let mut tips = Vec::new();
    for (flex, dev) in [(0.0, 0.0), (60.0, 0.0), (-50.0, 25.0)] {
        let q = hand.pose_from_degrees(&[("wrist.flex", flex), ("wrist.dev", dev)]).unwrap();
        let svg = document(&hand, &q, &layout, "wrist").unwrap();
        for (vi, view) in ["palm", "side"].iter().enumerate() {
            let o = layout.panel_origin_px[vi];
            let size = layout.window_size_mm[vi] * layout.px_per_mm;
            for (x, y) in view_points(&svg, view) {
                assert!(
                    x >= o.x - 0.01
                        && y >= o.y - 0.01
                        && x <= o.x + size.x + 0.01
                        && y <= o.y + size.y + 0.01,
                    "wrist ({flex}, {dev}): ({x}, {y}) outside the {view} panel"
                );
            }
        }
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let side = doc.descendants().find(|n| n.attribute("data-view") == Some("side")).unwrap();
        let label = side
            .descendants()
            .find(|n| n.attribute("class") == Some("label") && n.text() == Some("index"))
            .unwrap();
        tips.push((
            label.attribute("x").unwrap().parse::<f64>().unwrap(),
            label.attribute("y").unwrap().parse::<f64>().unwrap(),
        ));
    }
    // Wrist flexion about the forearm's x axis swings the finger in the side view.
    assert!((tips[0].0 - tips[1].0).abs() > 20.0, "{tips:?}");
    assert!((tips[0].0 - tips[2].0).abs() > 20.0, "{tips:?}");
}
