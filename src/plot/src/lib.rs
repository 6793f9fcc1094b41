//! Small PNG line plots: a [`Figure`] of N vertically stacked [`Panel`]s, each with a
//! title, axis labels, a legend and any number of named line [`Series`] (solid or
//! dashed, colours assigned automatically from a colour-blind-safe palette unless given).
//!
//! Built on `plotters` with its bitmap backend; text is rendered with `ab_glyph` from
//! the DejaVu Sans font read at run time from [`FONT_PATH`] (no font is compiled in, and
//! no system font lookup happens). A missing font is a [`PlotError::Font`] naming the
//! path and the Debian package that provides it.
//!
//! ```no_run
//! use twolink_plot::{Figure, Panel};
//! let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.05).collect();
//! let q: Vec<f64> = t.iter().map(|t| t.sin()).collect();
//! let r: Vec<f64> = t.iter().map(|_| 1.0).collect();
//! let mut fig = Figure::new(1000, 600).with_title("Tracking");
//! fig.push(
//!     Panel::new("joint 1", "time (s)", "q1 (rad)")
//!         .line("measured", &t, &q)
//!         .dashed("reference", &t, &r),
//! );
//! fig.save_png(std::path::Path::new("tracking.png")).unwrap();
//! ```
//!
//! Series with many more points than the panel has pixel columns are reduced by min/max
//! decimation (each pixel column keeps its first, minimum, maximum and last point), so a
//! 1 M-sample trace draws fast and looks the same as the full one; such dense series are
//! drawn 1 px wide (plotters draws wider lines as mitred polygons, whose mitres shoot far
//! outside the axes on a dense zig-zag).

use plotters::prelude::*;
use plotters::style::Color as _;
use std::path::Path;
use std::sync::OnceLock;

/// Where the DejaVu Sans font is read from (Debian/Ubuntu package `fonts-dejavu-core`).
pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Errors of the plot library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    #[error(
        "cannot load the plot font {path}: {reason} (install the `fonts-dejavu-core` package)"
    )]
    Font { path: String, reason: String },
    #[error("panel `{panel}`, series `{series}`: {x} x values but {y} y values")]
    Length {
        panel: String,
        series: String,
        x: usize,
        y: usize,
    },
    #[error("figure has no panels")]
    Empty,
    #[error(
        "a figure of {width} × {height} pixels: each side may be {}..={MAX_SIDE} pixels and \
         the image at most {} megapixels ({} of RGB)",
        MIN_SIDE,
        MAX_PIXELS / 1_000_000,
        twolink_files::bytes(MAX_PIXELS * 3)
    )]
    Size { width: u32, height: u32 },
    #[error("cannot draw {path}: {message}")]
    Draw { path: String, message: String },
    #[error("cannot write {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

/// Smallest and largest side of a figure (pixels), and its largest area: 40 megapixels,
/// 120 MB of RGB to draw in (plotters indexes its buffer with 32-bit arithmetic, which
/// wraps beyond 2³² bytes).
pub const MIN_SIDE: u32 = 16;
pub const MAX_SIDE: u32 = 16_384;
pub const MAX_PIXELS: u64 = 40_000_000;

/// Whether a figure of `width × height` pixels may be drawn (see [`MAX_PIXELS`]).
pub fn check_size(width: u32, height: u32) -> Result<(), PlotError> {
    let side = MIN_SIDE..=MAX_SIDE;
    if side.contains(&width)
        && side.contains(&height)
        && u64::from(width) * u64::from(height) <= MAX_PIXELS
    {
        Ok(())
    } else {
        Err(PlotError::Size { width, height })
    }
}

/// An RGB colour.
pub type Color = (u8, u8, u8);

/// Okabe–Ito colour-blind-safe palette (black last), used in order for series without
/// an explicit colour.
pub const PALETTE: [Color; 8] = [
    (0, 114, 178),
    (213, 94, 0),
    (0, 158, 115),
    (204, 121, 167),
    (230, 159, 0),
    (86, 180, 233),
    (240, 228, 66),
    (0, 0, 0),
];

/// One named line.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// `None`: the next palette colour of the panel.
    pub color: Option<Color>,
    pub dashed: bool,
    /// Stroke width in pixels.
    pub width: u32,
}

impl Series {
    pub fn new(name: &str, x: &[f64], y: &[f64]) -> Self {
        Series {
            name: name.to_string(),
            x: x.to_vec(),
            y: y.to_vec(),
            color: None,
            dashed: false,
            width: 2,
        }
    }
    pub fn dashed(mut self, dashed: bool) -> Self {
        self.dashed = dashed;
        self
    }
    pub fn color(mut self, c: Color) -> Self {
        self.color = Some(c);
        self
    }
    pub fn width(mut self, w: u32) -> Self {
        self.width = w.max(1);
        self
    }
}

/// One panel (a set of axes).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Fixed axis ranges; `None` = fitted to the data with a 5 % margin on y.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
}

impl Panel {
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Panel::default()
        }
    }
    /// Add a solid line with an automatic colour.
    pub fn line(mut self, name: &str, x: &[f64], y: &[f64]) -> Self {
        self.series.push(Series::new(name, x, y));
        self
    }
    /// Add a dashed line with an automatic colour.
    pub fn dashed(mut self, name: &str, x: &[f64], y: &[f64]) -> Self {
        self.series.push(Series::new(name, x, y).dashed(true));
        self
    }
    /// Add a fully specified series.
    pub fn series(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }
    pub fn x_range(mut self, lo: f64, hi: f64) -> Self {
        self.x_range = Some((lo, hi));
        self
    }
    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }
}

/// A figure: panels stacked vertically, sharing the image width equally in height.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub width: u32,
    pub height: u32,
    pub title: Option<String>,
    pub panels: Vec<Panel>,
}

static FONT: OnceLock<Result<(), PlotError>> = OnceLock::new();

/// Load DejaVu Sans from [`FONT_PATH`] and register it as `sans-serif` (once per
/// process).
pub fn ensure_font() -> Result<(), PlotError> {
    let r = FONT.get_or_init(|| {
        let err = |reason: String| PlotError::Font {
            path: FONT_PATH.into(),
            reason,
        };
        let bytes = std::fs::read(FONT_PATH).map_err(|e| err(e.to_string()))?;
        // plotters keeps a `&'static` reference to the font: leak it once per process.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| err("not a valid TrueType font".into()))?;
        Ok(())
    });
    match r {
        Ok(()) => Ok(()),
        Err(PlotError::Font { path, reason }) => Err(PlotError::Font {
            path: path.clone(),
            reason: reason.clone(),
        }),
        Err(e) => Err(PlotError::Font {
            path: FONT_PATH.into(),
            reason: e.to_string(),
        }),
    }
}

/// Indices kept by min/max decimation of `y` into `buckets` equal runs of samples:
/// each run keeps its first, minimum, maximum and last sample (in order), so spikes and
/// the envelope survive. All indices are returned when `y.len() ≤ 4·buckets`.
///
/// Public so that callers holding very long traces can decimate before building a
/// [`Series`] (which copies its data).
pub fn min_max_indices(y: &[f64], buckets: usize) -> Vec<usize> {
    let n = y.len();
    if n <= 4 * buckets || buckets == 0 {
        return (0..n).collect();
    }
    let mut out = Vec::with_capacity(4 * buckets + 4);
    for b in 0..buckets {
        let (s, e) = (
            b * n / buckets,
            ((b + 1) * n / buckets).max(b * n / buckets + 1),
        );
        let seg = s..e.min(n);
        let (mut imin, mut imax) = (seg.start, seg.start);
        for k in seg.clone() {
            if y[k] < y[imin] {
                imin = k;
            }
            if y[k] > y[imax] {
                imax = k;
            }
        }
        let mut idx = [seg.start, imin, imax, seg.end - 1];
        idx.sort_unstable();
        for (j, &k) in idx.iter().enumerate() {
            if j == 0 || idx[j - 1] != k {
                out.push(k);
            }
        }
    }
    out
}

/// Min/max decimation of (x, y) to about `4·buckets` points (x assumed increasing).
fn decimate(x: &[f64], y: &[f64], buckets: usize) -> Vec<(f64, f64)> {
    min_max_indices(y, buckets)
        .into_iter()
        .map(|k| (x[k], y[k]))
        .collect()
}

fn finite_range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = vals
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    (lo <= hi).then_some((lo, hi))
}

fn widen((lo, hi): (f64, f64), margin: f64) -> (f64, f64) {
    let span = hi - lo;
    if span <= 0.0 || !span.is_finite() {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.05 };
        (lo - d, hi + d)
    } else {
        (lo - margin * span, hi + margin * span)
    }
}

impl Figure {
    /// A figure of `width × height` pixels.
    pub fn new(width: u32, height: u32) -> Self {
        Figure {
            width: width.max(200),
            height: height.max(150),
            title: None,
            panels: Vec::new(),
        }
    }
    pub fn with_title(mut self, title: &str) -> Self {
        self.title = Some(title.into());
        self
    }
    /// Append a panel below the existing ones.
    pub fn push(&mut self, panel: Panel) -> &mut Self {
        self.panels.push(panel);
        self
    }

    fn check(&self) -> Result<(), PlotError> {
        check_size(self.width, self.height)?;
        if self.panels.is_empty() {
            return Err(PlotError::Empty);
        }
        for p in &self.panels {
            for s in &p.series {
                if s.x.len() != s.y.len() {
                    return Err(PlotError::Length {
                        panel: p.title.clone(),
                        series: s.name.clone(),
                        x: s.x.len(),
                        y: s.y.len(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Render to a PNG file. The image is written to a temporary file next to `path`
    /// and renamed, so a failure never leaves a partial PNG behind.
    pub fn save_png(&self, path: &Path) -> Result<(), PlotError> {
        self.check()?;
        ensure_font()?;
        let shown = path.display().to_string();
        let io = |e: twolink_files::FileError| PlotError::Io {
            path: shown.clone(),
            source: e.into_reason(),
        };
        // The output rule of `twolink_files`; plotters writes the PNG by path, so it
        // draws into the rule's temporary file (a `.png` name: the encoder goes by it).
        let out = twolink_files::OutputFile::create_with_suffix(path, ".png").map_err(io)?;
        self.draw(out.temporary_path())
            .map_err(|message| PlotError::Draw {
                path: shown.clone(),
                message,
            })?;
        out.commit().map_err(io)
    }

    /// Render into an RGB buffer (`width × height × 3` bytes, row-major), e.g. to embed
    /// the image elsewhere or to test what was drawn.
    pub fn render_rgb(&self) -> Result<Vec<u8>, PlotError> {
        self.check()?;
        ensure_font()?;
        let mut buf = vec![0u8; self.width as usize * self.height as usize * 3];
        {
            let root =
                BitMapBackend::with_buffer(&mut buf, (self.width, self.height)).into_drawing_area();
            self.draw_on(root).map_err(|message| PlotError::Draw {
                path: "<memory>".into(),
                message,
            })?;
        }
        Ok(buf)
    }

    fn draw(&self, file: &Path) -> Result<(), String> {
        let root = BitMapBackend::new(file, (self.width, self.height)).into_drawing_area();
        self.draw_on(root)
    }

    fn draw_on(
        &self,
        root: DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let body = match &self.title {
            Some(t) => {
                let (top, rest) = root.split_vertically(36);
                top.titled(t, ("sans-serif", 22))
                    .map_err(|e| e.to_string())?;
                rest
            }
            None => root.clone(),
        };
        let areas = body.split_evenly((self.panels.len(), 1));
        for (panel, area) in self.panels.iter().zip(areas.iter()) {
            draw_panel(panel, area, self.width)?;
        }
        root.present().map_err(|e| e.to_string())?;
        Ok(())
    }
}

fn draw_panel(
    panel: &Panel,
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    width: u32,
) -> Result<(), String> {
    let buckets = (width as usize).saturating_sub(120).max(50);
    let data: Vec<Vec<(f64, f64)>> = panel
        .series
        .iter()
        .map(|s| decimate(&s.x, &s.y, buckets))
        .collect();
    let xr = panel
        .x_range
        .or_else(|| finite_range(data.iter().flatten().map(|p| p.0)))
        .map(|r| widen(r, 0.0))
        .unwrap_or((0.0, 1.0));
    let yr = panel
        .y_range
        .or_else(|| finite_range(data.iter().flatten().map(|p| p.1)).map(|r| widen(r, 0.05)))
        .unwrap_or((0.0, 1.0));
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 18))
        .margin(8)
        .margin_right(28)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| e.to_string())?;
    let mut auto = 0usize;
    for (s, pts) in panel.series.iter().zip(data) {
        let (r, g, b) = s.color.unwrap_or_else(|| {
            let c = PALETTE[auto % PALETTE.len()];
            auto += 1;
            c
        });
        // plotters draws lines wider than 1 px as mitred polygons; on a dense zig-zag
        // (a decimated long trace) the mitres shoot far outside the axes, so dense
        // series are drawn 1 px wide.
        let width = if pts.len() > buckets { 1 } else { s.width };
        let style = RGBColor(r, g, b).stroke_width(width);
        let legend_style = style;
        let dashed = s.dashed;
        let anno = if dashed {
            chart
                .draw_series(DashedLineSeries::new(pts, 8, 5, style))
                .map_err(|e| e.to_string())?
        } else {
            chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(|e| e.to_string())?
        };
        anno.label(s.name.as_str()).legend(move |(x, y)| {
            if dashed {
                PathElement::new(vec![(x, y), (x + 8, y)], legend_style)
            } else {
                PathElement::new(vec![(x, y), (x + 20, y)], legend_style)
            }
        });
    }
    if !panel.series.is_empty() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_extremes_and_ends() {
        let x: Vec<f64> = (0..100_000).map(|k| k as f64).collect();
        let mut y: Vec<f64> = x.iter().map(|t| (t * 0.001).sin()).collect();
        y[54_321] = 7.0; // a spike must survive
        let d = decimate(&x, &y, 500);
        assert!(d.len() <= 2000 && d.len() >= 1000, "{}", d.len());
        assert_eq!(d.first().copied(), Some((0.0, y[0])));
        assert_eq!(d.last().copied(), Some((99_999.0, y[99_999])));
        assert!(d.iter().any(|p| p.1 == 7.0));
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn dense_series_stay_inside_the_axes() {
        // 200 000 samples of white noise in [−0.5, 0.5]: decimated to a dense zig-zag.
        // No pixel of the series colour may appear in the bottom 25 rows (below the x
        // axis: tick labels only): wide mitred joins would spike down to the edge.
        let n = 200_000;
        let mut rng = twolink_testkit::Rng::new(1);
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.01).collect();
        let y: Vec<f64> = (0..n).map(|_| rng.uniform(-0.5, 0.5)).collect();
        let (w, h) = (800usize, 300usize);
        let mut fig = Figure::new(w as u32, h as u32);
        fig.push(
            Panel::new("noise", "t", "y")
                .series(Series::new("m", &t, &y).color((0, 114, 178)).width(3)),
        );
        let rgb = fig.render_rgb().unwrap();
        let is_series = |r: usize, c: usize| {
            let p = &rgb[(r * w + c) * 3..(r * w + c) * 3 + 3];
            p == [0, 114, 178]
        };
        let inside = (0..h).flat_map(|r| (0..w).map(move |c| (r, c)));
        assert!(inside.filter(|&(r, c)| is_series(r, c)).count() > 10_000);
        let below = (h - 25..h).flat_map(|r| (0..w).map(move |c| (r, c)));
        assert_eq!(below.filter(|&(r, c)| is_series(r, c)).count(), 0);
    }

    #[test]
    fn renders_png_and_rejects_bad_series() {
        let dir = std::env::temp_dir().join(format!("twolink-plot-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("two_panels.png");
        let t: Vec<f64> = (0..500).map(|k| k as f64 * 0.01).collect();
        let s: Vec<f64> = t.iter().map(|t| t.sin()).collect();
        let c: Vec<f64> = t.iter().map(|t| t.cos()).collect();
        let mut fig = Figure::new(640, 480).with_title("test");
        fig.push(
            Panel::new("a", "t (s)", "v")
                .line("sin", &t, &s)
                .dashed("cos", &t, &c),
        );
        fig.push(Panel::new("b", "t (s)", "v").line("const", &t, &vec![1.0; t.len()]));
        fig.save_png(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        // Width and height from the IHDR chunk.
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        assert_eq!((w, h), (640, 480));

        let mut bad = Figure::new(640, 480);
        bad.push(Panel::new("p", "x", "y").line("s", &[0.0, 1.0], &[0.0]));
        let bad_path = dir.join("bad.png");
        let err = bad.save_png(&bad_path).unwrap_err();
        assert!(matches!(err, PlotError::Length { x: 2, y: 1, .. }), "{err}");
        assert!(!bad_path.exists());
        assert!(matches!(
            Figure::new(10, 10).save_png(&bad_path),
            Err(PlotError::Empty)
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
