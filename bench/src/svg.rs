//! Hand-written SVG charts: a line chart (the paper's Figure 14) and a grouped bar chart
//! (Figure 12). In: series of numbers from the run. Out: a standalone SVG document.

use std::fmt::Write;

/// One line of a line chart.
pub struct Series {
    /// Legend text.
    pub name: String,
    /// CSS colour.
    pub color: &'static str,
    /// Dashed line (used for crb's CRB counts, solid for RB counts, as in the paper).
    pub dashed: bool,
    /// Points `(x, y)`.
    pub points: Vec<(f64, f64)>,
}

/// One group of bars of a bar chart.
pub struct Bars {
    /// Legend text.
    pub name: String,
    /// CSS colour.
    pub color: &'static str,
    /// One value per bin.
    pub values: Vec<f64>,
}

/// Colours per ε index, as in the paper's Figure 14 (blue, green, red for 10, 50, 100 mm).
pub const EPS_COLORS: [&str; 6] = ["#1f5fbf", "#2a9d3a", "#d0342c", "#8e44ad", "#e67e22", "#555555"];

const W: f64 = 720.0;
const H: f64 = 420.0;
const L: f64 = 70.0;
const R: f64 = 200.0;
const T: f64 = 40.0;
const B: f64 = 55.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// A "nice" tick step covering `range` with about `n` ticks.
fn tick_step(range: f64, n: f64) -> f64 {
    if range.is_nan() || range <= 0.0 {
        return 1.0;
    }
    let raw = range / n;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    mag * if f < 1.5 { 1.0 } else if f < 3.5 { 2.0 } else if f < 7.5 { 5.0 } else { 10.0 }
}

fn fmt_tick(v: f64) -> String {
    if v.abs() >= 1000.0 || v.fract() == 0.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

fn frame(out: &mut String, title: &str, xl: &str, yl: &str) {
    let _ = write!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">
<rect width="{W}" height="{H}" fill="white"/>
<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>
<text x="{}" y="{}" text-anchor="middle">{}</text>
<text transform="translate(18 {}) rotate(-90)" text-anchor="middle">{}</text>
"#,
        (L + W - R) / 2.0,
        esc(title),
        (L + W - R) / 2.0,
        H - 12.0,
        esc(xl),
        (T + H - B) / 2.0,
        esc(yl)
    );
}

fn axes(out: &mut String, x0: f64, x1: f64, y1: f64, xs: &dyn Fn(f64) -> f64, ys: &dyn Fn(f64) -> f64, x_ticks: bool) {
    let ystep = tick_step(y1, 5.0);
    let mut v = 0.0;
    while v <= y1 * 1.0001 {
        let y = ys(v);
        let _ = writeln!(out, r##"<line x1="{L}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##, W - R, L - 6.0, y + 4.0, fmt_tick(v));
        v += ystep;
    }
    if x_ticks {
        let xstep = tick_step(x1 - x0, 6.0);
        let mut v = (x0 / xstep).ceil() * xstep;
        while v <= x1 * 1.0001 {
            let x = xs(v);
            let _ = writeln!(out, r#"<text x="{x:.1}" y="{}" text-anchor="middle">{}</text>"#, H - B + 16.0, fmt_tick(v));
            v += xstep;
        }
    }
    let _ = writeln!(out, r#"<rect x="{L}" y="{T}" width="{}" height="{}" fill="none" stroke="black"/>"#, W - L - R, H - T - B);
}

fn legend(out: &mut String, items: &[(&str, &str, bool, bool)]) {
    for (k, (name, color, dashed, bar)) in items.iter().enumerate() {
        let y = T + 10.0 + 18.0 * k as f64;
        let x = W - R + 12.0;
        if *bar {
            let _ = writeln!(out, r#"<rect x="{x}" y="{}" width="18" height="10" fill="{color}"/>"#, y - 5.0);
        } else {
            let dash = if *dashed { r#" stroke-dasharray="5 3""# } else { "" };
            let _ = writeln!(out, r#"<line x1="{x}" x2="{}" y1="{y}" y2="{y}" stroke="{color}" stroke-width="2"{dash}/>"#, x + 18.0);
        }
        let _ = writeln!(out, r#"<text x="{}" y="{}">{}</text>"#, x + 24.0, y + 4.0, esc(name));
    }
}

/// A line chart of `series` (y from 0).
pub fn line_chart(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    let pts = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 1.0f64);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let y1 = (y1 / tick_step(y1, 5.0)).ceil() * tick_step(y1, 5.0);
    let xs = |x: f64| L + (x - x0) / (x1 - x0) * (W - L - R);
    let ys = |y: f64| H - B - y / y1 * (H - T - B);
    let mut out = String::new();
    frame(&mut out, title, x_label, y_label);
    axes(&mut out, x0, x1, y1, &xs, &ys, true);
    for s in series {
        let d: Vec<String> = s.points.iter().map(|&(x, y)| format!("{:.1},{:.1}", xs(x), ys(y))).collect();
        let dash = if s.dashed { r#" stroke-dasharray="5 3""# } else { "" };
        let _ = writeln!(out, r#"<polyline fill="none" stroke="{}" stroke-width="1.8"{dash} points="{}"/>"#, s.color, d.join(" "));
    }
    let items: Vec<(&str, &str, bool, bool)> = series.iter().map(|s| (s.name.as_str(), s.color, s.dashed, false)).collect();
    legend(&mut out, &items);
    out.push_str("</svg>\n");
    out
}

/// A grouped bar chart: one group of bars per bin, labelled `bin_labels`.
pub fn bar_chart(title: &str, x_label: &str, y_label: &str, bin_labels: &[String], bars: &[Bars]) -> String {
    let y1 = bars.iter().flat_map(|b| b.values.iter().copied()).fold(1e-9, f64::max);
    let y1 = (y1 / tick_step(y1, 5.0)).ceil() * tick_step(y1, 5.0);
    let n = bin_labels.len().max(1) as f64;
    let slot = (W - L - R) / n;
    let ys = |y: f64| H - B - y / y1 * (H - T - B);
    let mut out = String::new();
    frame(&mut out, title, x_label, y_label);
    axes(&mut out, 0.0, n, y1, &|x| L + x * slot, &ys, false);
    let g = bars.len().max(1) as f64;
    for (k, b) in bars.iter().enumerate() {
        for (i, &v) in b.values.iter().enumerate() {
            let x = L + i as f64 * slot + slot * 0.1 + k as f64 * slot * 0.8 / g;
            let _ = writeln!(out, r#"<rect x="{x:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{}"/>"#, ys(v), slot * 0.8 / g, ys(0.0) - ys(v), b.color);
        }
    }
    let every = (bin_labels.len() / 10).max(1);
    for (i, l) in bin_labels.iter().enumerate().step_by(every) {
        let _ = writeln!(out, r#"<text x="{:.1}" y="{}" text-anchor="middle">{}</text>"#, L + (i as f64 + 0.5) * slot, H - B + 16.0, esc(l));
    }
    let items: Vec<(&str, &str, bool, bool)> = bars.iter().map(|b| (b.name.as_str(), b.color, false, true)).collect();
    legend(&mut out, &items);
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn charts_are_well_formed_svg() {
        let s = line_chart("t", "x", "y", &[Series { name: "a<b".into(), color: "red", dashed: true, points: vec![(0.0, 1.0), (5.0, 3.0)] }]);
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>") && s.contains("a&lt;b"));
        let b = bar_chart("t", "x", "y", &["0".into(), "1".into()], &[Bars { name: "m".into(), color: "blue", values: vec![2.0, 0.0] }]);
        assert_eq!(b.matches("<rect x=").count(), 4); // two bars, one legend swatch, the plot frame
    }
}
