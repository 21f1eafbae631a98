//! Reg Write (0x04): a write the servo holds until Action; sets Registered Instruction.
//!
//! Never retried: a repeat after a lost reply would re-register it, and an Action
//! between the two would apply it twice.

acknowledged! {
    /// Reg Write: a write one servo holds until Action.
    write pub struct RegWrite<'a>;
    code: 0x04, name: "Reg Write", retry_safe: false;
}
