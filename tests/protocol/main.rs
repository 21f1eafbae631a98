//! The protocol layer (`dynamixel`, `bus`, `config`, `ops`): packets against the
//! manufacturer's vectors, framing properties, the driver against a scripted transport and
//! against the in-process simulator in both protocols, servo configuration on the bus.

#[path = "../support"]
mod support {
    pub mod paths;
    pub mod scripted;
    pub mod tampered;
}

mod client_scripted;
mod config_bus;
mod driver_sim;
mod driver_sim_protocol1;
mod ops_protocol1;
mod properties;
mod vectors;
