//! Plots of a sweep's figures against a swept parameter (plotters, SVG): one point per run, a
//! line through the medians; and the success rate with its 95 % interval.

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// The values a parameter took, as the x axis: numbers on a numeric axis, anything else as
/// categories side by side.
#[derive(Debug, Clone)]
pub struct XAxis {
    /// The parameter's name.
    pub name: String,
    /// Each value as a label.
    pub labels: Vec<String>,
    /// Each value as a number, when every value is one.
    pub numbers: Option<Vec<f64>>,
}

impl XAxis {
    /// An axis of these values: numeric when every one parses as a number.
    pub fn new(name: &str, labels: Vec<String>) -> XAxis {
        let numbers: Option<Vec<f64>> = labels.iter().map(|l| l.parse::<f64>().ok()).collect();
        XAxis {
            name: name.to_string(),
            numbers: numbers.filter(|n| n.iter().all(|x| x.is_finite())),
            labels,
        }
    }

    fn x(&self, i: usize) -> f64 {
        self.numbers.as_ref().map_or(i as f64, |n| n[i])
    }

    /// The x range, and the spacing points of one value may spread over.
    fn range(&self) -> (f64, f64, f64) {
        let xs: Vec<f64> = (0..self.labels.len()).map(|i| self.x(i)).collect();
        let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut sorted = xs.clone();
        sorted.sort_by(f64::total_cmp);
        let gap = sorted
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|g| *g > 0.0)
            .fold(f64::INFINITY, f64::min);
        let gap = if gap.is_finite() { gap } else { 1.0 };
        let pad = if hi > lo {
            (0.08 * (hi - lo)).max(0.4 * gap)
        } else {
            0.5 * gap.max(lo.abs() * 0.1).max(0.5)
        };
        (lo - pad, hi + pad, gap)
    }

    fn label_at(&self, x: f64) -> String {
        match &self.numbers {
            Some(_) => {
                let s = format!("{x:.4}");
                let s = s.trim_end_matches('0').trim_end_matches('.');
                if s.is_empty() || s == "-" {
                    "0".into()
                } else {
                    s.to_string()
                }
            }
            None => {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < self.labels.len() {
                    self.labels[i as usize].clone()
                } else {
                    String::new()
                }
            }
        }
    }
}

impl XAxis {
    /// Many categories get a wider plot and labels turned upright: (size, x label area,
    /// upright).
    fn layout(&self) -> ((u32, u32), u32, bool) {
        let n = self.labels.len() as u32;
        let upright = self.numbers.is_none() && n > 4;
        if !upright {
            return ((460, 300), 40, false);
        }
        let longest = self
            .labels
            .iter()
            .map(|l| l.chars().count())
            .max()
            .unwrap_or(4) as u32;
        let area = 36 + 6 * longest;
        (((36 * n + 120).max(460), 270 + area), area, true)
    }
}

fn err<E: std::fmt::Display>(e: E) -> String {
    format!("cannot draw the plot: {e}")
}

/// A figure against the parameter: `points` are (value index, figure) pairs, one per run.
pub fn scatter(axis: &XAxis, figure: &str, points: &[(usize, f64)]) -> Result<String, String> {
    let (_, _, gap) = axis.range();
    let ys: Vec<f64> = points.iter().map(|p| p.1).collect();
    let (mut y0, mut y1) = ys
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(*y), b.max(*y))
        });
    if !y0.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    let pad = if y1 > y0 {
        0.06 * (y1 - y0)
    } else {
        0.5f64.max(y0.abs() * 0.1)
    };
    let (y0, y1) = (y0 - pad, y1 + pad);
    // Spread a value's points sideways (the same way every time) so that equal figures show.
    let mut seen = vec![0usize; axis.labels.len()];
    let spread: Vec<(f64, f64)> = points
        .iter()
        .map(|&(i, y)| {
            let k = seen[i];
            seen[i] += 1;
            let j = ((k as f64 * 0.618_034).fract() - 0.5) * 0.3 * gap;
            (axis.x(i) + j, y)
        })
        .collect();
    let medians: Vec<(f64, f64)> = {
        let mut m: Vec<(f64, f64)> = (0..axis.labels.len())
            .filter_map(|i| {
                let mut v: Vec<f64> = points.iter().filter(|p| p.0 == i).map(|p| p.1).collect();
                if v.is_empty() {
                    return None;
                }
                v.sort_by(f64::total_cmp);
                let n = v.len();
                Some((axis.x(i), 0.5 * (v[(n - 1) / 2] + v[n / 2])))
            })
            .collect();
        m.sort_by(|a, b| a.0.total_cmp(&b.0));
        m
    };
    let caption = format!("{figure} against {} (red: median)", axis.name);
    frame(axis, &caption, figure, y0..y1, |chart| {
        chart
            .draw_series(
                spread
                    .iter()
                    .map(|&(x, y)| Circle::new((x, y), 3, BLUE.mix(0.45).filled())),
            )
            .map_err(err)?;
        // A line through the medians of a numeric parameter; a bar at each category's.
        let bars: Vec<Vec<(f64, f64)>> = if axis.numbers.is_some() {
            vec![medians.clone()]
        } else {
            medians
                .iter()
                .map(|&(x, y)| vec![(x - 0.25 * gap, y), (x + 0.25 * gap, y)])
                .collect()
        };
        for b in bars {
            chart
                .draw_series(LineSeries::new(b, RED.stroke_width(2)))
                .map_err(err)?;
        }
        Ok(())
    })
}

/// The success rate against the parameter: per value index (rate, low, high), all in 0..1.
pub fn success(axis: &XAxis, rates: &[(usize, f64, f64, f64)]) -> Result<String, String> {
    let caption = format!("success rate against {}", axis.name);
    frame(
        axis,
        &caption,
        "passed (95 % interval)",
        0.0..1.05,
        |chart| {
            let mut pts: Vec<(f64, f64)> = rates.iter().map(|r| (axis.x(r.0), r.1)).collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            if axis.numbers.is_some() {
                chart
                    .draw_series(LineSeries::new(pts, BLUE.stroke_width(2)))
                    .map_err(err)?;
            }
            chart
                .draw_series(rates.iter().map(|&(i, p, lo, hi)| {
                    ErrorBar::new_vertical(axis.x(i), lo, p, hi, BLUE.filled(), 8)
                }))
                .map_err(err)?;
            Ok(())
        },
    )
}

/// Colours of the lines of [`lines`], in order (then again).
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// One line per series against the parameter: each series a name and its (value index, y)
/// points. `y` is the axis range (None: from the points).
pub fn lines(
    axis: &XAxis,
    caption: &str,
    y_desc: &str,
    y: Option<std::ops::Range<f64>>,
    series: &[(String, Vec<(usize, f64)>)],
) -> Result<String, String> {
    let y = y.unwrap_or_else(|| {
        let (lo, hi) = series
            .iter()
            .flat_map(|s| s.1.iter().map(|p| p.1))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        if !lo.is_finite() {
            return 0.0..1.0;
        }
        let lo = lo.min(0.0);
        let pad = if hi > lo { 0.08 * (hi - lo) } else { 0.5 };
        lo..hi + pad
    });
    frame(axis, caption, y_desc, y, |chart| {
        // The legend in the top right corner, in data coordinates.
        let (xr, yr) = (chart.x_range(), chart.y_range());
        let (w, h) = (xr.end - xr.start, yr.end - yr.start);
        for (k, (name, pts)) in series.iter().enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            let mut xy: Vec<(f64, f64)> = pts.iter().map(|&(i, v)| (axis.x(i), v)).collect();
            xy.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(LineSeries::new(xy.clone(), colour.stroke_width(2)))
                .map_err(err)?;
            chart
                .draw_series(xy.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                .map_err(err)?;
            let (lx, ly) = (xr.start + 0.70 * w, yr.end - (0.06 + 0.065 * k as f64) * h);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(lx, ly), (lx + 0.06 * w, ly)],
                    colour.stroke_width(2),
                )))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    name.clone(),
                    (lx + 0.08 * w, ly + 0.02 * h),
                    ("sans-serif", 12).into_font(),
                )))
                .map_err(err)?;
        }
        Ok(())
    })
}

/// The plot both kinds share: the white SVG page, the caption, the axes over the parameter's
/// range and `y`, category labels at every value (upright when many); `draw` adds the series.
fn frame(
    axis: &XAxis,
    caption: &str,
    y_desc: &str,
    y: std::ops::Range<f64>,
    draw: impl FnOnce(
        &mut ChartContext<'_, SVGBackend<'_>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    ) -> Result<(), String>,
) -> Result<String, String> {
    let (x0, x1, _) = axis.range();
    let (size, x_area, upright) = axis.layout();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, ("sans-serif", 15))
            .margin(10)
            .x_label_area_size(x_area)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, y)
            .map_err(err)?;
        let fmt = |x: &f64| axis.label_at(*x);
        let mut mesh = chart.configure_mesh();
        // Upright labels would turn the axis name upright too; the caption names it.
        mesh.x_desc(if upright { "" } else { axis.name.as_str() })
            .y_desc(y_desc)
            .x_label_formatter(&fmt);
        if axis.numbers.is_none() {
            mesh.x_labels(2 * axis.labels.len() + 2).disable_x_mesh();
        }
        if upright {
            mesh.x_label_style(
                ("sans-serif", 12)
                    .into_font()
                    .transform(FontTransform::Rotate270),
            );
        }
        mesh.draw().map_err(err)?;
        draw(&mut chart)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plots_are_svg_with_their_labels() {
        let a = XAxis::new(
            "camera_model.focal_error",
            vec!["0.0".into(), "0.02".into(), "0.05".into()],
        );
        assert!(a.numbers.is_some());
        let svg = scatter(
            &a,
            "min clearance (m)",
            &[(0, 0.4), (0, 0.5), (1, 0.3), (2, 0.1)],
        )
        .unwrap();
        assert!(
            svg.starts_with("<svg")
                && svg.contains("min clearance (m) against camera_model.focal_error")
        );
        assert!(svg.matches("<circle").count() >= 4, "a point per run");
        let c = XAxis::new("perception.detector", vec!["harris".into(), "susan".into()]);
        assert!(c.numbers.is_none());
        let svg = success(&c, &[(0, 1.0, 0.8, 1.0), (1, 0.5, 0.2, 0.8)]).unwrap();
        assert!(svg.contains("harris") && svg.contains("susan"));
        // One value alone still gets an axis.
        let one = XAxis::new("world", vec!["aisle_loop".into()]);
        assert!(scatter(&one, "time (s)", &[(0, 20.0)]).is_ok());
    }
}
