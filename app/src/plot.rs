//! The paper's figures from a [`RunTrace`], each as PNG and SVG.
//!
//! - [`fig3`] (experiment 1): `fig3_cartesian` (path in the plane with the
//!   camera's field of view and the robot region f = 0 mapped to the plane),
//!   `fig3_image` (path in image space with the f = 0 and f_h = 0 contours and
//!   the desired circle), `fig3_errors` (x - x_d over time, region entry marked).
//! - [`fig4`] (experiment 2): `fig4_cartesian` (path, the 0.1 m circle around
//!   r_d, the target) and `fig4_errors` (position errors over time).
//!
//! Text in the PNGs is drawn with DejaVu Sans, shipped in `app/assets/`
//! and compiled in, so the plots need no system fonts. The region contours are
//! drawn for x_d at the time the end effector changed region (or at the end of
//! the run when it never did): x_d moves, so f = 0 moves with it.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use srx_arm::model::Vec2;

use crate::trace::RunTrace;

/// Pixel size of the PNGs (and the SVG canvas).
const SIZE: (u32, u32) = (1000, 800);
const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

const PATH_COLOR: RGBColor = RGBColor(31, 119, 180);
const DESIRED_COLOR: RGBColor = RGBColor(44, 160, 44);
const REGION_COLOR: RGBColor = RGBColor(214, 39, 40);
const FH_COLOR: RGBColor = RGBColor(255, 127, 14);
const FOV_COLOR: RGBColor = RGBColor(110, 110, 110);
const E2_COLOR: RGBColor = RGBColor(148, 103, 189);

/// Errors of plotting: each names the file.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The trace holds no samples.
    #[error("nothing to plot: the trace has no samples (was the recorder's trace enabled?)")]
    Empty,
    /// The output directory could not be created.
    #[error("{}: cannot create the plot directory: {source}", path.display())]
    Dir {
        /// The output directory.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Writing a file failed.
    #[error("{}: {source}", path.display())]
    Write {
        /// The file being written.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Encoding the PNG failed.
    #[error("{}: PNG encoding failed: {source}", path.display())]
    Png {
        /// The PNG file being written.
        path: PathBuf,
        /// What the PNG encoder said.
        source: png::EncodingError,
    },
    /// Drawing failed (a plotting backend error).
    #[error("{}: drawing failed: {reason}", path.display())]
    Draw {
        /// The figure file being drawn.
        path: PathBuf,
        /// What the plotting backend said.
        reason: String,
    },
    /// The shipped font could not be loaded.
    #[error("the plot font (app/assets/DejaVuSans.ttf) is not a valid font")]
    Font,
}

/// Writes `fig3_cartesian`, `fig3_image` and `fig3_errors` (`.png` and `.svg`) into `dir`.
pub fn fig3(trace: &RunTrace, dir: &Path) -> Result<(), PlotError> {
    prepare(trace, dir)?;
    render(Panel::P3A, trace, dir)?;
    render(Panel::P3B, trace, dir)?;
    render(Panel::P3C, trace, dir)
}

/// Writes `theta_hat` (`.png` and `.svg`) into `dir`: theta_hat(t) against
/// the plant's true theta (which steps where a payload is picked up).
pub fn theta(trace: &RunTrace, dir: &Path) -> Result<(), PlotError> {
    prepare(trace, dir)?;
    render(Panel::Theta, trace, dir)
}

/// Writes `fig4_cartesian` and `fig4_errors` (`.png` and `.svg`) into `dir`.
pub fn fig4(trace: &RunTrace, dir: &Path) -> Result<(), PlotError> {
    prepare(trace, dir)?;
    render(Panel::P4A, trace, dir)?;
    render(Panel::P4B, trace, dir)
}

#[derive(Clone, Copy, Debug)]
enum Panel {
    // Panels by the paper's letters: 3(a) Cartesian, 3(b) image, 3(c) errors, 4(a), 4(b).
    P3A,
    P3B,
    P3C,
    P4A,
    P4B,
    Theta,
}

impl Panel {
    fn stem(self) -> &'static str {
        match self {
            Panel::P3A => "fig3_cartesian",
            Panel::P3B => "fig3_image",
            Panel::P3C => "fig3_errors",
            Panel::P4A => "fig4_cartesian",
            Panel::P4B => "fig4_errors",
            Panel::Theta => "theta_hat",
        }
    }
}

fn prepare(trace: &RunTrace, dir: &Path) -> Result<(), PlotError> {
    if trace.is_empty() {
        return Err(PlotError::Empty);
    }
    register_font()?;
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Dir {
        path: dir.to_owned(),
        source,
    })
}

fn register_font() -> Result<(), PlotError> {
    static ONCE: Once = Once::new();
    let mut ok = true;
    ONCE.call_once(|| {
        ok = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok();
    });
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

fn render(panel: Panel, trace: &RunTrace, dir: &Path) -> Result<(), PlotError> {
    let svg_path = dir.join(format!("{}.svg", panel.stem()));
    let mut svg = String::new();
    draw_into(
        panel,
        trace,
        &SVGBackend::with_string(&mut svg, SIZE).into_drawing_area(),
        &svg_path,
    )?;
    std::fs::write(&svg_path, svg).map_err(|source| PlotError::Write { path: svg_path, source })?;

    let png_path = dir.join(format!("{}.png", panel.stem()));
    let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    draw_into(
        panel,
        trace,
        &BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area(),
        &png_path,
    )?;
    let png = encode_png(&rgb, SIZE).map_err(|source| PlotError::Png {
        path: png_path.clone(),
        source,
    })?;
    std::fs::write(&png_path, png).map_err(|source| PlotError::Write { path: png_path, source })
}

/// Draws `panel` on `root` and presents it; an error names `path`, the file
/// the drawing is for.
fn draw_into<DB: DrawingBackend>(
    panel: Panel,
    trace: &RunTrace,
    root: &DrawingArea<DB, Shift>,
    path: &Path,
) -> Result<(), PlotError> {
    let failed = |reason: String| PlotError::Draw {
        path: path.to_owned(),
        reason,
    };
    draw(panel, trace, root).map_err(failed)?;
    root.present().map_err(|e| failed(e.to_string()))
}

fn encode_png(rgb: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

/// A drawing step's result. Its error is the backend's message as text: the
/// figures are drawn on two backends (SVG, bitmap) with error types of their
/// own, and [`PlotError::Draw`] gives it the file it was drawing.
type DrawResult = Result<(), String>;

/// The backend's error as [`DrawResult`]'s text.
fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn draw<DB: DrawingBackend>(panel: Panel, trace: &RunTrace, root: &DrawingArea<DB, Shift>) -> DrawResult {
    root.fill(&WHITE).map_err(err)?;
    match panel {
        Panel::P3A => fig3_cartesian(trace, root),
        Panel::P3B => fig3_image(trace, root),
        Panel::P3C => errors_over_time(
            trace,
            root,
            "Fig. 3(c)  Tracking errors x - x_d",
            "tracking error [V]",
            "entered robot region",
            ["x_I1 - x_d1", "x_I2 - x_d2"],
        ),
        Panel::P4A => fig4_cartesian(trace, root),
        Panel::P4B => errors_over_time(
            trace,
            root,
            "Fig. 4(b)  Position errors r - r_d",
            "position error [m]",
            "entered human region",
            ["r1 - r_d1", "r2 - r_d2"],
        ),
        Panel::Theta => theta_over_time(trace, root),
    }
}

/// theta_hat_i(t), solid, and the true theta_i(t), dashed, in one colour each.
fn theta_over_time<DB: DrawingBackend>(trace: &RunTrace, root: &DrawingArea<DB, Shift>) -> DrawResult {
    let t_end = trace.t.last().copied().unwrap_or(1.0).max(1e-3);
    let truth = |i: usize| -> Vec<(f64, f64)> {
        let Some(th) = trace.setup.theta_true else {
            return Vec::new();
        };
        match trace.setup.payload {
            Some((at, after)) if at < t_end => {
                vec![(0.0, th[i]), (at, th[i]), (at, after[i]), (t_end, after[i])]
            }
            _ => vec![(0.0, th[i]), (t_end, th[i])],
        }
    };
    let hat = |i: usize| -> Vec<(f64, f64)> { trace.t.iter().zip(&trace.theta_hat).map(|(&t, h)| (t, h[i])).collect() };
    let series: Vec<[Vec<(f64, f64)>; 2]> = (0..3).map(|i| [hat(i), truth(i)]).collect();
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    for [h, tr] in &series {
        for p in h.iter().chain(tr) {
            if p.1.is_finite() {
                lo = lo.min(p.1);
                hi = hi.max(p.1);
            }
        }
    }
    if lo > hi {
        (lo, hi) = (0.0, 1.0);
    }
    let pad = 0.08 * (hi - lo).max(1e-6);
    let (y0, y1) = (lo - pad, hi + pad);
    let (area, _) = titled(root, "Parameter estimate theta_hat(t) and the plant's true theta")?;
    let mut c = chart(&area, (0.0, t_end), (y0, y1), "t [s]", "theta [kg m^2]")?;
    let sets: Vec<&[(f64, f64)]> = series
        .iter()
        .flat_map(|[h, tr]| [h.as_slice(), tr.as_slice()])
        .collect();
    let corner = quiet_corner(&sets, (0.0, t_end), (y0, y1));
    let colors = [PATH_COLOR, E2_COLOR, DESIRED_COLOR];
    for (i, [h, tr]) in series.into_iter().enumerate() {
        line(
            &mut c,
            h,
            colors[i].stroke_width(2),
            Some(&format!("theta_hat_{}", i + 1)),
        )?;
        if !tr.is_empty() {
            dashed(
                &mut c,
                tr,
                colors[i].mix(0.7).stroke_width(2),
                Some(&format!("true theta_{}", i + 1)),
            )?;
        }
    }
    if let Some((at, _)) = trace.setup.payload.filter(|(at, _)| *at < t_end) {
        dashed(
            &mut c,
            vec![(at, y0), (at, y1)],
            REGION_COLOR.stroke_width(1),
            Some(&format!("payload picked up (t = {at:.1} s)")),
        )?;
    }
    legend(&mut c, corner)
}

// ---- geometry -------------------------------------------------------------

/// The sample the region contours are drawn for: the region entry, else the last.
fn contour_index(trace: &RunTrace) -> usize {
    trace.region_entry().unwrap_or(trace.len() - 1)
}

/// The closed curve sum ((x_i - x_di) / (x_bi - x_di))^n = 1 with the bound
/// x_bi on the side of x_d the point is on (the region of (25)).
fn region_contour(x_d: [f64; 2], bounds: [[f64; 2]; 2], order: u32) -> Vec<(f64, f64)> {
    let p = 2.0 / f64::from(order.max(2));
    (0..=720)
        .map(|k| {
            let th = 2.0 * PI * f64::from(k) / 720.0;
            let (s, c) = th.sin_cos();
            let a = if c >= 0.0 {
                bounds[0][1] - x_d[0]
            } else {
                x_d[0] - bounds[0][0]
            };
            let b = if s >= 0.0 {
                bounds[1][1] - x_d[1]
            } else {
                x_d[1] - bounds[1][0]
            };
            (
                x_d[0] + a * c.signum() * c.abs().powf(p),
                x_d[1] + b * s.signum() * s.abs().powf(p),
            )
        })
        .collect()
}

fn circle(centre: [f64; 2], radius: f64) -> Vec<(f64, f64)> {
    (0..=360)
        .map(|k| {
            let th = 2.0 * PI * f64::from(k) / 360.0;
            (centre[0] + radius * th.cos(), centre[1] + radius * th.sin())
        })
        .collect()
}

fn fov_box(bounds: [[f64; 2]; 2]) -> Vec<(f64, f64)> {
    let [[x0, x1], [y0, y1]] = bounds;
    let mut pts = Vec::new();
    for (a, b) in [
        ((x0, y0), (x1, y0)),
        ((x1, y0), (x1, y1)),
        ((x1, y1), (x0, y1)),
        ((x0, y1), (x0, y0)),
    ] {
        for k in 0..=50 {
            let u = f64::from(k) / 50.0;
            pts.push((a.0 + (b.0 - a.0) * u, a.1 + (b.1 - a.1) * u));
        }
    }
    pts
}

/// Runs of consecutive `Some` points (a gap breaks the line).
fn runs(points: impl Iterator<Item = Option<(f64, f64)>>) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur = Vec::new();
    for p in points {
        match p {
            Some(p) if p.0.is_finite() && p.1.is_finite() => cur.push(p),
            _ => {
                if cur.len() > 1 {
                    out.push(std::mem::take(&mut cur));
                } else {
                    cur.clear();
                }
            }
        }
    }
    if cur.len() > 1 {
        out.push(cur);
    }
    out
}

/// Bounds of all points, padded by 8 %, widened so one unit is as long on
/// both axes in an area of `w` x `h` pixels.
fn equal_aspect(sets: &[&[(f64, f64)]], w: u32, h: u32) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in sets.iter().flat_map(|s| s.iter()) {
        if p.0.is_finite() && p.1.is_finite() {
            x0 = x0.min(p.0);
            x1 = x1.max(p.0);
            y0 = y0.min(p.1);
            y1 = y1.max(p.1);
        }
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    let pad = 0.08 * (x1 - x0).max(y1 - y0).max(1e-6);
    let (mut x0, mut x1, mut y0, mut y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    let (sx, sy) = ((x1 - x0) / f64::from(w.max(1)), (y1 - y0) / f64::from(h.max(1)));
    if sx > sy {
        let grow = (sx * f64::from(h) - (y1 - y0)) / 2.0;
        y0 -= grow;
        y1 += grow;
    } else {
        let grow = (sy * f64::from(w) - (x1 - x0)) / 2.0;
        x0 -= grow;
        x1 += grow;
    }
    ((x0, x1), (y0, y1))
}

// ---- drawing helpers ------------------------------------------------------

const MARGIN: u32 = 20;
const X_LABEL_AREA: u32 = 60;
const Y_LABEL_AREA: u32 = 90;

fn title_font() -> TextStyle<'static> {
    (FONT, 28).into_font().color(&BLACK)
}

/// An area below a title and the pixel size of the plotting area inside it.
type Titled<DB> = (DrawingArea<DB, Shift>, (u32, u32));

/// Area below the title, and the plotting area's pixel size inside it.
fn titled<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, title: &str) -> Result<Titled<DB>, String> {
    let area = root.titled(title, title_font()).map_err(err)?;
    let (w, h) = area.dim_in_pixel();
    let pw = w.saturating_sub(2 * MARGIN + Y_LABEL_AREA);
    let ph = h.saturating_sub(2 * MARGIN + X_LABEL_AREA);
    Ok((area, (pw, ph)))
}

type Chart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: (f64, f64),
    y: (f64, f64),
    x_desc: &str,
    y_desc: &str,
) -> Result<Chart<'a, DB>, String> {
    let mut c = ChartBuilder::on(area)
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(err)?;
    let (dx, dy) = (decimals(x.1 - x.0), decimals(y.1 - y.0));
    let fx = move |v: &f64| tick(*v, dx);
    let fy = move |v: &f64| tick(*v, dy);
    c.configure_mesh()
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style((FONT, 22))
        .label_style((FONT, 17))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .x_labels(8)
        .y_labels(8)
        .draw()
        .map_err(err)?;
    Ok(c)
}

/// Decimals that tell ticks about an eighth of `range` apart.
fn decimals(range: f64) -> usize {
    let step = (range / 8.0).abs().max(1e-9);
    (-step.log10()).ceil().clamp(0.0, 6.0) as usize
}

/// A tick label, never "-0".
fn tick(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_owned()
    } else {
        s
    }
}

/// Drops points closer than 1.5 px to the last kept one (thick lines drawn
/// from many tiny segments look ragged); keeps the first and the last.
fn thin<DB: DrawingBackend>(c: &Chart<'_, DB>, pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(pts.len().min(4096));
    let mut last_px: Option<(i32, i32)> = None;
    let n = pts.len();
    for (k, p) in pts.into_iter().enumerate() {
        let px = c.backend_coord(&p);
        let far = match last_px {
            None => true,
            Some(l) => {
                let (dx, dy) = (f64::from(px.0 - l.0), f64::from(px.1 - l.1));
                dx * dx + dy * dy >= 2.25
            }
        };
        if far || k + 1 == n {
            out.push(p);
            last_px = Some(px);
        }
    }
    out
}

/// The corner of the plot with the fewest points in it, for the legend.
fn quiet_corner(sets: &[&[(f64, f64)]], x: (f64, f64), y: (f64, f64)) -> SeriesLabelPosition {
    let (w, h) = (x.1 - x.0, y.1 - y.0);
    let corners = [
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::LowerLeft, false, false),
        (SeriesLabelPosition::LowerRight, true, false),
    ];
    let count = |right: bool, upper: bool| {
        sets.iter()
            .flat_map(|s| s.iter())
            .filter(|p| {
                let in_x = if right {
                    p.0 > x.1 - 0.5 * w
                } else {
                    p.0 < x.0 + 0.5 * w
                };
                let in_y = if upper {
                    p.1 > y.1 - 0.4 * h
                } else {
                    p.1 < y.0 + 0.4 * h
                };
                in_x && in_y
            })
            .count()
    };
    corners
        .into_iter()
        .min_by_key(|&(_, r, u)| count(r, u))
        .map(|(pos, _, _)| pos)
        .unwrap_or(SeriesLabelPosition::UpperRight)
}

fn line<'a, DB: DrawingBackend + 'a>(
    c: &mut Chart<'a, DB>,
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
    label: Option<&str>,
) -> DrawResult {
    let pts = thin(c, pts);
    let s = c.draw_series(LineSeries::new(pts, style)).map_err(err)?;
    if let Some(l) = label {
        s.label(l)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
    }
    Ok(())
}

fn dashed<'a, DB: DrawingBackend + 'a>(
    c: &mut Chart<'a, DB>,
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
    label: Option<&str>,
) -> DrawResult {
    let pts = thin(c, pts);
    let s = c.draw_series(DashedLineSeries::new(pts, 10, 6, style)).map_err(err)?;
    if let Some(l) = label {
        s.label(l).legend(move |(x, y)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (9, 0)], style)
                + PathElement::new(vec![(14, 0), (24, 0)], style)
        });
    }
    Ok(())
}

fn marker<'a, DB: DrawingBackend + 'a>(
    c: &mut Chart<'a, DB>,
    p: (f64, f64),
    color: RGBColor,
    filled: bool,
    label: &str,
    cross: bool,
) -> DrawResult {
    let style = if filled { color.filled() } else { color.stroke_width(3) };
    if cross {
        c.draw_series(std::iter::once(Cross::new(p, 9, color.stroke_width(3))))
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| Cross::new((x + 12, y), 7, color.stroke_width(3)));
    } else {
        c.draw_series(std::iter::once(Circle::new(p, 7, style)))
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 12, y), 6, style));
    }
    Ok(())
}

fn legend<'a, DB: DrawingBackend + 'a>(c: &mut Chart<'a, DB>, pos: SeriesLabelPosition) -> DrawResult {
    c.configure_series_labels()
        .position(pos)
        .margin(12)
        .label_font((FONT, 18))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.6))
        .draw()
        .map_err(err)
}

/// The end-effector path r(t) of a Cartesian figure with its start, its
/// region entry (marked `entry`) and its end.
fn end_effector_path<'a, DB: DrawingBackend + 'a>(
    c: &mut Chart<'a, DB>,
    trace: &RunTrace,
    path: &[(f64, f64)],
    entry: &str,
) -> DrawResult {
    line(
        c,
        path.to_vec(),
        PATH_COLOR.stroke_width(3),
        Some("end-effector path r(t)"),
    )?;
    marker(c, path[0], PATH_COLOR, false, "start", false)?;
    if let Some(e) = trace.region_entry() {
        marker(c, path[e], REGION_COLOR, true, entry, false)?;
    }
    marker(c, path[path.len() - 1], PATH_COLOR, true, "end", false)
}

fn xy(p: &[f64; 2]) -> (f64, f64) {
    (p[0], p[1])
}

// ---- the figures ----------------------------------------------------------

fn fig3_cartesian<DB: DrawingBackend>(trace: &RunTrace, root: &DrawingArea<DB, Shift>) -> DrawResult {
    let setup = &trace.setup;
    let cam = setup.camera;
    let to_plane = |p: (f64, f64)| {
        let r = cam.to_plane(&Vec2::new(p.0, p.1));
        (r[0], r[1])
    };
    let i = contour_index(trace);
    let path: Vec<(f64, f64)> = trace.r.iter().map(xy).collect();
    let fov: Vec<(f64, f64)> = fov_box(setup.bounds).into_iter().map(to_plane).collect();
    let region: Vec<(f64, f64)> = region_contour(trace.x_d[i], setup.bounds, setup.order_f)
        .into_iter()
        .map(to_plane)
        .collect();
    let desired: Vec<(f64, f64)> = trace.x_d.iter().map(|p| to_plane(xy(p))).collect();

    let (area, (pw, ph)) = titled(root, "Fig. 3(a)  Path of the end effector in Cartesian space")?;
    let sets: [&[(f64, f64)]; 4] = [&path, &fov, &region, &desired];
    let (xr, yr) = equal_aspect(&sets, pw, ph);
    let corner = quiet_corner(&sets, xr, yr);
    let mut c = chart(&area, xr, yr, "r1 [m]", "r2 [m]")?;
    dashed(&mut c, fov, FOV_COLOR.stroke_width(2), Some("camera field of view"))?;
    line(
        &mut c,
        region,
        REGION_COLOR.stroke_width(2),
        Some(&format!("robot region f = 0 (x_d at t = {:.1} s)", trace.t[i])),
    )?;
    dashed(&mut c, desired, DESIRED_COLOR.stroke_width(2), Some("desired x_d(t)"))?;
    end_effector_path(&mut c, trace, &path, "robot region entry")?;
    legend(&mut c, corner)
}

fn fig3_image<DB: DrawingBackend>(trace: &RunTrace, root: &DrawingArea<DB, Shift>) -> DrawResult {
    let setup = &trace.setup;
    let cam = setup.camera;
    let i = contour_index(trace);
    let measured = runs(trace.x.iter().zip(&trace.x_valid).map(|(p, &ok)| ok.then(|| xy(p))));
    // Where the PSD saw nothing, the image point of r(q) shows where the arm was.
    let unseen = runs(trace.r.iter().zip(&trace.x_valid).map(|(r, &ok)| {
        (!ok).then(|| {
            let x = cam.image(&Vec2::new(r[0], r[1]));
            (x[0], x[1])
        })
    }));
    let fov = fov_box(setup.bounds);
    let f0 = region_contour(trace.x_d[i], setup.bounds, setup.order_f);
    let fh0 = region_contour(trace.x_d[i], setup.bounds, setup.order_h);
    let desired: Vec<(f64, f64)> = trace.x_d.iter().map(xy).collect();

    let (area, (pw, ph)) = titled(root, "Fig. 3(b)  Path of the end effector in image space")?;
    let mut sets: Vec<&[(f64, f64)]> = vec![&fov, &f0, &desired];
    sets.extend(measured.iter().map(Vec::as_slice));
    sets.extend(unseen.iter().map(Vec::as_slice));
    let (xr, yr) = equal_aspect(&sets, pw, ph);
    let corner = quiet_corner(&sets, xr, yr);
    let mut c = chart(&area, xr, yr, "x_I1 [V]", "x_I2 [V]")?;
    dashed(
        &mut c,
        fov,
        FOV_COLOR.stroke_width(2),
        Some(&format!(
            "field of view x_b ([{}, {}] V, [{}, {}] V)",
            setup.bounds[0][0], setup.bounds[0][1], setup.bounds[1][0], setup.bounds[1][1]
        )),
    )?;
    line(
        &mut c,
        fh0,
        FH_COLOR.stroke_width(2),
        Some(&format!("f_h = 0 (order {}, t = {:.1} s)", setup.order_h, trace.t[i])),
    )?;
    line(
        &mut c,
        f0,
        REGION_COLOR.stroke_width(2),
        Some(&format!("f = 0 (order {}, t = {:.1} s)", setup.order_f, trace.t[i])),
    )?;
    dashed(
        &mut c,
        desired,
        DESIRED_COLOR.stroke_width(2),
        Some("desired circle x_d(t)"),
    )?;
    for (k, run) in unseen.into_iter().enumerate() {
        let label = (k == 0).then_some("outside the view (image of r(q))");
        dashed(&mut c, run, PATH_COLOR.mix(0.5).stroke_width(2), label)?;
    }
    for (k, run) in measured.iter().enumerate() {
        let label = (k == 0).then_some("measured path x(t)");
        line(&mut c, run.clone(), PATH_COLOR.stroke_width(3), label)?;
    }
    if let Some(e) = trace.region_entry() {
        marker(&mut c, xy(&trace.x[e]), REGION_COLOR, true, "robot region entry", false)?;
    }
    if let Some(last) = measured.last().and_then(|r| r.last()) {
        marker(&mut c, *last, PATH_COLOR, true, "end", false)?;
    }
    legend(&mut c, corner)
}

fn fig4_cartesian<DB: DrawingBackend>(trace: &RunTrace, root: &DrawingArea<DB, Shift>) -> DrawResult {
    let setup = &trace.setup;
    let path: Vec<(f64, f64)> = trace.r.iter().map(xy).collect();
    let target = (setup.target[0], setup.target[1]);
    let region = circle(setup.target, setup.radius);
    let (area, (pw, ph)) = titled(root, "Fig. 4(a)  Path of the end effector in Cartesian space")?;
    let sets: [&[(f64, f64)]; 2] = [&path, &region];
    let (xr, yr) = equal_aspect(&sets, pw, ph);
    let corner = quiet_corner(&sets, xr, yr);
    let mut c = chart(&area, xr, yr, "r1 [m]", "r2 [m]")?;
    line(
        &mut c,
        region,
        REGION_COLOR.stroke_width(2),
        Some(&format!("human region f = 0 ({} m around r_d)", setup.radius)),
    )?;
    end_effector_path(&mut c, trace, &path, "human region entry")?;
    marker(
        &mut c,
        target,
        BLACK_RGB,
        false,
        &format!("r_d = ({}, {}) m, the robot's goal", setup.target[0], setup.target[1]),
        true,
    )?;
    if let Some(p) = setup.person_target {
        marker(
            &mut c,
            (p[0], p[1]),
            REGION_COLOR,
            false,
            &format!("person's target ({}, {}) m", p[0], p[1]),
            true,
        )?;
    }
    legend(&mut c, corner)
}

const BLACK_RGB: RGBColor = RGBColor(0, 0, 0);

/// Tracking (Fig. 3(c)) or position (Fig. 4(b)) errors x - x_d per axis,
/// with the stretches where x was not measured shaded.
fn errors_over_time<DB: DrawingBackend>(
    trace: &RunTrace,
    root: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    entry_label: &str,
    names: [&str; 2],
) -> DrawResult {
    let err_k = |k: usize| {
        runs(
            trace
                .t
                .iter()
                .zip(trace.x.iter().zip(&trace.x_d))
                .zip(&trace.x_valid)
                .map(|((&t, (x, xd)), &ok)| ok.then_some((t, x[k] - xd[k]))),
        )
    };
    let (e1, e2) = (err_k(0), err_k(1));
    let t_end = trace.t.last().copied().unwrap_or(1.0).max(1e-3);
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    for p in e1.iter().chain(&e2).flatten() {
        lo = lo.min(p.1);
        hi = hi.max(p.1);
    }
    if lo > hi {
        (lo, hi) = (-1.0, 1.0);
    }
    let pad = 0.08 * (hi - lo).max(1e-6);
    let (y0, y1) = (lo - pad, hi + pad);
    let (area, _) = titled(root, title)?;
    let mut c = chart(&area, (0.0, t_end), (y0, y1), "t [s]", y_desc)?;

    // Shade where x was not measured.
    let mut first = true;
    let mut k = 0;
    while k < trace.len() {
        if trace.x_valid[k] {
            k += 1;
            continue;
        }
        let start = trace.t[k];
        while k < trace.len() && !trace.x_valid[k] {
            k += 1;
        }
        let end = trace.t.get(k).copied().unwrap_or(t_end);
        let band = Rectangle::new([(start, y0), (end, y1)], RGBColor(225, 225, 225).filled());
        let s = c.draw_series(std::iter::once(band)).map_err(err)?;
        if first {
            s.label("x not measured (outside the view)")
                .legend(|(x, y)| Rectangle::new([(x, y - 6), (x + 24, y + 6)], RGBColor(225, 225, 225).filled()));
            first = false;
        }
    }
    line(
        &mut c,
        vec![(0.0, 0.0), (t_end, 0.0)],
        BLACK.mix(0.4).stroke_width(1),
        None,
    )?;
    let mut sets: Vec<&[(f64, f64)]> = Vec::new();
    sets.extend(e1.iter().map(Vec::as_slice));
    sets.extend(e2.iter().map(Vec::as_slice));
    let corner = quiet_corner(&sets, (0.0, t_end), (y0, y1));
    for (k, run) in e1.iter().enumerate() {
        line(
            &mut c,
            run.clone(),
            PATH_COLOR.stroke_width(2),
            (k == 0).then_some(names[0]),
        )?;
    }
    for (k, run) in e2.iter().enumerate() {
        line(
            &mut c,
            run.clone(),
            E2_COLOR.stroke_width(2),
            (k == 0).then_some(names[1]),
        )?;
    }
    if let Some(te) = trace.region_entry_time() {
        let label = format!("{entry_label} (t = {te:.2} s)");
        dashed(
            &mut c,
            vec![(te, y0), (te, y1)],
            REGION_COLOR.stroke_width(2),
            Some(&label),
        )?;
    }
    legend(&mut c, corner)
}

/// A success-rate map over two perturbation axes (the sweep's figure).
#[derive(Clone, Debug, PartialEq)]
pub struct Heatmap {
    /// The figure's title.
    pub title: String,
    /// The x axis's label.
    pub x_label: String,
    /// The y axis's label.
    pub y_label: String,
    /// Draw the x axis on a log scale (a factor).
    pub x_log: bool,
    /// Draw the y axis on a log scale.
    pub y_log: bool,
    /// The cells' edges along x (one more than the columns), increasing.
    pub x_edges: Vec<f64>,
    /// The cells' edges along y (one more than the rows), increasing.
    pub y_edges: Vec<f64>,
    /// `cells[row][column]`: (runs that passed, runs) in the cell.
    pub cells: Vec<Vec<(u32, u32)>>,
}

/// Writes `heatmap.png` and `heatmap.svg` into `dir`: each cell coloured by
/// its success rate (red 0 % to green 100 %, grey where no run fell),
/// labelled with passed/runs, and a colour bar. Returns the files.
pub fn heatmap(map: &Heatmap, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    if map.x_edges.len() < 2 || map.y_edges.len() < 2 {
        return Err(PlotError::Empty);
    }
    register_font()?;
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Dir {
        path: dir.to_owned(),
        source,
    })?;
    let failed = |path: &Path| {
        let path = path.to_owned();
        move |reason: String| PlotError::Draw { path, reason }
    };
    let svg_path = dir.join("heatmap.svg");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        draw_heatmap(map, &root).map_err(failed(&svg_path))?;
        root.present().map_err(|e| failed(&svg_path)(e.to_string()))?;
    }
    std::fs::write(&svg_path, svg).map_err(|source| PlotError::Write {
        path: svg_path.clone(),
        source,
    })?;
    let png_path = dir.join("heatmap.png");
    let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        draw_heatmap(map, &root).map_err(failed(&png_path))?;
        root.present().map_err(|e| failed(&png_path)(e.to_string()))?;
    }
    let png = encode_png(&rgb, SIZE).map_err(|source| PlotError::Png {
        path: png_path.clone(),
        source,
    })?;
    std::fs::write(&png_path, png).map_err(|source| PlotError::Write {
        path: png_path.clone(),
        source,
    })?;
    Ok(vec![png_path, svg_path])
}

/// The colour of success rate `f` (0..1): red through yellow to green.
fn rate_color(f: f64) -> RGBColor {
    let f = f.clamp(0.0, 1.0);
    let lerp = |a: u8, b: u8, t: f64| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    let (red, yellow, green) = ((215, 48, 39), (254, 224, 139), (26, 152, 80));
    let (a, b, t) = if f < 0.5 {
        (red, yellow, f * 2.0)
    } else {
        (yellow, green, f * 2.0 - 1.0)
    };
    RGBColor(lerp(a.0, b.0, t), lerp(a.1, b.1, t), lerp(a.2, b.2, t))
}

fn draw_heatmap<DB: DrawingBackend>(map: &Heatmap, root: &DrawingArea<DB, Shift>) -> DrawResult {
    root.fill(&WHITE).map_err(err)?;
    let (area, _) = titled(root, &map.title)?;
    let (plot_area, bar_area) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(150));
    // The chart's coordinates are cell indices (cell i spans i..i+1), so the
    // ticks fall on the cells' edges and are labelled with the edges'
    // values; between edges a label is interpolated (geometrically on a
    // factor's axis, where the cells are even on a log scale).
    let (nx, ny) = (map.x_edges.len() - 1, map.y_edges.len() - 1);
    let mut c = ChartBuilder::on(&plot_area)
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)
        .map_err(err)?;
    let at = |edges: &[f64], log: bool, v: f64| -> f64 {
        let i = (v.floor().max(0.0) as usize).min(edges.len() - 2);
        let f = v - i as f64;
        let (a, b) = (edges[i], edges[i + 1]);
        if log && a > 0.0 && b > 0.0 {
            (a.ln() + f * (b.ln() - a.ln())).exp()
        } else {
            a + f * (b - a)
        }
    };
    let span = |e: &[f64]| e[e.len() - 1] - e[0];
    let (dx, dy) = (decimals(span(&map.x_edges)) + 1, decimals(span(&map.y_edges)) + 1);
    let fx = |v: &f64| tick(at(&map.x_edges, map.x_log, *v), dx);
    let fy = |v: &f64| tick(at(&map.y_edges, map.y_log, *v), dy);
    c.configure_mesh()
        .disable_mesh()
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .x_desc(map.x_label.as_str())
        .y_desc(map.y_label.as_str())
        .axis_desc_style((FONT, 22))
        .label_style((FONT, 17))
        .x_labels(nx + 1)
        .y_labels(ny + 1)
        .draw()
        .map_err(err)?;
    for (j, row) in map.cells.iter().enumerate() {
        for (i, &(ok, n)) in row.iter().enumerate() {
            let (xa, xb) = (i as f64, i as f64 + 1.0);
            let (ya, yb) = (j as f64, j as f64 + 1.0);
            let fill = if n == 0 {
                RGBColor(220, 220, 220)
            } else {
                rate_color(f64::from(ok) / f64::from(n))
            };
            c.draw_series(std::iter::once(Rectangle::new([(xa, ya), (xb, yb)], fill.filled())))
                .map_err(err)?;
            c.draw_series(std::iter::once(Rectangle::new(
                [(xa, ya), (xb, yb)],
                WHITE.stroke_width(1),
            )))
            .map_err(err)?;
            if n > 0 {
                let style = (FONT, 16)
                    .into_font()
                    .color(&BLACK)
                    .pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ));
                c.draw_series(std::iter::once(Text::new(
                    format!("{ok}/{n}"),
                    (0.5 * (xa + xb), 0.5 * (ya + yb)),
                    style,
                )))
                .map_err(err)?;
            }
        }
    }
    // The colour bar: success rate 0 % (bottom) to 100 % (top).
    let mut bar = ChartBuilder::on(&bar_area)
        .margin(MARGIN)
        .margin_bottom(MARGIN + X_LABEL_AREA)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, 0.0..100.0)
        .map_err(err)?;
    let percent = |v: &f64| format!("{v:.0}");
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_label_formatter(&percent)
        .y_desc("success rate [%]")
        .axis_desc_style((FONT, 20))
        .label_style((FONT, 16))
        .y_labels(6)
        .draw()
        .map_err(err)?;
    let steps = 50;
    bar.draw_series((0..steps).map(|k| {
        let (a, b) = (k as f64 * 100.0 / steps as f64, (k + 1) as f64 * 100.0 / steps as f64);
        Rectangle::new([(0.0, a), (1.0, b)], rate_color((a + b) / 200.0).filled())
    }))
    .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::PlotError;

    #[test]
    fn the_font_error_names_the_file_that_is_shipped() {
        let message = PlotError::Font.to_string();
        let named = message
            .split(['(', ')'])
            .nth(1)
            .expect("the message names the font's path in parentheses");
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        assert!(root.join(named).is_file(), "{message}: no such file");
    }
}
