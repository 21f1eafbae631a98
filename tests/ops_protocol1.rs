//! The bus operations in Protocol 1.0. The simulator speaks Protocol 2.0 only, so this
//! test puts a minimal Protocol 1.0 front end (Ping, Read, Write; answered at once) on
//! virtual servos' control tables: enough to check what the operations do differently
//! in 1.0 (the model number read from the table, one-byte addresses, per-ID scans).

use std::collections::VecDeque;
use std::time::Duration;

use tendon::bus::{Instant, Transport, TransportError};
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::protocol1::{self, Decode1};
use tendon::dynamixel::{Client, ClientConfig, DriverError, Protocol};
use tendon::ops;
use tendon::sim::VirtualServo;

const PING: u8 = 0x01;
const READ: u8 = 0x02;
const WRITE: u8 = 0x03;
const RANGE_ERROR: u8 = 0x08;

struct Protocol1Bus {
    servos: Vec<VirtualServo>,
    line: Vec<u8>,
    replies: VecDeque<u8>,
    now: Duration,
    packets: u32,
}

impl Protocol1Bus {
    fn new(models: &[(u8, Model)]) -> Self {
        let servos = models.iter().map(|&(id, m)| VirtualServo::new(m, id)).collect();
        Protocol1Bus { servos, line: Vec::new(), replies: VecDeque::new(), now: Duration::ZERO, packets: 0 }
    }

    fn answer(&mut self, id: u8, instruction: u8, params: &[u8]) {
        self.packets += 1;
        let Some(servo) = self.servos.iter_mut().find(|s| s.id() == id) else { return };
        let mut data = Vec::new();
        let error = match (instruction, params) {
            (PING, []) => 0,
            (READ, &[address, len]) => match servo.read_into(address.into(), len.into(), &mut data) {
                Ok(()) => 0,
                Err(_) => RANGE_ERROR,
            },
            (WRITE, [address, bytes @ ..]) => match servo.write((*address).into(), bytes, false) {
                Ok(()) => 0,
                Err(_) => RANGE_ERROR,
            },
            _ => 0x40,
        };
        if error != 0 {
            data.clear();
        }
        let mut out = Vec::new();
        protocol1::encode_status(id, error, &data, &mut out).unwrap();
        self.replies.extend(out);
    }
}

impl Transport for Protocol1Bus {
    fn name(&self) -> &str {
        "p1-sim"
    }
    fn baud_rate(&self) -> u32 {
        1_000_000
    }
    fn set_baud_rate(&mut self, _baud: u32) -> Result<(), TransportError> {
        Ok(())
    }
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.line.extend_from_slice(bytes);
        let mut params = Vec::new();
        while let Decode1::Packet(p) = protocol1::decode(&self.line, &mut params) {
            self.line.drain(..p.consumed);
            self.answer(p.id, p.code, &params.clone());
        }
        Ok(())
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        if self.replies.is_empty() {
            self.now = self.now.max(deadline.0);
            return Ok(0);
        }
        let n = buf.len().min(self.replies.len());
        for (slot, byte) in buf.iter_mut().zip(self.replies.drain(..n)) {
            *slot = byte;
        }
        Ok(n)
    }
    fn discard_input(&mut self) -> Result<(), TransportError> {
        self.replies.clear();
        Ok(())
    }
    fn now(&self) -> Instant {
        Instant(self.now)
    }
    fn sleep(&mut self, d: Duration) {
        self.now += d;
    }
}

fn client(models: &[(u8, Model)]) -> Client<Protocol1Bus> {
    let config = ClientConfig { protocol: Protocol::V1, ..ClientConfig::default() };
    Client::with_config(Protocol1Bus::new(models), config)
}

#[test]
fn identify_reads_the_model_number_a_protocol1_ping_does_not_carry() {
    let mut c = client(&[(3, Model::Xl330M288)]);
    let ping = c.ping(3).unwrap();
    assert_eq!(ping.model_number, None, "a 1.0 status packet has no data");
    let identity = ops::identify(&mut c, 3).unwrap();
    assert_eq!(
        (identity.model, identity.model_number, identity.firmware_version),
        (Some(Model::Xl330M288), 1200, 52)
    );
}

#[test]
fn a_protocol1_scan_pings_each_id_and_names_the_models() {
    let mut c = client(&[(4, Model::Xm430W350), (1, Model::Xc330T288)]);
    let found = ops::scan(&mut c, 0..=6, &[1_000_000]).unwrap().found;
    let seen: Vec<(u8, &str)> =
        found.iter().map(|f| (f.identity.id, f.identity.model.unwrap().name())).collect();
    assert_eq!(seen, vec![(1, "XC330-T288"), (4, "XM430-W350")]);
    // A ping per ID (the driver tries a silent ID three times), then a read of each model number.
    assert_eq!(c.transport().packets, 5 * 3 + 2 + 2);
}

#[test]
fn items_by_name_and_a_dump_within_one_byte_addresses() {
    let mut c = client(&[(2, Model::Xm430W350)]);
    ops::write_named(&mut c, 2, "goal_position", "180deg").unwrap();
    assert_eq!(ops::read_named(&mut c, 2, "goal_position").unwrap().raw, 2048);
    let err = ops::write_named(&mut c, 2, "goal_current", "5A").unwrap_err();
    assert!(err.to_string().contains("outside its range"), "{err}");
    let dump = ops::dump(&mut c, 2).unwrap();
    assert!(dump.rows.iter().all(|(r, _)| r.end() <= 256));
    assert!(dump.rows.iter().any(|(r, raw)| r.name == "goal_position" && *raw == 2048));
    let unreachable: Vec<&str> = dump.unreachable.iter().map(|r| r.name).collect();
    assert!(
        unreachable.contains(&"indirect_data_56") && !unreachable.contains(&"goal_position"),
        "{unreachable:?}"
    );
    assert_eq!(dump.rows.len() + dump.unreachable.len(), Model::Xm430W350.table().len());
    // An address beyond 255 cannot be put in a 1.0 packet: refused before sending.
    let sent = c.transport().packets;
    assert!(matches!(c.read(2, 600, 1), Err(DriverError::Invalid { .. })));
    assert_eq!(c.transport().packets, sent);
}
