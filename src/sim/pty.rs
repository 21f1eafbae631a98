//! The simulated bus on a pseudo-terminal, so any Dynamixel tool can open it as a
//! serial port: a pty pair, a symlink at the path the user asked for, and a loop that
//! feeds what the client writes to a [`SimBus`] and writes its replies back.
//!
//! The bus's virtual clock follows the wall clock, so the servos' physics runs in real
//! time. Unless told a fixed baud rate, the bus follows the rate the client set on the
//! pty (the slave's termios speed): a scan over baud rates then finds each servo at its own
//! rate only, as on a real bus. At a rate no Dynamixel can be set to (`123`), what the
//! client sends is lost and nothing answers, fixed rate or not. Replies go out at once, or, with `realtime`, when their last byte would have
//! arrived on a real wire (return delay and wire time included), so loop rates
//! measured against the pty mean something.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use super::{SimBus, SimError};
use crate::bus::{Instant, Transport};
use crate::dynamixel::control_table::BAUD_RATES;

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_stop_signal(_signal: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Installs SIGINT and SIGTERM handlers that set the returned flag.
pub fn install_stop_signals() -> &'static AtomicBool {
    let handler = on_stop_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
    }
    &STOP
}

/// Which way bytes went, for the exchange log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// From the client to the servos.
    ToServos,
    /// From the servos to the client.
    ToClient,
}

/// A [`SimBus`] served on a pseudo-terminal behind a symlink.
pub struct PtyServer {
    master: serialport::TTYPort,
    // Held open so the master never sees a hang-up between clients.
    _slave: serialport::TTYPort,
    slave_path: PathBuf,
    link: PathBuf,
    bus: SimBus,
    realtime: bool,
    follow_client_baud: bool,
    epoch: std::time::Instant,
}

impl std::fmt::Debug for PtyServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PtyServer").field("link", &self.link).field("slave", &self.slave_path).finish()
    }
}

/// Checks `link` can be (re)made: absent, or a stale link of ours to a pty that is gone.
fn prepare_link(link: &Path) -> Result<(), SimError> {
    let path = link.display().to_string();
    match std::fs::symlink_metadata(link) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(source) => Err(SimError::Io { path, source }),
        Ok(meta) if meta.file_type().is_symlink() => {
            let target =
                std::fs::read_link(link).map_err(|source| SimError::Io { path: path.clone(), source })?;
            let ours = target.starts_with("/dev/pts/");
            if ours && !target.exists() {
                std::fs::remove_file(link).map_err(|source| SimError::Io { path, source })
            } else {
                let what = if ours { "a link to a pty in use" } else { "a link elsewhere" };
                Err(SimError::LinkExists { path, what: format!("{what}: {}", target.display()) })
            }
        }
        Ok(meta) => {
            let what = if meta.is_dir() { "a directory" } else { "a file" };
            Err(SimError::LinkExists { path, what: what.to_string() })
        }
    }
}

impl PtyServer {
    /// Creates the pty and the link at `link` to it. Refuses to replace anything at
    /// `link` that is not a stale link of its own.
    pub fn open(bus: SimBus, link: &Path, realtime: bool) -> Result<PtyServer, SimError> {
        PtyServer::open_with(bus, link, realtime, true)
    }

    /// Like [`PtyServer::open`]; with `follow_client_baud` false the bus keeps its own
    /// baud rate whatever the client sets.
    pub fn open_with(
        bus: SimBus,
        link: &Path,
        realtime: bool,
        follow_client_baud: bool,
    ) -> Result<PtyServer, SimError> {
        prepare_link(link)?;
        let (mut master, slave) = serialport::TTYPort::pair().map_err(|e| SimError::Pty(e.to_string()))?;
        let slave_path =
            PathBuf::from(slave.name().ok_or_else(|| SimError::Pty("the pty has no name".into()))?);
        std::os::unix::fs::symlink(&slave_path, link)
            .map_err(|source| SimError::Io { path: link.display().to_string(), source })?;
        use serialport::SerialPort;
        master.set_timeout(Duration::from_millis(5)).map_err(|e| SimError::Pty(e.to_string()))?;
        Ok(PtyServer {
            master,
            _slave: slave,
            slave_path,
            link: link.to_path_buf(),
            bus,
            realtime,
            follow_client_baud,
            epoch: std::time::Instant::now(),
        })
    }

    /// The pty device the link points at.
    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }

    /// The symlink clients open.
    pub fn link(&self) -> &Path {
        &self.link
    }

    /// The simulated bus behind the pty.
    pub fn bus(&self) -> &SimBus {
        &self.bus
    }

    /// The baud rate the client last set on the pty, if the system tells.
    pub fn client_baud(&self) -> Option<u32> {
        #[cfg(target_os = "linux")]
        {
            use std::os::fd::AsRawFd;
            // SAFETY: TCGETS2 fills a `termios2`, which is plain data.
            unsafe {
                let mut t: libc::termios2 = std::mem::zeroed();
                if libc::ioctl(self._slave.as_raw_fd(), libc::TCGETS2 as _, &mut t) == 0 {
                    return Some(t.c_ospeed);
                }
            }
        }
        None
    }

    fn wall(&self) -> Instant {
        Instant(self.epoch.elapsed())
    }

    /// Polls without sleeping until input is waiting (true) or `until` passes (false).
    fn poll_for_input(&self, until: std::time::Instant) -> bool {
        use serialport::SerialPort;
        while std::time::Instant::now() < until {
            match self.master.bytes_to_read() {
                Ok(0) => {}
                Ok(_) => return true,
                // The read that follows reports it.
                Err(_) => return false,
            }
            // Yields, not just spins: the kernel worker that moves the bytes across the pty
            // may be waiting for this very core (two spinning threads on two cores would
            // starve it for milliseconds).
            std::thread::yield_now();
        }
        false
    }

    /// Serves until `stop` is set, calling `log` with each chunk of bytes moved.
    pub fn serve(
        &mut self,
        stop: &AtomicBool,
        log: &mut dyn FnMut(Direction, &[u8]),
    ) -> Result<(), SimError> {
        self.serve_watched(stop, log, &mut |_| {})
    }

    /// [`Self::serve`], showing the bus to `watch` between requests (at least every 5 ms,
    /// the master's read timeout) and once more at the end: what the servos and the
    /// plant truly are, for whoever checks them from outside.
    pub fn serve_watched(
        &mut self,
        stop: &AtomicBool,
        log: &mut dyn FnMut(Direction, &[u8]),
        watch: &mut dyn FnMut(&mut SimBus),
    ) -> Result<(), SimError> {
        let served = self.serve_loop(stop, log, watch);
        watch(&mut self.bus);
        served
    }

    fn serve_loop(
        &mut self,
        stop: &AtomicBool,
        log: &mut dyn FnMut(Direction, &[u8]),
        watch: &mut dyn FnMut(&mut SimBus),
    ) -> Result<(), SimError> {
        if self.realtime {
            crate::bus::serial::precise_timers();
        }
        let mut buf = [0u8; 4096];
        let mut out = Vec::with_capacity(4096);
        let mut request_expected_until = None;
        let io =
            |source: std::io::Error, path: &Path| SimError::Io { path: path.display().to_string(), source };
        while !stop.load(Ordering::SeqCst) {
            let wall = self.wall();
            self.bus.advance_to(wall);
            let waiting = request_expected_until.take().is_some_and(|until| self.poll_for_input(until));
            // Bytes waiting are taken at once; else a read that waits up to the master's timeout.
            let read = if waiting {
                crate::bus::serial::read_waiting(&self.master, &mut buf)
            } else {
                self.master.read(&mut buf)
            };
            let n = match read {
                Ok(n) => n,
                Err(e)
                    if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted) =>
                {
                    0
                }
                Err(e) => return Err(io(e, &self.slave_path)),
            };
            if n == 0 {
                watch(&mut self.bus);
                continue;
            }
            // The bytes were on the wire no later than now: their wire time counts from here.
            let arrived = self.wall();
            match self.client_baud() {
                // A line at a rate no servo can be set to carries nothing a servo can read,
                // as on a real bus: the bytes are lost.
                Some(baud) if !BAUD_RATES.contains(&baud) => {
                    log(Direction::ToServos, &buf[..n]);
                    continue;
                }
                Some(baud) if self.follow_client_baud && baud != self.bus.baud_rate() => {
                    self.bus.set_baud_rate(baud).map_err(|e| SimError::Pty(e.to_string()))?;
                }
                _ => {}
            }
            log(Direction::ToServos, &buf[..n]);
            self.bus.advance_to(arrived);
            self.bus.write_all(&buf[..n]).map_err(|e| SimError::Pty(e.to_string()))?;
            out.clear();
            let Some(last) = self.bus.take_output(&mut out) else { continue };
            // The servos' physics up to the reply's end, while the reply is still on the
            // wire, rather than after its due time.
            self.bus.advance_to(last);
            log(Direction::ToClient, &out);
            if self.realtime {
                wait_until(self.epoch, last);
            }
            // One write(2), without the serial-port layer's readiness poll and drain.
            crate::bus::serial::write_all_now(&self.master, &out).map_err(|e| io(e, &self.slave_path))?;
            // A client usually answers a reply with its next request within tens of µs.
            request_expected_until = Some(std::time::Instant::now() + REQUEST_POLL);
        }
        Ok(())
    }
}

/// How long after a reply the server polls for the next request without sleeping: a
/// sleeping reader is woken after the bytes land by 35 µs to 2 ms (p10-p90, on a pty of a
/// 2-core virtual machine, whose idle CPU must first be scheduled again), a poller sees
/// them within a few µs, and a late wake-up is wire time lost per cycle.
const REQUEST_POLL: Duration = Duration::from_millis(1);

/// How much of a wait for a reply's due time is spun (yielding) rather than slept: a
/// thread asleep on a virtual machine lets its CPU halt, and a halted CPU is given back
/// 35 µs to 2 ms late (p10-p90; 3 ms seen), which would make the servos answer late
/// (and, past the client's margin, not at all). A control cycle at 1 Mbit/s or faster
/// waits less than this in all, so it never sleeps.
const SPUN: Duration = Duration::from_millis(5);

/// Returns at `due` on the clock counted from `epoch`: never earlier, and as little later
/// as the machine allows (sleeps what is longer than [`SPUN`], spins the rest).
fn wait_until(epoch: std::time::Instant, due: Instant) {
    let left = due.0.saturating_sub(epoch.elapsed());
    if left > SPUN {
        std::thread::sleep(left - SPUN);
    }
    while epoch.elapsed() < due.0 {
        // Yields: the kernel worker moving the other side's bytes may need this core.
        std::thread::yield_now();
    }
}

impl Drop for PtyServer {
    fn drop(&mut self) {
        // Remove the link only if it is still ours.
        if std::fs::read_link(&self.link).is_ok_and(|t| t == self.slave_path) {
            let _ = std::fs::remove_file(&self.link);
        }
    }
}

/// Bytes as spaced hex, for the exchange log.
pub fn hex(bytes: &[u8]) -> String {
    let mut s = String::with_capacity(bytes.len() * 3);
    for (i, b) in bytes.iter().enumerate() {
        if i > 0 {
            s.push(' ');
        }
        s.push_str(&format!("{b:02X}"));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An empty directory of this test process's own, for links and files.
    fn scratch_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("tendon-pty-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn refuses_to_replace_what_is_not_its_link() {
        let dir = scratch_dir("test");
        let file = dir.join("file");
        std::fs::write(&file, b"keep me").unwrap();
        let err = PtyServer::open(SimBus::new(1_000_000), &file, false).unwrap_err();
        assert!(matches!(err, SimError::LinkExists { .. }), "{err}");
        assert_eq!(std::fs::read(&file).unwrap(), b"keep me");
        let other = dir.join("other");
        std::os::unix::fs::symlink("/etc/hostname", &other).unwrap();
        assert!(matches!(
            PtyServer::open(SimBus::new(1_000_000), &other, false),
            Err(SimError::LinkExists { .. })
        ));
        // A stale link of ours is replaced, and removed again on drop.
        let stale = dir.join("stale");
        std::os::unix::fs::symlink("/dev/pts/999999", &stale).unwrap();
        let server = PtyServer::open(SimBus::new(1_000_000), &stale, false).unwrap();
        assert_eq!(std::fs::read_link(&stale).unwrap(), server.slave_path());
        drop(server);
        assert!(std::fs::symlink_metadata(&stale).is_err(), "link removed");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn sees_the_baud_rate_the_client_sets() {
        let dir = scratch_dir("baud");
        let link = dir.join("bus");
        let server = PtyServer::open(SimBus::new(1_000_000), &link, false).unwrap();
        let mut client = crate::bus::serial::SerialTransport::open(link.to_str().unwrap(), 57_600).unwrap();
        if cfg!(target_os = "linux") {
            assert_eq!(server.client_baud(), Some(57_600));
            client.set_baud_rate(3_000_000).unwrap();
            assert_eq!(server.client_baud(), Some(3_000_000));
        }
        drop(client);
        drop(server);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// In real time, no reply is complete before the wire could have carried the request,
    /// the return delay and the reply: timed from before the write to the last byte read,
    /// so a busy machine only makes it later. Sync Write and Fast Sync Read in one write
    /// (as the control loop sends them), and a Ping, with return delays 0 and 500 µs.
    #[test]
    fn realtime_replies_come_no_sooner_than_the_wire_allows() {
        use crate::bus::serial::SerialTransport;
        use crate::bus::wire_time;
        use crate::dynamixel::control_table::Model;
        use crate::dynamixel::instructions::{encode_packet, FastSyncRead, Ping, SyncWrite};

        let dir = scratch_dir("wire");
        let link = dir.join("bus");
        let baud = 1_000_000;
        let ids: Vec<u8> = (1..=20).collect();
        let stop = AtomicBool::new(false);
        std::thread::scope(|scope| {
            let server = scope.spawn(|| {
                let mut bus = SimBus::with_servos(baud, Model::Xc330T288, ids.iter().copied()).unwrap();
                for &id in &ids[..10] {
                    bus.servo_mut(id).unwrap().configure("return_delay_time", 0).unwrap();
                }
                let mut server = PtyServer::open_with(bus, &link, true, false).unwrap();
                server.serve(&stop, &mut |_, _| {}).unwrap();
            });
            // Stops the server however this thread ends, a failed assertion included.
            struct StopOnDrop<'a>(&'a AtomicBool);
            impl Drop for StopOnDrop<'_> {
                fn drop(&mut self) {
                    self.0.store(true, Ordering::SeqCst);
                }
            }
            let _stop = StopOnDrop(&stop);
            let started = std::time::Instant::now();
            while std::fs::symlink_metadata(&link).is_err() {
                assert!(started.elapsed() < Duration::from_secs(10), "no link");
                std::thread::sleep(Duration::from_millis(5));
            }
            let mut port = SerialTransport::open(link.to_str().unwrap(), baud).unwrap();
            let goals: Vec<(u8, [u8; 4])> = ids.iter().map(|&id| (id, 2048i32.to_le_bytes())).collect();
            let mut exchanges: Vec<(Vec<u8>, usize, Duration)> = Vec::new();
            for (fast_ids, delay_us) in [(&ids[..10], 0), (&ids[10..], 500)] {
                let mut request = Vec::new();
                encode_packet(&SyncWrite { address: 116, writes: &goals }, &mut request);
                encode_packet(&FastSyncRead { address: 126, len: 10, ids: fast_ids }, &mut request);
                // The combined reply: 7-byte prefix, instruction, then ID/error/data/CRC per servo.
                exchanges.push((request, 8 + fast_ids.len() * 14, Duration::from_micros(delay_us)));
                let mut ping = Vec::new();
                encode_packet(&Ping { id: fast_ids[0] }, &mut ping);
                exchanges.push((ping, 14, Duration::from_micros(delay_us)));
            }
            for round in 0..20 {
                for (request, reply_len, delay) in &exchanges {
                    let before = std::time::Instant::now();
                    port.write_all(request).unwrap();
                    let mut got = 0;
                    let mut buf = [0u8; 512];
                    let deadline = port.now() + Duration::from_millis(200);
                    while got < *reply_len {
                        let n = port.read(&mut buf[got..], deadline).unwrap();
                        assert!(n > 0, "round {round}: the reply stopped at {got} of {reply_len} bytes");
                        got += n;
                    }
                    let took = before.elapsed();
                    let wire = wire_time(request.len(), baud) + *delay + wire_time(*reply_len, baud);
                    assert!(took >= wire, "round {round}: a reply after {took:?}, the wire needs {wire:?}");
                    assert_eq!(got, *reply_len);
                }
            }
            drop(_stop);
            server.join().unwrap();
        });
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn hex_is_spaced_upper_case() {
        assert_eq!(hex(&[0xFF, 0x0A, 0x00]), "FF 0A 00");
    }
}
