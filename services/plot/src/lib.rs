//! Figures as PNG: BSDF values over the exit hemisphere on a log colour scale (panels side by
//! side, one scale for all, a colour bar in decades), and line plots of totals against incident
//! theta. [`figures`] composes them from measurements, models and files, for `gonio plot` and
//! the web console alike.

pub mod canvas;
pub mod figures;

use canvas::{Align, BLACK, Canvas, GREY, LIGHT_GREY, Rgb, WHITE, viridis};
use gonio_core::geom::{Direction, Side};

/// Disk radius of a hemisphere panel, pixels.
pub const DISK_RADIUS_PX: u32 = 160;
const PANEL_PAD: i64 = 40;
const TOP: i64 = 64;
const BAR_W: i64 = 22;
const RIGHT: i64 = 120;
const BOTTOM: i64 = 40;

/// The exit direction of a point of the unit disk (the hemisphere seen along its normal from
/// the front, x to the right and y up: the orthographic projection, equal in projected solid
/// angle), on `side`; `None` outside the disk.
pub fn disk_exit(u: f64, v: f64, side: Side) -> Option<Direction> {
    let r2 = u * u + v * v;
    if r2 >= 1.0 {
        return None;
    }
    Direction::from_xyz(u, v, side.z_sign() * (1.0 - r2).sqrt())
}

/// Disk coordinates of pixel (i, j) of a panel of `2 * radius` pixels (row 0 at the top).
pub fn pixel_to_disk(i: u32, j: u32, radius: u32) -> (f64, f64) {
    let r = radius as f64;
    ((i as f64 + 0.5) / r - 1.0, 1.0 - (j as f64 + 0.5) / r)
}

/// One panel's values, `(2 * DISK_RADIUS_PX)^2` of them row by row from the top; NaN where
/// there is no value (no reading nearby).
#[derive(Debug, Clone)]
pub struct HemispherePanel {
    pub title: String,
    pub values: Vec<f64>,
}

#[derive(Debug, Clone)]
pub struct HemisphereFigure {
    pub title: String,
    pub subtitle: String,
    /// What the colours show, e.g. "BSDF [1/sr]".
    pub quantity: String,
    pub panels: Vec<HemispherePanel>,
    /// The colour scale spans this many decades below the largest value.
    pub decades: f64,
    /// Notes under the panels, one or two lines.
    pub footer: String,
}

/// Where a panel's disk landed in the image.
#[derive(Debug, Clone, PartialEq)]
pub struct PanelPlace {
    pub title: String,
    pub centre_px: (f64, f64),
    pub radius_px: f64,
}

/// The colour scale of a figure: log10 of its lower and upper ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogScale {
    pub lo: f64,
    pub hi: f64,
}

impl LogScale {
    fn of(panels: &[HemispherePanel], decades: f64) -> LogScale {
        let max = panels
            .iter()
            .flat_map(|p| p.values.iter())
            .copied()
            .filter(|v| v.is_finite() && *v > 0.0)
            .fold(0.0, f64::max);
        if max <= 0.0 {
            return LogScale { lo: -1.0, hi: 0.0 };
        }
        let hi = max.log10();
        let lo = hi - decades.max(0.5);
        // A constant image still needs a span to draw a bar.
        LogScale { lo, hi }
    }

    fn colour(&self, v: f64) -> Rgb {
        if !v.is_finite() {
            return LIGHT_GREY;
        }
        let t = if v > 0.0 {
            (v.log10() - self.lo) / (self.hi - self.lo)
        } else {
            0.0
        };
        viridis(t)
    }
}

/// `m` x 10^k as a colour-bar label: 1, 10, 2e-3, ...
fn format_tick_label(m: f64, k: i64) -> String {
    match k {
        0 => format!("{m:.0}"),
        1 => format!("{:.0}", 10.0 * m),
        _ => format!("{m:.0}e{k}"),
    }
}

/// Draws the figure; returns the image, the place of each disk and the colour scale.
pub fn render_hemispheres(fig: &HemisphereFigure) -> (Canvas, Vec<PanelPlace>, LogScale) {
    let r = DISK_RADIUS_PX as i64;
    let panel_w = 2 * r + 2 * PANEL_PAD;
    let n = fig.panels.len().max(1) as i64;
    let width = (n * panel_w + RIGHT)
        .max(24 + Canvas::text_width(&fig.title, 2))
        .max(24 + Canvas::text_width(&fig.subtitle, 1))
        .max(
            fig.footer
                .lines()
                .map(|l| 24 + Canvas::text_width(l, 1))
                .max()
                .unwrap_or(0),
        );
    let height = TOP + 24 + 2 * r + 2 * PANEL_PAD + BOTTOM;
    let mut c = Canvas::new(width as u32, height as u32, WHITE);
    let scale = LogScale::of(&fig.panels, fig.decades);
    c.text(12, 10, &fig.title, 2, Align::Left, BLACK);
    c.text(12, 34, &fig.subtitle, 1, Align::Left, GREY);
    let mut places = Vec::new();
    for (k, p) in fig.panels.iter().enumerate() {
        let x0 = k as i64 * panel_w + PANEL_PAD;
        let y0 = TOP + 24 + PANEL_PAD;
        let title_scale = if Canvas::text_width(&p.title, 2) > panel_w - 8 {
            1
        } else {
            2
        };
        c.text(x0 + r, TOP, &p.title, title_scale, Align::Centre, BLACK);
        let side = 2 * r as usize;
        for j in 0..side {
            for i in 0..side {
                let (u, v) = pixel_to_disk(i as u32, j as u32, DISK_RADIUS_PX);
                if u * u + v * v >= 1.0 {
                    continue;
                }
                let val = p.values.get(j * side + i).copied().unwrap_or(f64::NAN);
                c.set(x0 + i as i64, y0 + j as i64, scale.colour(val));
            }
        }
        let centre = ((x0 + r) as f64, (y0 + r) as f64);
        // Rings of exit theta (orthographic radius sin theta) and the azimuth axes.
        for t in [30.0f64, 60.0] {
            let rr = r as f64 * t.to_radians().sin();
            c.circle(centre, rr, WHITE, 3);
            c.text(
                centre.0 as i64 + (rr * std::f64::consts::FRAC_1_SQRT_2) as i64 + 2,
                centre.1 as i64 - (rr * std::f64::consts::FRAC_1_SQRT_2) as i64 - 10,
                &format!("{t:.0}"),
                1,
                Align::Left,
                WHITE,
            );
        }
        c.circle(centre, r as f64, BLACK, 0);
        c.line(
            (centre.0 - r as f64, centre.1),
            (centre.0 + r as f64, centre.1),
            WHITE,
            2,
            1,
        );
        c.line(
            (centre.0, centre.1 - r as f64),
            (centre.0, centre.1 + r as f64),
            WHITE,
            2,
            1,
        );
        let (cx, cy) = (centre.0 as i64, centre.1 as i64);
        c.text(cx + r + 4, cy - 4, "0", 1, Align::Left, BLACK);
        c.text(cx, cy - r - 12, "90", 1, Align::Centre, BLACK);
        c.text(cx - r - 4, cy - 4, "180", 1, Align::Right, BLACK);
        c.text(cx, cy + r + 4, "270", 1, Align::Centre, BLACK);
        places.push(PanelPlace {
            title: p.title.clone(),
            centre_px: centre,
            radius_px: r as f64,
        });
    }
    // The colour bar, in decades.
    let bx = n * panel_w + 12;
    let by = TOP + 24 + PANEL_PAD;
    let bh = 2 * r;
    for y in 0..bh {
        let t = 1.0 - (y as f64 + 0.5) / bh as f64;
        c.fill_rect(bx, by + y, BAR_W, 1, viridis(t));
    }
    c.line(
        (bx as f64, by as f64),
        (bx as f64, (by + bh) as f64),
        BLACK,
        0,
        1,
    );
    c.text(bx, by - 18, &fig.quantity, 1, Align::Left, BLACK);
    let (lo, hi) = (scale.lo, scale.hi);
    // Decades; on a short scale also 2 and 5 times each.
    let mantissas: &[f64] = if hi - lo < 2.0 {
        &[1.0, 2.0, 5.0]
    } else {
        &[1.0]
    };
    let mut ticks = Vec::new();
    for k in (lo.floor() as i64)..=(hi.ceil() as i64) {
        for &m in mantissas {
            let at = k as f64 + m.log10();
            if at >= lo - 1e-9 && at <= hi + 1e-9 {
                ticks.push((at, format_tick_label(m, k)));
            }
        }
    }
    for (at, label) in ticks {
        let y = by as f64 + (hi - at) / (hi - lo) * bh as f64;
        c.line(
            ((bx + BAR_W) as f64, y),
            ((bx + BAR_W + 5) as f64, y),
            BLACK,
            0,
            1,
        );
        c.text(bx + BAR_W + 8, y as i64 - 4, &label, 1, Align::Left, BLACK);
    }
    for (k, line) in fig.footer.lines().enumerate() {
        c.text(12, height - 30 + 12 * k as i64, line, 1, Align::Left, GREY);
    }
    (c, places, scale)
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    Line,
    Dots,
    Squares,
}

#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub colour: Rgb,
    pub mark: Mark,
    pub points: Vec<(f64, f64)>,
}

#[derive(Debug, Clone)]
pub struct LineFigure {
    pub title: String,
    pub subtitle: String,
    pub x_label: String,
    pub y_label: String,
    pub x_range: (f64, f64),
    pub x_tick: f64,
    pub series: Vec<Series>,
}

/// The plot area of a line figure in pixels: left, top, width, height.
pub const PLOT_AREA: (i64, i64, i64, i64) = (90, 70, 640, 400);

/// A tick step of 1, 2 or 5 times a power of ten giving about five ticks up to `max`.
fn nice_step(max: f64) -> f64 {
    let raw = (max / 5.0).max(1e-12);
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p)
}

fn format_tick(v: f64, step: f64) -> String {
    // As many decimals as the step needs (0.25 needs two).
    let mut digits = 0;
    while digits < 6 {
        let scaled = step * 10f64.powi(digits);
        if (scaled.round() - scaled).abs() < 1e-6 {
            break;
        }
        digits += 1;
    }
    format!("{v:.*}", digits as usize)
}

/// A filled disk of radius 3 px.
fn dot(c: &mut Canvas, x: i64, y: i64, colour: Rgb) {
    for dy in -3i64..=3 {
        for dx in -3i64..=3 {
            if dx * dx + dy * dy <= 10 {
                c.set(x + dx, y + dy, colour);
            }
        }
    }
}

/// An open square 9 px wide.
fn square(c: &mut Canvas, x: i64, y: i64, colour: Rgb) {
    c.fill_rect(x - 4, y - 4, 9, 9, colour);
    c.fill_rect(x - 2, y - 2, 5, 5, WHITE);
}

/// Draws a line figure (y from 0 to a round number above the largest value).
pub fn render_lines(fig: &LineFigure) -> Canvas {
    let (l, t, w, h) = PLOT_AREA;
    let legend_w = fig
        .series
        .iter()
        .map(|s| 42 + Canvas::text_width(&s.label, 1))
        .max()
        .unwrap_or(0);
    let width = (l + w + 16 + legend_w + 12)
        .max(24 + Canvas::text_width(&fig.title, 2))
        .max(24 + Canvas::text_width(&fig.subtitle, 1));
    let mut c = Canvas::new(width as u32, (t + h + 70) as u32, WHITE);
    c.text(12, 10, &fig.title, 2, Align::Left, BLACK);
    c.text(12, 34, &fig.subtitle, 1, Align::Left, GREY);
    let y_max_data = fig
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let step = nice_step(if y_max_data > 0.0 { y_max_data } else { 1.0 });
    let y_max = ((y_max_data / step).floor() + 1.0) * step;
    let (x0, x1) = fig.x_range;
    let px = |x: f64| l as f64 + (x - x0) / (x1 - x0) * w as f64;
    let py = |y: f64| (t + h) as f64 - y / y_max * h as f64;
    // Grid and ticks.
    let mut y = 0.0;
    while y <= y_max + 1e-9 {
        c.line((l as f64, py(y)), ((l + w) as f64, py(y)), LIGHT_GREY, 0, 1);
        c.line(((l - 5) as f64, py(y)), (l as f64, py(y)), BLACK, 0, 1);
        c.text(
            l - 8,
            py(y) as i64 - 4,
            &format_tick(y, step),
            1,
            Align::Right,
            BLACK,
        );
        y += step;
    }
    let mut x = x0;
    while x <= x1 + 1e-9 {
        c.line((px(x), t as f64), (px(x), (t + h) as f64), LIGHT_GREY, 0, 1);
        c.line(
            (px(x), (t + h) as f64),
            (px(x), (t + h + 5) as f64),
            BLACK,
            0,
            1,
        );
        c.text(
            px(x) as i64,
            t + h + 9,
            &format!("{x:.0}"),
            1,
            Align::Centre,
            BLACK,
        );
        x += fig.x_tick;
    }
    c.line(
        (l as f64, t as f64),
        (l as f64, (t + h) as f64),
        BLACK,
        0,
        1,
    );
    c.line(
        (l as f64, (t + h) as f64),
        ((l + w) as f64, (t + h) as f64),
        BLACK,
        0,
        1,
    );
    c.text(l + w / 2, t + h + 26, &fig.x_label, 1, Align::Centre, BLACK);
    c.text_up(24, t + h / 2, &fig.y_label, 1, BLACK);
    // Lines under the marks, so a file's dots stay visible on the model's curve.
    for mark in [Mark::Line, Mark::Dots, Mark::Squares] {
        for s in fig.series.iter().filter(|s| s.mark == mark) {
            match s.mark {
                Mark::Line => {
                    for p in s.points.windows(2) {
                        c.line(
                            (px(p[0].0), py(p[0].1)),
                            (px(p[1].0), py(p[1].1)),
                            s.colour,
                            0,
                            2,
                        );
                    }
                }
                Mark::Dots => {
                    for p in &s.points {
                        dot(&mut c, px(p.0) as i64, py(p.1) as i64, s.colour);
                    }
                }
                Mark::Squares => {
                    for p in &s.points {
                        square(&mut c, px(p.0) as i64, py(p.1) as i64, s.colour);
                    }
                }
            }
        }
    }
    // Legend.
    let lx = l + w + 16;
    for (k, s) in fig.series.iter().enumerate() {
        let ly = t + 8 + 22 * k as i64;
        match s.mark {
            Mark::Line => c.fill_rect(lx, ly + 3, 20, 2, s.colour),
            Mark::Dots => dot(&mut c, lx + 10, ly + 4, s.colour),
            Mark::Squares => square(&mut c, lx + 10, ly + 4, s.colour),
        }
        c.text(lx + 26, ly, &s.label, 1, Align::Left, BLACK);
    }
    c
}
