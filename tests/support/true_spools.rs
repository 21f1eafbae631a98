//! The spool maps a perfect calibration would find, from the plant's hidden truth: for
//! tests of what comes after calibration (the loop, typing, faults).

use tendon::sim::TrueTendon;
use tendon::spool::{MeasuredSpool, Winding};

/// The true spool map of `t`, its zero `frame_ticks` along (the turn a servo counts in).
pub fn true_spool(t: &TrueTendon, frame_ticks: f64) -> MeasuredSpool {
    MeasuredSpool {
        zero_offset_ticks: (t.taut_ticks() + frame_ticks).round() as i32,
        radius_mm: t.radius_mm,
        direction: if t.direction() > 0.0 { Winding::Positive } else { Winding::Negative },
    }
}
