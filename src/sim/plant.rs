//! The mechanical world behind the spools. Each physics step the bus hands the plant
//! every spool's angle and velocity and takes back the external torque on each spool;
//! the servos turn that into the current they draw.
//!
//! Sign convention: angles are the spool's physical angle (multi-turn, radians, the
//! servo's positive direction with Drive Mode's reverse bit clear); a returned torque
//! acts on the spool in that positive direction. A tendon wound by positive rotation
//! therefore pulls back with a negative torque: `-tension_n * radius_m`.

/// One spool as the plant sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpoolState {
    /// ID of the servo driving the spool.
    pub id: u8,
    /// Physical spool angle (rad, multi-turn, continuous since the simulation began).
    pub angle_rad: f64,
    /// Spool angular velocity, in rad/s.
    pub velocity_rad_s: f64,
}

/// What the servos drive.
pub trait Plant: Send {
    /// Advances the plant by `dt_s` and writes the external torque on each spool
    /// (N·m, same order as `spools`) into `torques_nm`.
    fn step(&mut self, dt_s: f64, spools: &[SpoolState], torques_nm: &mut [f64]);

    /// Fault hook: the tendon on spool `id` snaps. Returns whether the plant has such a
    /// tendon (plants without tendons ignore it).
    fn snap_tendon(&mut self, id: u8) -> bool {
        let _ = id;
        false
    }

    /// The plant as `Any`, for tests that read a concrete plant's hidden truth.
    fn as_any(&self) -> Option<&dyn std::any::Any> {
        None
    }

    /// The plant as mutable `Any`, for tests that set a concrete plant's hidden truth.
    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        None
    }
}

/// Nothing attached: free spools.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoLoad;

impl Plant for NoLoad {
    fn step(&mut self, _dt_s: f64, _spools: &[SpoolState], torques_nm: &mut [f64]) {
        torques_nm.fill(0.0);
    }
}

/// A spring and a pair of hard stops on one spool: enough load for tests of current
/// sensing, stalls and overload before the tendon plant exists.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct SpringStop {
    /// ID of the servo driving the spool.
    pub id: u8,
    /// Torsion spring stiffness about the spool (N·m/rad); 0 for none.
    #[serde(default)]
    pub stiffness_nm_per_rad: f64,
    /// Spool angle where the spring is relaxed (rad).
    #[serde(default)]
    pub rest_angle_rad: f64,
    /// Hard stops (rad); the spool meets a very stiff wall beyond them.
    #[serde(default = "neg_inf")]
    pub stop_min_rad: f64,
    /// The upper hard stop (rad).
    #[serde(default = "pos_inf")]
    pub stop_max_rad: f64,
}

fn neg_inf() -> f64 {
    f64::NEG_INFINITY
}
fn pos_inf() -> f64 {
    f64::INFINITY
}

/// Stiffness of a hard stop (N·m/rad) and its damping (N·m·s/rad): stiff enough to
/// stall any supported servo within a few degrees, soft enough for a 0.5 ms step.
const STOP_STIFFNESS_NM_PER_RAD: f64 = 40.0;
const STOP_DAMPING_NM_S_PER_RAD: f64 = 0.3;

impl SpringStop {
    /// The external torque at this angle and velocity.
    pub fn torque_nm(&self, angle_rad: f64, velocity_rad_s: f64) -> f64 {
        let mut torque = -self.stiffness_nm_per_rad * (angle_rad - self.rest_angle_rad);
        if angle_rad > self.stop_max_rad {
            torque -= STOP_STIFFNESS_NM_PER_RAD * (angle_rad - self.stop_max_rad)
                + STOP_DAMPING_NM_S_PER_RAD * velocity_rad_s.max(0.0);
        } else if angle_rad < self.stop_min_rad {
            torque -= STOP_STIFFNESS_NM_PER_RAD * (angle_rad - self.stop_min_rad)
                + STOP_DAMPING_NM_S_PER_RAD * velocity_rad_s.min(0.0);
        }
        torque
    }
}

/// Springs and hard stops on some spools; the others run free.
#[derive(Clone, Debug, Default)]
pub struct SpringStopPlant {
    /// The spools with a spring and stops.
    pub springs: Vec<SpringStop>,
    /// Spools whose spring has "snapped" (their torque is zero from then on).
    pub snapped: Vec<u8>,
}

impl SpringStopPlant {
    /// Springs and stops on `springs`' spools, none snapped.
    pub fn new(springs: Vec<SpringStop>) -> Self {
        SpringStopPlant { springs, snapped: Vec::new() }
    }
}

impl Plant for SpringStopPlant {
    fn step(&mut self, _dt_s: f64, spools: &[SpoolState], torques_nm: &mut [f64]) {
        for (spool, torque) in spools.iter().zip(torques_nm.iter_mut()) {
            *torque = match self.springs.iter().find(|s| s.id == spool.id) {
                Some(s) if !self.snapped.contains(&spool.id) => {
                    s.torque_nm(spool.angle_rad, spool.velocity_rad_s)
                }
                _ => 0.0,
            };
        }
    }

    fn snap_tendon(&mut self, id: u8) -> bool {
        let known = self.springs.iter().any(|s| s.id == id);
        if known && !self.snapped.contains(&id) {
            self.snapped.push(id);
        }
        known
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spring_pulls_back_and_a_stop_pushes_harder() {
        let s = SpringStop {
            id: 1,
            stiffness_nm_per_rad: 0.5,
            rest_angle_rad: 0.0,
            stop_min_rad: -1.0,
            stop_max_rad: 1.0,
        };
        assert!((s.torque_nm(0.5, 0.0) + 0.25).abs() < 1e-12);
        assert!(s.torque_nm(1.1, 0.0) < -0.5 - 0.1 * STOP_STIFFNESS_NM_PER_RAD + 1e-9);
        let mut plant = SpringStopPlant::new(vec![s]);
        let spools = [
            SpoolState { id: 1, angle_rad: 0.5, velocity_rad_s: 0.0 },
            SpoolState { id: 2, angle_rad: 3.0, velocity_rad_s: 0.0 },
        ];
        let mut t = [9.0; 2];
        plant.step(0.001, &spools, &mut t);
        assert_eq!(t[1], 0.0);
        assert!(t[0] < 0.0);
        assert!(plant.snap_tendon(1));
        assert!(!plant.snap_tendon(2));
        plant.step(0.001, &spools, &mut t);
        assert_eq!(t[0], 0.0, "a snapped spring carries nothing");
    }
}
