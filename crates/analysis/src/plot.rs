//! Small plotting helpers: every call writes the same figure as PNG and SVG (`path` with the
//! extensions `png` and `svg`), each atomically (drawn to a temporary file, then renamed).

use plotters::coord::Shift;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A named curve of (x, y) points.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Points, in drawing order.
    pub points: Vec<(f64, f64)>,
}

/// A named set of measured points (x, y, standard error of y).
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorSeries {
    /// Legend label.
    pub name: String,
    /// Points (x, y, error of y).
    pub points: Vec<(f64, f64, f64)>,
}

/// A plot that could not be written.
#[derive(Debug, Error)]
pub enum PlotError {
    /// Nothing finite to draw (for a log axis: no positive value).
    #[error("{0}: no finite data to plot")]
    Empty(PathBuf),
    /// The drawing backend failed (e.g. the file could not be written).
    #[error("{path}: {message}")]
    Draw {
        /// The file being drawn.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

/// One figure: curves, measured points with error bars, axis labels.
struct Figure<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    log_y: bool,
    /// Draw the curves as right-continuous steps (survival functions).
    steps: bool,
    lines: &'a [Series],
    /// Dashed curves, the k-th in the colour of the k-th of `lines` (reference laws).
    dashed: &'a [Series],
    points: &'a [ErrorSeries],
}

const SIZE: (u32, u32) = (900, 560);

/// Writes the PNG and the SVG of `fig`; returns their paths.
fn save(path: &Path, fig: &Figure) -> Result<Vec<PathBuf>, PlotError> {
    crate::font::ensure_font();
    let mut written = Vec::new();
    for ext in ["png", "svg"] {
        let target = path.with_extension(ext);
        let tmp = path.with_extension(format!("tmp.{ext}"));
        let fail = |message: String| PlotError::Draw { path: target.clone(), message };
        if ext == "png" {
            render(BitMapBackend::new(&tmp, SIZE).into_drawing_area(), fig, &target)?;
        } else {
            render(SVGBackend::new(&tmp, SIZE).into_drawing_area(), fig, &target)?;
        }
        std::fs::rename(&tmp, &target).map_err(|e| fail(format!("renaming {}: {e}", tmp.display())))?;
        written.push(target);
    }
    Ok(written)
}

/// The drawable points of a curve: finite, positive if the y axis is logarithmic, and turned
/// into steps if asked.
fn drawable(points: &[(f64, f64)], fig: &Figure) -> Vec<(f64, f64)> {
    let keep: Vec<(f64, f64)> =
        points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite() && (!fig.log_y || *y > 0.0)).collect();
    if !fig.steps {
        return keep;
    }
    let mut out = Vec::with_capacity(2 * keep.len());
    for (k, &(x, y)) in keep.iter().enumerate() {
        if k > 0 {
            out.push((x, keep[k - 1].1));
        }
        out.push((x, y));
    }
    out
}

/// A padded range around `values`, never empty; `headroom` leaves a quarter of the span free
/// above the data for the legend.
fn range(values: impl Iterator<Item = f64>, log: bool, headroom: bool) -> Option<(f64, f64)> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() || !hi.is_finite() {
        return None;
    }
    Some(if log {
        (lo / 1.5, hi * 1.5)
    } else if hi > lo {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + if headroom { 5.0 * pad } else { pad })
    } else {
        let pad = 0.1 * lo.abs().max(1.0);
        (lo - pad, hi + pad)
    })
}

fn render<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure, target: &Path) -> Result<(), PlotError> {
    let fail = |e: &dyn std::fmt::Display| PlotError::Draw { path: target.to_path_buf(), message: e.to_string() };
    let lines: Vec<Vec<(f64, f64)>> = fig.lines.iter().map(|s| drawable(&s.points, fig)).collect();
    let no_steps = Figure { steps: false, ..*fig };
    let dashed: Vec<Vec<(f64, f64)>> = fig.dashed.iter().map(|s| drawable(&s.points, &no_steps)).collect();
    let bars: Vec<Vec<(f64, f64, f64)>> = fig
        .points
        .iter()
        .map(|s| {
            s.points
                .iter()
                .copied()
                .filter(|(x, y, _)| x.is_finite() && y.is_finite() && (!fig.log_y || *y > 0.0))
                .map(|(x, y, e)| (x, y, if e.is_finite() { e.abs() } else { 0.0 }))
                .collect()
        })
        .collect();
    let xs = lines.iter().flatten().map(|p| p.0).chain(bars.iter().flatten().map(|p| p.0));
    let ys =
        lines.iter().flatten().map(|p| p.1).chain(
            bars.iter().flatten().flat_map(|&(_, y, e)| [y + e, if fig.log_y && y - e <= 0.0 { y } else { y - e }]),
        );
    let (Some(xr), Some(yr)) = (range(xs, false, false), range(ys, fig.log_y, true)) else {
        return Err(PlotError::Empty(target.to_path_buf()));
    };
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let mut builder = ChartBuilder::on(&root);
    builder.caption(fig.title, ("sans-serif", 24)).margin(12).x_label_area_size(48).y_label_area_size(72);
    if fig.log_y {
        let chart = builder.build_cartesian_2d(xr.0..xr.1, (yr.0..yr.1).log_scale()).map_err(|e| fail(&e))?;
        draw(chart, fig, [&lines, &dashed], &bars, yr.0).map_err(|e| fail(&e))?;
    } else {
        let chart = builder.build_cartesian_2d(xr.0..xr.1, yr.0..yr.1).map_err(|e| fail(&e))?;
        draw(chart, fig, [&lines, &dashed], &bars, yr.0).map_err(|e| fail(&e))?;
    }
    root.present().map_err(|e| fail(&e))
}

/// An axis tick label: at most three significant digits, no trailing zeros, exponent notation
/// for very large or small magnitudes.
fn tick(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        return format!("{v:.1e}");
    }
    let decimals = if a == 0.0 { 0 } else { (2 - a.log10().floor() as i32).max(0) as usize };
    let s = format!("{v:.decimals$}");
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
}

/// Draws the mesh, the curves, the points with error bars (clipped below at `y_floor`) and the
/// legend.
fn draw<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64> + ValueFormatter<f64>>(
    mut chart: ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    fig: &Figure,
    [lines, dashed]: [&[Vec<(f64, f64)>]; 2],
    bars: &[Vec<(f64, f64, f64)>],
    y_floor: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_mesh()
        .x_desc(fig.x_label)
        .y_desc(fig.y_label)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    let colour = |k: usize| Palette99::pick(k).to_rgba();
    for (k, (s, pts)) in fig.lines.iter().zip(lines).enumerate() {
        let style = colour(k).stroke_width(2);
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), style))?
            .label(s.name.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
    }
    for (k, (s, pts)) in fig.dashed.iter().zip(dashed).enumerate() {
        if pts.is_empty() {
            continue;
        }
        let style = colour(k).stroke_width(1);
        chart
            .draw_series(DashedLineSeries::new(pts.iter().copied(), 6, 4, style))?
            .label(s.name.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
    }
    for (k, (s, pts)) in fig.points.iter().zip(bars).enumerate() {
        // The colour of the k-th curve, so that a model and its data match.
        let c = colour(k);
        let bar = c.stroke_width(2);
        chart
            .draw_series(pts.iter().map(|&(x, y, e)| PathElement::new([(x, (y - e).max(y_floor)), (x, y + e)], bar)))?;
        // Caps, 8 pixels wide, at both ends of each bar.
        let cap = move |x: f64, y: f64| EmptyElement::at((x, y)) + PathElement::new([(-4, 0), (4, 0)], bar);
        chart.draw_series(pts.iter().map(|&(x, y, e)| cap(x, (y - e).max(y_floor))))?;
        chart.draw_series(pts.iter().map(|&(x, y, e)| cap(x, y + e)))?;
        chart
            .draw_series(pts.iter().map(|&(x, y, _)| Circle::new((x, y), 4, c.filled())))?
            .label(s.name.as_str())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
}

/// Time series on linear axes, one line per series (e.g. N_pp(t) and N_pb(t), or Rg(t)).
pub fn time_series(path: &Path, title: &str, y_label: &str, series: &[Series]) -> Result<Vec<PathBuf>, PlotError> {
    lines(path, title, "t (τ0)", y_label, series)
}

/// Curves against any variable on linear axes, one line per series (e.g. a density profile).
pub fn lines(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<Vec<PathBuf>, PlotError> {
    save(path, &Figure { title, x_label, y_label, log_y: false, steps: false, lines: series, dashed: &[], points: &[] })
}

/// Survival curves S(t) as steps on a logarithmic y axis (points with S = 0 are not drawn);
/// `references[k]` (e.g. the exponential law of the same mean) is drawn dashed in the colour of
/// `curves[k]` (an empty reference draws nothing).
pub fn survival_curves(
    path: &Path,
    title: &str,
    curves: &[Series],
    references: &[Series],
) -> Result<Vec<PathBuf>, PlotError> {
    save(
        path,
        &Figure {
            title,
            x_label: "lifetime t (τ0)",
            y_label: "S(t)",
            log_y: true,
            steps: true,
            lines: curves,
            dashed: references,
            points: &[],
        },
    )
}

/// Measured points with error bars against `x_label` (e.g. x(r) and y(r) against the sticky
/// fraction r), with optional model curves, `models[k]` in the colour of `data[k]`.
pub fn scatter_with_models(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    data: &[ErrorSeries],
    models: &[Series],
) -> Result<Vec<PathBuf>, PlotError> {
    save(
        path,
        &Figure { title, x_label, y_label, log_y: false, steps: false, lines: models, dashed: &[], points: data },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh empty directory under the system temporary directory.
    fn temp_dir(name: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
        let dir = std::env::temp_dir().join(format!("biofilm-plot-{name}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Both files exist; the PNG has its signature and the figure's size, the SVG is an SVG
    /// holding the title.
    fn check(files: &[PathBuf], title: &str) {
        assert_eq!(files.len(), 2);
        let png = std::fs::read(&files[0]).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let (w, h) =
            (u32::from_be_bytes(png[16..20].try_into().unwrap()), u32::from_be_bytes(png[20..24].try_into().unwrap()));
        assert_eq!((w, h), SIZE);
        let svg = std::fs::read_to_string(&files[1]).unwrap();
        assert!(svg.contains("<svg") && svg.contains(title), "{}", &svg[..svg.len().min(200)]);
        assert!(!files[0].with_extension("tmp.png").exists() && !files[1].with_extension("tmp.svg").exists());
    }

    fn line(name: &str, f: impl Fn(f64) -> f64) -> Series {
        Series { name: name.into(), points: (0..50).map(|k| (k as f64, f(k as f64))).collect() }
    }

    #[test]
    fn tick_labels_are_short() {
        for (v, want) in
            [(0.6000000001, "0.6"), (20.0, "20"), (0.0, "0"), (0.01, "0.01"), (1234.0, "1234"), (-2.5, "-2.5")]
        {
            assert_eq!(tick(v), want);
        }
        assert_eq!(tick(2e-5), "2.0e-5");
    }

    #[test]
    fn time_series_writes_png_and_svg() {
        let dir = temp_dir("ts");
        let s =
            [line("N_pp", |t| 100.0 * (1.0 - (-t / 10.0).exp())), line("N_pb", |t| 30.0 * (1.0 - (-t / 5.0).exp()))];
        check(&time_series(&dir.join("counts"), "Crosslinks", "N", &s).unwrap(), "Crosslinks");
        // One constant series still gets a non-empty range.
        check(&time_series(&dir.join("rg"), "Rg", "Rg", &[line("Rg", |_| 2.5)]).unwrap(), "Rg");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn survival_curves_on_log_axis_skip_zero() {
        let dir = temp_dir("surv");
        let mut pp = line("pp", |t| (-t / 8.0).exp());
        pp.points.push((60.0, 0.0));
        let reference = line("exp", |t| (-t / 8.0).exp());
        check(&survival_curves(&dir.join("survival"), "Survival", &[pp], &[reference]).unwrap(), "Survival");
        assert!(matches!(
            survival_curves(&dir.join("none"), "None", &[line("zero", |_| 0.0)], &[]),
            Err(PlotError::Empty(_))
        ));
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn scatter_with_error_bars_and_models() {
        let dir = temp_dir("xy");
        let x = ErrorSeries {
            name: "x".into(),
            points: (1..10).map(|k| (k as f64 / 10.0, 1.0 - k as f64 / 10.0, 0.03)).collect(),
        };
        let model = Series {
            name: "model".into(),
            points: (0..=50).map(|k| (k as f64 / 50.0, 1.0 - k as f64 / 50.0)).collect(),
        };
        check(&scatter_with_models(&dir.join("xy"), "Fractions", "r", "x, y", &[x], &[model]).unwrap(), "Fractions");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
