//! A plot of a calibration: one panel per tendon with its measured points (spool
//! position against the model's predicted length change) and the fitted line, so that a
//! bad fit, an outlier or a sticking tendon can be seen at a glance. Plain SVG, written
//! by hand.

use super::file::{CalibFile, CalibStatus, TendonCalib};
use crate::spool::RAD_PER_TICK;
use crate::xml::escape;
use std::fmt::Write;

const PANEL_W: f64 = 380.0;
const PANEL_H: f64 = 280.0;
const LEFT: f64 = 62.0;
const RIGHT: f64 = 14.0;
const TOP: f64 = 34.0;
const BOTTOM: f64 = 46.0;
const COLUMNS: usize = 3;
const POINT_COLOUR: &str = "#1f77b4";
const FIT_COLOUR: &str = "#d62728";

/// The SVG document for `file`. Every tendon with a fit or with points gets exactly one
/// `<polyline>`: the fitted model, or (no fit) its points joined by a dashed line. A
/// tendon with neither gets a panel stating why.
pub fn plot_svg(file: &CalibFile) -> String {
    let n = file.tendons.len().max(1);
    let cols = n.min(COLUMNS);
    let rows = n.div_ceil(cols);
    let (width, height) = (cols as f64 * PANEL_W, rows as f64 * PANEL_H + 30.0);
    let mut s = String::new();
    let _ = writeln!(s, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect x="0" y="0" width="{width:.0}" height="{height:.0}" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="10" y="20" font-size="14" font-weight="bold">Spool calibration of {} ({})</text>"#,
        escape(&file.hand),
        escape(&file.date)
    );
    for (i, tendon) in file.tendons.iter().enumerate() {
        let (x0, y0) = ((i % cols) as f64 * PANEL_W, 30.0 + (i / cols) as f64 * PANEL_H);
        panel(&mut s, tendon, x0, y0);
    }
    s.push_str("</svg>\n");
    s
}

/// Maps data to panel pixels.
struct Frame {
    x_min: f64,
    x_max: f64,
    y_min: f64,
    y_max: f64,
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
}

impl Frame {
    fn px(&self, x: f64) -> f64 {
        self.left + (x - self.x_min) / (self.x_max - self.x_min) * (self.right - self.left)
    }
    fn py(&self, y: f64) -> f64 {
        self.bottom - (y - self.y_min) / (self.y_max - self.y_min) * (self.bottom - self.top)
    }
}

/// The fitted line `dl = -direction * radius * rad_per_tick * (t - zero)`, if there is one.
fn model(t: &TendonCalib) -> Option<impl Fn(f64) -> f64> {
    let (zero, r, dir) = (t.zero_offset_ticks?, t.radius_mm?, t.direction?);
    Some(move |ticks: f64| -dir.sign() * r * RAD_PER_TICK * (ticks - f64::from(zero)))
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if hi <= lo || !(hi - lo).is_finite() {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = (hi - lo) * 0.06;
    (lo - pad, hi + pad)
}

/// Round tick positions (1, 2 or 5 times a power of ten) covering [lo, hi].
fn nice_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let raw = (hi - lo) / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let mut v = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while v <= hi + step * 1e-9 && out.len() < 20 {
        out.push(if v.abs() < step * 1e-9 { 0.0 } else { v });
        v += step;
    }
    out
}

fn label(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e7 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    }
}

fn panel(s: &mut String, t: &TendonCalib, x0: f64, y0: f64) {
    let status = match (&t.status, &t.last_failure) {
        (CalibStatus::Ok, None) => "ok".to_owned(),
        (CalibStatus::Ok, Some(f)) => format!("ok, in use; a later run failed ({}): {}", f.at, f.reason),
        (CalibStatus::Failed { reason }, _) => format!("failed: {reason}"),
    };
    let _ = writeln!(s, r#"<g class="tendon" id="tendon-{}">"#, escape(&t.tendon));
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" font-weight="bold">{} (servo {})</text>"#,
        x0 + LEFT,
        y0 + 16.0,
        escape(&t.tendon),
        t.servo_id
    );
    // A long reason is cut to the panel's width; the full text is the tooltip.
    let cut: String = if status.chars().count() > 72 {
        status.chars().take(71).chain(std::iter::once('…')).collect()
    } else {
        status.clone()
    };
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" font-size="9"><title>{}</title>{}</text>"#,
        x0 + LEFT,
        y0 + 28.0,
        escape(&status),
        escape(&cut)
    );
    let fitted = model(t);
    if t.points.is_empty() && fitted.is_none() {
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" fill="gray">no points measured</text>"#,
            x0 + PANEL_W / 2.0 - 50.0,
            y0 + PANEL_H / 2.0
        );
        s.push_str("</g>\n");
        return;
    }

    let mut xs: Vec<f64> = t.points.iter().map(|p| f64::from(p.ticks)).collect();
    if let Some(z) = t.zero_offset_ticks {
        xs.push(f64::from(z));
    }
    let (x_lo, x_hi) = xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let mut ys: Vec<f64> = t.points.iter().map(|p| p.length_change_mm).collect();
    if let Some(f) = &fitted {
        ys.extend([f(x_lo), f(x_hi)]);
    }
    let (y_lo, y_hi) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| (a.min(y), b.max(y)));
    let (x_min, x_max) = padded(x_lo, x_hi);
    let (y_min, y_max) = padded(y_lo, y_hi);
    let fr = Frame {
        x_min,
        x_max,
        y_min,
        y_max,
        left: x0 + LEFT,
        right: x0 + PANEL_W - RIGHT,
        top: y0 + TOP,
        bottom: y0 + PANEL_H - BOTTOM,
    };

    // Plot area and axes.
    let _ = writeln!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#888"/>"##,
        fr.left,
        fr.top,
        fr.right - fr.left,
        fr.bottom - fr.top
    );
    for v in nice_ticks(x_min, x_max) {
        let x = fr.px(v);
        let _ = writeln!(
            s,
            r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#888"/><text x="{x:.1}" y="{:.1}" text-anchor="middle" font-size="9">{}</text>"##,
            fr.bottom,
            fr.bottom + 4.0,
            fr.bottom + 14.0,
            label(v)
        );
    }
    for v in nice_ticks(y_min, y_max) {
        let y = fr.py(v);
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#888"/><text x="{:.1}" y="{:.1}" text-anchor="end" font-size="9">{}</text>"##,
            fr.left - 4.0,
            fr.left,
            fr.left - 6.0,
            y + 3.0,
            label(v)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">spool position (ticks)</text>"#,
        (fr.left + fr.right) / 2.0,
        fr.bottom + 30.0
    );
    let (lx, ly) = (x0 + 14.0, (fr.top + fr.bottom) / 2.0);
    let _ = writeln!(
        s,
        r#"<text x="{lx:.1}" y="{ly:.1}" text-anchor="middle" transform="rotate(-90 {lx:.1} {ly:.1})">predicted length change (mm)</text>"#
    );

    // The one polyline: the fit, or the points joined when there is none.
    let line_label = match (&fitted, t.radius_mm, t.residual_mm_rms) {
        (Some(f), Some(r), rms) => {
            let pts: Vec<String> = (0..=20)
                .map(|i| {
                    let x = x_lo + (x_hi - x_lo) * f64::from(i) / 20.0;
                    format!("{:.1},{:.1}", fr.px(x), fr.py(f(x)))
                })
                .collect();
            let _ = writeln!(
                s,
                r#"<polyline class="fit" points="{}" fill="none" stroke="{FIT_COLOUR}" stroke-width="1.5"/>"#,
                pts.join(" ")
            );
            match rms {
                Some(e) => format!("fit: r = {r:.3} mm, rms {e:.3} mm"),
                None => format!("fit: r = {r:.3} mm"),
            }
        }
        _ => {
            let pts: Vec<String> = t
                .points
                .iter()
                .map(|p| format!("{:.1},{:.1}", fr.px(f64::from(p.ticks)), fr.py(p.length_change_mm)))
                .collect();
            let _ = writeln!(
                s,
                r#"<polyline class="points" points="{}" fill="none" stroke="{POINT_COLOUR}" stroke-dasharray="4 3"/>"#,
                pts.join(" ")
            );
            "no fit".to_owned()
        }
    };
    for p in &t.points {
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{POINT_COLOUR}"/>"#,
            fr.px(f64::from(p.ticks)),
            fr.py(p.length_change_mm)
        );
    }

    // Legend, top right of the plot area.
    let (gx, gy) = (fr.right - 170.0, fr.top + 12.0);
    let _ = writeln!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="166" height="34" fill="white" fill-opacity="0.85" stroke="#ccc"/>"##,
        gx - 4.0,
        gy - 10.0
    );
    let _ = writeln!(
        s,
        r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{POINT_COLOUR}"/><text x="{:.1}" y="{:.1}" font-size="9">measured ({} points)</text>"#,
        gx + 8.0,
        gy - 3.0,
        gx + 20.0,
        gy,
        t.points.len()
    );
    let stroke = if fitted.is_some() { FIT_COLOUR } else { POINT_COLOUR };
    let _ = writeln!(
        s,
        r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{stroke}" stroke-width="1.5"/><text x="{:.1}" y="{:.1}" font-size="9">{}</text>"#,
        gx,
        gy + 11.0,
        gx + 16.0,
        gy + 11.0,
        gx + 20.0,
        gy + 14.0,
        escape(&line_label)
    );
    s.push_str("</g>\n");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::CalibPoint;
    use std::path::Path;

    /// A small XML well-formedness check: tags balance, attributes are quoted, text has
    /// no stray `<` or bare `&`. Returns the element names in document order.
    fn check_well_formed(doc: &str) -> Result<Vec<String>, String> {
        let mut stack: Vec<String> = Vec::new();
        let mut elements = Vec::new();
        let mut rest = doc;
        let mut seen_root = false;
        while let Some(lt) = rest.find('<') {
            check_text(&rest[..lt])?;
            rest = &rest[lt..];
            if let Some(after) = rest.strip_prefix("<?") {
                let end = after.find("?>").ok_or("unterminated declaration")?;
                rest = &after[end + 2..];
                continue;
            }
            let end = tag_end(rest)
                .ok_or_else(|| format!("unterminated tag at {:?}", &rest[..rest.len().min(40)]))?;
            let tag = &rest[1..end];
            rest = &rest[end + 1..];
            if let Some(name) = tag.strip_prefix('/') {
                let open = stack.pop().ok_or_else(|| format!("</{name}> closes nothing"))?;
                if open != name.trim() {
                    return Err(format!("</{name}> closes <{open}>"));
                }
                continue;
            }
            let self_closing = tag.ends_with('/');
            let body = tag.trim_end_matches('/');
            let name: String = body.chars().take_while(|c| !c.is_whitespace()).collect();
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == ':') {
                return Err(format!("bad element name in <{tag}>"));
            }
            check_attributes(&body[name.len()..])?;
            if stack.is_empty() {
                if seen_root {
                    return Err("more than one root element".into());
                }
                seen_root = true;
            }
            elements.push(name.clone());
            if !self_closing {
                stack.push(name);
            }
        }
        check_text(rest)?;
        if !stack.is_empty() {
            return Err(format!("unclosed elements {stack:?}"));
        }
        Ok(elements)
    }

    fn tag_end(s: &str) -> Option<usize> {
        let mut quote = None;
        for (i, c) in s.char_indices() {
            match (quote, c) {
                (None, '"' | '\'') => quote = Some(c),
                (Some(q), c) if c == q => quote = None,
                (None, '>') => return Some(i),
                (None, '<') if i > 0 => return None,
                _ => {}
            }
        }
        None
    }

    fn check_attributes(mut s: &str) -> Result<(), String> {
        loop {
            s = s.trim_start();
            if s.is_empty() {
                return Ok(());
            }
            let eq = s.find('=').ok_or_else(|| format!("attribute without value: {s}"))?;
            let name = &s[..eq];
            if name.is_empty() || name.contains(char::is_whitespace) {
                return Err(format!("bad attribute name {name:?}"));
            }
            let v = &s[eq + 1..];
            let q = v.chars().next().filter(|c| *c == '"' || *c == '\'').ok_or("unquoted attribute")?;
            let close = v[1..].find(q).ok_or("unterminated attribute value")?;
            check_text(&v[1..1 + close])?;
            s = &v[close + 2..];
        }
    }

    fn check_text(t: &str) -> Result<(), String> {
        for (i, _) in t.match_indices('&') {
            let ent = &t[i..];
            if !["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"].iter().any(|e| ent.starts_with(e)) {
                return Err(format!("bare & in {t:?}"));
            }
        }
        if t.contains('<') {
            return Err(format!("stray < in {t:?}"));
        }
        Ok(())
    }

    #[test]
    fn the_checker_rejects_broken_documents() {
        assert!(check_well_formed("<svg><g></svg>").is_err());
        assert!(check_well_formed("<svg a=b/>").is_err());
        assert!(check_well_formed("<svg>a & b</svg>").is_err());
        assert!(check_well_formed("<svg/><svg/>").is_err());
        assert!(check_well_formed(r#"<svg a="1"><g/></svg>"#).is_ok());
    }

    #[test]
    fn the_sample_plot_is_well_formed_with_one_polyline_per_tendon() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/test-finger.ron");
        let mut file = crate::calib::file::load(&path).unwrap();
        // One tendon failed, with a few points, so that both kinds are drawn.
        let failed = file.tendons.last_mut().unwrap();
        let servo = crate::calib::ServoInfo {
            servo_id: failed.servo_id,
            model_number: failed.model_number,
            firmware_version: failed.firmware_version,
        };
        let reason = "never taut: the spool wound two turns without its present current showing tension \
                      (slack, snapped or unhooked)";
        *failed = TendonCalib::failed(&failed.tendon.clone(), servo, reason, Vec::new());
        failed.points = vec![
            CalibPoint { ticks: 0, length_change_mm: 0.0 },
            CalibPoint { ticks: 400, length_change_mm: -0.2 },
            CalibPoint { ticks: 800, length_change_mm: -0.1 },
        ];
        failed.point_count = 3;
        let svg = plot_svg(&file);
        let elements = check_well_formed(&svg).unwrap_or_else(|e| panic!("{e}\n{svg}"));
        assert_eq!(elements[0], "svg");
        let count = |name: &str| elements.iter().filter(|e| *e == name).count();
        assert_eq!(count("polyline"), file.tendons.len());
        assert_eq!(
            svg.matches(r#"class="fit""#).count(),
            file.tendons.iter().filter(|t| t.measured().is_some()).count()
        );
        assert_eq!(svg.matches(r#"class="points""#).count(), 1);
        // One circle per point, plus one legend marker per panel.
        let points: usize = file.tendons.iter().map(|t| t.points.len()).sum();
        assert_eq!(count("circle"), points + file.tendons.len());
        for t in &file.tendons {
            assert!(svg.contains(&format!("{} (servo {})", t.tendon, t.servo_id)), "{}", t.tendon);
        }
        assert!(svg.contains("spool position (ticks)") && svg.contains("predicted length change (mm)"));
        assert!(svg.contains("fit: r = 8.210 mm"));
        // The failed tendon's reason is cut on the panel and whole in its tooltip.
        let reason = match &file.tendons.iter().find(|t| t.measured().is_none()).unwrap().status {
            CalibStatus::Failed { reason } => reason.clone(),
            CalibStatus::Ok => unreachable!(),
        };
        assert!(
            format!("failed: {reason}").chars().count() > 72,
            "the sample's reason is long enough to be cut"
        );
        assert!(svg.contains(&format!("<title>failed: {reason}</title>")));
        assert!(svg.contains('…'));
    }

    #[test]
    fn the_fitted_line_passes_through_the_points() {
        let points: Vec<CalibPoint> = (0..5)
            .map(|i| CalibPoint {
                ticks: 1000 + 500 * i,
                length_change_mm: -(500 * i) as f64 * 5.0 * RAD_PER_TICK,
            })
            .collect();
        let t = TendonCalib {
            tendon: "fdp".into(),
            servo_id: 1,
            model_number: 1220,
            firmware_version: 52,
            zero_offset_ticks: Some(1000),
            radius_mm: Some(5.0),
            direction: Some(crate::spool::Winding::Positive),
            residual_mm_rms: Some(0.0),
            point_count: 5,
            points,
            status: CalibStatus::Ok,
            measured_over: crate::calib::file::MeasuredOver::SerialDevice,
            measured_at: None,
            last_failure: None,
            model_check: None,
            rezeroed_at: None,
        };
        let mut file = CalibFile::new("h & <co>", std::time::UNIX_EPOCH);
        file.tendons.push(t);
        let svg = plot_svg(&file);
        check_well_formed(&svg).unwrap();
        assert!(svg.contains("h &amp; &lt;co&gt;"));
        let polyline = svg.lines().find(|l| l.starts_with("<polyline")).unwrap();
        let coords: Vec<(f64, f64)> = polyline
            .split("points=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap()
            .split(' ')
            .map(|xy| {
                let (x, y) = xy.split_once(',').unwrap();
                (x.parse().unwrap(), y.parse().unwrap())
            })
            .collect();
        for circle in svg.lines().filter(|l| l.starts_with("<circle")).take(5) {
            let attr = |name: &str| -> f64 {
                circle
                    .split(&format!("{name}=\""))
                    .nth(1)
                    .unwrap()
                    .split('"')
                    .next()
                    .unwrap()
                    .parse()
                    .unwrap()
            };
            let (cx, cy) = (attr("cx"), attr("cy"));
            // The nearest polyline vertex in x has (nearly) the same y: the line is on the points.
            let nearest = coords.iter().min_by(|a, b| (a.0 - cx).abs().total_cmp(&(b.0 - cx).abs())).unwrap();
            assert!((nearest.0 - cx).abs() < 0.2 && (nearest.1 - cy).abs() < 0.2, "{nearest:?} vs {cx},{cy}");
        }
    }

    #[test]
    fn nice_ticks_are_round_and_cover_the_range() {
        assert_eq!(nice_ticks(0.0, 10.0), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(nice_ticks(-28.0, 1.0), vec![-25.0, -20.0, -15.0, -10.0, -5.0, 0.0]);
        assert_eq!(nice_ticks(2000.0, 5200.0), vec![2000.0, 3000.0, 4000.0, 5000.0]);
    }
}
