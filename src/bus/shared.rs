//! One transport used from two threads: the control loop's and, when the loop does not
//! answer, the console's emergency safe state. Each call takes the lock for its own length
//! only, so a thread stalled between calls does not keep the other off the bus.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use super::{Instant, Transport, TransportError};

/// A [`Transport`] behind a lock; clones share it.
#[derive(Debug)]
pub struct SharedTransport<T> {
    inner: Arc<Mutex<T>>,
    /// The transport's name, copied: [`Transport::name`] lends a `&str` past the lock.
    name: String,
}

impl<T> Clone for SharedTransport<T> {
    fn clone(&self) -> Self {
        SharedTransport { inner: self.inner.clone(), name: self.name.clone() }
    }
}

impl<T: Transport> SharedTransport<T> {
    /// `transport`, shareable.
    pub fn new(transport: T) -> SharedTransport<T> {
        let name = transport.name().to_owned();
        SharedTransport { inner: Arc::new(Mutex::new(transport)), name }
    }

    /// The transport, locked (a panic elsewhere leaves it usable: bytes, not invariants).
    pub fn lock(&self) -> MutexGuard<'_, T> {
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

impl<T: Transport> Transport for SharedTransport<T> {
    fn name(&self) -> &str {
        &self.name
    }
    fn baud_rate(&self) -> u32 {
        self.lock().baud_rate()
    }
    fn set_baud_rate(&mut self, baud: u32) -> Result<(), TransportError> {
        self.lock().set_baud_rate(baud)
    }
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.lock().write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        self.lock().read(buf, deadline)
    }
    fn discard_input(&mut self) -> Result<(), TransportError> {
        self.lock().discard_input()
    }
    fn now(&self) -> Instant {
        self.lock().now()
    }
    fn sleep(&mut self, duration: Duration) {
        self.lock().sleep(duration)
    }
}
