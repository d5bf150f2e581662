//! `rover plot`: one picture of a recorded run, as SVG or PNG.
//!
//! Six panels over the run's time (seconds from its first message):
//! acceleration (m/s^2), angular rate (rad/s), the TOF distance (m), the
//! four motor currents (A) with the full scale of each CSA gain marked
//! (D16; the gains of the last Set Motor CSA Gains in the file, else the
//! default), the throttles commanded (percent, from `/roverhat/command`;
//! the twin's own on a `rover sim --record` file), and the path the rover
//! took when the file has the twin's ground truth. A panel with nothing to
//! show says so.
//!
//! The format follows the file name: `.svg`, or `.png`. SVG needs no font
//! (the viewer draws the text). PNG text is drawn from a TrueType or
//! OpenType font found on the system at run time: the file named by
//! `ROVER_FONT`, else the first sans-serif font under the usual font
//! folders. With none, `plot` writes an SVG beside the PNG asked for and
//! says so. No font ships with `rover`.
//!
//! Exit status: 0 when the picture is written (or its SVG stand-in), 2
//! when the input is not a recording or the output cannot be written.

use std::ops::Range;
use std::path::{Path, PathBuf};

use ab_glyph::{Font, FontVec, PxScale, ScaleFont};
use clap::Args;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{BackendColor, BackendCoord, BackendTextStyle, DrawingErrorKind};
use roverhat::record::{Event, Recording};
use roverhat::{Command, CsaGain, Timeout};

use crate::{Console, Exit, Failure};

/// Arguments of `rover plot`.
#[derive(Debug, Clone, Args)]
pub struct PlotArgs {
    /// The MCAP file (from `rover record`, `demo --record` or `sim --record`)
    #[arg(value_name = "FILE.mcap")]
    pub file: PathBuf,

    /// The picture to write: FILE.svg or FILE.png
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub out: PathBuf,

    /// Size in pixels, COLSxROWS
    #[arg(long, value_name = "WxH", default_value = "1600x1200", value_parser = parse_size)]
    pub size: (u32, u32),
}

/// Parses `--size`: `WxH`, each 200..=8000.
///
/// # Errors
/// A message naming the form.
pub fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let bad =
        || format!("'{text}' is not a size WxH with each side in 200 to 8000, e.g. 1600x1200");
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.parse().map_err(|_| bad())?;
    let h: u32 = h.parse().map_err(|_| bad())?;
    if (200..=8000).contains(&w) && (200..=8000).contains(&h) {
        Ok((w, h))
    } else {
        Err(bad())
    }
}

/// What the picture shows, taken out of a recording.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlotData {
    /// Reading times, s.
    pub t: Vec<f64>,
    /// Acceleration X, Y, Z, m/s^2.
    pub accel: [Vec<f64>; 3],
    /// Angular rate X, Y, Z, rad/s.
    pub gyro: [Vec<f64>; 3],
    /// TOF distance, (t, m), readings with MODI on only.
    pub tof: Vec<(f64, f64)>,
    /// Motor 1..=4 currents, A.
    pub currents: [Vec<f64>; 4],
    /// Full scale of each motor's CSA gain, A.
    pub full_scale_a: [f64; 4],
    /// Throttles per motor as steps (t, percent).
    pub throttles: [Vec<(f64, f64)>; 4],
    /// The true path (x, y), m.
    pub path: Vec<(f64, f64)>,
    /// Length of the run, s.
    pub span_s: f64,
}

fn set(throttles: &mut [Vec<(f64, f64)>; 4], t: f64, motor: usize, value: f64) {
    if let Some(steps) = throttles.get_mut(motor) {
        let last = steps.last().map_or(0.0, |p| p.1);
        steps.push((t, last));
        steps.push((t, value));
    }
}

impl PlotData {
    /// The series of `run`.
    #[must_use]
    pub fn from_recording(run: &Recording) -> PlotData {
        let first = run.span_ns().map_or(0, |(f, _)| f);
        let secs = |ns: u64| ns.saturating_sub(first) as f64 / 1e9;
        let mut d = PlotData {
            full_scale_a: [f64::from(CsaGain::G2.full_scale_amps()); 4],
            throttles: Default::default(),
            span_s: run.span_ns().map_or(0.0, |(f, l)| (l - f) as f64 / 1e9),
            ..PlotData::default()
        };
        for s in &mut d.throttles {
            s.push((0.0, 0.0));
        }
        let mut commanded = false;
        let mut twin_throttles: [Vec<(f64, f64)>; 4] = Default::default();
        for e in run.entries() {
            let t = secs(e.log_time_ns);
            match &e.event {
                Event::Reading { reading, .. } => {
                    d.t.push(t);
                    for (s, v) in d.accel.iter_mut().zip(reading.accel_mps2()) {
                        s.push(f64::from(v));
                    }
                    for (s, v) in d.gyro.iter_mut().zip(reading.gyro_rad_s()) {
                        s.push(f64::from(v));
                    }
                    if let Some(m) = reading.tof_m() {
                        d.tof.push((t, f64::from(m)));
                    }
                    for (s, v) in d.currents.iter_mut().zip(reading.currents_a()) {
                        s.push(f64::from(v));
                    }
                }
                Event::Command {
                    id,
                    mailbox,
                    attempt: 1,
                } => {
                    let Ok(c) = Command::decode(*id, mailbox) else {
                        continue;
                    };
                    commanded = true;
                    let th = &mut d.throttles;
                    match c {
                        Command::SetMotor1(x) => set(th, t, 0, f64::from(x.get())),
                        Command::SetMotor2(x) => set(th, t, 1, f64::from(x.get())),
                        Command::SetMotor3(x) => set(th, t, 2, f64::from(x.get())),
                        Command::SetMotor4(x) => set(th, t, 3, f64::from(x.get())),
                        Command::SetMotors12(x) => {
                            for (i, x) in x.iter().enumerate() {
                                set(th, t, i, f64::from(x.get()));
                            }
                        }
                        Command::SetMotors34(x) => {
                            for (i, x) in x.iter().enumerate() {
                                set(th, t, i + 2, f64::from(x.get()));
                            }
                        }
                        Command::SetAll(x) => {
                            for (i, x) in x.iter().enumerate() {
                                set(th, t, i, f64::from(x.get()));
                            }
                        }
                        Command::SetAllFinite(m) => {
                            for (i, m) in m.iter().enumerate() {
                                if m.timeout != Timeout::Unchanged {
                                    set(th, t, i, f64::from(m.throttle.get()));
                                }
                            }
                        }
                        Command::KillAll => {
                            for i in 0..4 {
                                set(th, t, i, 0.0);
                            }
                        }
                        Command::SetCsaGains(g) => {
                            d.full_scale_a = g.map(|g| f64::from(g.full_scale_amps()));
                        }
                        _ => {}
                    }
                }
                Event::Twin(tw) => {
                    d.path.push((tw.x_m, tw.y_m));
                    for (i, v) in tw.throttles.iter().enumerate() {
                        set(&mut twin_throttles, t, i, f64::from(*v));
                    }
                }
                _ => {}
            }
        }
        if !commanded && twin_throttles.iter().any(|s| !s.is_empty()) {
            d.throttles = twin_throttles;
        }
        for s in &mut d.throttles {
            let last = s.last().map_or(0.0, |p| p.1);
            s.push((d.span_s, last));
        }
        d
    }
}

/// Which picture format a file name asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `.svg`.
    Svg,
    /// `.png`.
    Png,
}

/// The format of `path` from its extension.
///
/// # Errors
/// A usage message for any other extension.
pub fn format_of(path: &Path) -> Result<Format, Failure> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("svg") => Ok(Format::Svg),
        Some("png") => Ok(Format::Png),
        _ => Err(Failure::Usage(format!(
            "{}: give a file name ending in .svg or .png",
            path.display()
        ))),
    }
}

// ---- drawing -----------------------------------------------------------

const AXIS_COLORS: [RGBColor; 3] = [RGBColor(214, 39, 40), RGBColor(44, 160, 44), BLUE];
const MOTOR_COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];
const FONT: &str = "sans-serif";

fn range(values: impl Iterator<Item = f64>) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return -1.0..1.0;
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    (lo - pad)..(hi + pad)
}

type Series<'a> = (String, RGBColor, Vec<(f64, f64)>);

/// Text and margin sizes for a picture: those of 1600 x 1200, scaled.
#[derive(Debug, Clone, Copy)]
struct Scale(f64);

impl Scale {
    fn of(size: (u32, u32)) -> Scale {
        let k = (f64::from(size.0) / 1600.0).min(f64::from(size.1) / 1200.0);
        Scale(k.clamp(0.4, 4.0))
    }

    fn px(self, base: u32) -> u32 {
        (f64::from(base) * self.0).round().max(1.0) as u32
    }

    fn font(self, base: u32) -> (&'static str, u32) {
        (FONT, self.px(base))
    }
}

#[allow(clippy::too_many_arguments)]
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    k: Scale,
    caption: &str,
    x: Range<f64>,
    series: &[Series<'_>],
    y_extra: &[f64],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let points = series.iter().flat_map(|s| s.2.iter().map(|p| p.1));
    let y = range(points.chain(y_extra.iter().copied()));
    let mut chart = ChartBuilder::on(area)
        .caption(caption, k.font(22))
        .margin(k.px(12))
        .x_label_area_size(k.px(36))
        .y_label_area_size(k.px(60))
        .build_cartesian_2d(x, y)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .light_line_style(WHITE.mix(0.0))
        .label_style(k.font(14))
        .draw()
        .map_err(e)?;
    if series.iter().all(|s| s.2.is_empty()) {
        area.draw(&Text::new(
            "no data in this recording",
            (
                area.dim_in_pixel().0 as i32 / 3,
                area.dim_in_pixel().1 as i32 / 2,
            ),
            k.font(18),
        ))
        .map_err(e)?;
        return Ok(());
    }
    for (label, color, points) in series {
        let color = *color;
        let drawn = chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(e)?;
        // An unlabelled series is the second line of a labelled one.
        if !label.is_empty() {
            drawn.label(label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(k.font(14))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}

fn path_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    k: Scale,
    d: &PlotData,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    if d.path.is_empty() {
        let mut chart = ChartBuilder::on(area)
            .caption("path (m), ground truth", k.font(22))
            .margin(k.px(12))
            .x_label_area_size(k.px(36))
            .y_label_area_size(k.px(60))
            .build_cartesian_2d(0.0..3.0, 0.0..2.0)
            .map_err(e)?;
        chart.configure_mesh().draw().map_err(e)?;
        area.draw(&Text::new(
            "no ground truth: not a run on the twin",
            (
                area.dim_in_pixel().0 as i32 / 5,
                area.dim_in_pixel().1 as i32 / 2,
            ),
            k.font(18),
        ))
        .map_err(e)?;
        return Ok(());
    }
    // The default arena is 3 m x 2 m; show at least that.
    let xs = range(d.path.iter().map(|p| p.0).chain([0.0, 3.0]));
    let ys = range(d.path.iter().map(|p| p.1).chain([0.0, 2.0]));
    let mut chart = ChartBuilder::on(area)
        .caption("path (m), ground truth", k.font(22))
        .margin(k.px(12))
        .x_label_area_size(k.px(36))
        .y_label_area_size(k.px(60))
        .build_cartesian_2d(xs, ys)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .light_line_style(WHITE.mix(0.0))
        .label_style(k.font(14))
        .draw()
        .map_err(e)?;
    let color = MOTOR_COLORS[0];
    chart
        .draw_series(LineSeries::new(
            d.path.iter().copied(),
            color.stroke_width(2),
        ))
        .map_err(e)?
        .label("path")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    if let (Some(a), Some(b)) = (d.path.first(), d.path.last()) {
        chart
            .draw_series([
                Circle::new(*a, 6, GREEN.filled()),
                Circle::new(*b, 6, RED.filled()),
            ])
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(k.font(14))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}

fn zip_t(t: &[f64], v: &[f64]) -> Vec<(f64, f64)> {
    t.iter().copied().zip(v.iter().copied()).collect()
}

/// Draws the whole picture on `root`.
///
/// # Errors
/// The drawing backend's error, as text.
pub fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &PlotData) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let k = Scale::of(root.dim_in_pixel());
    let root = root
        .titled(
            &format!("roverhat run, {:.1} s, {} readings", d.span_s, d.t.len()),
            k.font(28),
        )
        .map_err(e)?;
    let panels = root.split_evenly((3, 2));
    let x = 0.0..d.span_s.max(0.1);
    let axes = |name: &str, v: &[Vec<f64>; 3]| -> Vec<Series<'static>> {
        ["x", "y", "z"]
            .iter()
            .zip(v)
            .zip(AXIS_COLORS)
            .map(|((a, v), c)| (format!("{name} {a}"), c, zip_t(&d.t, v)))
            .collect()
    };
    let mut it = panels.iter();
    if let Some(a) = it.next() {
        panel(
            a,
            k,
            "acceleration (m/s²)",
            x.clone(),
            &axes("accel", &d.accel),
            &[],
        )?;
    }
    if let Some(a) = it.next() {
        panel(
            a,
            k,
            "angular rate (rad/s)",
            x.clone(),
            &axes("gyro", &d.gyro),
            &[],
        )?;
    }
    if let Some(a) = it.next() {
        let tof = vec![(String::from("tof"), MOTOR_COLORS[3], d.tof.clone())];
        panel(a, k, "TOF distance (m)", x.clone(), &tof, &[])?;
    }
    if let Some(a) = it.next() {
        let mut s: Vec<Series<'_>> = d
            .currents
            .iter()
            .zip(MOTOR_COLORS)
            .enumerate()
            .map(|(i, (v, c))| (format!("I{}", i + 1), c, zip_t(&d.t, v)))
            .collect();
        let fs = d.full_scale_a.iter().copied().fold(0.0, f64::max);
        if !d.t.is_empty() {
            let grey = RGBColor(120, 120, 120);
            s.push((
                format!("CSA full scale ±{fs:.3} A"),
                grey,
                vec![(x.start, fs), (x.end, fs)],
            ));
            s.push((String::new(), grey, vec![(x.start, -fs), (x.end, -fs)]));
        }
        panel(a, k, "motor currents (A)", x.clone(), &s, &[])?;
    }
    if let Some(a) = it.next() {
        let s: Vec<Series<'_>> = d
            .throttles
            .iter()
            .zip(MOTOR_COLORS)
            .enumerate()
            .map(|(i, (v, c))| (format!("M{}", i + 1), c, v.clone()))
            .collect();
        panel(a, k, "throttles (%)", x.clone(), &s, &[-100.0, 100.0])?;
    }
    if let Some(a) = it.next() {
        path_panel(a, k, d)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// The picture as SVG text.
///
/// # Errors
/// The drawing's error, as text.
pub fn svg(d: &PlotData, size: (u32, u32)) -> Result<String, String> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
        draw(&root, d)?;
    }
    Ok(out)
}

mod png;
pub use png::{find_font, png};

fn write(path: &Path, bytes: &[u8]) -> Result<(), Failure> {
    std::fs::write(path, bytes)
        .map_err(|e| Failure::Usage(format!("cannot write {}: {e}", path.display())))
}

/// `rover plot`.
pub fn run(args: &PlotArgs, con: &mut Console<'_>) -> Exit {
    let format = match format_of(&args.out) {
        Ok(f) => f,
        Err(f) => return con.fail(&f),
    };
    let recording = match super::replay::open(&args.file) {
        Ok(r) => r,
        Err(f) => return con.fail(&f),
    };
    if let Some(note) = super::replay::truncation_note(&args.file, &recording) {
        con.note(&note);
    }
    let data = PlotData::from_recording(&recording);
    let written = match format {
        Format::Svg => svg(&data, args.size)
            .map_err(Failure::Usage)
            .and_then(|s| write(&args.out, s.as_bytes()))
            .map(|()| args.out.clone()),
        Format::Png => match find_font() {
            Ok((font, font_path)) => png(&data, args.size, &font)
                .map_err(Failure::Usage)
                .and_then(|b| write(&args.out, &b))
                .map(|()| {
                    con.note(&format!("text in {}\n", font_path.display()));
                    args.out.clone()
                }),
            Err(why) => {
                let svg_path = args.out.with_extension("svg");
                con.note(&format!(
                    "note: a PNG needs a font for its text: {why}; writing {} as SVG instead\n",
                    svg_path.display()
                ));
                svg(&data, args.size)
                    .map_err(Failure::Usage)
                    .and_then(|s| write(&svg_path, s.as_bytes()))
                    .map(|()| svg_path)
            }
        },
    };
    match written {
        Ok(p) => {
            con.note(&format!(
                "wrote {} ({} readings over {:.1} s)\n",
                p.display(),
                data.t.len(),
                data.span_s
            ));
            Exit::Success
        }
        Err(f) => con.fail(&f),
    }
}

#[cfg(test)]
mod tests {
    use super::png::rank;
    use super::*;

    #[test]
    fn sizes_and_formats() {
        assert_eq!(parse_size("800x600"), Ok((800, 600)));
        assert!(parse_size("10x10").is_err());
        assert!(parse_size("wide").is_err());
        assert_eq!(format_of(Path::new("a.SVG")).unwrap(), Format::Svg);
        assert_eq!(format_of(Path::new("a.png")).unwrap(), Format::Png);
        assert!(format_of(Path::new("a.jpg")).is_err());
    }

    #[test]
    fn fonts_rank_plain_sans_first() {
        assert!(rank(Path::new("DejaVuSans.ttf")) < rank(Path::new("DejaVuSans-Bold.ttf")));
        assert!(rank(Path::new("DejaVuSans.ttf")) < rank(Path::new("DejaVuSerif.ttf")));
        assert!(rank(Path::new("DejaVuSans.ttf")) < rank(Path::new("DejaVuSansMono.ttf")));
    }
}
