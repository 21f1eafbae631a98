//! What to do about an error that stopped the hand: remedies a front end shows under the
//! error (the command line as `hint: ...`, a console beside the fault), decided here once.

use crate::control::fault::{every_servo_silent, FaultKind};
use crate::control::ControlError;
use crate::hand::Hand;
use crate::spool::MeasuredSpool;

/// Every remedy that fits `e`, most specific first; `measured` are the spools the run drove
/// (per tendon of `hand`, `None` for a nominal spool).
pub fn hints(hand: &Hand, measured: &[Option<MeasuredSpool>], e: &ControlError) -> Vec<String> {
    [uncalibrated_slack(hand, measured, e), bus_silent(hand, e)].into_iter().flatten().collect()
}

/// A slack fault of spools without a calibration: their zero offsets were the present
/// positions at the start, right only for a hand that started at its rest pose with every
/// tendon just taut.
pub fn uncalibrated_slack(
    hand: &Hand,
    measured: &[Option<MeasuredSpool>],
    e: &ControlError,
) -> Option<String> {
    let ControlError::Fault { faults, .. } = e else { return None };
    let ids: Vec<String> = faults
        .iter()
        .filter(|f| matches!(f.kind, FaultKind::UnexpectedSlack { .. }))
        .filter(|f| hand.tendons.iter().zip(measured).any(|(t, m)| t.spool.servo_id == f.id && m.is_none()))
        .map(|f| f.id.to_string())
        .collect();
    let servos = match ids.as_slice() {
        [] => return None,
        [one] => format!("servo {one} has"),
        many => format!("servos {} have", many.join(", ")),
    };
    Some(format!(
        "{servos} no calibration, so the present positions at the start were taken as the tendons \
         just taut at the rest pose; `tendon calibrate --hand FILE --port PATH` measures the spools \
         (or start at the rest pose with every tendon just taut)"
    ))
}

/// Every servo of the hand silent at once: the bus, not the servos.
pub fn bus_silent(hand: &Hand, e: &ControlError) -> Option<String> {
    let ControlError::Fault { faults, .. } = e else { return None };
    every_servo_silent(faults, hand.tendon_count()).then(|| {
        "every servo went silent at once: the port, the adapter, the bus power or the machine \
         (too loaded to serve the link in time), not the servos one by one"
            .to_string()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::fault::{Fault, SafeState};
    use crate::control::safe_state::SafeReport;
    use crate::spool::Winding;

    fn fault(faults: Vec<Fault>) -> ControlError {
        ControlError::Fault {
            safe: SafeReport::untouched(SafeState::HoldLowCurrent { current_ma: 20.0 }),
            faults,
        }
    }

    fn slack(id: u8) -> Fault {
        Fault { id, kind: FaultKind::UnexpectedSlack { cycles: 26 } }
    }

    fn silent(id: u8) -> Fault {
        Fault { id, kind: FaultKind::NoReply { missed_cycles: 3 } }
    }

    fn hand() -> Hand {
        Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/test-finger.ron")).unwrap()
    }

    #[test]
    fn a_slack_fault_of_uncalibrated_spools_says_to_calibrate() {
        let hand = hand();
        let none = vec![None; hand.tendon_count()];
        let hint = uncalibrated_slack(&hand, &none, &fault(vec![slack(2)])).unwrap();
        assert!(
            hint.starts_with("servo 2 has no calibration") && hint.contains("tendon calibrate"),
            "{hint}"
        );
        let hint = uncalibrated_slack(&hand, &none, &fault(vec![slack(2), slack(5)])).unwrap();
        assert!(hint.starts_with("servos 2, 5 have"), "{hint}");
        // Calibrated spools, or another fault: no hint.
        let spool = MeasuredSpool { zero_offset_ticks: 0, radius_mm: 7.5, direction: Winding::Positive };
        let all = vec![Some(spool); hand.tendon_count()];
        assert_eq!(uncalibrated_slack(&hand, &all, &fault(vec![slack(2)])), None);
        assert_eq!(uncalibrated_slack(&hand, &none, &fault(vec![silent(2)])), None);
    }

    #[test]
    fn every_servo_silent_at_once_points_at_the_bus() {
        let hand = hand();
        let ids: Vec<u8> = hand.tendons.iter().map(|t| t.spool.servo_id).collect();
        let all = fault(ids.iter().map(|&id| silent(id)).collect());
        assert!(bus_silent(&hand, &all).unwrap().contains("the port, the adapter"));
        assert_eq!(bus_silent(&hand, &fault(vec![silent(ids[0])])), None, "one servo is that servo");
        let none = vec![None; hand.tendon_count()];
        assert_eq!(hints(&hand, &none, &all).len(), 1);
        assert_eq!(hints(&hand, &none, &fault(vec![slack(ids[0])])).len(), 1);
        let not_a_fault = ControlError::NotPositive { what: "rate", value: -1.0 };
        assert!(hints(&hand, &none, &not_a_fault).is_empty());
    }
}
