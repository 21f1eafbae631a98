//! Deterministic fault injection: the same seed and the same traffic give the same
//! faults, so a failing test can be replayed. Wire faults (corrupted bits, dropped
//! bytes, late replies, a silent ID) act on packets as the bus moves them; servo and
//! plant faults (overheating, a stalled spool, a snapped tendon) fire at their time.

/// One fault, as a scenario file names it.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub enum Fault {
    /// Each packet (either direction) has one bit flipped with this probability.
    CorruptBits {
        /// The chance per packet, in 0..=1.
        probability: f64,
    },
    /// Each reply byte is lost with this probability.
    DropBytes {
        /// The chance per byte, in 0..=1.
        probability: f64,
    },
    /// Each reply byte has one bit flipped with this probability.
    CorruptBytes {
        /// The chance per byte, in 0..=1.
        probability: f64,
    },
    /// Each reply is held back by `delay_us` with this probability.
    LateReplies {
        /// The chance per reply, in 0..=1.
        probability: f64,
        /// How long a late reply is held back, in µs.
        delay_us: u64,
    },
    /// The servo executes what it is sent but never answers.
    NoReply {
        /// The silent servo's ID.
        id: u8,
    },
    /// The servo heats `heating_factor` times faster than normal.
    Overheat {
        /// The servo ID.
        id: u8,
        /// The heating rate over the normal one (>= 0).
        heating_factor: f64,
    },
    /// The spool jams from `from_s` (simulated seconds) on.
    StalledSpool {
        /// The servo ID.
        id: u8,
        /// When the spool jams, in simulated seconds.
        #[serde(default)]
        from_s: f64,
    },
    /// The tendon on this spool snaps at `at_s` (the plant's job).
    TendonSnap {
        /// The servo ID of the spool.
        id: u8,
        /// When the tendon snaps, in simulated seconds.
        at_s: f64,
    },
    /// The supply at this servo changes to `volts` at `from_s`.
    SupplyVoltage {
        /// The servo ID.
        id: u8,
        /// The new supply voltage, in V.
        volts: f64,
        /// When it changes, in simulated seconds.
        #[serde(default)]
        from_s: f64,
    },
}

impl Fault {
    /// The servo the fault concerns, if it concerns one.
    pub fn id(&self) -> Option<u8> {
        match *self {
            Fault::NoReply { id }
            | Fault::Overheat { id, .. }
            | Fault::StalledSpool { id, .. }
            | Fault::TendonSnap { id, .. }
            | Fault::SupplyVoltage { id, .. } => Some(id),
            _ => None,
        }
    }

    /// Checks the numbers make sense; the message says which.
    pub fn validate(&self) -> Result<(), String> {
        let prob = |p: f64, what: &str| {
            if (0.0..=1.0).contains(&p) {
                Ok(())
            } else {
                Err(format!("{what} probability {p} is not within 0..=1"))
            }
        };
        match *self {
            Fault::CorruptBits { probability } => prob(probability, "CorruptBits"),
            Fault::DropBytes { probability } => prob(probability, "DropBytes"),
            Fault::CorruptBytes { probability } => prob(probability, "CorruptBytes"),
            Fault::LateReplies { probability, .. } => prob(probability, "LateReplies"),
            Fault::Overheat { heating_factor, .. } if !at_least(heating_factor, 0.0) => {
                Err(format!("Overheat heating_factor {heating_factor} must be >= 0"))
            }
            Fault::StalledSpool { from_s, .. } | Fault::SupplyVoltage { from_s, .. }
                if !at_least(from_s, 0.0) =>
            {
                Err(format!("fault time {from_s} s must be >= 0"))
            }
            Fault::TendonSnap { at_s, .. } if !at_least(at_s, 0.0) => {
                Err(format!("TendonSnap at_s {at_s} must be >= 0"))
            }
            _ => Ok(()),
        }
    }
}

/// `x >= lo`, false for NaN.
pub(crate) fn at_least(x: f64, lo: f64) -> bool {
    x >= lo
}

/// A fault that fires at a time, for the bus to apply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimedFault {
    /// The servo starts heating `heating_factor` times faster.
    Overheat {
        /// The servo ID.
        id: u8,
        /// The heating rate over the normal one.
        heating_factor: f64,
    },
    /// The servo's spool jams.
    StalledSpool {
        /// The servo ID.
        id: u8,
    },
    /// The tendon on the servo's spool snaps.
    TendonSnap {
        /// The servo ID of the spool.
        id: u8,
    },
    /// The supply at the servo changes.
    SupplyVoltage {
        /// The servo ID.
        id: u8,
        /// The new supply voltage, in V.
        volts: f64,
    },
}

/// SplitMix64: small, fast, and plenty for fault dice.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator started from `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in (0, 1): never 0, so that its logarithm is finite.
    pub fn next_open_f64(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Gaussian with standard deviation `sigma` (Box-Muller on two [`Self::next_open_f64`]):
    /// fixed-seed measurement noise.
    pub fn gaussian(&mut self, sigma: f64) -> f64 {
        let (u1, u2) = (self.next_open_f64(), self.next_open_f64());
        sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Uniform in 0..n (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.next_f64() < p
    }
}

/// What the injector has done so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounts {
    /// Instruction packets with a bit flipped.
    pub corrupted_requests: u64,
    /// Status packets with a bit flipped.
    pub corrupted_replies: u64,
    /// Reply bytes lost.
    pub dropped_bytes: u64,
    /// Reply bytes with a bit flipped.
    pub corrupted_bytes: u64,
    /// Replies held back.
    pub late_replies: u64,
}

/// Applies a scenario's faults, deterministically from its seed.
#[derive(Clone, Debug)]
pub struct FaultInjector {
    rng: SplitMix64,
    faults: Vec<Fault>,
    fired: Vec<bool>,
    counts: FaultCounts,
    corrupt: f64,
    drop: f64,
    corrupt_bytes: f64,
    late: (f64, u64),
}

impl Default for FaultInjector {
    fn default() -> Self {
        FaultInjector::new(0, Vec::new())
    }
}

impl FaultInjector {
    /// An injector for `faults`, its dice seeded with `seed`.
    pub fn new(seed: u64, faults: Vec<Fault>) -> Self {
        let mut corrupt = 0.0;
        let mut drop = 0.0;
        let mut corrupt_bytes = 0.0;
        let mut late = (0.0, 0);
        for f in &faults {
            match *f {
                Fault::CorruptBits { probability } => corrupt = probability,
                Fault::DropBytes { probability } => drop = probability,
                Fault::CorruptBytes { probability } => corrupt_bytes = probability,
                Fault::LateReplies { probability, delay_us } => late = (probability, delay_us),
                _ => {}
            }
        }
        let fired = vec![false; faults.len()];
        FaultInjector {
            rng: SplitMix64::new(seed),
            faults,
            fired,
            counts: FaultCounts::default(),
            corrupt,
            drop,
            corrupt_bytes,
            late,
        }
    }

    /// The faults it applies.
    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }

    /// What it has done so far.
    pub fn counts(&self) -> FaultCounts {
        self.counts
    }

    /// Adds a fault while running.
    pub fn push(&mut self, fault: Fault) {
        *self =
            FaultInjector::new(self.rng.next_u64(), [std::mem::take(&mut self.faults), vec![fault]].concat());
    }

    /// Whether the servo with `id` never answers.
    pub fn is_silent(&self, id: u8) -> bool {
        self.faults.iter().any(|f| matches!(*f, Fault::NoReply { id: i } if i == id))
    }

    /// Whether any wire fault is active (lets the bus skip the dice).
    pub fn touches_wire(&self) -> bool {
        self.corrupt > 0.0 || self.drop > 0.0 || self.corrupt_bytes > 0.0 || self.late.0 > 0.0
    }

    /// Maybe flips a bit of an instruction packet on its way to the servos.
    pub fn mangle_request(&mut self, bytes: &mut [u8]) {
        if !bytes.is_empty() && self.rng.chance(self.corrupt) {
            let i = self.rng.below(bytes.len());
            bytes[i] ^= 1 << self.rng.below(8);
            self.counts.corrupted_requests += 1;
        }
    }

    /// Maybe corrupts, shortens or delays a reply; returns the extra delay (ns).
    pub fn mangle_reply(&mut self, bytes: &mut Vec<u8>) -> u64 {
        if bytes.is_empty() {
            return 0;
        }
        if self.rng.chance(self.corrupt) {
            let i = self.rng.below(bytes.len());
            bytes[i] ^= 1 << self.rng.below(8);
            self.counts.corrupted_replies += 1;
        }
        if self.corrupt_bytes > 0.0 {
            for b in bytes.iter_mut() {
                if self.rng.chance(self.corrupt_bytes) {
                    *b ^= 1 << self.rng.below(8);
                    self.counts.corrupted_bytes += 1;
                }
            }
        }
        if self.drop > 0.0 {
            let before = bytes.len();
            let (rng, p) = (&mut self.rng, self.drop);
            bytes.retain(|_| !rng.chance(p));
            self.counts.dropped_bytes += (before - bytes.len()) as u64;
        }
        if self.rng.chance(self.late.0) {
            self.counts.late_replies += 1;
            return self.late.1 * 1000;
        }
        0
    }

    /// The timed faults that have come due by `t_s` and not fired yet.
    pub fn due(&mut self, t_s: f64, out: &mut Vec<TimedFault>) {
        for (f, fired) in self.faults.iter().zip(self.fired.iter_mut()) {
            if *fired {
                continue;
            }
            let event = match *f {
                Fault::Overheat { id, heating_factor } => Some(TimedFault::Overheat { id, heating_factor }),
                Fault::StalledSpool { id, from_s } if t_s >= from_s => Some(TimedFault::StalledSpool { id }),
                Fault::TendonSnap { id, at_s } if t_s >= at_s => Some(TimedFault::TendonSnap { id }),
                Fault::SupplyVoltage { id, volts, from_s } if t_s >= from_s => {
                    Some(TimedFault::SupplyVoltage { id, volts })
                }
                Fault::StalledSpool { .. } | Fault::TendonSnap { .. } | Fault::SupplyVoltage { .. } => None,
                _ => {
                    *fired = true;
                    None
                }
            };
            if let Some(e) = event {
                *fired = true;
                out.push(e);
            }
        }
    }

    /// The earliest time a timed fault that has not fired is due (s).
    pub fn next_due_s(&self) -> Option<f64> {
        self.faults
            .iter()
            .zip(&self.fired)
            .filter(|(_, fired)| !**fired)
            .filter_map(|(f, _)| match *f {
                Fault::Overheat { .. } => Some(0.0),
                Fault::StalledSpool { from_s, .. } | Fault::SupplyVoltage { from_s, .. } => Some(from_s),
                Fault::TendonSnap { at_s, .. } => Some(at_s),
                _ => None,
            })
            .reduce(f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_faults() {
        let faults = vec![Fault::CorruptBits { probability: 0.3 }, Fault::DropBytes { probability: 0.05 }];
        let run = |seed| {
            let mut f = FaultInjector::new(seed, faults.clone());
            (0..50)
                .map(|k| {
                    let mut b = vec![k as u8; 20];
                    f.mangle_reply(&mut b);
                    b
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
        let mut f = FaultInjector::new(7, faults);
        for _ in 0..1000 {
            let mut b = vec![0u8; 20];
            f.mangle_reply(&mut b);
        }
        let c = f.counts();
        assert!((200..400).contains(&c.corrupted_replies), "{c:?}");
        assert!((700..1300).contains(&c.dropped_bytes), "{c:?}");
    }

    #[test]
    fn timed_faults_fire_once_when_due() {
        let mut f =
            FaultInjector::new(1, vec![Fault::TendonSnap { id: 2, at_s: 1.5 }, Fault::NoReply { id: 4 }]);
        assert!(f.is_silent(4) && !f.is_silent(2));
        let mut out = Vec::new();
        f.due(1.0, &mut out);
        assert!(out.is_empty());
        assert_eq!(f.next_due_s(), Some(1.5));
        f.due(1.5, &mut out);
        f.due(2.0, &mut out);
        assert_eq!(out, vec![TimedFault::TendonSnap { id: 2 }]);
        assert_eq!(f.next_due_s(), None);
    }

    #[test]
    fn nonsense_numbers_are_refused() {
        assert!(Fault::CorruptBits { probability: 1.5 }.validate().is_err());
        assert!(Fault::TendonSnap { id: 1, at_s: f64::NAN }.validate().is_err());
        assert!(Fault::LateReplies { probability: 0.1, delay_us: 5 }.validate().is_ok());
    }
}
