//! The few per-model facts that servo configuration needs: maxima and units, read from
//! the protocol layer's control tables (the one place they are written down).

use std::sync::LazyLock;

use crate::dynamixel::control_table::Model;
pub use crate::dynamixel::control_table::BAUD_RATES;

/// Limits and units of one servo model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelLimits {
    /// The model's name, e.g. `XM430-W350`.
    pub name: &'static str,
    /// The model number a ping reports.
    pub model_number: u16,
    /// mA per Current Limit / Goal Current unit.
    pub current_unit_ma: f64,
    /// Largest raw Current Limit.
    pub current_limit_max_raw: u16,
    /// Largest Baud Rate code the model accepts.
    pub max_baud_code: u8,
}

impl ModelLimits {
    /// The limits of `model`, from its control table.
    pub fn of(model: Model) -> ModelLimits {
        let table = model.table();
        let max = |name: &str| table.register(name).map_or(0, |r| r.max);
        ModelLimits {
            name: model.name(),
            model_number: model.number(),
            current_unit_ma: model.current_a_per_lsb() * 1000.0,
            current_limit_max_raw: u16::try_from(max("current_limit")).unwrap_or(0),
            max_baud_code: u8::try_from(max("baud_rate")).unwrap_or(0),
        }
    }

    /// The largest current limit in mA.
    pub fn current_limit_max_ma(&self) -> f64 {
        f64::from(self.current_limit_max_raw) * self.current_unit_ma
    }
}

/// The models this controller configures: every model the control tables know.
pub static MODELS: LazyLock<[ModelLimits; Model::ALL.len()]> =
    LazyLock::new(|| Model::ALL.map(ModelLimits::of));

/// Looks a model up by name (`XC330-T288`) in `models`.
pub fn find_model<'a>(models: &'a [ModelLimits], name: &str) -> Option<&'a ModelLimits> {
    models.iter().find(|m| m.name.eq_ignore_ascii_case(name))
}

/// Looks a model up by its model number in `models`.
pub fn find_model_number(models: &[ModelLimits], model_number: u16) -> Option<&ModelLimits> {
    models.iter().find(|m| m.model_number == model_number)
}

/// The Baud Rate code for `baud` on `model`, `None` if the model cannot run at it.
pub fn baud_code(model: &ModelLimits, baud: u32) -> Option<u8> {
    let code = BAUD_RATES.iter().position(|&b| b == baud)? as u8;
    (code <= model.max_baud_code).then_some(code)
}

/// The bit rate of a Baud Rate code.
pub fn baud_from_code(code: u8) -> Option<u32> {
    BAUD_RATES.get(usize::from(code)).copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn baud_codes_follow_the_model() {
        let xm = find_model(&*MODELS, "XM430-W350").unwrap();
        let xc = find_model(&*MODELS, "xc330-t288").unwrap();
        assert_eq!(baud_code(xc, 57_600), Some(1));
        assert_eq!(baud_code(xc, 4_000_000), Some(6));
        assert_eq!(baud_code(xc, 4_500_000), None, "X330 stops at 4 Mbps");
        assert_eq!(baud_code(xm, 4_500_000), Some(7));
        assert_eq!(baud_code(xm, 250_000), None);
        assert_eq!(baud_from_code(3), Some(1_000_000));
        assert_eq!(baud_from_code(8), None);
        assert_eq!(find_model_number(&*MODELS, 1220).unwrap().name, "XC330-T288");
        assert!((xm.current_limit_max_ma() - 3209.17).abs() < 0.01);
        assert_eq!(xc.current_limit_max_ma(), 910.0);
    }
}
