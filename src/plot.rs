//! Minimal SVG line plots for the validation report: axes with ticks, one or more polylines and
//! shaded target bands. Plain text output, no dependencies.

use std::fmt::Write;

/// A shaded band of a plot, in data coordinates.
#[derive(Clone, Debug)]
pub enum Band {
    /// A horizontal band y ∈ [lo, hi].
    Y(f64, f64, String),
    /// A vertical band x ∈ [lo, hi].
    X(f64, f64, String),
}

/// One line plot.
#[derive(Clone, Debug, Default)]
pub struct Plot {
    /// Title above the plot.
    pub title: String,
    /// Axis labels.
    pub x_label: String,
    /// Axis labels.
    pub y_label: String,
    /// Curves: (legend, colour, points).
    pub series: Vec<(String, String, Vec<[f64; 2]>)>,
    /// Target bands.
    pub bands: Vec<Band>,
}

/// A "nice" tick step for the span `span` with about `n` ticks (1, 2 or 5 × 10^k).
pub fn tick_step(span: f64, n: usize) -> f64 {
    if !(span > 0.0) || !span.is_finite() {
        return 1.0;
    }
    let raw = span / n.max(1) as f64;
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let k = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    k * p
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

impl Plot {
    /// The plot as an SVG document (640 × 420 px). Ranges cover the data and the bands, from 0.
    pub fn to_svg(&self) -> String {
        let (w, h) = (640.0, 420.0);
        let (l, r, t, b) = (70.0, 20.0, 40.0, 55.0);
        let mut xmax: f64 = 0.0;
        let mut ymax: f64 = 0.0;
        for (_, _, pts) in &self.series {
            for p in pts {
                if p[0].is_finite() && p[1].is_finite() {
                    xmax = xmax.max(p[0]);
                    ymax = ymax.max(p[1]);
                }
            }
        }
        for band in &self.bands {
            match band {
                Band::Y(_, hi, _) => ymax = ymax.max(*hi),
                Band::X(_, hi, _) => xmax = xmax.max(*hi),
            }
        }
        let xs = tick_step(xmax, 6);
        let ys = tick_step(ymax, 6);
        let xmax = (xmax / xs).ceil().max(1.0) * xs;
        let ymax = (ymax / ys).ceil().max(1.0) * ys;
        let px = |x: f64| l + (w - l - r) * x / xmax;
        let py = |y: f64| h - b - (h - t - b) * y / ymax;
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#,
            w / 2.0,
            esc(&self.title)
        );
        for band in &self.bands {
            let (x0, y0, x1, y1, label) = match band {
                Band::Y(lo, hi, lab) => (0.0, *lo, xmax, *hi, lab),
                Band::X(lo, hi, lab) => (*lo, 0.0, *hi, ymax, lab),
            };
            let _ = writeln!(
                s,
                r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#f4c542" fill-opacity="0.3"/><text x="{:.1}" y="{:.1}" fill="#8a6d00">{}</text>"##,
                px(x0),
                py(y1),
                px(x1) - px(x0),
                py(y0) - py(y1),
                px(x0) + 4.0,
                py(y1) + 14.0,
                esc(label)
            );
        }
        // Axes and ticks.
        let _ = writeln!(
            s,
            r#"<path d="M{l} {t} L{l} {} L{} {}" stroke="black" fill="none"/>"#,
            h - b,
            w - r,
            h - b
        );
        let mut x = 0.0;
        while x <= xmax + 1e-9 * xmax {
            let _ = writeln!(
                s,
                r#"<line x1="{0:.1}" y1="{1}" x2="{0:.1}" y2="{2}" stroke="black"/><text x="{0:.1}" y="{3}" text-anchor="middle">{4}</text>"#,
                px(x),
                h - b,
                h - b + 5.0,
                h - b + 19.0,
                fmt_tick(x, xs)
            );
            x += xs;
        }
        let mut y = 0.0;
        while y <= ymax + 1e-9 * ymax {
            let _ = writeln!(
                s,
                r##"<line x1="{0}" y1="{1:.1}" x2="{2}" y2="{1:.1}" stroke="#dddddd"/><text x="{3}" y="{4:.1}" text-anchor="end">{5}</text>"##,
                l,
                py(y),
                w - r,
                l - 6.0,
                py(y) + 4.0,
                fmt_tick(y, ys)
            );
            y += ys;
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (l + w - r) / 2.0,
            h - 12.0,
            esc(&self.x_label)
        );
        let _ = writeln!(
            s,
            r#"<text x="16" y="{}" text-anchor="middle" transform="rotate(-90 16 {})">{}</text>"#,
            (t + h - b) / 2.0,
            (t + h - b) / 2.0,
            esc(&self.y_label)
        );
        for (k, (name, colour, pts)) in self.series.iter().enumerate() {
            let mut d = String::new();
            for p in pts.iter().filter(|p| p[0].is_finite() && p[1].is_finite()) {
                let _ = write!(
                    d,
                    "{}{:.1} {:.1}",
                    if d.is_empty() { "M" } else { " L" },
                    px(p[0]),
                    py(p[1])
                );
            }
            let _ = writeln!(
                s,
                r#"<path d="{d}" stroke="{colour}" stroke-width="2" fill="none"/><text x="{}" y="{}" fill="{colour}" text-anchor="end">{}</text>"#,
                w - r - 10.0,
                t + 16.0 + 16.0 * k as f64,
                esc(name)
            );
        }
        s.push_str("</svg>\n");
        s
    }
}

fn fmt_tick(v: f64, step: f64) -> String {
    if step >= 1.0 {
        format!("{v:.0}")
    } else {
        let digits = (-step.log10()).ceil().max(0.0) as usize;
        format!("{v:.digits$}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_steps_are_1_2_5() {
        assert_eq!(tick_step(10.0, 5), 2.0);
        assert_eq!(tick_step(300.0, 6), 50.0);
        assert!((tick_step(0.7, 6) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn svg_contains_every_series_and_band() {
        let p = Plot {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![("a".into(), "red".into(), vec![[0.0, 0.0], [1.0, 2.0]])],
            bands: vec![Band::Y(1.0, 1.5, "band".into())],
        };
        let s = p.to_svg();
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        assert_eq!(s.matches("<path").count(), 2); // axes + one series
        assert!(s.contains(">band<"));
    }
}
