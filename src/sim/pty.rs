//! The simulated bus on a pseudo-terminal, so any Dynamixel tool can open it as a
//! serial port: a pty pair, a symlink at the path the user asked for, and a loop that
//! feeds what the client writes to a [`SimBus`] and writes its replies back.
//!
//! The bus's virtual clock follows the wall clock, so the servos' physics runs in real
//! time. Unless told a fixed baud rate, the bus follows the rate the client set on the
//! pty (when it is a Dynamixel rate): a scan over baud rates then finds each servo at
//! its own rate only, as on a real bus. Replies go out at once, or, with `realtime`, when their last byte would have
//! arrived on a real wire (return delay and wire time included), so loop rates
//! measured against the pty mean something.

use std::io::{Read, Write};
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

    pub fn link(&self) -> &Path {
        &self.link
    }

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

    /// Serves until `stop` is set, calling `log` with each chunk of bytes moved.
    pub fn serve(
        &mut self,
        stop: &AtomicBool,
        log: &mut dyn FnMut(Direction, &[u8]),
    ) -> Result<(), SimError> {
        if self.realtime {
            crate::bus::serial::precise_timers();
        }
        let mut buf = [0u8; 4096];
        let mut out = Vec::with_capacity(4096);
        let io =
            |source: std::io::Error, path: &Path| SimError::Io { path: path.display().to_string(), source };
        while !stop.load(Ordering::SeqCst) {
            let wall = self.wall();
            self.bus.advance_to(wall);
            let n = match self.master.read(&mut buf) {
                Ok(n) => n,
                Err(e)
                    if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted) =>
                {
                    0
                }
                Err(e) => return Err(io(e, &self.slave_path)),
            };
            if n == 0 {
                continue;
            }
            if self.follow_client_baud {
                if let Some(baud) = self.client_baud().filter(|b| BAUD_RATES.contains(b)) {
                    if baud != self.bus.baud_rate() {
                        self.bus.set_baud_rate(baud).map_err(|e| SimError::Pty(e.to_string()))?;
                    }
                }
            }
            log(Direction::ToServos, &buf[..n]);
            self.bus.advance_to(self.wall());
            self.bus.write_all(&buf[..n]).map_err(|e| SimError::Pty(e.to_string()))?;
            out.clear();
            let Some(last) = self.bus.take_output(&mut out) else { continue };
            if self.realtime {
                wait_until(self.epoch, last);
            }
            self.bus.advance_to(last);
            log(Direction::ToClient, &out);
            self.master.write_all(&out).map_err(|e| io(e, &self.slave_path))?;
            self.master.flush().map_err(|e| io(e, &self.slave_path))?;
        }
        Ok(())
    }
}

/// The last stretch of a wait is spun: a sleep, even with the timer slack off
/// ([`crate::bus::serial::precise_timers`]), wakes some 20 µs late. Kept short, since a
/// spinning thread holds a core another process on a busy machine may need.
const SPIN: Duration = Duration::from_micros(25);

/// Waits until `due` on the clock counted from `epoch`: never earlier, and as little
/// later as the machine allows.
fn wait_until(epoch: std::time::Instant, due: Instant) {
    loop {
        let left = due.0.saturating_sub(epoch.elapsed());
        if left.is_zero() {
            return;
        }
        if left > SPIN {
            std::thread::sleep(left - SPIN);
        } else {
            std::hint::spin_loop();
        }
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

    #[test]
    fn refuses_to_replace_what_is_not_its_link() {
        let dir = std::env::temp_dir().join(format!("tendon-pty-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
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
        let dir = std::env::temp_dir().join(format!("tendon-pty-baud-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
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

    #[test]
    fn hex_is_spaced_upper_case() {
        assert_eq!(hex(&[0xFF, 0x0A, 0x00]), "FF 0A 00");
    }
}
