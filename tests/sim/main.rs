//! The simulator (`sim`): virtual servos in raw packets, the in-process bus, scenario
//! files, the tendon plant's hidden truth, `tendon sim --link` as a process, and the
//! manufacturer's Python SDK as its client.

#[path = "../support"]
mod support {
    pub mod packets;
    pub mod plant;
    pub mod sim_process;
}

mod bus;
mod config_agreement;
mod link_process;
mod plant_client;
mod plant_faults;
mod plant_finger;
mod plant_scenarios;
mod python_sdk;
mod python_sdk_protocol1;
mod robust;
mod scenarios;
mod servo;
