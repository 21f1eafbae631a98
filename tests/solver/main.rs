//! The hand and what is computed from it (`hand`, `solve`, `render`, `export`): loading
//! and hostile files, the forward and inverse solves, puppet mode, drawings, the MJCF
//! against MuJoCo, the sample files against the hands they are for.

#[path = "../support"]
mod support {
    pub mod finger_on_a_wrist;
    pub mod hands;
    pub mod paths;
    pub mod poses;
    pub mod ron_files;
}

mod config_fuzz;
mod finger_dependence;
mod hand_forward;
mod mjcf_mujoco;
mod puppet_paper;
mod render_wrist;
mod sample_files_match_hands;
mod solve_inverse;
