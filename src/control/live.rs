//! A joint source the control loop follows live: what a console (or any front end that
//! commands the hand while it runs) drives through the very loop `tendon move` plays a
//! trajectory with.
//!
//! Scope: [`JointSource`], what [`crate::control::run::Controller::run`] plays (a
//! [`Trajectory`] is one); [`LiveInput`], the shared side a front end writes to (the latest
//! joint setpoint, a queued trajectory, a request to end the run); [`LiveSource`], the loop's
//! side, which follows the setpoint with bounded joint speed and acceleration (smooth, never a
//! step), plays a queued trajectory from where the hand is and then holds its end, and runs
//! until stopped (the stop flag) or asked to end the run. No I/O, no wall clock: time is the
//! loop's (transport clock). The steady-state sample does not allocate.

use std::cell::RefCell;
use std::sync::{Arc, Mutex, MutexGuard};

use crate::control::trajectory::{JointSample, Trajectory};
use crate::control::ControlError;

/// What the control loop plays: joint samples over time, for `duration_s` (which may be
/// infinite: a live source runs until stopped).
pub trait JointSource {
    /// Joints per sample.
    fn joint_count(&self) -> usize;
    /// Length of the run (s); the loop ends once it has sent the sample at this instant.
    fn duration_s(&self) -> f64;
    /// The sample at `t_s` seconds from the start of the run, into `out` (buffers reused).
    fn sample_into(&self, t_s: f64, out: &mut JointSample);
}

impl JointSource for Trajectory {
    fn joint_count(&self) -> usize {
        Trajectory::joint_count(self)
    }
    fn duration_s(&self) -> f64 {
        Trajectory::duration_s(self)
    }
    fn sample_into(&self, t_s: f64, out: &mut JointSample) {
        Trajectory::sample_into(self, t_s, out)
    }
}

/// How fast a [`LiveSource`] moves toward its setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveLimits {
    /// Largest joint speed (rad/s). Below the loop's slack-check speed the hand is watched
    /// for slack tendons as at rest; above it, as in a move.
    pub max_speed_rad_s: f64,
    /// Largest joint acceleration (rad/s²): the speed ramps, no step in it.
    pub max_acceleration_rad_s2: f64,
    /// Gain of the approach (1/s): the speed asked for is this times the distance left.
    pub gain_per_s: f64,
    /// The longest run (s) before the loop ends it and the console starts the next one
    /// (keeps each run's timing record bounded; the motion goes on across runs).
    pub run_s: f64,
}

impl Default for LiveLimits {
    fn default() -> Self {
        LiveLimits { max_speed_rad_s: 1.5, max_acceleration_rad_s2: 12.0, gain_per_s: 6.0, run_s: 30.0 }
    }
}

impl LiveLimits {
    /// Positive and finite, or the error naming the value.
    pub fn check(&self) -> Result<(), ControlError> {
        for (what, value) in [
            ("live max speed (rad/s)", self.max_speed_rad_s),
            ("live max acceleration (rad/s^2)", self.max_acceleration_rad_s2),
            ("live gain (1/s)", self.gain_per_s),
            ("live run length (s)", self.run_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControlError::NotPositive { what, value });
            }
        }
        Ok(())
    }
}

/// What a front end asks of the live source (shared with the loop's thread).
#[derive(Debug)]
struct Wanted {
    setpoint_rad: Vec<f64>,
    /// Bumped at every new setpoint: a newer one cancels a trajectory that plays.
    setpoint_generation: u64,
    queued: Option<Trajectory>,
    /// Bumped at every queued trajectory.
    queued_generation: u64,
    end_run: bool,
    /// What the loop's side last published.
    progress: Progress,
}

/// Where the live source is, as the loop last sampled it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Progress {
    /// The source's clock (s, over every run since it was made).
    pub t_s: f64,
    /// Whether a joint moves (the speed is not zero) or a trajectory plays.
    pub moving: bool,
    /// Seconds into the queued trajectory that plays, if one does, and its generation.
    pub playing: Option<(u64, f64)>,
    /// The generation of the last queued trajectory that is over: played to its end, or
    /// given up for a new setpoint or trajectory. One queued and not yet over has a higher
    /// generation (it may still be waiting for the hand to reach its start).
    pub finished: u64,
}

/// The front end's side of a live source: the latest setpoint, a queued trajectory, an
/// end of the run. Cheap to clone (shared).
#[derive(Debug, Clone)]
pub struct LiveInput {
    wanted: Arc<Mutex<Wanted>>,
}

fn lock(m: &Mutex<Wanted>) -> MutexGuard<'_, Wanted> {
    // A panic elsewhere while holding it leaves plain data: still usable.
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl LiveInput {
    /// Joints the setpoint has.
    pub fn joint_count(&self) -> usize {
        lock(&self.wanted).setpoint_rad.len()
    }

    /// Follow `target_rad` (limits applied by the loop) from now on; a trajectory that
    /// plays is cancelled (the hand turns toward the new setpoint, smoothly).
    pub fn set_setpoint(&self, target_rad: &[f64]) -> Result<(), ControlError> {
        let mut w = lock(&self.wanted);
        check_joints(w.setpoint_rad.len(), target_rad)?;
        w.setpoint_rad.copy_from_slice(target_rad);
        w.setpoint_generation += 1;
        w.queued = None;
        Ok(())
    }

    /// The setpoint now (rad).
    pub fn setpoint_rad(&self) -> Vec<f64> {
        lock(&self.wanted).setpoint_rad.clone()
    }

    /// Play `trajectory` from the next cycle (it should start where the hand is: the
    /// source goes from where it is to the trajectory's start at its bounded speed first),
    /// then hold its end. Returns its generation (see [`Progress::playing`]).
    pub fn play(&self, trajectory: Trajectory) -> Result<u64, ControlError> {
        let mut w = lock(&self.wanted);
        if trajectory.joint_count() != w.setpoint_rad.len() {
            return Err(ControlError::LengthMismatch {
                what: "trajectory joints vs hand joints",
                expected: w.setpoint_rad.len(),
                actual: trajectory.joint_count(),
            });
        }
        w.setpoint_rad.copy_from_slice(trajectory.end_rad());
        w.queued = Some(trajectory);
        w.queued_generation += 1;
        Ok(w.queued_generation)
    }

    /// Ends the loop's run at its next cycle (the hand held where it is; the next run
    /// goes on from there).
    pub fn end_run(&self) {
        lock(&self.wanted).end_run = true;
    }

    /// Where the source was at its last sample.
    pub fn progress(&self) -> Progress {
        lock(&self.wanted).progress
    }
}

fn check_joints(expected: usize, q: &[f64]) -> Result<(), ControlError> {
    if q.len() != expected {
        return Err(ControlError::LengthMismatch {
            what: "setpoint joints vs hand joints",
            expected,
            actual: q.len(),
        });
    }
    if let Some(i) = q.iter().position(|v| !v.is_finite()) {
        return Err(ControlError::NotFinite { what: "setpoint", name: format!("joint {i}"), value: q[i] });
    }
    Ok(())
}

/// The loop's side of the live source.
#[derive(Debug)]
struct Follower {
    limits: LiveLimits,
    position_rad: Vec<f64>,
    velocity_rad_s: Vec<f64>,
    acceleration_rad_s2: Vec<f64>,
    /// The setpoint followed (a copy, so the lock is held briefly).
    target_rad: Vec<f64>,
    setpoint_generation: u64,
    queued_generation: u64,
    /// See [`Progress::finished`].
    finished_generation: u64,
    /// The trajectory that plays, and when it started (source clock).
    playing: Option<(Trajectory, f64)>,
    /// The last sample's run time, and the clock at the start of this run.
    last_run_t_s: Option<f64>,
    run_origin_s: f64,
    ended: bool,
}

/// The loop's side: follows a [`LiveInput`]; a [`JointSource`] of infinite duration (it
/// ends when the loop's stop flag is set, or when [`LiveInput::end_run`] was asked, or
/// after [`LiveLimits::run_s`]).
#[derive(Debug)]
pub struct LiveSource {
    input: LiveInput,
    state: RefCell<Follower>,
}

impl LiveSource {
    /// A source resting at `start_rad` (the hand's estimate at start), and its input.
    pub fn new(start_rad: &[f64], limits: LiveLimits) -> Result<(LiveSource, LiveInput), ControlError> {
        limits.check()?;
        check_joints(start_rad.len(), start_rad)?;
        let n = start_rad.len();
        let input = LiveInput {
            wanted: Arc::new(Mutex::new(Wanted {
                setpoint_rad: start_rad.to_vec(),
                setpoint_generation: 0,
                queued: None,
                queued_generation: 0,
                end_run: false,
                progress: Progress::default(),
            })),
        };
        let state = Follower {
            limits,
            position_rad: start_rad.to_vec(),
            velocity_rad_s: vec![0.0; n],
            acceleration_rad_s2: vec![0.0; n],
            target_rad: start_rad.to_vec(),
            setpoint_generation: 0,
            queued_generation: 0,
            finished_generation: 0,
            playing: None,
            last_run_t_s: None,
            run_origin_s: 0.0,
            ended: false,
        };
        Ok((LiveSource { input: input.clone(), state: RefCell::new(state) }, input))
    }

    /// Another source on the same input, for the next run (or a new controller after a
    /// re-arm), starting at `start_rad` (the estimate) at rest; the setpoint becomes it
    /// unless `keep_setpoint`.
    pub fn restart(&self, start_rad: &[f64], keep_setpoint: bool) -> Result<(), ControlError> {
        check_joints(self.input.joint_count(), start_rad)?;
        let mut s = self.state.borrow_mut();
        s.position_rad.copy_from_slice(start_rad);
        s.velocity_rad_s.fill(0.0);
        s.acceleration_rad_s2.fill(0.0);
        s.playing = None;
        if !keep_setpoint {
            let mut w = lock(&self.input.wanted);
            w.setpoint_rad.copy_from_slice(start_rad);
            w.setpoint_generation += 1;
            w.queued = None;
        }
        Ok(())
    }

    /// Makes the next run start at its clock's zero (call between runs).
    pub fn begin_run(&self) {
        let mut s = self.state.borrow_mut();
        if let Some(last) = s.last_run_t_s.take() {
            s.run_origin_s += last;
        }
        s.ended = false;
        lock(&self.input.wanted).end_run = false;
    }

    /// Steps the follower to run time `t_s`.
    fn step(&self, t_s: f64) {
        let mut s = self.state.borrow_mut();
        let s = &mut *s;
        let dt = match s.last_run_t_s {
            // A sample for an instant already passed (a cycle later than prepared) or the
            // same one: the state as it is.
            Some(last) => (t_s - last).max(0.0),
            None => 0.0,
        };
        s.last_run_t_s = Some(s.last_run_t_s.map_or(t_s, |l| l.max(t_s)));
        let now_s = s.run_origin_s + s.last_run_t_s.unwrap_or(t_s);
        {
            let mut w = lock(&self.input.wanted);
            if w.setpoint_generation != s.setpoint_generation {
                s.setpoint_generation = w.setpoint_generation;
                s.target_rad.copy_from_slice(&w.setpoint_rad);
                if s.playing.take().is_some() {
                    s.finished_generation = s.queued_generation;
                }
            }
            if w.queued_generation != s.queued_generation {
                // One still queued or playing is given up for the new one.
                s.finished_generation = s.finished_generation.max(w.queued_generation - 1);
                s.queued_generation = w.queued_generation;
                if let Some(t) = w.queued.take() {
                    s.target_rad.copy_from_slice(t.sample(0.0).position_rad.as_slice());
                    s.playing = Some((t, f64::NAN));
                }
            }
            s.ended |= w.end_run;
        }
        let dt = dt.min(0.1);
        // A queued trajectory starts once the follower has reached its start.
        let playing = match &mut s.playing {
            Some((t, started)) if started.is_nan() => {
                let at_start = s
                    .position_rad
                    .iter()
                    .zip(&s.target_rad)
                    .zip(&s.velocity_rad_s)
                    .all(|((p, q), v)| (p - q).abs() < 1e-4 && v.abs() < 1e-3);
                if at_start {
                    *started = now_s;
                    Some((t as &Trajectory, 0.0))
                } else {
                    None
                }
            }
            Some((t, started)) => Some((t as &Trajectory, now_s - *started)),
            None => None,
        };
        if let Some((trajectory, into_s)) = playing {
            let duration = trajectory.duration_s();
            let mut sample = JointSample {
                position_rad: std::mem::take(&mut s.position_rad),
                velocity_rad_s: std::mem::take(&mut s.velocity_rad_s),
                acceleration_rad_s2: std::mem::take(&mut s.acceleration_rad_s2),
            };
            trajectory.sample_into(into_s.min(duration), &mut sample);
            s.position_rad = sample.position_rad;
            s.velocity_rad_s = sample.velocity_rad_s;
            s.acceleration_rad_s2 = sample.acceleration_rad_s2;
            let generation = s.queued_generation;
            if into_s >= duration {
                s.target_rad.copy_from_slice(trajectory.end_rad());
                s.velocity_rad_s.fill(0.0);
                s.acceleration_rad_s2.fill(0.0);
                s.playing = None;
                s.finished_generation = generation;
            }
            let moving = s.playing.is_some();
            lock(&self.input.wanted).progress = Progress {
                t_s: now_s,
                moving,
                playing: moving.then_some((generation, into_s)),
                finished: s.finished_generation,
            };
            return;
        }
        let l = s.limits;
        let mut moving = false;
        for j in 0..s.position_rad.len() {
            let error = s.target_rad[j] - s.position_rad[j];
            let v = s.velocity_rad_s[j];
            // The speed that still stops at the target with the acceleration allowed,
            // and the approach's own: the smaller, within the speed limit.
            let braking = (2.0 * l.max_acceleration_rad_s2 * error.abs()).sqrt();
            let wanted = (l.gain_per_s * error.abs()).min(braking).min(l.max_speed_rad_s) * error.signum();
            let dv = (wanted - v).clamp(-l.max_acceleration_rad_s2 * dt, l.max_acceleration_rad_s2 * dt);
            let v_new = v + dv;
            let mut p = s.position_rad[j] + 0.5 * (v + v_new) * dt;
            let mut v_out = v_new;
            // Arrived (or about to cross it): at rest on the target.
            if (error.abs() < 1e-6 && v_new.abs() < 1e-3) || (dt > 0.0 && (s.target_rad[j] - p) * error < 0.0)
            {
                p = s.target_rad[j];
                v_out = 0.0;
            }
            s.acceleration_rad_s2[j] = if dt > 0.0 { (v_out - v) / dt } else { 0.0 };
            s.position_rad[j] = p;
            s.velocity_rad_s[j] = v_out;
            moving |= v_out != 0.0 || p != s.target_rad[j];
        }
        moving |= s.playing.is_some();
        lock(&self.input.wanted).progress =
            Progress { t_s: now_s, moving, playing: None, finished: s.finished_generation };
    }
}

impl JointSource for LiveSource {
    fn joint_count(&self) -> usize {
        self.state.borrow().position_rad.len()
    }

    fn duration_s(&self) -> f64 {
        let s = self.state.borrow();
        if s.ended || lock(&self.input.wanted).end_run {
            // Ends at the cycle now (the loop stops once a cycle at or past it was sent).
            s.last_run_t_s.unwrap_or(0.0)
        } else {
            s.limits.run_s
        }
    }

    fn sample_into(&self, t_s: f64, out: &mut JointSample) {
        self.step(t_s);
        let s = self.state.borrow();
        let n = s.position_rad.len();
        out.position_rad.resize(n, 0.0);
        out.velocity_rad_s.resize(n, 0.0);
        out.acceleration_rad_s2.resize(n, 0.0);
        out.position_rad.copy_from_slice(&s.position_rad);
        out.velocity_rad_s.copy_from_slice(&s.velocity_rad_s);
        out.acceleration_rad_s2.copy_from_slice(&s.acceleration_rad_s2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_for(source: &LiveSource, from_s: f64, to_s: f64, dt: f64, out: &mut JointSample) -> Vec<Vec<f64>> {
        let mut path = Vec::new();
        let mut t = from_s;
        while t <= to_s + 1e-12 {
            source.sample_into(t, out);
            path.push(out.position_rad.clone());
            t += dt;
        }
        path
    }

    #[test]
    fn the_setpoint_is_followed_within_the_speed_and_acceleration_limits_without_a_step() {
        let limits = LiveLimits::default();
        let (source, input) = LiveSource::new(&[0.0, 0.0], limits).unwrap();
        input.set_setpoint(&[1.0, -0.5]).unwrap();
        let mut out = JointSample::default();
        let dt = 0.005;
        let path = run_for(&source, 0.0, 3.0, dt, &mut out);
        let mut last_v = [0.0f64; 2];
        for w in path.windows(2) {
            for j in 0..2 {
                let v = (w[1][j] - w[0][j]) / dt;
                assert!(v.abs() <= limits.max_speed_rad_s + 1e-9, "speed {v}");
                // The speed changes by at most the acceleration allowed (and the snap to rest).
                assert!(
                    (v - last_v[j]).abs() <= limits.max_acceleration_rad_s2 * dt * 2.0 + 0.02,
                    "{v} after {}",
                    last_v[j]
                );
                last_v[j] = v;
            }
        }
        assert_eq!(path.last().unwrap(), &vec![1.0, -0.5]);
        assert!(!input.progress().moving);
    }

    #[test]
    fn a_queued_trajectory_plays_from_where_the_hand_is_then_holds_its_end() {
        let (source, input) = LiveSource::new(&[0.0], LiveLimits::default()).unwrap();
        let mut t = Trajectory::new(vec![0.0]).unwrap();
        t.move_to(vec![0.4], 0.5, "press").unwrap().move_to(vec![0.1], 0.5, "release").unwrap();
        let generation = input.play(t).unwrap();
        // Queued, not yet taken by the loop: not over.
        assert!(input.progress().finished < generation);
        let mut out = JointSample::default();
        source.sample_into(0.0, &mut out);
        source.sample_into(0.25, &mut out);
        assert!(matches!(input.progress().playing, Some((g, _)) if g == generation));
        assert!(input.progress().finished < generation);
        let path = run_for(&source, 0.25, 2.0, 0.01, &mut out);
        let peak = path.iter().map(|q| q[0]).fold(0.0, f64::max);
        assert!((peak - 0.4).abs() < 1e-3, "{peak}");
        assert!((path.last().unwrap()[0] - 0.1).abs() < 1e-12);
        assert_eq!(input.progress().playing, None);
        assert_eq!(input.progress().finished, generation, "played to its end");
        // A new setpoint cancels a trajectory that plays: it is over.
        let mut t = Trajectory::new(vec![0.1]).unwrap();
        t.move_to(vec![1.0], 1.0, "far").unwrap();
        let far = input.play(t).unwrap();
        source.sample_into(2.01, &mut out);
        assert!(input.progress().finished < far);
        input.set_setpoint(&[0.1]).unwrap();
        let path = run_for(&source, 2.02, 3.0, 0.01, &mut out);
        assert!(path.iter().all(|q| q[0] < 0.2), "{path:?}");
        assert_eq!(input.progress().finished, far, "given up for the setpoint");
    }

    #[test]
    fn a_run_ends_when_asked_and_the_next_goes_on_from_there() {
        let (source, input) = LiveSource::new(&[0.0], LiveLimits::default()).unwrap();
        let mut out = JointSample::default();
        assert_eq!(source.duration_s(), LiveLimits::default().run_s);
        input.set_setpoint(&[0.3]).unwrap();
        source.sample_into(0.1, &mut out);
        input.end_run();
        assert_eq!(source.duration_s(), 0.1);
        source.begin_run();
        assert_eq!(source.duration_s(), LiveLimits::default().run_s);
        let before = out.position_rad[0];
        source.sample_into(0.0, &mut out);
        assert_eq!(out.position_rad[0], before, "no jump across runs");
        assert!(input.set_setpoint(&[f64::NAN]).is_err() && input.set_setpoint(&[0.0, 1.0]).is_err());
    }
}
