//! One cycle's command, computed without touching the bus: the trajectory's target at
//! this instant, clamped to the joint limits and constraints, turned into tendon lengths
//! by the caller's [`TendonModel`], and those clamped to the tendon length limits. What
//! the loop sends (through the spool mapping) is therefore within every limit however
//! the target was produced.

use crate::control::safety::{Clamped, JointLimiter, LengthLimiter, Limiter};
use crate::control::trajectory::{JointSample, Trajectory};
use crate::control::ControlError;

/// Joint angles to tendon path lengths: the solver's forward model, seen from the loop.
pub trait TendonModel {
    fn tendon_count(&self) -> usize;
    /// Writes each tendon's length (mm) at `joints_rad` into `lengths_mm`
    /// (`tendon_count()` long).
    fn tendon_lengths_mm(&self, joints_rad: &[f64], lengths_mm: &mut [f64]);
}

/// What one cycle commands. Buffers are reused from cycle to cycle.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CycleCommand {
    /// The trajectory's sample before any limit.
    pub sample: JointSample,
    /// Joint targets after the joint limits.
    pub joints_rad: Vec<f64>,
    /// Tendon lengths after the length limits.
    pub lengths_mm: Vec<f64>,
    /// Everything the limiters changed this cycle.
    pub clamped: Vec<Clamped>,
}

/// The pure part of a cycle: trajectory, joint limits, model, length limits.
#[derive(Debug)]
pub struct CommandChain<'a, M> {
    pub trajectory: &'a Trajectory,
    pub joint_limits: &'a JointLimiter,
    pub model: &'a M,
    pub length_limits: &'a LengthLimiter,
}

impl<M: TendonModel> CommandChain<'_, M> {
    /// Fills `out` with the command for `t_s` seconds into the trajectory.
    pub fn command_at(&self, t_s: f64, out: &mut CycleCommand) -> Result<(), ControlError> {
        let joints = self.joint_limits.joint_names().len();
        if self.trajectory.joint_count() != joints {
            return Err(ControlError::LengthMismatch {
                what: "trajectory joints vs joint limits",
                expected: joints,
                actual: self.trajectory.joint_count(),
            });
        }
        let tendons = self.length_limits.tendon_names().len();
        if self.model.tendon_count() != tendons {
            return Err(ControlError::LengthMismatch {
                what: "model tendons vs length limits",
                expected: tendons,
                actual: self.model.tendon_count(),
            });
        }
        self.trajectory.sample_into(t_s, &mut out.sample);
        out.joints_rad.clear();
        out.joints_rad.extend_from_slice(&out.sample.position_rad);
        out.clamped = self.joint_limits.limit(&mut out.joints_rad)?;
        out.lengths_mm.clear();
        out.lengths_mm.resize(tendons, 0.0);
        self.model.tendon_lengths_mm(&out.joints_rad, &mut out.lengths_mm);
        let lengths = self.length_limits.limit(&mut out.lengths_mm)?;
        out.clamped.extend(lengths);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::safety::{Channel, Limit, NamedRange};

    /// Two joints (MCP, PIP) on pulleys: a flexor shortens as they flex, an extensor
    /// lengthens.
    struct Pulleys;

    impl TendonModel for Pulleys {
        fn tendon_count(&self) -> usize {
            2
        }
        fn tendon_lengths_mm(&self, q: &[f64], l: &mut [f64]) {
            l[0] = 200.0 - 10.0 * q[0] - 8.0 * q[1];
            l[1] = 150.0 + 10.0 * q[0] + 8.0 * q[1];
        }
    }

    fn range(name: &str, min: f64, max: f64) -> NamedRange {
        NamedRange { name: name.into(), min, max }
    }

    #[test]
    fn every_cycle_of_a_move_past_the_limits_commands_within_them() {
        let joint_limits =
            JointLimiter::new(vec![range("mcp", 0.0, 1.5), range("pip", 0.0, 1.8)], vec![], vec![]).unwrap();
        // The extensor may not be paid out past 170 mm: tighter than the joint limits allow.
        let length_limits =
            LengthLimiter::new(vec![range("flexor", 170.0, 200.0), range("extensor", 150.0, 170.0)]).unwrap();
        let mut trajectory = Trajectory::new(vec![0.0, 0.0]).unwrap();
        trajectory.move_to(vec![2.0, 2.0], 1.0, "fist").unwrap();
        let chain = CommandChain {
            trajectory: &trajectory,
            joint_limits: &joint_limits,
            model: &Pulleys,
            length_limits: &length_limits,
        };
        let mut cmd = CycleCommand::default();
        let mut first_clamp = None;
        for t in trajectory.sample_times(100.0).unwrap() {
            chain.command_at(t, &mut cmd).unwrap();
            assert!(cmd.joints_rad[0] <= 1.5 && cmd.joints_rad[1] <= 1.8);
            assert!(cmd.lengths_mm[1] <= 170.0 && cmd.lengths_mm[0] >= 170.0, "t {t}: {:?}", cmd.lengths_mm);
            if first_clamp.is_none() && !cmd.clamped.is_empty() {
                first_clamp = Some((t, cmd.clamped.clone()));
            }
        }
        // At the end: both joints at their maxima, the extensor held at 170 mm.
        assert_eq!(cmd.joints_rad, [1.5, 1.8]);
        assert_eq!(cmd.sample.position_rad, [2.0, 2.0], "the unclamped target is kept for the log");
        let extensor = cmd.clamped.iter().find(|c| c.channel == Channel::Tendon("extensor".into())).unwrap();
        assert_eq!(extensor.limit, Limit::Max(170.0));
        assert!((extensor.requested - (150.0 + 15.0 + 14.4)).abs() < 1e-9);
        // The extensor limit bites before any joint limit: at 10 q0 + 8 q1 = 20.
        let (t, clamps) = first_clamp.unwrap();
        assert!(t > 0.4 && t < 0.7, "{t}");
        assert_eq!(clamps[0].channel, Channel::Tendon("extensor".into()));
    }

    #[test]
    fn mismatched_parts_are_refused() {
        let joint_limits = JointLimiter::new(vec![range("mcp", 0.0, 1.5)], vec![], vec![]).unwrap();
        let length_limits =
            LengthLimiter::new(vec![range("flexor", 0.0, 300.0), range("extensor", 0.0, 300.0)]).unwrap();
        let trajectory = Trajectory::new(vec![0.0, 0.0]).unwrap();
        let chain = CommandChain {
            trajectory: &trajectory,
            joint_limits: &joint_limits,
            model: &Pulleys,
            length_limits: &length_limits,
        };
        let err = chain.command_at(0.0, &mut CycleCommand::default()).unwrap_err();
        assert!(matches!(err, ControlError::LengthMismatch { expected: 1, actual: 2, .. }), "{err}");
    }
}
