//! Figures as PNG and SVG (plotters, no system fonts: DejaVu Sans is bundled in
//! `assets/fonts`, licence beside it).
//!
//! A [`Figure`] is plain data (titled axes with units, labelled series), so the tasks build
//! figures from their results and [`save`] draws both formats the same way.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::prelude::*;
use plotters::style::FontStyle;

/// The bundled font (DejaVu Sans, see `assets/fonts/DejaVu-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

/// A plotting failure.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// The output folder cannot be created.
    #[error("cannot create the plots folder {path}: {source}")]
    Folder {
        /// The folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Drawing or encoding failed.
    #[error("cannot draw {path}: {reason}")]
    Draw {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The bundled font does not load (a broken build).
    #[error("the bundled font does not load")]
    Font,
    /// Nothing to draw, or a non-finite value.
    #[error("figure {name}: {reason}")]
    Data {
        /// The figure.
        name: String,
        /// Why.
        reason: String,
    },
}

/// An axis range `(min, max)`.
type Range = (f64, f64);

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A solid line.
    Line,
    /// A thin line.
    ThinLine,
    /// Dots.
    Points,
    /// Crosses.
    Crosses,
    /// A thin black reference line (e.g. the exact circle), drawn over the others.
    Reference,
}

/// One labelled series of `(x, y)` points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The legend label.
    pub label: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
    /// How to draw it.
    pub mark: Mark,
}

impl Series {
    /// A line series.
    #[must_use]
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.into(),
            points,
            mark: Mark::Line,
        }
    }

    /// A series with another mark.
    #[must_use]
    pub fn with_mark(mut self, mark: Mark) -> Self {
        self.mark = mark;
        self
    }
}

/// A 2-D figure: title, axis labels (with units) and series.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File stem, e.g. `tip_path`.
    pub name: String,
    /// Title.
    pub title: String,
    /// x axis label with unit.
    pub x_label: String,
    /// y axis label with unit.
    pub y_label: String,
    /// The series.
    pub series: Vec<Series>,
    /// Same scale on both axes (paths in space).
    pub equal_aspect: bool,
    /// Log scale on y.
    pub log_y: bool,
}

impl Figure {
    /// An empty figure.
    #[must_use]
    pub fn new(name: &str, title: &str, x_label: &str, y_label: &str) -> Self {
        Figure {
            name: name.to_owned(),
            title: title.to_owned(),
            x_label: x_label.to_owned(),
            y_label: y_label.to_owned(),
            series: Vec::new(),
            equal_aspect: false,
            log_y: false,
        }
    }

    /// Add a series.
    #[must_use]
    pub fn with(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    fn ranges(&self) -> Result<(Range, Range), PlotError> {
        let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
        let mut ys = xs;
        for s in &self.series {
            for &(x, y) in &s.points {
                if !x.is_finite() || !y.is_finite() {
                    return Err(PlotError::Data {
                        name: self.name.clone(),
                        reason: format!("series {} has a non-finite point", s.label),
                    });
                }
                xs = (xs.0.min(x), xs.1.max(x));
                ys = (ys.0.min(y), ys.1.max(y));
            }
        }
        if !xs.0.is_finite() {
            return Err(PlotError::Data {
                name: self.name.clone(),
                reason: "no points".to_owned(),
            });
        }
        let pad = |r: (f64, f64)| {
            let span = (r.1 - r.0).abs();
            let p = if span > 0.0 {
                0.05 * span
            } else {
                0.5 * r.0.abs().max(1.0)
            };
            (r.0 - p, r.1 + p)
        };
        let (mut xr, mut yr) = (pad(xs), pad(ys));
        if self.equal_aspect {
            let half = 0.5 * (xr.1 - xr.0).max(yr.1 - yr.0);
            let (cx, cy) = (0.5 * (xr.0 + xr.1), 0.5 * (yr.0 + yr.1));
            xr = (cx - half, cx + half);
            yr = (cy - half, cy + half);
        }
        if self.log_y {
            let lo = ys.0.max(1e-12);
            yr = (lo / 1.5, ys.1.max(lo) * 1.5);
        }
        Ok((xr, yr))
    }
}

/// The palette (colour-blind friendly, Okabe-Ito).
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
    RGBColor(240, 228, 66),
];

fn ensure_font() -> Result<(), PlotError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

fn draw_err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError::Draw {
        path: path.to_owned(),
        reason: e.to_string(),
    }
}

/// The axes with their labels, then the figure's series and their legend.
fn draw_axes_and_series<'a, DB: DrawingBackend + 'a, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    fig: &Figure,
    path: &Path,
) -> Result<(), PlotError>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .x_desc(&fig.x_label)
        .y_desc(&fig.y_label)
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 18))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| draw_err(path, e))?;
    // Reference lines last, so they stay visible over the data.
    let order = fig
        .series
        .iter()
        .enumerate()
        .filter(|(_, s)| s.mark != Mark::Reference)
        .chain(
            fig.series
                .iter()
                .enumerate()
                .filter(|(_, s)| s.mark == Mark::Reference),
        );
    for (i, s) in order {
        let colour = if s.mark == Mark::Reference {
            BLACK
        } else {
            PALETTE[i % PALETTE.len()]
        };
        let pts = s.points.iter().copied();
        let anno = match s.mark {
            Mark::Line => chart
                .draw_series(LineSeries::new(pts, colour.stroke_width(2)))
                .map_err(|e| draw_err(path, e))?,
            Mark::ThinLine | Mark::Reference => chart
                .draw_series(LineSeries::new(pts, colour.stroke_width(1)))
                .map_err(|e| draw_err(path, e))?,
            Mark::Points => chart
                .draw_series(pts.map(|p| Circle::new(p, 4, colour.filled())))
                .map_err(|e| draw_err(path, e))?,
            Mark::Crosses => chart
                .draw_series(pts.map(|p| Cross::new(p, 6, colour.stroke_width(2))))
                .map_err(|e| draw_err(path, e))?,
        };
        anno.label(s.label.clone()).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))
        });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 16))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| draw_err(path, e))
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    path: &Path,
) -> Result<(), PlotError> {
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let ((x0, x1), (y0, y1)) = fig.ranges()?;
    let mut builder = ChartBuilder::on(root);
    builder
        .caption(&fig.title, (FAMILY, 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80);
    if fig.log_y {
        let mut chart = builder
            .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
            .map_err(|e| draw_err(path, e))?;
        draw_axes_and_series(&mut chart, fig, path)?;
    } else {
        let mut chart = builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| draw_err(path, e))?;
        draw_axes_and_series(&mut chart, fig, path)?;
    }
    root.present().map_err(|e| draw_err(path, e))
}

fn size(fig: &Figure) -> (u32, u32) {
    if fig.equal_aspect {
        (800, 800)
    } else {
        (1000, 600)
    }
}

fn create_dir(dir: &Path) -> Result<(), PlotError> {
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Folder {
        path: dir.to_owned(),
        source,
    })
}

/// Draw `fig` as `dir/<name>.png` and `dir/<name>.svg`; returns both paths.
pub fn save(fig: &Figure, dir: &Path) -> Result<[PathBuf; 2], PlotError> {
    ensure_font()?;
    create_dir(dir)?;
    let png = dir.join(format!("{}.png", fig.name));
    let svg = dir.join(format!("{}.svg", fig.name));
    {
        let root = BitMapBackend::new(&png, size(fig)).into_drawing_area();
        draw_on(&root, fig, &png)?;
    }
    {
        let root = SVGBackend::new(&svg, size(fig)).into_drawing_area();
        draw_on(&root, fig, &svg)?;
    }
    Ok([png, svg])
}

/// A detection drawn over a camera image: a circle (centre and radius, px) and a label.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Centre x, px.
    pub x: f64,
    /// Centre y, px.
    pub y: f64,
    /// Radius, px.
    pub radius: f64,
    /// Label.
    pub label: String,
    /// Green for a hit, red for a miss or a false positive.
    pub ok: bool,
}

/// Draw an RGB image (`width * height * 3` bytes, row-major) with markers, as
/// `dir/<name>.png` and `dir/<name>.svg`.
pub fn save_image(
    dir: &Path,
    name: &str,
    title: &str,
    rgb: &[u8],
    width: u32,
    height: u32,
    markers: &[Marker],
) -> Result<[PathBuf; 2], PlotError> {
    ensure_font()?;
    create_dir(dir)?;
    let expected = width as usize * height as usize * 3;
    if rgb.len() != expected || width == 0 || height == 0 {
        return Err(PlotError::Data {
            name: name.to_owned(),
            reason: format!(
                "image is {} bytes, {width}x{height} RGB needs {expected}",
                rgb.len()
            ),
        });
    }
    let png = dir.join(format!("{name}.png"));
    let svg = dir.join(format!("{name}.svg"));
    {
        let root = BitMapBackend::new(&png, (width, height)).into_drawing_area();
        for y in 0..height {
            for x in 0..width {
                let i = (y as usize * width as usize + x as usize) * 3;
                root.draw_pixel(
                    (x as i32, y as i32),
                    &RGBColor(rgb[i], rgb[i + 1], rgb[i + 2]),
                )
                .map_err(|e| draw_err(&png, e))?;
            }
        }
        draw_markers(&root, title, markers, &png)?;
        root.present().map_err(|e| draw_err(&png, e))?;
    }
    {
        // The SVG carries the markers over the PNG's file name (SVG viewers load it beside).
        let root = SVGBackend::new(&svg, (width, height)).into_drawing_area();
        root.fill(&RGBColor(40, 40, 40))
            .map_err(|e| draw_err(&svg, e))?;
        draw_markers(&root, title, markers, &svg)?;
        root.present().map_err(|e| draw_err(&svg, e))?;
    }
    Ok([png, svg])
}

fn draw_markers<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    markers: &[Marker],
    path: &Path,
) -> Result<(), PlotError> {
    let font = (FAMILY, 28).into_font().color(&WHITE);
    root.draw(&Text::new(title.to_owned(), (12, 12), font.clone()))
        .map_err(|e| draw_err(path, e))?;
    for m in markers {
        let colour = if m.ok {
            RGBColor(0, 230, 64)
        } else {
            RGBColor(255, 40, 40)
        };
        let c = (m.x.round() as i32, m.y.round() as i32);
        let r = m.radius.round().max(4.0) as i32;
        root.draw(&Circle::new(c, r, colour.stroke_width(3)))
            .map_err(|e| draw_err(path, e))?;
        root.draw(&Text::new(
            m.label.clone(),
            (c.0 + r + 4, c.1 - r),
            (FAMILY, 24).into_font().color(&colour),
        ))
        .map_err(|e| draw_err(path, e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_png_and_svg() {
        let dir = std::env::temp_dir().join(format!("arm-plots-test-{}", std::process::id()));
        let fig = Figure::new("t", "A test", "time (s)", "angle (rad)").with(Series::line(
            "sin",
            (0..50)
                .map(|i| (f64::from(i) * 0.1, (f64::from(i) * 0.1).sin()))
                .collect(),
        ));
        let [png, svg] = save(&fig, &dir).unwrap();
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        assert!(svg_text.contains("angle (rad)"));
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn non_finite_data_is_refused() {
        let fig =
            Figure::new("t", "A test", "x", "y").with(Series::line("bad", vec![(0.0, f64::NAN)]));
        assert!(matches!(fig.ranges(), Err(PlotError::Data { .. })));
    }
}
