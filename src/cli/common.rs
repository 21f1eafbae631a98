//! What several subcommands share that is neither the loop ([`super::drive`]) nor the bus
//! ([`super::connect`]): the hand file, parsing `name=value` lists and vectors, writing to
//! standard output, the hand's firmware config.

use std::path::PathBuf;

use anyhow::Context;
use glam::DVec3;
use tendon::calib::select::Selection;
use tendon::config::ServoConfigFile;
use tendon::control::bring_up::BusExpectation;
use tendon::hand::Hand;

use super::BusOptions;

/// `--hand`, for every subcommand that works on a hand.
#[derive(Debug, Clone, clap::Args)]
pub struct HandArg {
    /// The hand description (RON).
    #[arg(long = "hand", id = "hand", value_name = "HAND")]
    pub path: PathBuf,
}

impl HandArg {
    /// The hand file, loaded.
    pub fn load(&self) -> anyhow::Result<Hand> {
        Hand::load(&self.path).with_context(|| format!("loading {}", self.path.display()))
    }
}

/// `--hand` and the bus it is on, for the commands that drive a hand over a port.
#[derive(Debug, Clone, clap::Args)]
pub struct HandOnBusArgs {
    #[command(flatten)]
    pub hand: HandArg,
    #[command(flatten)]
    pub bus: BusOptions,
}

impl HandOnBusArgs {
    /// The hand, loaded, and the bus options checked: before the port is opened.
    pub fn load(&self) -> anyhow::Result<Hand> {
        let hand = self.hand.load()?;
        self.bus.check()?;
        Ok(hand)
    }
}

/// `name=value`.
pub fn parse_assignment(s: &str) -> Result<(String, f64), String> {
    let (name, value) =
        s.split_once('=').ok_or_else(|| format!("`{s}` is not NAME=VALUE (e.g. index.pip=45)"))?;
    let name = name.trim();
    if name.is_empty() {
        return Err(format!("`{s}` has no name before `=`"));
    }
    let v: f64 = value.trim().parse().map_err(|e| format!("`{s}`: `{value}` is not a number ({e})"))?;
    if !v.is_finite() {
        return Err(format!("`{s}`: the value must be finite"));
    }
    Ok((name.to_string(), v))
}

/// `x,y,z`.
pub fn parse_vec3(s: &str) -> Result<DVec3, String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(format!("`{s}` is not x,y,z ({} values)", parts.len()));
    }
    let mut v = [0.0f64; 3];
    for (slot, p) in v.iter_mut().zip(&parts) {
        *slot = p.trim().parse().map_err(|e| format!("`{s}`: `{p}` is not a number ({e})"))?;
        if !slot.is_finite() {
            return Err(format!("`{s}`: values must be finite"));
        }
    }
    Ok(DVec3::from(v))
}

/// `FINGER=x,y,z`.
pub fn parse_fingertip(s: &str) -> Result<(String, DVec3), String> {
    let (finger, xyz) = s.split_once('=').ok_or_else(|| format!("`{s}` is not FINGER=x,y,z"))?;
    Ok((finger.trim().to_owned(), parse_vec3(xyz)?))
}

/// Parsed `name=value` pairs as the library takes them.
pub fn pairs(assignments: &[(String, f64)]) -> Vec<(&str, f64)> {
    assignments.iter().map(|(n, v)| (n.as_str(), *v)).collect()
}

/// Writes to standard output; a closed pipe (`| head`) is not an error.
pub fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("writing to standard output"),
        _ => Ok(()),
    }
}

/// `--firmware-config`, for the commands that check the bus against the hand.
#[derive(Debug, Clone, clap::Args)]
pub struct FirmwareConfigArg {
    /// The hand's servo configuration (IDs and models the bus must hold); default
    /// `firmware-config/<hand>.ron` when it exists.
    #[arg(long, value_name = "FILE")]
    pub firmware_config: Option<PathBuf>,
}

impl FirmwareConfigArg {
    /// The hand's firmware config as the library chooses it ([`tendon::config::source`]:
    /// `--firmware-config`, else `firmware-config/<hand>.ron` where it exists); says on
    /// stderr which.
    pub fn load(&self, hand: &Hand) -> anyhow::Result<Option<(ServoConfigFile, PathBuf)>> {
        let Some(path) = tendon::config::source(&hand.name, self.firmware_config.as_deref()) else {
            eprintln!("firmware config: none (servo models checked against the calibration only)");
            return Ok(None);
        };
        eprintln!("firmware config: {}", path.display());
        Ok(Some((ServoConfigFile::load(&path)?, path)))
    }

    /// What the bus must hold for `hand`: its firmware config and the models `spools` were
    /// calibrated on.
    pub fn bus_expectation(&self, hand: &Hand, spools: &Selection) -> anyhow::Result<BusExpectation> {
        let config = self.load(hand)?;
        Ok(BusExpectation::for_hand(
            hand,
            config.as_ref().map(|(c, p)| (c, p.as_path())),
            &spools.model_numbers,
        )?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignments_vectors_and_fingertips_parse_and_bad_ones_say_why() {
        assert_eq!(parse_assignment(" index.pip = 45 "), Ok(("index.pip".to_string(), 45.0)));
        assert!(parse_assignment("pip:30").unwrap_err().contains("NAME=VALUE"));
        assert!(parse_assignment("=30").unwrap_err().contains("no name"));
        assert!(parse_assignment("pip=x").unwrap_err().contains("not a number"));
        assert!(parse_assignment("pip=inf").unwrap_err().contains("finite"));
        assert_eq!(parse_vec3("-20, 150.5,-30"), Ok(DVec3::new(-20.0, 150.5, -30.0)));
        assert!(parse_vec3("1,2").unwrap_err().contains("2 values"));
        assert!(parse_vec3("1,2,nan").unwrap_err().contains("finite"));
        assert_eq!(parse_fingertip("index=1,2,3"), Ok(("index".to_string(), DVec3::new(1.0, 2.0, 3.0))));
        assert!(parse_fingertip("index").unwrap_err().contains("FINGER=x,y,z"));
        let given = [("a".to_string(), 1.0)];
        assert_eq!(pairs(&given), [("a", 1.0)]);
    }
}
