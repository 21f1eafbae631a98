//! Reboot (0x08): restart the servo; RAM returns to its defaults (torque off) and a
//! latched hardware error clears. Allow about 0.3 s before talking to it again. Never
//! retried: a repeat could land while the servo is booting.

acknowledged! {
    /// Reboot: restart one servo.
    pub struct Reboot {}
    code: 0x08, name: "Reboot", retry_safe: false;
}
