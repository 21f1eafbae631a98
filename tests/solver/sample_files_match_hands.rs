//! The sample files agree with the hands they are for: every `firmware-config/<hand>.ron`
//! configures exactly the servos the hand of the same name winds its tendons on, and every
//! tendon of a `calib/<hand>.ron` sample is a tendon of that hand on the same servo.

use crate::support::paths::repo_path;
use crate::support::ron_files::ron_files;

use tendon::calib::file as calib_file;
use tendon::config::ServoConfigFile;
use tendon::hand::Hand;

fn hand_named(name: &str) -> Hand {
    let path = repo_path("hands").join(format!("{name}.ron"));
    Hand::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn every_firmware_config_configures_exactly_the_spools_of_its_hand() {
    let files = ron_files("firmware-config");
    assert!(files.len() >= 2, "{files:?}");
    for path in files {
        let config = ServoConfigFile::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let stem = path.file_stem().unwrap().to_str().unwrap();
        assert_eq!(config.hand, stem, "{}: hand name and file name differ", path.display());
        let hand = hand_named(&config.hand);
        let mut config_ids: Vec<u8> = config.servos.iter().map(|s| s.id).collect();
        let mut spool_ids: Vec<u8> = hand.tendons.iter().map(|t| t.spool.servo_id).collect();
        config_ids.sort_unstable();
        spool_ids.sort_unstable();
        spool_ids.dedup();
        assert_eq!(config_ids, spool_ids, "{}: servo IDs vs the spools of hands/{stem}.ron", path.display());
    }
}

#[test]
fn every_calib_sample_names_tendons_of_its_hand_on_their_servos() {
    for path in ron_files("calib") {
        let file = calib_file::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let hand = hand_named(&file.hand);
        for t in &file.tendons {
            let i = hand.tendon_index(&t.tendon).unwrap_or_else(|| {
                panic!("{}: hand {} has no tendon {}", path.display(), hand.name, t.tendon)
            });
            assert_eq!(hand.tendons[i].spool.servo_id, t.servo_id, "{}: tendon {}", path.display(), t.tendon);
            if let Some(m) = t.measured() {
                assert_eq!(
                    format!("{:?}", m.direction),
                    format!("{:?}", hand.tendons[i].spool.winding),
                    "{}: {}",
                    path.display(),
                    t.tendon
                );
            }
        }
        assert_eq!(file.tendons.len(), hand.tendons.len(), "{}: one entry per tendon", path.display());
        // What `tendon move` checks before it uses one: every tendon fits (servo, status,
        // a radius within the plausible band of nominal).
        let options = tendon::calib::select::SelectOptions::default();
        let selection =
            tendon::calib::select::for_hand(&file, &path, &hand, &options).unwrap_or_else(|e| panic!("{e}"));
        assert!(selection.measured.iter().all(Option::is_some), "{}", path.display());
    }
}
