//! An expectation-style transport for driver tests: each step expects one exact write
//! and answers with canned bytes after given delays, on a virtual clock (no sleeping).
//! Bytes arrive one byte time apart at the transport's baud, as on a real line.

use std::collections::VecDeque;
use std::time::Duration;

use tendon::bus::{byte_time, wire_time, Instant, Transport, TransportError};

pub fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace().map(|b| u8::from_str_radix(b, 16).expect("hex byte")).collect()
}

struct Step {
    expect: Vec<u8>,
    /// (delay after the previous chunk, or after the request, ends; bytes)
    replies: Vec<(Duration, Vec<u8>)>,
}

pub struct Scripted {
    name: String,
    baud: u32,
    now: Duration,
    steps: VecDeque<Step>,
    incoming: VecDeque<(Duration, u8)>,
    /// Every packet the driver wrote, in order.
    pub written: Vec<Vec<u8>>,
    /// Reads that return nothing before their deadline (as an interrupted read does).
    pub early_empty_reads: usize,
}

impl Scripted {
    pub fn new(baud: u32) -> Self {
        Scripted {
            name: "/dev/ttyTEST0".into(),
            baud,
            now: Duration::ZERO,
            steps: VecDeque::new(),
            incoming: VecDeque::new(),
            written: Vec::new(),
            early_empty_reads: 0,
        }
    }

    /// Expects `request` next; answer it with [`Self::reply`]. No reply = silence.
    pub fn expect(&mut self, request: &[u8]) -> &mut Self {
        self.steps.push_back(Step { expect: request.to_vec(), replies: Vec::new() });
        self
    }

    /// Bytes sent back `delay` after the request (or the previous reply) has ended.
    pub fn reply(&mut self, delay: Duration, bytes: &[u8]) -> &mut Self {
        self.steps.back_mut().expect("reply() after expect()").replies.push((delay, bytes.to_vec()));
        self
    }

    /// Bytes already waiting in the input buffer (stale input).
    pub fn inject_now(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.incoming.push_back((self.now, b));
        }
    }

    pub fn elapsed(&self) -> Duration {
        self.now
    }

    pub fn assert_done(&self) {
        assert!(self.steps.is_empty(), "{} expected write(s) never happened", self.steps.len());
    }
}

impl Transport for Scripted {
    fn name(&self) -> &str {
        &self.name
    }
    fn baud_rate(&self) -> u32 {
        self.baud
    }
    fn set_baud_rate(&mut self, baud: u32) -> Result<(), TransportError> {
        self.baud = baud;
        Ok(())
    }
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.written.push(bytes.to_vec());
        let step = self.steps.pop_front().unwrap_or_else(|| panic!("unexpected write {bytes:02X?}"));
        assert_eq!(bytes, &step.expect[..], "write #{} differs from the script", self.written.len());
        self.now += wire_time(bytes.len(), self.baud);
        let mut t = self.now;
        for (delay, chunk) in step.replies {
            t += delay;
            for &b in &chunk {
                t += byte_time(self.baud);
                self.incoming.push_back((t, b));
            }
        }
        Ok(())
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        if self.early_empty_reads > 0 && self.now < deadline.0 {
            self.early_empty_reads -= 1;
            return Ok(0);
        }
        match self.incoming.front() {
            Some(&(arrival, _)) if arrival <= deadline.0 => {
                self.now = self.now.max(arrival);
                let mut n = 0;
                while n < buf.len() {
                    match self.incoming.front() {
                        Some(&(arrival, b)) if arrival <= self.now => {
                            buf[n] = b;
                            n += 1;
                            self.incoming.pop_front();
                        }
                        _ => break,
                    }
                }
                Ok(n)
            }
            _ => {
                self.now = self.now.max(deadline.0);
                Ok(0)
            }
        }
    }
    fn discard_input(&mut self) -> Result<(), TransportError> {
        while matches!(self.incoming.front(), Some(&(arrival, _)) if arrival <= self.now) {
            self.incoming.pop_front();
        }
        Ok(())
    }
    fn now(&self) -> Instant {
        Instant(self.now)
    }
    fn sleep(&mut self, duration: Duration) {
        self.now += duration;
    }
}
