//! The simulator (`sim`): virtual servos in raw packets, the in-process bus, scenario
//! files, the tendon plant's hidden truth, and `tendon sim --link` as a process.

#[path = "../support"]
mod support {
    pub mod packets;
    pub mod paths;
    pub mod plant;
    pub mod ron_files;
}

mod bus;
mod config_agreement;
mod link_process;
mod plant_client;
mod plant_faults;
mod plant_finger;
mod plant_mismatch;
mod plant_scenarios;
mod robust;
mod scenarios;
mod servo;
