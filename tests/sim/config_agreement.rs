//! Every configuration file in `firmware-config/` is accepted, write by write, by virtual
//! servos that refuse what real ones refuse, and reads back as written.

use crate::support::ron_files::ron_files;

use crate::support::packets::*;
use tendon::config::registers::register_writes;
use tendon::config::ServoConfigFile;
use tendon::dynamixel::control_table::{Model, TORQUE_ENABLE};
use tendon::sim::SimBus;

#[test]
fn every_firmware_config_is_accepted_by_the_virtual_servos() {
    let files = ron_files("firmware-config");
    assert!(!files.is_empty());
    for path in files {
        let file = ServoConfigFile::load(&path).unwrap_or_else(|e| panic!("{e}"));
        for servo in &file.servos {
            let model = Model::from_name(&servo.model).unwrap();
            let mut bus = SimBus::with_servos(servo.baud, model, [servo.id]).unwrap();
            // Torque on first: the configuration's own order must turn it off before EEPROM.
            assert_eq!(write(&mut bus, servo.id, TORQUE_ENABLE.address(), &[1]).unwrap().error, 0);
            let writes = register_writes(servo).unwrap();
            for w in &writes {
                let reply = write(&mut bus, servo.id, w.register.address, &w.data());
                let error = reply.map_or(0, |r| r.error);
                assert_eq!(
                    error,
                    0,
                    "{}: servo {}: {} = {} refused",
                    path.display(),
                    servo.id,
                    w.register.name,
                    w.shown
                );
            }
            for w in &writes {
                let got = read(&mut bus, servo.id, w.register.address, u16::from(w.register.size))
                    .unwrap_or_else(|| panic!("{}: servo {} silent", path.display(), servo.id));
                assert_eq!(
                    got.data,
                    w.data(),
                    "{}: servo {}: {} reads back",
                    path.display(),
                    servo.id,
                    w.register.name
                );
            }
        }
    }
}
