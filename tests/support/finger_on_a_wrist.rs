//! A test hand with a wrist: the test finger on a two-axis wrist (shared by tests).

use crate::support::paths::repo_path;

use tendon::hand::Hand;

/// The test finger on a two-axis wrist with a wrist flexor (far muscle) and extensor, so the
/// forearm -> wrist -> palm part of the export is checked too.
pub fn finger_on_a_wrist() -> Hand {
    let src = std::fs::read_to_string(repo_path("hands/test-finger.ron")).unwrap();
    let wrist = r#"    wrist: (base: (translation_mm: (0.0, -30.0, 0.0), rotation_zyx_deg: (0.0, 0.0, 0.0)), segments: [
        (name: "carpus", length_mm: 0.0, joints: [
            (name: "flex", axis: (1.0, 0.0, 0.0), limits_deg: (-60.0, 70.0), stiffness_nmm_per_rad: 200.0),
            (name: "dev", axis: (0.0, 0.0, 1.0), limits_deg: (-20.0, 30.0), stiffness_nmm_per_rad: 200.0),
        ]),
        (name: "hamate", length_mm: 30.0),
    ]),
    tendons: [
        (name: "fcr", spool: (servo_id: 6, radius_mm: 8.0, winding: Positive), length_limits_mm: (20.0, 200.0),
         max_tension_n: 60.0, stiffness_n_per_mm: 40.0,
         routing: Path((muscle_toward: (0.0, -1.0, 0.0), points: [
            (body: "forearm", at_mm: (-5.0, -40.0, -12.0)),
            (body: "forearm", at_mm: (-5.0, -5.0, -12.0)),
            (body: "palm", at_mm: (-8.0, 15.0, -10.0)),
         ]))),
        (name: "ecr", spool: (servo_id: 7, radius_mm: 8.0, winding: Negative), length_limits_mm: (20.0, 200.0),
         max_tension_n: 60.0, stiffness_n_per_mm: 40.0,
         routing: Path((points: [
            (body: "forearm", at_mm: (-6.0, -40.0, 12.0)),
            (body: "palm", at_mm: (-7.0, 20.0, 10.0)),
         ]))),
"#;
    Hand::from_ron_str(&src.replacen("    tendons: [\n", wrist, 1)).unwrap()
}
