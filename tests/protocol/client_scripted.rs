//! The driver against a scripted transport on a virtual clock: exact bytes out, canned
//! bytes back. Timeouts, retries, wrong IDs, CRC errors, garbage, stale input, Status
//! Return Level, broadcast, and a servo missing from a fast sync read.

use std::time::Duration;

use crate::support::scripted::{hex, Scripted};
use tendon::bus::{wire_time, Transport};
use tendon::dynamixel::instructions::{
    encode_packet, BulkReadEntry, BulkWriteEntry, ClearKind, FastSyncRead, Ping, Read, ReplyLevel, ResetMode,
    SyncRead, SyncReadData, SyncWrite,
};
use tendon::dynamixel::packet::{self, FastBlock};
use tendon::dynamixel::status::StatusError;
use tendon::dynamixel::{Client, ClientConfig, DriverError, Protocol, ProtocolError};

const RDT: Duration = Duration::from_micros(500);

fn client(t: &mut Scripted) -> Client<&mut Scripted> {
    Client::new(t, Protocol::V2)
}

fn status(id: u8, error: u8, data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    packet::encode_status(id, error, data, &mut out);
    out
}

fn read_request(id: u8, address: u16, len: u16) -> Vec<u8> {
    let mut out = Vec::new();
    encode_packet(&Read { id, address, len }, &mut out);
    out
}

#[test]
fn ping_reads_model_and_firmware() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&hex("FF FF FD 00 01 03 00 01 19 4E"))
        .reply(RDT, &hex("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"));
    let reply = client(&mut t).ping(1).unwrap();
    assert_eq!(
        (reply.id, reply.model_number, reply.firmware_version, reply.alert),
        (1, Some(1030), Some(38), false)
    );
    t.assert_done();
}

#[test]
fn a_read_is_one_exact_packet_and_its_reply_decoded() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&hex("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"))
        .reply(RDT, &hex("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"));
    let reply = client(&mut t).read_at::<u32>(1, 132).unwrap();
    assert_eq!((reply.id, reply.value, reply.alert), (1, 166, false));
}

#[test]
fn a_silent_servo_is_named_with_port_and_baud_and_costs_only_the_computed_window() {
    for baud in [57_600, 1_000_000, 4_000_000] {
        let mut t = Scripted::new(baud);
        let request = read_request(7, 132, 4);
        for _ in 0..3 {
            t.expect(&request);
        }
        let mut c = client(&mut t);
        let err = c.read_at::<u32>(7, 132).unwrap_err();
        // The one check of the driver's wording: what a user reads names the servo, the
        // port, the baud rate and the attempts.
        let message = err.to_string();
        assert!(message.contains("ID 7"), "{message}");
        assert!(message.contains("/dev/ttyTEST0"), "{message}");
        assert!(message.contains(&format!("{baud} bps")), "{message}");
        assert!(message.contains("3 attempt"), "{message}");
        let DriverError::NoReply { id, port, baud: said_baud, waited, attempts, .. } = err else {
            panic!("{err:?}")
        };
        assert_eq!((id, port.as_str(), said_baud, attempts), (7, "/dev/ttyTEST0", baud, 3));
        // Request wire time + return delay + reply wire time (15 bytes at most) + margin.
        let request_time = wire_time(request.len(), baud);
        let expected = request_time + RDT + wire_time(11 + 4 + 1, baud) + Duration::from_millis(2);
        assert_eq!(waited, expected);
        drop(c);
        // Each attempt: the request on the wire, then the wait.
        assert_eq!(t.elapsed(), 3 * (request_time + expected));
        if baud == 1_000_000 {
            assert!(t.elapsed() < Duration::from_millis(34), "{:?}", t.elapsed());
        }
    }
}

#[test]
fn the_return_delay_and_margin_are_configurable() {
    let mut t = Scripted::new(1_000_000);
    let request = read_request(3, 132, 4);
    t.expect(&request);
    let config =
        ClientConfig { return_delay_us: 0, margin_us: 100, read_retries: 0, ..ClientConfig::default() };
    let mut c = Client::with_config(&mut t, config);
    let DriverError::NoReply { waited, .. } = c.read_at::<u32>(3, 132).unwrap_err() else { panic!() };
    assert_eq!(
        waited,
        wire_time(request.len(), 1_000_000) + Duration::from_micros(100) + wire_time(16, 1_000_000)
    );
}

#[test]
fn a_read_is_retried_after_a_lost_reply() {
    let mut t = Scripted::new(1_000_000);
    let request = read_request(1, 132, 4);
    t.expect(&request);
    t.expect(&request).reply(RDT, &status(1, 0, &2048u32.to_le_bytes()));
    assert_eq!(client(&mut t).read_at::<u32>(1, 132).unwrap().value, 2048);
    assert_eq!(t.written.len(), 2);
}

#[test]
fn a_late_reply_is_not_awaited_and_is_discarded_before_the_next_request() {
    let mut t = Scripted::new(1_000_000);
    // The reply comes 4 ms late, after the deadline; by the next request it sits in the
    // input buffer, from the same ID and of the same length as the next reply, so
    // only the discard keeps it from being taken as the answer to that request.
    t.expect(&read_request(1, 132, 4)).reply(Duration::from_millis(4), &status(1, 0, &111u32.to_le_bytes()));
    t.expect(&read_request(1, 126, 4)).reply(RDT, &status(1, 0, &222u32.to_le_bytes()));
    let mut c = Client::with_config(&mut t, ClientConfig { read_retries: 0, ..ClientConfig::default() });
    assert!(matches!(c.read_at::<u32>(1, 132), Err(DriverError::NoReply { id: 1, .. })));
    c.transport_mut().sleep(Duration::from_millis(3));
    assert_eq!(c.read_at::<u32>(1, 126).unwrap().value, 222);
}

#[test]
fn a_late_reply_arriving_after_the_next_request_is_skipped_as_stale() {
    let mut t = Scripted::new(1_000_000);
    // The 1-byte reply to the first read comes after its deadline and after the discard
    // before the next request, then the real 4-byte reply: the stale one is skipped.
    t.expect(&read_request(6, 65, 1)).reply(Duration::from_micros(3000), &status(6, 0, &[1]));
    t.expect(&read_request(6, 132, 4)).reply(RDT, &status(6, 0, &2048u32.to_le_bytes()));
    let mut c = Client::with_config(&mut t, ClientConfig { read_retries: 0, ..ClientConfig::default() });
    assert!(matches!(c.read_at::<u8>(6, 65), Err(DriverError::NoReply { id: 6, .. })));
    assert_eq!(c.read_at::<u32>(6, 132).unwrap().value, 2048);
    assert_eq!(c.stale_replies(), 1);
    drop(c);
    t.assert_done();
}

#[test]
fn only_a_stale_reply_is_an_error_naming_its_id_and_length() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&read_request(6, 132, 4)).reply(RDT, &status(6, 0, &[1]));
    let mut c = Client::with_config(&mut t, ClientConfig { read_retries: 0, ..ClientConfig::default() });
    let err = c.read_at::<u32>(6, 132).unwrap_err();
    assert!(
        matches!(&err, DriverError::MismatchedReply { instruction: "Read", id: 6, expected: 4, actual: 1, port }
            if port == "/dev/ttyTEST0"),
        "{err:?}"
    );
    assert!(err.is_transient(), "a retry may get the real reply");
    // A refusal from the right ID carries no data and is still the answer.
    t.expect(&read_request(6, 132, 4)).reply(RDT, &status(6, 0x07, &[]));
    let err = client(&mut t).read_at::<u32>(6, 132).unwrap_err();
    assert!(matches!(err, DriverError::Status { id: 6, .. }), "{err:?}");
}

#[test]
fn an_early_empty_read_is_not_taken_for_a_timeout() {
    let mut t = Scripted::new(1_000_000);
    t.early_empty_reads = 3;
    t.expect(&read_request(1, 132, 4)).reply(RDT, &status(1, 0, &166u32.to_le_bytes()));
    assert_eq!(client(&mut t).read_at::<u32>(1, 132).unwrap().value, 166);
    assert_eq!((t.written.len(), t.early_empty_reads), (1, 0));
}

#[test]
fn stale_input_is_discarded_before_each_transaction() {
    let mut t = Scripted::new(1_000_000);
    t.inject_now(&status(1, 0, &999u32.to_le_bytes()));
    t.expect(&read_request(1, 132, 4)).reply(RDT, &status(1, 0, &166u32.to_le_bytes()));
    assert_eq!(client(&mut t).read_at::<u32>(1, 132).unwrap().value, 166);
}

#[test]
fn garbage_before_the_reply_is_skipped() {
    let mut t = Scripted::new(1_000_000);
    let mut wire = hex("00 13 FF FF FF FD 00 FF FF FD 00 01 A0 0F 55");
    wire.extend(status(1, 0, &166u32.to_le_bytes()));
    t.expect(&read_request(1, 132, 4)).reply(RDT, &wire);
    assert_eq!(client(&mut t).read_at::<u32>(1, 132).unwrap().value, 166);
    assert_eq!(t.written.len(), 1);
}

#[test]
fn a_reply_from_the_wrong_id_is_reported_never_taken_as_data() {
    let mut t = Scripted::new(1_000_000);
    let request = read_request(1, 132, 4);
    for _ in 0..3 {
        t.expect(&request).reply(RDT, &status(2, 0, &5u32.to_le_bytes()));
    }
    let err = client(&mut t).read_at::<u32>(1, 132).unwrap_err();
    assert!(
        matches!(err, DriverError::WrongId { instruction: "Read", expected: 1, actual: 2, .. }),
        "{err:?}"
    );
}

#[test]
fn the_right_id_after_a_wrong_one_is_taken() {
    let mut t = Scripted::new(1_000_000);
    let mut wire = status(2, 0, &5u32.to_le_bytes());
    wire.extend(status(1, 0, &6u32.to_le_bytes()));
    t.expect(&read_request(1, 132, 4)).reply(RDT, &wire);
    assert_eq!(client(&mut t).read_at::<u32>(1, 132).unwrap().value, 6);
}

#[test]
fn a_crc_error_is_reported_as_such_and_retried() {
    let mut t = Scripted::new(1_000_000);
    let request = read_request(1, 132, 4);
    let mut corrupt = status(1, 0, &166u32.to_le_bytes());
    let last = corrupt.len() - 1;
    corrupt[last] ^= 0x40;
    for _ in 0..3 {
        t.expect(&request).reply(RDT, &corrupt);
    }
    let err = client(&mut t).read_at::<u32>(1, 132).unwrap_err();
    let DriverError::BadCrc { id: 1, claimed, computed, .. } = err else { panic!("{err:?}") };
    assert_ne!(claimed, computed);

    let mut t = Scripted::new(1_000_000);
    t.expect(&request).reply(RDT, &corrupt);
    t.expect(&request).reply(RDT, &status(1, 0, &166u32.to_le_bytes()));
    assert_eq!(client(&mut t).read_at::<u32>(1, 132).unwrap().value, 166);
}

#[test]
fn a_status_error_names_instruction_id_and_address_and_is_not_retried() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&hex("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89")).reply(RDT, &status(1, 0x07, &[]));
    let err = client(&mut t).write_at::<u32>(1, 116, 512).unwrap_err();
    assert!(
        matches!(
            err,
            DriverError::Status {
                instruction: "Write",
                id: 1,
                address: Some(116),
                error: StatusError::Access
            }
        ),
        "{err:?}"
    );
    assert_eq!(t.written.len(), 1);
}

#[test]
fn the_alert_bit_is_a_flag_on_the_reply() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&read_request(1, 132, 4)).reply(RDT, &status(1, 0x80, &166u32.to_le_bytes()));
    t.expect(&hex("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89")).reply(RDT, &status(1, 0x80, &[]));
    t.expect(&read_request(1, 70, 1)).reply(RDT, &status(1, 0x80, &[0x24]));
    let mut c = client(&mut t);
    let reply = c.read_at::<u32>(1, 132).unwrap();
    assert_eq!((reply.value, reply.alert), (166, true));
    let ack = c.write_at::<u32>(1, 116, 512).unwrap().unwrap();
    assert!(ack.alert);
    // The alert says: read Hardware Error Status.
    let hardware = c.read_hardware_error_status(1).unwrap();
    assert!(hardware.overload() && hardware.overheating());
    assert_eq!(hardware.to_string(), "overheating error, overload error");
}

#[test]
fn a_plain_write_is_retried_but_never_reg_write_action_clear_reboot_or_reset() {
    let write = hex("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89");
    let mut t = Scripted::new(1_000_000);
    t.expect(&write);
    t.expect(&write).reply(RDT, &status(1, 0, &[]));
    assert!(client(&mut t).write_at::<u32>(1, 116, 512).unwrap().is_some());
    assert_eq!(t.written.len(), 2);

    type Op =
        fn(&mut Client<&mut Scripted>) -> Result<Option<tendon::dynamixel::instructions::Ack>, DriverError>;
    let once: [(&str, Op); 6] = [
        ("FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E", |c| c.reg_write(1, 104, &200u32.to_le_bytes())),
        ("FF FF FD 00 01 03 00 05 02 CE", |c| c.action(1)),
        ("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC", |c| c.clear(1, ClearKind::MultiTurn)),
        ("FF FF FD 00 01 03 00 08 2F 4E", |c| c.reboot(1)),
        ("FF FF FD 00 01 04 00 06 01 A1 E6", |c| c.factory_reset(1, ResetMode::KeepId)),
        ("FF FF FD 00 01 08 00 20 01 43 54 52 4C 16 F5", |c| {
            c.control_table_backup(1, tendon::dynamixel::instructions::BackupOperation::Store)
        }),
    ];
    for (bytes, op) in once {
        let mut t = Scripted::new(1_000_000);
        t.expect(&hex(bytes));
        let err = op(&mut client(&mut t)).unwrap_err();
        assert!(matches!(err, DriverError::NoReply { attempts: 1, .. }), "{bytes}: {err:?}");
        assert_eq!(t.written.len(), 1, "{bytes} was sent again");
    }
}

#[test]
fn an_id_above_252_is_refused_before_anything_is_sent() {
    let mut t = Scripted::new(1_000_000);
    let mut c = client(&mut t);
    assert!(matches!(c.read_at::<u32>(253, 132), Err(DriverError::Invalid { .. })));
    assert!(matches!(c.ping(255), Err(DriverError::Invalid { .. })));
    assert!(matches!(c.write_at::<u8>(253, 65, 1), Err(DriverError::Invalid { .. })));
    assert!(matches!(c.sync_read(132, 4, &[1, 253]), Err(DriverError::Invalid { .. })));
    assert!(matches!(c.sync_write(116, &[(1, [0u8; 4]), (1, [0; 4])]), Err(DriverError::Invalid { .. })));
    assert!(matches!(
        c.sync_write(116, &[(1, vec![0u8; 4]), (2, vec![0; 2])]),
        Err(DriverError::Invalid { .. })
    ));
    assert!(matches!(c.factory_reset(0xFE, ResetMode::All), Err(DriverError::Invalid { .. })));
    assert!(matches!(c.scan(0..=253), Err(DriverError::Invalid { .. })));
    let err = c.read_at::<u32>(253, 132).unwrap_err();
    assert!(
        matches!(
            err,
            DriverError::Invalid { instruction: "Read", source: ProtocolError::IdOutOfRange { id: 253 } }
        ),
        "{err:?}"
    );
    drop(c);
    assert!(t.written.is_empty());
}

#[test]
fn broadcast_writes_are_not_awaited() {
    let mut t = Scripted::new(1_000_000);
    let mut bytes = Vec::new();
    packet::encode_instruction(0xFE, 0x03, &[64, 0, 1], &mut bytes);
    t.expect(&bytes);
    assert_eq!(client(&mut t).write_at::<u8>(0xFE, 64, 1).unwrap(), None);
    assert_eq!(t.elapsed(), wire_time(bytes.len(), 1_000_000));
}

#[test]
fn status_return_level_decides_what_is_awaited() {
    let write = hex("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89");
    let mut t = Scripted::new(1_000_000);
    t.expect(&write);
    t.expect(&read_request(1, 132, 4)).reply(RDT, &status(1, 0, &7u32.to_le_bytes()));
    let mut c = client(&mut t);
    c.set_status_return_level(1).unwrap();
    assert_eq!(c.write_at::<u32>(1, 116, 512).unwrap(), None);
    assert_eq!(c.read_at::<u32>(1, 132).unwrap().value, 7);
    drop(c);

    let mut t = Scripted::new(1_000_000);
    t.expect(&hex("FF FF FD 00 01 03 00 01 19 4E"))
        .reply(RDT, &hex("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"));
    let mut c = client(&mut t);
    c.config_mut().status_return_level = ReplyLevel::PingOnly;
    assert!(matches!(c.read_at::<u32>(1, 132), Err(DriverError::NotAnswered { status_return_level: 0, .. })));
    assert!(c.ping(1).is_ok(), "ping is answered at every level");
    let err = c.set_status_return_level(3).unwrap_err();
    assert!(
        matches!(
            &err,
            DriverError::Invalid {
                source: ProtocolError::OutOfRange { what: "Status Return Level", value: 3, min: 0, max: 2 },
                ..
            }
        ),
        "{err:?}"
    );
    drop(c);
    assert_eq!(t.written.len(), 1);
}

#[test]
fn sync_read_collects_replies_in_request_order_and_names_a_missing_servo() {
    let request = hex("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA");
    let mut t = Scripted::new(1_000_000);
    t.expect(&request)
        .reply(RDT, &hex("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"))
        .reply(RDT, &hex("FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE"));
    let data = client(&mut t).sync_read(132, 4, &[1, 2]).unwrap();
    assert_eq!((data.u32_at(0, 0), data.u32_at(1, 0)), (Some(166), Some(2079)));

    let mut t = Scripted::new(1_000_000);
    t.expect(&request).reply(RDT, &hex("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"));
    let mut c = Client::with_config(&mut t, ClientConfig { read_retries: 0, ..ClientConfig::default() });
    let mut out = SyncReadData::new();
    let err = c.sync_read_into(&SyncRead { address: 132, len: 4, ids: &[1, 2] }, &mut out).unwrap_err();
    assert!(matches!(err, DriverError::NoReply { id: 2, .. }), "{err:?}");
    assert_eq!((out.received(), out.get(1), out.missing()), (1, Some(&166u32.to_le_bytes()[..]), Some(2)));
}

fn fast_reply(ids: &[u8], values: &[u32]) -> Vec<u8> {
    let data: Vec<[u8; 4]> = values.iter().map(|v| v.to_le_bytes()).collect();
    let blocks: Vec<FastBlock<'_>> =
        ids.iter().zip(&data).map(|(&id, d)| FastBlock { id, error: 0, data: d }).collect();
    let mut out = Vec::new();
    packet::encode_fast_status(&blocks, &mut out);
    out
}

#[test]
fn a_sync_write_and_a_fast_sync_read_go_out_in_one_write_and_a_retry_repeats_only_the_read() {
    let mut t = Scripted::new(1_000_000);
    let goals = [(3u8, 100i32.to_le_bytes()), (7, 200i32.to_le_bytes()), (4, (-5i32).to_le_bytes())];
    let mut both = Vec::new();
    let write = SyncWrite { address: 116, writes: &goals };
    let read_request = FastSyncRead { address: 132, len: 4, ids: &[3, 7, 4] };
    encode_packet(&write, &mut both);
    let read = hex("FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2");
    both.extend_from_slice(&read);
    let reply = hex(
        "FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E",
    );
    // The first reply is lost: the read is sent again, the goals are not.
    t.expect(&both);
    t.expect(&read).reply(RDT, &reply);
    let mut out = SyncReadData::new();
    client(&mut t).sync_write_fast_sync_read_into(&write, &read_request, &mut out).unwrap();
    assert_eq!(t.written, [both.clone(), read.clone()]);
    assert_eq!(out.get(7), Some(&2079u32.to_le_bytes()[..]));
    t.assert_done();
    // Answered at once: one write, and the reply taken.
    let mut t = Scripted::new(1_000_000);
    t.expect(&both).reply(RDT, &reply);
    client(&mut t).sync_write_fast_sync_read_into(&write, &read_request, &mut out).unwrap();
    assert_eq!(t.written, [both]);
    assert_eq!(out.get(4), Some(&1023u32.to_le_bytes()[..]));
    t.assert_done();
}

#[test]
fn a_bad_read_behind_a_sync_write_sends_neither() {
    let mut t = Scripted::new(1_000_000);
    let goals = [(3u8, 100i32.to_le_bytes())];
    let mut out = SyncReadData::new();
    let write = SyncWrite { address: 116, writes: &goals };
    let bad_read = FastSyncRead { address: 132, len: 4, ids: &[3, 253] };
    let err = client(&mut t).sync_write_fast_sync_read_into(&write, &bad_read, &mut out).unwrap_err();
    assert!(matches!(err, DriverError::Invalid { .. }), "{err:?}");
    let bad_write = SyncWrite { address: 116, writes: &[(253u8, [0u8; 4])] };
    let read = FastSyncRead { address: 132, len: 4, ids: &[3] };
    let err = client(&mut t).sync_write_fast_sync_read_into(&bad_write, &read, &mut out);
    assert!(matches!(err, Err(DriverError::Invalid { .. })), "{err:?}");
    assert!(t.written.is_empty(), "nothing sent: {:?}", t.written);
}

#[test]
fn fast_sync_read_decodes_the_combined_reply() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&hex("FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2")).reply(
        RDT,
        &hex(
            "FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E",
        ),
    );
    let data = client(&mut t).fast_sync_read(132, 4, &[3, 7, 4]).unwrap();
    assert_eq!(
        data.iter().map(|(id, _, d)| (id, d.to_vec())).collect::<Vec<_>>(),
        [
            (3, 166u32.to_le_bytes().to_vec()),
            (7, 2079u32.to_le_bytes().to_vec()),
            (4, 1023u32.to_le_bytes().to_vec()),
        ]
    );
}

#[test]
fn a_servo_missing_from_a_fast_sync_read_is_named_and_the_prefix_kept() {
    let ids = [3, 7, 4];
    let full = fast_reply(&ids, &[166, 2079, 1023]);
    // Servo 7 is silent: the packet stops after servo 3's block.
    let truncated = &full[..8 + 8];
    let mut request = Vec::new();
    encode_packet(&FastSyncRead { address: 132, len: 4, ids: &ids }, &mut request);
    let mut t = Scripted::new(1_000_000);
    t.expect(&request).reply(RDT, truncated);
    let mut c = Client::with_config(&mut t, ClientConfig { read_retries: 0, ..ClientConfig::default() });
    let mut out = SyncReadData::new();
    let err = c.sync_read_into(&FastSyncRead { address: 132, len: 4, ids: &ids }, &mut out).unwrap_err();
    assert!(matches!(err, DriverError::FastReplyIncomplete { missing_id: 7, received: 1, .. }), "{err:?}");
    assert_eq!((out.received(), out.u32_at(0, 0), out.missing()), (1, Some(166), Some(7)));
    drop(c);

    // A corrupt middle block: named as a CRC error of that servo, the prefix kept.
    let mut corrupt = full.clone();
    corrupt[8 + 8 + 3] ^= 0x01;
    let mut t = Scripted::new(1_000_000);
    t.expect(&request).reply(RDT, &corrupt);
    let mut c = Client::with_config(&mut t, ClientConfig { read_retries: 0, ..ClientConfig::default() });
    let err = c.sync_read_into(&FastSyncRead { address: 132, len: 4, ids: &ids }, &mut out).unwrap_err();
    assert!(matches!(err, DriverError::BadCrc { id: 7, .. }), "{err:?}");
    assert_eq!(out.received(), 1);
}

#[test]
fn a_truncated_fast_reply_after_garbage_is_still_salvaged() {
    let ids = [3, 7, 4];
    let full = fast_reply(&ids, &[166, 2079, 1023]);
    let mut wire = hex("FF FF FD 00 01 FF 00");
    wire.extend_from_slice(&full[..8 + 8 + 8]);
    let mut request = Vec::new();
    encode_packet(&FastSyncRead { address: 132, len: 4, ids: &ids }, &mut request);
    let mut t = Scripted::new(1_000_000);
    t.expect(&request).reply(RDT, &wire);
    let mut c = Client::with_config(&mut t, ClientConfig { read_retries: 0, ..ClientConfig::default() });
    let mut out = SyncReadData::new();
    let err = c.sync_read_into(&FastSyncRead { address: 132, len: 4, ids: &ids }, &mut out).unwrap_err();
    assert!(matches!(err, DriverError::FastReplyIncomplete { missing_id: 4, received: 2, .. }), "{err:?}");
    assert_eq!((out.u32_at(0, 0), out.u32_at(1, 0)), (Some(166), Some(2079)));
}

#[test]
fn signed_reads_and_writes() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&read_request(1, 126, 2)).reply(RDT, &status(1, 0, &(-1i16).to_le_bytes()));
    let mut write = Vec::new();
    encode_packet(
        &tendon::dynamixel::instructions::Write { id: 1, address: 116, data: &(-131_073i32).to_le_bytes() },
        &mut write,
    );
    // -131073 is FF FD FF FF... on the wire its bytes FF FF FD get stuffed.
    t.expect(&write).reply(RDT, &status(1, 0, &[]));
    let mut c = client(&mut t);
    assert_eq!(c.read_at::<i16>(1, 126).unwrap().value, -1);
    assert!(c.write_at::<i32>(1, 116, -131_073).unwrap().is_some());
    drop(c);
    assert_eq!(t.written[1], hex("FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD FF 23 E5"));
}

#[test]
fn a_fast_block_with_an_error_number_is_refused_with_its_id() {
    let data = 5u32.to_le_bytes();
    let blocks = [FastBlock { id: 1, error: 0, data: &data }, FastBlock { id: 2, error: 0x07, data: &data }];
    let mut reply = Vec::new();
    packet::encode_fast_status(&blocks, &mut reply);
    let mut request = Vec::new();
    encode_packet(&FastSyncRead { address: 132, len: 4, ids: &[1, 2] }, &mut request);
    let mut t = Scripted::new(1_000_000);
    t.expect(&request).reply(RDT, &reply);
    let err = client(&mut t).fast_sync_read(132, 4, &[1, 2]).unwrap_err();
    assert!(matches!(err, DriverError::Status { id: 2, error: StatusError::Access, .. }), "{err:?}");
}

#[test]
fn fast_sync_read_into_reuses_its_buffers() {
    let ids: Vec<u8> = (1..=20).collect();
    let mut request = Vec::new();
    encode_packet(&FastSyncRead { address: 132, len: 4, ids: &ids }, &mut request);
    let mut t = Scripted::new(4_000_000);
    for cycle in 0..3u32 {
        let values: Vec<u32> = ids.iter().map(|&id| u32::from(id) * 100 + cycle).collect();
        t.expect(&request).reply(Duration::ZERO, &fast_reply(&ids, &values));
    }
    let mut c = client(&mut t);
    let mut out = SyncReadData::new();
    for cycle in 0..3u32 {
        c.sync_read_into(&FastSyncRead { address: 132, len: 4, ids: &ids }, &mut out).unwrap();
        assert_eq!(out.u32_at(19, 0), Some(2000 + cycle));
    }
}

#[test]
fn bulk_reads_and_writes() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&hex("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05"))
        .reply(RDT, &hex("FF FF FD 00 01 06 00 55 00 77 00 C3 69"))
        .reply(RDT, &hex("FF FF FD 00 02 05 00 55 00 24 8B A9"));
    t.expect(&hex("FF FF FD 00 FE 12 00 9A 03 84 00 04 00 07 7C 00 02 00 04 92 00 01 00 DA 2D"))
        .reply(RDT, &hex("FF FF FD 00 FE 14 00 55 00 03 A6 00 00 00 67 A4 00 07 A5 01 24 74 00 04 1F D9 C1"));
    t.expect(&hex("FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68"));
    t.expect(&hex("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87"));
    let mut c = client(&mut t);
    let replies = c
        .bulk_read(&[
            BulkReadEntry { id: 1, address: 144, len: 2 },
            BulkReadEntry { id: 2, address: 146, len: 1 },
        ])
        .unwrap();
    assert_eq!((replies[0].data.clone(), replies[1].data.clone()), (vec![119, 0], vec![36]));
    let replies = c
        .fast_bulk_read(&[
            BulkReadEntry { id: 3, address: 132, len: 4 },
            BulkReadEntry { id: 7, address: 124, len: 2 },
            BulkReadEntry { id: 4, address: 146, len: 1 },
        ])
        .unwrap();
    assert_eq!(
        replies.iter().map(|r| (r.id, r.data.clone())).collect::<Vec<_>>(),
        [(3, vec![0xA6, 0, 0, 0]), (7, vec![0xA5, 0x01]), (4, vec![31])]
    );
    c.bulk_write(&[
        BulkWriteEntry { id: 1, address: 32, data: &160u16.to_le_bytes() },
        BulkWriteEntry { id: 2, address: 31, data: &[80] },
    ])
    .unwrap();
    c.sync_write(116, &[(1, 150u32.to_le_bytes()), (2, 170u32.to_le_bytes())]).unwrap();
    drop(c);
    t.assert_done();
}

#[test]
fn scan_lists_every_servo_that_answers_in_id_order_within_the_range() {
    let ping = hex("FF FF FD 00 FE 03 00 01 31 42");
    let reply = |id: u8| status(id, 0, &[0xB0, 0x04, 52]);
    for (range, expected) in [(0..=252, vec![1u8, 2, 9]), (2..=5, vec![2])] {
        let mut t = Scripted::new(1_000_000);
        let mut garbage = hex("FF 00 FF FF");
        garbage.extend(reply(9));
        t.expect(&ping).reply(RDT, &reply(2)).reply(RDT, &reply(1)).reply(RDT, &garbage);
        let found = client(&mut t).scan(range).unwrap();
        assert_eq!(found.iter().map(|r| r.id).collect::<Vec<_>>(), expected);
        assert!(found.iter().all(|r| r.model_number == Some(1200) && r.firmware_version == Some(52)));
    }
}

#[test]
fn protocol1_ping_read_and_error_bits() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&hex("FF FF 01 02 01 FB")).reply(RDT, &hex("FF FF 01 02 00 FC"));
    // An adapter that echoes what it sends: the echo is skipped.
    t.expect(&hex("FF FF 01 04 02 2B 01 CC"))
        .reply(Duration::ZERO, &hex("FF FF 01 04 02 2B 01 CC"))
        .reply(RDT, &hex("FF FF 01 03 00 20 DB"));
    t.expect(&hex("FF FF 01 04 02 2B 01 CC")).reply(RDT, &hex("FF FF 01 03 24 20 B7"));
    t.expect(&hex("FF FF 01 05 03 0C 64 AA DC")).reply(RDT, &hex("FF FF 01 02 08 F4"));
    let mut c = Client::new(&mut t, Protocol::V1);
    let ping = c.ping(1).unwrap();
    assert_eq!((ping.id, ping.model_number), (1, None));
    assert_eq!(c.read_at::<u8>(1, 43).unwrap().value, 32);
    // Overload + overheating: hardware conditions, reported as the alert flag.
    let hot = c.read_at::<u8>(1, 43).unwrap();
    assert_eq!((hot.value, hot.alert), (32, true));
    // Range error: the write failed.
    let err = c.write_bytes(1, 12, &[100, 170]).unwrap_err();
    assert!(
        matches!(err, DriverError::Status1 { id: 1, address: Some(12), error, .. } if error.range()),
        "{err:?}"
    );
    // Instructions 1.0 lacks are refused before sending.
    assert!(matches!(c.fast_sync_read(132, 4, &[1]), Err(DriverError::Invalid { .. })));
    assert!(matches!(c.reboot(1), Err(DriverError::Invalid { .. })));
    assert!(matches!(c.read_bytes(1, 300, 1), Err(DriverError::Invalid { .. })));
    drop(c);
    t.assert_done();
}

#[test]
fn protocol1_on_an_echoing_line_a_ping_copy_is_the_echo_and_a_second_copy_the_reply() {
    let mut t = Scripted::new(1_000_000);
    let ping = hex("FF FF 01 02 01 FB");
    // Echo, then the reply with the input voltage bit: identical bytes.
    t.expect(&ping).reply(Duration::ZERO, &ping).reply(RDT, &ping);
    // A silent servo on the echoing line: the echo alone is no reply.
    t.expect(&ping).reply(Duration::ZERO, &ping);
    t.expect(&ping).reply(Duration::ZERO, &ping);
    t.expect(&ping).reply(Duration::ZERO, &ping);
    let mut c = Client::new(&mut t, Protocol::V1);
    assert!(c.ping(1).unwrap().alert);
    assert_eq!(c.line_echoes(), Some(true));
    assert!(matches!(c.ping(1), Err(DriverError::NoReply { id: 1, .. })));
    drop(c);
    t.assert_done();
}

#[test]
fn protocol1_scan_pings_each_id_once_and_again_only_after_a_damaged_reply() {
    let mut t = Scripted::new(57_600);
    let ping = |id: u8| {
        let mut out = Vec::new();
        tendon::dynamixel::protocol1::encode_instruction(id, 0x01, &[], &mut out).unwrap();
        out
    };
    let reply = |id: u8| {
        let mut out = Vec::new();
        tendon::dynamixel::protocol1::encode_status(id, 0, &[], &mut out).unwrap();
        out
    };
    let mut damaged = reply(2);
    *damaged.last_mut().unwrap() ^= 0x10;
    // Silent IDs 0 and 4 are pinged once; ID 2's damaged reply earns it a second ping
    // after the pass.
    t.expect(&ping(0));
    t.expect(&ping(1)).reply(RDT, &reply(1));
    t.expect(&ping(2)).reply(RDT, &damaged);
    t.expect(&ping(3)).reply(RDT, &reply(3));
    t.expect(&ping(4));
    t.expect(&ping(2)).reply(RDT, &reply(2));
    let found = Client::new(&mut t, Protocol::V1).scan(0..=4).unwrap();
    assert_eq!(found.iter().map(|r| r.id).collect::<Vec<_>>(), [1, 2, 3]);
    t.assert_done();
}

#[test]
fn run_takes_any_instruction() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&hex("FF FF FD 00 01 03 00 01 19 4E"))
        .reply(RDT, &hex("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"));
    let reply = client(&mut t).run(&Ping { id: 1 }).unwrap();
    assert_eq!(reply.model_number, Some(1030));
}

#[test]
fn protocol1_bulk_read_and_sync_write() {
    let mut t = Scripted::new(1_000_000);
    t.expect(&hex("FF FF FE 09 92 00 02 01 1E 02 02 24 1D"))
        .reply(RDT, &hex("FF FF 01 04 00 00 80 7A"))
        .reply(RDT, &hex("FF FF 02 04 00 00 80 79"));
    t.expect(&hex("FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67"));
    let mut c = Client::new(&mut t, Protocol::V1);
    let replies = c
        .bulk_read(&[
            BulkReadEntry { id: 1, address: 30, len: 2 },
            BulkReadEntry { id: 2, address: 36, len: 2 },
        ])
        .unwrap();
    assert_eq!(
        replies.iter().map(|r| (r.id, r.data.clone())).collect::<Vec<_>>(),
        [(1, vec![0x00, 0x80]), (2, vec![0x00, 0x80])]
    );
    c.sync_write(30, &[(0, [0x10, 0x00, 0x50, 0x01]), (1, [0x20, 0x02, 0x60, 0x03])]).unwrap();
    drop(c);
    t.assert_done();
}
