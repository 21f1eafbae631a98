//! Read a servo: ping it, name its model, and read a few items of its control table as
//! typed values and in SI units. Runs against one virtual XC330-T288 on the in-process
//! simulated bus; give a transport on a serial port (`tendon::bus::serial`) for real servos.
//!
//!     cargo run --example read_servo

use tendon::dynamixel::control_table::{
    Model, PRESENT_CURRENT, PRESENT_POSITION, PRESENT_TEMPERATURE, TORQUE_ENABLE,
};
use tendon::dynamixel::{Client, Protocol};
use tendon::sim::SimBus;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    const ID: u8 = 1;
    let bus = SimBus::with_servos(57_600, Model::Xc330T288, [ID])?;
    let mut client = Client::new(bus, Protocol::V2);

    let ping = client.ping(ID)?;
    let model = Model::try_from_number(ping.model_number.unwrap_or(0))?;
    println!("servo {ID}: {} (model {}), firmware {:?}", model.name(), model.number(), ping.firmware_version);

    // Each read is typed by its item: Present Position is an i32, Present Current an i16.
    let position: i32 = client.read(ID, PRESENT_POSITION)?.value;
    let current: i16 = client.read(ID, PRESENT_CURRENT)?.value;
    let temperature: u8 = client.read(ID, PRESENT_TEMPERATURE)?.value;
    let torque: u8 = client.read(ID, TORQUE_ENABLE)?.value;
    // The model's table row gives the unit of each raw value.
    let position_rad = PRESENT_POSITION.row(model)?.to_si(position.into());
    let current_a = PRESENT_CURRENT.row(model)?.to_si(current.into());
    println!("present position {position} ticks = {position_rad:.4} rad");
    println!("present current {current} = {:.1} mA", current_a * 1e3);
    println!("present temperature {temperature} degC, torque {}", if torque == 1 { "on" } else { "off" });
    Ok(())
}
