//! One test per step of the loader that has a failure of its own, calling the step directly.
//! Whole-file cases (every step in turn, shipped hands) are in `hand::tests`.

use super::*;

/// Two fingers, `index` and `ring`, of three segments: `metacarpal` fixed, `proximal` on
/// `mcp_abd` and `mcp_flex`, `distal` on `pip`; no tendons.
fn two_fingers_text() -> String {
    let joint = |name: &str, axis: &str, limits: &str| {
        format!("(name: \"{name}\", axis: {axis}, limits_deg: {limits}, stiffness_nmm_per_rad: 40.0)")
    };
    let finger = |name: &str, x_mm: f64| {
        let abd = joint("mcp_abd", "(0.0, 0.0, 1.0)", "(-20.0, 20.0)");
        let flex = joint("mcp_flex", "(0.0, 1.0, 0.0)", "(-20.0, 90.0)");
        let pip = joint("pip", "(0.0, 1.0, 0.0)", "(0.0, 100.0)");
        format!(
            "    Finger(name: \"{name}\", base: (translation_mm: ({x_mm:?}, 0.0, 0.0), rotation_zyx_deg: (90.0, 0.0, 0.0)),\n\
             \x20       segments: [(name: \"metacarpal\", length_mm: 60.0),\n\
             \x20           (name: \"proximal\", length_mm: 40.0, joints: [{abd},\n{flex}]),\n\
             \x20           (name: \"distal\", length_mm: 25.0, joints: [{pip}])]),\n"
        )
    };
    format!(
        "Hand(name: \"two\", fingers: [\n{}{}],\n    tendons: [],\n)",
        finger("index", 0.0),
        finger("ring", 20.0)
    )
}

fn line_of(src: &str, needle: &str) -> usize {
    src[..src.find(needle).unwrap_or_else(|| panic!("{needle}"))].matches('\n').count() + 1
}

fn ron<T: serde::de::DeserializeOwned>(text: &str) -> T {
    ron_file::parse(text, Optionals::Bare).unwrap_or_else(|e| panic!("{e}: {text}"))
}

/// The two fingers' chains, through step 2.
fn two_fingers() -> Chains {
    let text = two_fingers_text();
    let file = parse(&text).unwrap();
    build_chains(&chain_specs(&file), &mut Places::new(&text)).unwrap()
}

/// A tendon on spool 1 with `routing`, as the text it is parsed from.
fn tendon_text(routing: &str) -> String {
    format!(
        "(name: \"flexor\", spool: (servo_id: 1, radius_mm: 8.0, winding: Positive),\n \
         length_limits_mm: (10.0, 100.0), max_tension_n: 40.0, stiffness_n_per_mm: 40.0,\n \
         routing: {routing})"
    )
}

fn problem(err: &HandError) -> &str {
    match err {
        HandError::Invalid { problem, .. } => problem,
        other => panic!("not Invalid: {other}"),
    }
}

#[test]
fn parse_reports_a_syntax_error_at_its_line_and_column() {
    let src = "Hand(\n  name: \"x\",\n  fingers: [],\n  tendons: [] ]\n)";
    let err = parse(src).unwrap_err();
    let HandError::Parse { at, .. } = err else { panic!("{err}") };
    assert_eq!((at.line, at.column), (4, 15));
}

#[test]
fn check_name_refuses_a_name_that_leaves_calib_and_points_at_it() {
    let src = "Hand(\n    name: \"../x\",\n)";
    let err = check_name("../x", &Places::new(src)).unwrap_err();
    assert!(matches!(&err, HandError::UnsafeName { at, name } if at.line == 2 && name == "../x"), "{err}");
    assert!(check_name("robot-hand", &Places::new(src)).is_ok());
}

#[test]
fn check_chain_refuses_reserved_dotted_duplicate_names_and_a_wrong_segment_count() {
    let text = two_fingers_text();
    let file = parse(&text).unwrap();
    let built = two_fingers();
    let at = FilePos { line: 7, column: 3 };
    let spec = |name| ChainSpec {
        name,
        kind: ChainKind::Finger,
        base: &file.fingers[0].base,
        segments: &file.fingers[0].segments,
    };
    for name in ["palm", "forearm", "wrist"] {
        assert_eq!(
            problem(&check_chain(&spec(name), at, &[]).unwrap_err()),
            "is a reserved name (palm, forearm, wrist)"
        );
    }
    for name in ["a.b", ""] {
        let err = check_chain(&spec(name), at, &[]).unwrap_err();
        assert!(problem(&err).contains("non-empty and contain no '.'"), "{err}");
    }
    let err = check_chain(&spec("ring"), at, &built.chains).unwrap_err();
    assert!(
        matches!(&err, HandError::DuplicateName { what: "finger", name, at: a } if name == "ring" && *a == at)
    );
    let wrist = ChainSpec { kind: ChainKind::Wrist, ..spec("wrist") };
    assert!(check_chain(&wrist, at, &built.chains).is_ok(), "the wrist may be called wrist");
    let six = vec![file.fingers[0].segments[0].clone(); MAX_SEGMENTS + 1];
    for segments in [&[][..], &six[..]] {
        let err = check_chain(&ChainSpec { segments, ..spec("thumb") }, at, &[]).unwrap_err();
        assert!(problem(&err).starts_with("needs 1 to 5 segments"), "{err}");
    }
}

#[test]
fn build_chain_refuses_a_duplicate_segment_or_joint_and_a_sixth_joint() {
    let text = two_fingers_text();
    let file = parse(&text).unwrap();
    let index = &file.fingers[0];
    let spec = |segments| ChainSpec { name: "index", kind: ChainKind::Finger, base: &index.base, segments };
    let mut places = Places::new(&text);

    let mut twice = index.segments.clone();
    twice[2].name = "proximal".into();
    let err = build_chain(0, &spec(&twice), &mut Vec::new(), &mut places).unwrap_err();
    assert!(
        matches!(&err, HandError::DuplicateName { what: "segment", name, .. } if name == "index.proximal")
    );

    let mut twice = index.segments.clone();
    twice[2].joints[0].name = "mcp_flex".into();
    let err = build_chain(0, &spec(&twice), &mut Vec::new(), &mut places).unwrap_err();
    assert!(matches!(&err, HandError::DuplicateName { what: "joint", name, .. } if name == "index.mcp_flex"));

    let mut six = index.segments.clone();
    six[1].joints = (0..MAX_JOINTS + 1)
        .map(|k| JointFile { name: format!("j{k}"), ..index.segments[1].joints[0].clone() })
        .collect();
    let err = build_chain(0, &spec(&six), &mut Vec::new(), &mut places).unwrap_err();
    assert!(matches!(&err, HandError::Invalid { name, .. } if name == "index.j5"), "{err}");
    assert_eq!(problem(&err), "a chain has at most 5 joints");

    let mut joints = Vec::new();
    let chain = build_chain(1, &spec(&index.segments), &mut joints, &mut places).unwrap();
    assert_eq!((chain.model.joint_count, chain.model.segments[2].first_joint), (3, 2));
    assert_eq!(joints[2], JointInfo { name: "index.pip".into(), chain: 1, local: 2 });
}

#[test]
fn build_joint_refuses_a_degenerate_axis_inverted_limits_and_a_rest_outside_them() {
    let at = FilePos { line: 3, column: 9 };
    let joint = |fields: &str| -> JointFile {
        ron(&format!("(name: \"pip\", stiffness_nmm_per_rad: 1.0, {fields})"))
    };
    for axis in ["(0.0, 0.0, 0.0)", "(inf, 0.0, 0.0)", "(1e300, 1e300, 0.0)"] {
        let jf = joint(&format!("axis: {axis}, limits_deg: (0.0, 90.0)"));
        let err = build_joint(&jf, 1, at, "index.pip").unwrap_err();
        assert!(problem(&err).ends_with("must be finite and nonzero"), "{axis}: {err}");
    }
    let jf = joint("axis: (0.0, 1.0, 0.0), limits_deg: (90.0, 0.0)");
    let err = build_joint(&jf, 1, at, "index.pip").unwrap_err();
    assert!(matches!(err, HandError::LimitInverted { min_deg: 90.0, max_deg: 0.0, .. }), "{err}");
    let jf = joint("axis: (0.0, 1.0, 0.0), limits_deg: (0.0, 90.0), rest_deg: -5.0");
    let err = build_joint(&jf, 1, at, "index.pip").unwrap_err();
    assert_eq!(problem(&err), "rest angle -5 deg is outside [0, 90] deg");
    let jf = joint("axis: (0.0, 2.0, 0.0), limits_deg: (0.0, 90.0), rest_deg: 45.0");
    let j = build_joint(&jf, 1, at, "index.pip").unwrap();
    assert_eq!((j.axis, j.segment, j.rest_rad), (DVec3::Y, 1, 45f64.to_radians()));
}

#[test]
fn constrain_refuses_unknown_or_repeated_joints_and_a_coupling_that_cannot_hold() {
    let cases = [
        ("abduction_limit: (abduction: \"mcp_abd\", flexion: \"knuckle\", k: 0.5)", "knuckle"),
        ("coupling: (follower: \"dip\", leader: \"pip\", ratio: 0.5)", "dip"),
    ];
    for (constraint, unknown) in cases {
        let src =
            two_fingers_text().replacen("name: \"index\",", &format!("name: \"index\", {constraint},"), 1);
        let file = parse(&src).unwrap();
        let mut built = build_chains(&chain_specs(&file), &mut Places::new(&src)).unwrap();
        let err = constrain(&file.fingers, &mut built, &Places::new(&src)).unwrap_err();
        let HandError::UnknownJoint { at, owner, joint, known } = &err else { panic!("{err}") };
        assert_eq!((owner.as_str(), joint.as_str()), ("index", unknown));
        assert_eq!(known, "index.mcp_abd, index.mcp_flex, index.pip");
        assert_eq!(at.line, line_of(&src, unknown));
    }
    let refused = [
        ("abduction_limit: (abduction: \"mcp_abd\", flexion: \"mcp_flex\", k: 1.5)", "must be in [0, 1]"),
        ("abduction_limit: (abduction: \"mcp_abd\", flexion: \"mcp_abd\", k: 0.5)", "joints distinct"),
        ("coupling: (follower: \"pip\", leader: \"pip\", ratio: 0.5)", "two distinct joints"),
        ("coupling: (follower: \"pip\", leader: \"mcp_abd\", ratio: 0.5)", "ranges do not overlap"),
        (
            "abduction_limit: (abduction: \"mcp_abd\", flexion: \"mcp_flex\", k: 0.5), \
             coupling: (follower: \"mcp_flex\", leader: \"pip\", ratio: 0.5)",
            "cannot be in the abduction limit",
        ),
    ];
    for (constraints, expected) in refused {
        // The pip's range leaves out zero: mcp_abd's range, through 0.5, does not reach it.
        let src = two_fingers_text()
            .replacen("name: \"index\",", &format!("name: \"index\", {constraints},"), 1)
            .replacen("limits_deg: (0.0, 100.0)", "limits_deg: (30.0, 100.0), rest_deg: 30.0", 1);
        let file = parse(&src).unwrap();
        let mut built = build_chains(&chain_specs(&file), &mut Places::new(&src)).unwrap();
        let err = constrain(&file.fingers, &mut built, &Places::new(&src)).unwrap_err();
        assert!(problem(&err).contains(expected), "{constraints}: {err}");
        assert_eq!(err.position(), Some(built.at[0]), "{err}");
    }
}

#[test]
fn bodies_are_fixed_until_the_first_joint_of_a_finger() {
    let built = two_fingers();
    let bodies = Bodies::of(&built.chains, false);
    assert_eq!(
        bodies.known(),
        "palm, index.metacarpal, index.proximal, index.distal, ring.metacarpal, ring.proximal, ring.distal"
    );
    assert!(matches!(bodies.find("index.metacarpal"), Some(Body::Hand(_))));
    assert!(matches!(bodies.find("index.distal"), Some(Body::Moving { chain: 0, segment: 2 })));
    assert!(bodies.find("forearm").is_none());
    assert!(matches!(Bodies::of(&built.chains, true).find("forearm"), Some(Body::Forearm)));
}

#[test]
fn path_routing_refuses_unknown_bodies_too_few_points_two_chains_and_no_joint() {
    let built = two_fingers();
    let bodies = Bodies::of(&built.chains, false);
    let route = |points: &str| {
        let text = tendon_text(&format!("Path((points: [{points}]))"));
        let tf: TendonFile = ron(&text);
        let RoutingFile::Path(p) = &tf.routing else { unreachable!() };
        let at = FilePos { line: 1, column: 8 };
        path_routing(&tf, p, at, &bodies, None, &built.chains, &mut Places::new(&text))
    };
    let point = |body: &str| format!("(body: \"{body}\", at_mm: (1.0, 0.0, -8.0)),");

    let err = route(&[point("palm"), point("index.middle")].concat()).unwrap_err();
    let HandError::UnknownBody { body, known, .. } = &err else { panic!("{err}") };
    assert_eq!(body, "index.middle");
    assert_eq!(known, &bodies.known());

    assert_eq!(problem(&route(&point("index.distal")).unwrap_err()), "a path needs 2 to 10 points");
    let err = route(&[point("index.distal"), point("ring.proximal")].concat()).unwrap_err();
    assert!(matches!(&err, HandError::CouplesChains { chains, .. } if chains == "index, ring"), "{err}");
    let err = route(&[point("palm"), point("index.metacarpal")].concat()).unwrap_err();
    assert!(matches!(&err, HandError::CrossesNoJoint { .. }), "{err}");

    let routed = route(&[point("index.metacarpal"), point("index.proximal")].concat()).unwrap();
    assert_eq!((routed.chain, routed.crossed_local.as_slice()), (0, &[0, 1][..]));
    assert_eq!(routed.point_bodies, ["index.metacarpal", "index.proximal"]);
}

#[test]
fn muscle_toward_needs_a_fixed_first_body_and_a_direction() {
    let built = two_fingers();
    let bodies = Bodies::of(&built.chains, false);
    let route = |first: &str, toward: &str| {
        let text = tendon_text(&format!(
            "Path((muscle_toward: {toward}, points: [\n(body: \"{first}\", at_mm: (1.0, 0.0, 0.0)),\n\
             (body: \"index.distal\", at_mm: (1.0, 0.0, 0.0))]))"
        ));
        let tf: TendonFile = ron(&text);
        let RoutingFile::Path(p) = &tf.routing else { unreachable!() };
        let at = FilePos { line: 1, column: 8 };
        (path_routing(&tf, p, at, &bodies, None, &built.chains, &mut Places::new(&text)), text)
    };
    let (err, text) = route("index.proximal", "(-1.0, 0.0, 0.0)");
    let err = err.unwrap_err();
    assert_eq!(problem(&err), "muscle_toward needs the first point on a fixed body");
    assert_eq!(err.position().unwrap().line, line_of(&text, "\"index.proximal\""));
    let (err, _) = route("index.metacarpal", "(0.0, 0.0, 0.0)");
    assert_eq!(problem(&err.unwrap_err()), "muscle_toward must be finite and nonzero");
    let (routed, _) = route("index.metacarpal", "(0.0, -3.0, 0.0)");
    let Routing::Path { muscle_toward: Some(v), .. } = routed.unwrap().routing else { panic!() };
    // The index base is turned 90 deg about z: the metacarpal's -y is the base frame's -y.
    assert!((v - DVec3::NEG_Y).length() < 1e-12, "{v}");
}

#[test]
fn pulley_routing_refuses_unknown_repeated_cross_chain_and_zero_radii() {
    let built = two_fingers();
    let route = |radii: &str| {
        let text = tendon_text(&format!("Pulleys((length_at_zero_mm: 50.0, radii_mm: [{radii}]))"));
        let tf: TendonFile = ron(&text);
        let RoutingFile::Pulleys(p) = &tf.routing else { unreachable!() };
        let at = FilePos { line: 1, column: 8 };
        pulley_routing(&tf, p, at, &built.chains, &built.joints, &mut Places::new(&text))
    };
    let err = route("(\"index.dip\", 5.0)").unwrap_err();
    let HandError::UnknownJoint { joint, known, .. } = &err else { panic!("{err}") };
    assert_eq!(joint, "index.dip");
    assert!(known.contains("index.pip") && known.contains("ring.mcp_flex"), "{known}");
    let err = route("(\"index.pip\", 5.0), (\"index.pip\", 4.0)").unwrap_err();
    assert_eq!(problem(&err), "joint `index.pip` listed twice");
    let err = route("(\"index.pip\", 5.0), (\"ring.mcp_flex\", 4.0)").unwrap_err();
    assert!(matches!(&err, HandError::CouplesChains { chains, .. } if chains == "index, ring"), "{err}");
    for radii in ["", "(\"index.pip\", 0.0)"] {
        assert!(matches!(route(radii).unwrap_err(), HandError::CrossesNoJoint { .. }), "{radii}");
    }
    let routed = route("(\"ring.mcp_flex\", 4.0)").unwrap();
    assert_eq!((routed.chain, routed.crossed_local.as_slice()), (1, &[1][..]));
}

#[test]
fn attach_refuses_a_tendon_past_the_chains_limit() {
    let mut chain = two_fingers().chains.remove(1);
    let tf: TendonFile = ron(&tendon_text("Pulleys((length_at_zero_mm: 50.0, radii_mm: []))"));
    let routed = Routed {
        chain: 1,
        routing: Routing::Pulleys { length_at_zero_mm: 50.0, radius_mm: [4.0, 0.0, 0.0, 0.0, 0.0] },
        crossed_local: vec![0],
        point_bodies: Vec::new(),
    };
    let at = FilePos { line: 1, column: 8 };
    for k in 0..MAX_TENDONS {
        assert_eq!(attach(&tf, &routed, 10 + k, 0, &mut chain, at).unwrap(), k);
    }
    let err = attach(&tf, &routed, 99, 0, &mut chain, at).unwrap_err();
    assert_eq!(problem(&err), "chain `ring` already has 8 tendons");
    assert_eq!(chain.tendon_ids, (10..18).collect::<Vec<_>>());
}

#[test]
fn puppet_order_defaults_to_distal_first_and_refuses_a_joint_not_crossed() {
    let built = two_fingers();
    let order = |puppet: &str| {
        let text = tendon_text("Pulleys((length_at_zero_mm: 50.0, radii_mm: []))").replacen(
            ")",
            &format!("), puppet_order: [{puppet}]"),
            1,
        );
        let tf: TendonFile = ron(&text);
        puppet_order(&tf, &[1, 2], &built.joints, &Places::new(&text))
    };
    assert_eq!(order("").unwrap(), [2, 1]);
    assert_eq!(order("\"index.mcp_flex\", \"index.pip\"").unwrap(), [1, 2]);
    let err = order("\"index.mcp_abd\"").unwrap_err();
    let HandError::UnknownJoint { joint, known, .. } = &err else { panic!("{err}") };
    assert_eq!(joint, "index.mcp_abd");
    assert_eq!(known, "joints the tendon crosses: index.mcp_flex, index.pip");
}

#[test]
fn build_pose_refuses_a_second_pose_of_a_name_and_names_an_unknown_joint() {
    let hand = Hand::from_ron_str(&two_fingers_text().replacen(
        "tendons: [],",
        r#"tendons: [(name: "f", spool: (servo_id: 1, radius_mm: 8.0, winding: Positive),
            length_limits_mm: (10.0, 100.0), max_tension_n: 40.0, stiffness_n_per_mm: 40.0,
            routing: Pulleys((length_at_zero_mm: 50.0, radii_mm: [("index.pip", 5.0)])))],"#,
        1,
    ))
    .unwrap();
    let text = "poses: [\n  (name: \"fist\", joints_deg: [(\"index.pip\", 90.0)]),\n  \
                (name: \"fist\", joints_deg: [(\"index.dip\", 9.0)]),\n]";
    let poses: Vec<PoseFile> = ron(&text["poses: ".len()..]);
    let mut places = Places::new(text);
    let mut hand = hand;
    hand.poses.push(build_pose(&poses[0], &hand, &mut places).unwrap());
    let err = build_pose(&poses[1], &hand, &mut places).unwrap_err();
    assert!(matches!(&err, HandError::DuplicateName { what: "pose", at, .. } if at.line == 3), "{err}");
    hand.poses.clear();
    let err = build_pose(&poses[1], &hand, &mut Places::new(text)).unwrap_err();
    assert!(
        matches!(&err, HandError::UnknownJoint { joint, owner, at, .. }
        if joint == "index.dip" && owner == "fist" && at.line == 3),
        "{err}"
    );
}
