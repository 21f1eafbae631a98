//! The in-process simulated bus behind a test's hand on the line: each test says, in a
//! [`Tamper`], what happens to the host's writes and reads (garbage before replies, a
//! flipped bit, a refused write, a stall, a dead link, a stop flag set mid-run); the
//! servos, the virtual clock and everything else are the bus's own.

use std::ops::{Deref, DerefMut};
use std::time::Duration;

use tendon::bus::{Instant, Transport, TransportError};
use tendon::sim::SimBus;

/// What a test does to the traffic between the host and the simulated bus.
pub trait Tamper {
    /// The host writes `bytes`: `Ok(true)` passes them on to the bus, `Ok(false)` drops them.
    /// Bytes put in `inject` reach the host before anything the bus sends.
    fn write(&mut self, bus: &mut SimBus, bytes: &[u8], inject: &mut Vec<u8>)
        -> Result<bool, TransportError>;

    /// The host reads what the bus sends; a tamper may change those bytes or fail instead.
    fn read(&mut self, bus: &mut SimBus, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        bus.read(buf, deadline)
    }
}

/// The simulated bus behind a [`Tamper`]; derefs to the tamper, so a test sets its knobs
/// through the client's `transport_mut()`.
pub struct Tampered<T> {
    /// The simulated bus (its servos and plant hold the truth).
    pub bus: SimBus,
    /// What the test does to the line.
    pub tamper: T,
    inject: Vec<u8>,
}

impl<T: Tamper> Tampered<T> {
    /// `bus` behind `tamper`.
    pub fn new(bus: SimBus, tamper: T) -> Self {
        Tampered { bus, tamper, inject: Vec::new() }
    }
}

impl<T> Deref for Tampered<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.tamper
    }
}

impl<T> DerefMut for Tampered<T> {
    fn deref_mut(&mut self) -> &mut T {
        &mut self.tamper
    }
}

impl<T: Tamper> Transport for Tampered<T> {
    fn name(&self) -> &str {
        self.bus.name()
    }
    fn baud_rate(&self) -> u32 {
        self.bus.baud_rate()
    }
    fn set_baud_rate(&mut self, baud: u32) -> Result<(), TransportError> {
        self.bus.set_baud_rate(baud)
    }
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        if self.tamper.write(&mut self.bus, bytes, &mut self.inject)? {
            self.bus.write_all(bytes)?;
        }
        Ok(())
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        if !self.inject.is_empty() {
            let n = self.inject.len().min(buf.len());
            buf[..n].copy_from_slice(&self.inject[..n]);
            self.inject.drain(..n);
            return Ok(n);
        }
        self.tamper.read(&mut self.bus, buf, deadline)
    }
    fn discard_input(&mut self) -> Result<(), TransportError> {
        self.inject.clear();
        self.bus.discard_input()
    }
    fn now(&self) -> Instant {
        self.bus.now()
    }
    fn sleep(&mut self, duration: Duration) {
        self.bus.sleep(duration)
    }
}
