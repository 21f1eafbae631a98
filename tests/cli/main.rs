//! The `tendon` command end to end, as a user runs it: the bus subcommands, `move`, `type`,
//! `calibrate` over `tendon sim` on a pty, the argument checks, honest port messages, and
//! `solve`, `render`, `export` without a bus; the manufacturer's Python SDK as a client of
//! `tendon sim` over the pty, alone and alongside `tendon`.

#[path = "../support"]
mod support {
    pub mod paths;
    pub mod sim_process;
}

mod bus_commands_pty;
mod calibrate_pty;
mod checks_pty;
mod identity_pty;
mod move_pty;
mod muscle_loss;
mod port_pty;
mod python_sdk;
mod python_sdk_alongside_pty;
mod python_sdk_protocol1;
mod solve_render_export;
mod type_pty;
