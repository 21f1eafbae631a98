use super::*;

fn shipped(name: &str) -> String {
    let path = format!("{}/hands/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The shipped finger, five-finger hand and human hand, for the tests of the layers above.
pub(crate) fn shipped_hands() -> Vec<Hand> {
    ["test-finger", "robot-hand", "human"]
        .iter()
        .map(|n| Hand::from_ron_str(&shipped(&format!("{n}.ron"))).unwrap_or_else(|e| panic!("{n}: {e}")))
        .collect()
}

#[test]
fn test_finger_loads() {
    let hand = Hand::from_ron_str(&shipped("test-finger.ron")).unwrap();
    assert_eq!(hand.joint_count(), 4);
    assert_eq!(hand.tendon_count(), 5);
}

#[test]
fn robot_hand_loads() {
    let hand = Hand::from_ron_str(&shipped("robot-hand.ron")).unwrap();
    assert_eq!(hand.chains.len(), 5);
    assert_eq!(hand.tendon_count(), 20);
    let ids: Vec<u8> = hand.tendons.iter().map(|t| t.spool.servo_id).collect();
    assert_eq!(ids, (1..=20).collect::<Vec<u8>>());
    assert!(hand.joint_index("index.mcp_flex").is_some());
    assert!(hand.pose("fist").is_some());
}

const SMALL: &str = r#"Hand(
    name: "small",
    fingers: [
        Finger(
            name: "index",
            base: (translation_mm: (0.0, 0.0, 0.0), rotation_zyx_deg: (90.0, 0.0, 0.0)),
            segments: [
                (name: "metacarpal", length_mm: 60.0),
                (name: "proximal", length_mm: 40.0, joints: [
                    (name: "mcp_flex", axis: (0.0, 1.0, 0.0), limits_deg: (-20.0, 90.0),
                     stiffness_nmm_per_rad: 40.0),
                ]),
            ],
        ),
    ],
    tendons: [
        (
            name: "flexor",
            spool: (servo_id: 1, radius_mm: 8.0, winding: Positive),
            length_limits_mm: (10.0, 100.0),
            max_tension_n: 40.0,
            stiffness_n_per_mm: 40.0,
            routing: Path((points: [
                (body: "index.metacarpal", at_mm: (40.0, 0.0, -8.0)),
                (body: "index.proximal", at_mm: (20.0, 0.0, -8.0)),
            ])),
        ),
    ],
)"#;

fn with(from: &str, to: &str) -> String {
    assert!(SMALL.contains(from), "{from}");
    SMALL.replacen(from, to, 1)
}

fn line_of(src: &str, needle: &str) -> usize {
    src[..src.find(needle).unwrap()].matches('\n').count() + 1
}

#[test]
fn the_small_hand_loads() {
    let hand = Hand::from_ron_str(SMALL).unwrap();
    assert_eq!(hand.joints[0].name, "index.mcp_flex");
    assert_eq!(hand.tendons[0].crossed, vec![0]);
}

#[test]
fn an_unknown_field_is_reported_with_line_and_column() {
    let src = with("length_mm: 40.0,", "length_mm: 40.0, colour: 3,");
    let err = Hand::from_ron_str(&src).unwrap_err();
    let HandError::Parse { at, message } = &err else { panic!("{err}") };
    assert_eq!(at.line, line_of(&src, "colour"));
    assert!(message.contains("colour"), "{message}");
}

#[test]
fn an_inverted_limit_names_the_joint_and_its_line() {
    let src = with("(-20.0, 90.0)", "(90.0, -20.0)");
    let err = Hand::from_ron_str(&src).unwrap_err();
    match &err {
        HandError::LimitInverted { at, joint, min_deg, max_deg } => {
            assert_eq!(joint, "index.mcp_flex");
            assert_eq!((*min_deg, *max_deg), (90.0, -20.0));
            assert_eq!(at.line, line_of(&src, "\"mcp_flex\""));
        }
        other => panic!("{other}"),
    }
}

#[test]
fn a_via_point_on_a_missing_body_names_it() {
    let src = with("\"index.proximal\", at_mm", "\"index.middle\", at_mm");
    let err = Hand::from_ron_str(&src).unwrap_err();
    match &err {
        HandError::UnknownBody { at, tendon, body, known } => {
            assert_eq!((tendon.as_str(), body.as_str()), ("flexor", "index.middle"));
            assert_eq!(at.line, line_of(&src, "\"index.middle\""));
            assert!(known.contains("index.proximal"), "{known}");
        }
        other => panic!("{other}"),
    }
}

#[test]
fn a_tendon_crossing_no_joint_is_refused() {
    let src = with("(body: \"index.proximal\", at_mm: (20.0", "(body: \"index.metacarpal\", at_mm: (20.0");
    let err = Hand::from_ron_str(&src).unwrap_err();
    match &err {
        HandError::CrossesNoJoint { at, tendon } => {
            assert_eq!(tendon, "flexor");
            assert_eq!(at.line, line_of(&src, "\"flexor\""));
        }
        other => panic!("{other}"),
    }
}

#[test]
fn duplicate_names_are_refused() {
    let src = with("name: \"proximal\"", "name: \"metacarpal\"");
    let err = Hand::from_ron_str(&src).unwrap_err();
    match &err {
        HandError::DuplicateName { at, what, name } => {
            assert_eq!((*what, name.as_str()), ("segment", "index.metacarpal"));
            // The second occurrence is the duplicate.
            let second = src.rfind("name: \"metacarpal\"").unwrap();
            assert_eq!(at.line, src[..second].matches('\n').count() + 1);
        }
        other => panic!("{other}"),
    }
    let two_tendons = SMALL.to_string();
    let t_start = two_tendons.find("        (\n            name: \"flexor\"").unwrap();
    let t_end = two_tendons.rfind("    ],\n)").unwrap();
    let tendon_text = &two_tendons[t_start..t_end];
    let doubled = format!("{}{}{}", &two_tendons[..t_end], tendon_text, &two_tendons[t_end..]);
    let err = Hand::from_ron_str(&doubled).unwrap_err();
    assert!(matches!(&err, HandError::DuplicateName { what: "tendon", .. }), "{err}");
}

#[test]
fn a_parse_error_reports_its_position() {
    let src = with("length_mm: 60.0", "length_mm: sixty");
    let err = Hand::from_ron_str(&src).unwrap_err();
    let at = err.position().unwrap();
    assert_eq!(at.line, line_of(&src, "sixty"));
}

#[test]
fn a_tendon_coupling_two_fingers_is_refused() {
    let src = SMALL.replacen(
        "    tendons: [",
        r#"    wrist: (base: (translation_mm: (0.0, 0.0, 0.0)), segments: [(name: "carpus", length_mm: 0.0,
        joints: [(name: "flex", axis: (1.0, 0.0, 0.0), limits_deg: (-60.0, 60.0), stiffness_nmm_per_rad: 100.0)])]),
    tendons: ["#,
        1,
    )
    .replacen("\"index.metacarpal\", at_mm: (40.0", "\"forearm\", at_mm: (40.0", 1);
    let err = Hand::from_ron_str(&src).unwrap_err();
    assert!(matches!(&err, HandError::CouplesChains { tendon, .. } if tendon == "flexor"), "{err}");
}

#[test]
fn out_of_range_values_are_refused_with_the_name() {
    for (from, to, name) in [
        ("length_mm: 40.0", "length_mm: -4.0", "proximal"),
        ("radius_mm: 8.0", "radius_mm: 0.0", "flexor"),
        ("stiffness_n_per_mm: 40.0", "stiffness_n_per_mm: -1.0", "flexor"),
        ("servo_id: 1", "servo_id: 253", "flexor"),
    ] {
        let err = Hand::from_ron_str(&with(from, to)).unwrap_err();
        let named = match &err {
            HandError::OutOfRange { name, .. } | HandError::Invalid { name, .. } => name,
            other => panic!("{to}: {other:?}"),
        };
        assert_eq!(named, name, "{to}: {err}");
        assert!(err.position().is_some());
    }
    let err = Hand::from_ron_str(&with("(10.0, 100.0)", "(100.0, 10.0)")).unwrap_err();
    assert!(matches!(err, HandError::LengthLimitInverted { .. }), "{err}");
}

/// Every number outside its physical range is refused by field, with the range and the
/// line of the item it belongs to (a segment of 1e200 mm once overflowed the solver).
#[test]
fn a_number_outside_its_physical_range_names_field_range_and_line() {
    let pulleys = r#"routing: Pulleys((length_at_zero_mm: 100.0, radii_mm: [("index.mcp_flex", 8.0)])),"#;
    let with_pulleys = |from: &str, to: &str| {
        let src = SMALL.replacen(
            r#"routing: Path((points: [
                (body: "index.metacarpal", at_mm: (40.0, 0.0, -8.0)),
                (body: "index.proximal", at_mm: (20.0, 0.0, -8.0)),
            ])),"#,
            pulleys,
            1,
        );
        assert!(src.contains(pulleys) && src.contains(from), "{from}");
        src.replacen(from, to, 1)
    };
    let cases = [
        (with("length_mm: 40.0", "length_mm: 1e200"), "proximal", "length_mm", ranges::SEGMENT_LENGTH_MM),
        (with("length_mm: 40.0", "length_mm: 501.0"), "proximal", "length_mm", ranges::SEGMENT_LENGTH_MM),
        (with("(-20.0, 90.0)", "(-20.0, 270.0)"), "\"mcp_flex\"", "limits_deg", ranges::JOINT_ANGLE_DEG),
        (with("(-20.0, 90.0)", "(-1e300, 90.0)"), "\"mcp_flex\"", "limits_deg", ranges::JOINT_ANGLE_DEG),
        (
            with("stiffness_nmm_per_rad: 40.0", "stiffness_nmm_per_rad: 1e9"),
            "\"mcp_flex\"",
            "stiffness_nmm_per_rad",
            ranges::JOINT_STIFFNESS_NMM_PER_RAD,
        ),
        (
            with("radius_mm: 8.0", "radius_mm: 800.0"),
            "\"flexor\"",
            "spool.radius_mm",
            ranges::SPOOL_RADIUS_MM,
        ),
        (with("radius_mm: 8.0", "radius_mm: 0.0"), "\"flexor\"", "spool.radius_mm", ranges::SPOOL_RADIUS_MM),
        (with("(10.0, 100.0)", "(0.0, 100.0)"), "\"flexor\"", "length_limits_mm", ranges::TENDON_LENGTH_MM),
        (with("(10.0, 100.0)", "(10.0, 1e200)"), "\"flexor\"", "length_limits_mm", ranges::TENDON_LENGTH_MM),
        (
            with("max_tension_n: 40.0", "max_tension_n: 1e12"),
            "\"flexor\"",
            "max_tension_n",
            ranges::TENSION_LIMIT_N,
        ),
        (
            with("stiffness_n_per_mm: 40.0", "stiffness_n_per_mm: 0.0"),
            "\"flexor\"",
            "stiffness_n_per_mm",
            ranges::TENDON_STIFFNESS_N_PER_MM,
        ),
        (
            with("at_mm: (20.0, 0.0, -8.0)", "at_mm: (20.0, 0.0, -8e9)"),
            "\"index.proximal\"",
            "at_mm",
            ranges::COORDINATE_MM,
        ),
        (
            with("translation_mm: (0.0, 0.0, 0.0)", "translation_mm: (0.0, 1e200, 0.0)"),
            "\"index\"",
            "base.translation_mm",
            ranges::COORDINATE_MM,
        ),
        (
            with("rotation_zyx_deg: (90.0, 0.0, 0.0)", "rotation_zyx_deg: (90.0, 0.0, 1e200)"),
            "\"index\"",
            "base.rotation_zyx_deg",
            ranges::BASE_ROTATION_DEG,
        ),
        (with_pulleys("8.0)]", "80.0)]"), "\"index.mcp_flex\"", "radii_mm", ranges::MOMENT_ARM_MM),
        (
            with_pulleys("length_at_zero_mm: 100.0", "length_at_zero_mm: -5.0"),
            "\"flexor\"",
            "length_at_zero_mm",
            ranges::TENDON_LENGTH_MM,
        ),
    ];
    for (src, item, expected_field, expected_range) in cases {
        let err = Hand::from_ron_str(&src).unwrap_err();
        let HandError::OutOfRange { at, field, range, .. } = &err else { panic!("{expected_field}: {err}") };
        assert_eq!((*field, *range), (expected_field, expected_range), "{err}");
        assert_eq!(at.line, line_of(&src, item), "{err}");
        // The hand file's one wording check: the message names the range.
        assert!(err.to_string().contains(&expected_range.to_string()), "{err}");
    }
}

#[test]
fn a_hand_name_must_be_safe_as_a_file_name() {
    for name in ["../../tmp/x", "/etc/passwd", ".hidden", "a b", ""] {
        let src = with("name: \"small\"", &format!("name: {name:?}"));
        let err = Hand::from_ron_str(&src).unwrap_err();
        let HandError::UnsafeName { at, name: got } = &err else { panic!("{name}: {err}") };
        assert_eq!((got.as_str(), at.line), (name, 2), "{err}");
    }
    assert!(Hand::from_ron_str(&with("name: \"small\"", "name: \"small_v2.1-b\"")).is_ok());
}

#[test]
fn a_joint_given_twice_in_a_pose_is_refused() {
    let hand = Hand::from_ron_str(SMALL).unwrap();
    let err = hand.pose_from_degrees(&[("index.mcp_flex", 10.0), ("index.mcp_flex", 20.0)]).unwrap_err();
    assert_eq!(err, PoseError::GivenTwice { joint: "index.mcp_flex".into() });
    let err = hand.targets_from_degrees(&[("index.mcp_flex", f64::NAN)]).unwrap_err();
    assert!(matches!(err, PoseError::NotFinite { .. }), "{err}");
    // Targets past a limit are the controller's to clamp.
    let q = hand.targets_from_degrees(&[("index.mcp_flex", 120.0)]).unwrap();
    assert!((q[0] - 120f64.to_radians()).abs() < 1e-12);
}

#[test]
fn poses_with_unknown_joints_or_outside_limits_are_refused() {
    let src =
        SMALL.replacen("\n)", "\n    poses: [(name: \"bad\", joints_deg: [(\"index.pip\", 10.0)])],\n)", 1);
    let err = Hand::from_ron_str(&src).unwrap_err();
    assert!(matches!(&err, HandError::UnknownJoint { joint, .. } if joint == "index.pip"), "{err}");
    let src = SMALL.replacen(
        "\n)",
        "\n    poses: [(name: \"far\", joints_deg: [(\"index.mcp_flex\", 120.0)])],\n)",
        1,
    );
    let err = Hand::from_ron_str(&src).unwrap_err();
    // The pose's own refusal reaches the hand file as text: no variant carries the angle.
    assert!(
        matches!(&err, HandError::Invalid { name, problem, .. } if name == "far" && problem.contains("120")),
        "{err:?}"
    );
}

#[test]
fn every_shipped_hand_parses_and_validates() {
    let dir = format!("{}/hands", env!("CARGO_MANIFEST_DIR"));
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "ron") {
            let hand = Hand::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            for p in &hand.poses {
                hand.check_pose(&p.joints_rad).unwrap();
            }
            hand.check_pose(&hand.rest_pose()).unwrap();
            n += 1;
        }
    }
    assert!(n >= 3, "expected the three shipped hands, found {n}");
}

#[test]
fn the_abduction_range_shrinks_as_the_mcp_flexes() {
    let hand = Hand::from_ron_str(&shipped("test-finger.ron")).unwrap();
    // k = 0.6, abduction +-20 deg, flexion max 90 deg: at full flexion +-8 deg remain.
    assert!(hand.pose_from_degrees(&[("index.mcp_abd", 19.0), ("index.mcp_flex", 0.0)]).is_ok());
    let err = hand.pose_from_degrees(&[("index.mcp_abd", 10.0), ("index.mcp_flex", 90.0)]).unwrap_err();
    match err {
        PoseError::OutOfLimits { joint, max_deg, .. } => {
            assert_eq!(joint, "index.mcp_abd");
            assert!((max_deg - 8.0).abs() < 1e-9, "{max_deg}");
        }
        other => panic!("{other}"),
    }
    let m = &hand.chains[0].model;
    let mut q = [20f64.to_radians(), 45f64.to_radians(), 0.0, 0.0];
    m.clamp(&mut q);
    assert!((q[0].to_degrees() - 20.0 * (1.0 - 0.6 * 0.5)).abs() < 1e-9);
}

#[test]
fn a_coupled_follower_moves_with_its_leader_and_cannot_be_set_alone() {
    let hand = Hand::from_ron_str(&shipped("robot-hand.ron")).unwrap();
    let q = hand.pose_from_degrees(&[("index.pip", 50.0)]).unwrap();
    let dip = hand.joint_index("index.dip").unwrap();
    assert!((q[dip].to_degrees() - 40.0).abs() < 1e-9);
    let err = hand.pose_from_degrees(&[("index.dip", 10.0)]).unwrap_err();
    assert_eq!(err, PoseError::CoupledJoint { joint: "index.dip".into(), leader: "index.pip".into() });
    let mut broken = q.clone();
    broken[dip] += 0.1;
    assert!(matches!(hand.check_pose(&broken), Err(PoseError::CouplingBroken { .. })));
}

#[test]
fn an_unknown_joint_in_a_pose_lists_the_joints() {
    let hand = Hand::from_ron_str(&shipped("robot-hand.ron")).unwrap();
    let err = hand.pose_from_degrees(&[("index.knuckle", 10.0)]).unwrap_err();
    let PoseError::UnknownJoint { joint, known } = err else { panic!() };
    assert_eq!(joint, "index.knuckle");
    assert!(known.contains("index.mcp_flex") && known.contains("thumb.cmc_abd"));
}

/// The hand file names the winding (`Positive`, `Negative`); calibration files write the same
/// `spool::Winding` as `1` or `-1`.
#[test]
fn a_winding_is_written_by_name() {
    let err = Hand::from_ron_str(&with("winding: Positive", "winding: Sideways")).unwrap_err();
    let HandError::Parse { message, .. } = &err else { panic!("{err}") };
    assert_eq!(
        message,
        "Unexpected variant named `Sideways` in enum `Winding`, expected either `Positive` or `Negative` instead"
    );
    let err = Hand::from_ron_str(&with("winding: Positive", "winding: 1")).unwrap_err();
    assert!(matches!(&err, HandError::Parse { message, .. } if message.contains("\"1\"")), "{err}");
    let hand = Hand::from_ron_str(&with("winding: Positive", "winding: Negative")).unwrap();
    assert_eq!(hand.tendons[0].spool.winding, crate::spool::Winding::Negative);
}

/// Two one-joint fingers, a flexor that splits over both, an extensor on each, a link.
const TWO: &str = r#"Hand(
    name: "two",
    fingers: [
        Finger(name: "a", base: (translation_mm: (0.0, 0.0, 0.0), rotation_zyx_deg: (90.0, 0.0, 0.0)),
            segments: [(name: "m", length_mm: 60.0), (name: "p", length_mm: 40.0, joints: [
                (name: "flex", axis: (0.0, 1.0, 0.0), limits_deg: (-20.0, 90.0), stiffness_nmm_per_rad: 40.0)])]),
        Finger(name: "b", base: (translation_mm: (20.0, 0.0, 0.0), rotation_zyx_deg: (90.0, 0.0, 0.0)),
            segments: [(name: "m", length_mm: 60.0), (name: "p", length_mm: 40.0, joints: [
                (name: "flex", axis: (0.0, 1.0, 0.0), limits_deg: (-20.0, 90.0), stiffness_nmm_per_rad: 40.0)])]),
    ],
    tendons: [
        (name: "flexor", spool: (servo_id: 1, radius_mm: 8.0, winding: Positive),
         length_limits_mm: (10.0, 300.0), max_tension_n: 40.0, stiffness_n_per_mm: 40.0,
         routing: Slips([
            (name: "flex_a", weight: 3.0, routing: Pulleys((length_at_zero_mm: 100.0, radii_mm: [("a.flex", 8.0)]))),
            (name: "flex_b", weight: 1.0, routing: Pulleys((length_at_zero_mm: 100.0, radii_mm: [("b.flex", 8.0)]))),
         ])),
        (name: "ext_a", spool: (servo_id: 2, radius_mm: 8.0, winding: Positive),
         length_limits_mm: (10.0, 300.0), max_tension_n: 40.0, stiffness_n_per_mm: 40.0,
         routing: Pulleys((length_at_zero_mm: 100.0, radii_mm: [("a.flex", -8.0)]))),
        (name: "ext_b", spool: (servo_id: 3, radius_mm: 8.0, winding: Positive),
         length_limits_mm: (10.0, 300.0), max_tension_n: 40.0, stiffness_n_per_mm: 40.0,
         routing: Pulleys((length_at_zero_mm: 100.0, radii_mm: [("b.flex", -8.0)]))),
    ],
    links: [(between: ("ext_a", "ext_b"), stiffness_n_per_mm: 2.0, slack_mm: 0.5)],
)"#;

fn two_with(from: &str, to: &str) -> String {
    assert!(TWO.contains(from), "{from}");
    TWO.replacen(from, to, 1)
}

#[test]
fn a_split_tendon_loads_with_normalised_weights_and_one_group() {
    let hand = Hand::from_ron_str(TWO).unwrap();
    let t = &hand.tendons[0];
    assert!(t.splits());
    assert_eq!(t.slips.iter().map(|s| s.weight).collect::<Vec<_>>(), vec![0.75, 0.25]);
    assert_eq!(t.slips[1].chain, 1);
    assert_eq!(t.crossed, vec![0, 1]);
    assert_eq!(hand.groups.len(), 1);
    assert_eq!(hand.groups[0].chains, vec![0, 1]);
    assert_eq!(hand.groups[0].tendons, vec![0, 1, 2]);
    assert_eq!(hand.links[0].a, StringRef { tendon: 1, slip: 0 });
    assert_eq!(hand.links[0].force_n(1.5), 2.0);
    assert_eq!(hand.links[0].force_n(-0.25), 0.0);
    assert_eq!(hand.chains[1].tendon_ids, vec![0, 2]);
    assert_eq!(hand.chains[1].tendon_slips, vec![1, 0]);
    assert!(hand.share_a_chain(0, 2) && !hand.share_a_chain(1, 2));
    let alone = hand.with_independent_slips();
    assert_eq!(alone.tendon_count(), 4);
    assert!(alone.groups.is_empty() && alone.links.is_empty());
    assert_eq!(alone.chains[1].tendon_ids, vec![1, 3]);
}

#[test]
fn slips_and_links_are_checked_with_their_place() {
    let cases: Vec<(String, &str, &str)> = vec![
        (two_with("weight: 1.0, ", ""), "flexor", "give every slip a weight"),
        (two_with("\"b.flex\", 8.0", "\"a.flex\", 8.0"), "flex_b", "two slips of `flexor` on chain `a`"),
        (two_with("name: \"flex_b\"", "name: \"ext_a\""), "ext_a\", spool", "duplicate tendon or slip name"),
        (two_with("(\"ext_a\", \"ext_b\")", "(\"ext_a\", \"flexor\")"), "flexor", "names no such string"),
        (two_with("(\"ext_a\", \"ext_b\")", "(\"ext_a\", \"ext_a\")"), "ext_a", "two different strings"),
        (two_with("stiffness_n_per_mm: 2.0", "stiffness_n_per_mm: -2.0"), "ext_a", "stiffness_n_per_mm"),
        (two_with("weight: 3.0", "weight: 0.0"), "flex_a", "weight"),
        (
            two_with(
                "routing: Pulleys((length_at_zero_mm: 100.0, radii_mm: [(\"a.flex\", 8.0)]))",
                "routing: Slips([])",
            ),
            "flex_a",
            "cannot split again",
        ),
    ];
    for (src, name, says) in cases {
        let err = Hand::from_ron_str(&src).unwrap_err();
        let at = err.position().unwrap();
        assert!(err.to_string().contains(says), "{err}");
        // At the quoted name at fault (a duplicate at its second use).
        assert_eq!(at.line, line_of(&src, &format!("\"{name}")), "{err}");
    }
    let err = Hand::from_ron_str(&two_with("slack_mm: 0.5)", "slack_mm: 0.5, colour: 1)")).unwrap_err();
    assert!(matches!(&err, HandError::Parse { message, .. } if message.contains("colour")), "{err}");
}
