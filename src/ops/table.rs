//! Plain-text tables for the terminal: the scan list and the control-table dump.

use std::fmt;

use super::servo::{Dump, Found};
use super::value::format_value;
use crate::dynamixel::control_table::{Access, Area};

/// Columns padded to their widest cell; numeric columns right-aligned.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Table {
    headers: Vec<String>,
    right: Vec<bool>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// Headers; a header starting with `>` marks a right-aligned column (the `>` is dropped).
    pub fn new(headers: &[&str]) -> Self {
        Table {
            headers: headers.iter().map(|h| h.trim_start_matches('>').to_string()).collect(),
            right: headers.iter().map(|h| h.starts_with('>')).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row, one cell per column.
    pub fn push(&mut self, row: Vec<String>) {
        self.rows.push(row);
    }

    /// The rows, in the order pushed.
    pub fn rows(&self) -> &[Vec<String>] {
        &self.rows
    }

    /// The column headers, without their alignment marks.
    pub fn headers(&self) -> &[String] {
        &self.headers
    }
}

impl fmt::Display for Table {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let columns = self.headers.len();
        let mut widths: Vec<usize> = self.headers.iter().map(|h| h.chars().count()).collect();
        for row in &self.rows {
            for (w, cell) in widths.iter_mut().zip(row) {
                *w = (*w).max(cell.chars().count());
            }
        }
        let line = |f: &mut fmt::Formatter<'_>, cells: &[String]| -> fmt::Result {
            let mut out = String::new();
            for (i, cell) in cells.iter().enumerate().take(columns) {
                if i > 0 {
                    out.push_str("  ");
                }
                let pad = widths[i].saturating_sub(cell.chars().count());
                if self.right[i] {
                    out.push_str(&" ".repeat(pad));
                    out.push_str(cell);
                } else {
                    out.push_str(cell);
                    if i + 1 < columns {
                        out.push_str(&" ".repeat(pad));
                    }
                }
            }
            writeln!(f, "{}", out.trim_end())
        };
        line(f, &self.headers)?;
        for row in &self.rows {
            line(f, row)?;
        }
        Ok(())
    }
}

/// ID, model name, model number, firmware version, baud: one row per servo found.
pub fn scan_table(found: &[Found]) -> Table {
    let mut t = Table::new(&[">ID", "model", ">model number", ">firmware", ">baud"]);
    for f in found {
        let i = &f.identity;
        t.push(vec![
            i.id.to_string(),
            i.model_name(),
            i.model_number.to_string(),
            i.firmware_version.to_string(),
            f.baud.to_string(),
        ]);
    }
    t
}

/// Every item: address, name, size, access, area, raw value and value in units.
pub fn dump_table(dump: &Dump) -> Table {
    let mut t = Table::new(&[">address", "name", ">size", "access", "area", ">raw", "value"]);
    for (r, raw) in &dump.rows {
        t.push(vec![
            r.address.to_string(),
            r.name.to_string(),
            r.size.to_string(),
            match r.access {
                Access::R => "R",
                Access::RW => "RW",
            }
            .to_string(),
            match r.area {
                Area::Eeprom => "EEPROM",
                Area::Ram => "RAM",
            }
            .to_string(),
            raw.to_string(),
            format_value(r, *raw),
        ]);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamixel::control_table::Model;
    use crate::ops::servo::Identity;

    #[test]
    fn columns_line_up_and_numbers_align_right() {
        let mut t = Table::new(&[">ID", "model", ">baud"]);
        t.push(vec!["1".into(), "XC330-T288".into(), "1000000".into()]);
        t.push(vec!["12".into(), "unknown (1030)".into(), "57600".into()]);
        let text = t.to_string();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "ID  model              baud");
        assert_eq!(lines[1], " 1  XC330-T288      1000000");
        assert_eq!(lines[2], "12  unknown (1030)    57600");
    }

    #[test]
    fn scan_and_dump_rows_carry_names_numbers_and_units() {
        let identity = Identity {
            id: 3,
            model_number: 1220,
            firmware_version: 52,
            model: Some(Model::Xc330T288),
            alert: false,
        };
        let t = scan_table(&[Found { identity, baud: 1_000_000 }]);
        assert_eq!(t.rows()[0], vec!["3", "XC330-T288", "1220", "52", "1000000"]);
        let gp = *Model::Xc330T288.table().register("goal_position").unwrap();
        let dump = Dump { identity, rows: vec![(gp, 2048)], unreachable: vec![] };
        let t = dump_table(&dump);
        assert_eq!(t.rows()[0], vec!["116", "goal_position", "4", "RW", "RAM", "2048", "3.14159 rad = 180°"]);
    }
}
