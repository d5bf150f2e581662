//! Rendering of the [`App`] and the compact [`Teleop`] view.
//!
//! Everything is drawn through ratatui widgets into rectangles that come
//! from `Layout` or `Rect` arithmetic clipped to the area given, so any
//! terminal size is safe: below a minimum the app shows a one-screen
//! summary with the quit and kill keys instead of the panels.

use std::time::Duration;

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style, Stylize};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph, Widget, Wrap};
use roverhat_protocol::command::Throttle;

use crate::app::{App, View};
use crate::model::{led_state, Rgb, Sample, WINDOW};
use crate::teleop::{DriveMode, Teleop};

/// Smallest area for the full dashboard.
const DASHBOARD_MIN: (u16, u16) = (40, 12);
/// Smallest area for the teleop view.
const TELEOP_MIN: (u16, u16) = (30, 8);

const AXIS_COLOURS: [Color; 3] = [Color::Red, Color::Green, Color::Blue];
const MOTOR_COLOURS: [Color; 4] = [
    Color::Yellow,
    Color::Cyan,
    Color::Magenta,
    Color::LightGreen,
];

impl Widget for &App {
    fn render(self, area: Rect, buf: &mut Buffer) {
        let area = area.intersection(buf.area);
        let (min_w, min_h) = match self.view {
            View::Dashboard => DASHBOARD_MIN,
            View::Teleop => TELEOP_MIN,
        };
        if area.width < min_w || area.height < min_h {
            render_tiny(self, area, buf);
            return;
        }
        match self.view {
            View::Dashboard => render_dashboard(self, area, buf),
            View::Teleop => render_teleop_screen(self, area, buf),
        }
    }
}

impl Widget for &Teleop {
    /// The compact driving panel: mode, speed, the four throttles last sent
    /// and the refresh schedule.
    fn render(self, area: Rect, buf: &mut Buffer) {
        let area = area.intersection(buf.area);
        let mut title = vec![Span::raw(format!(
            " teleop · {} · speed {} % ",
            self.mode().name(),
            self.speed().percent()
        ))
        .bold()];
        if self.is_stopped() {
            title.push(Span::raw("· STOPPED ").red().bold());
        }
        let block = Block::bordered().title(Line::from(title));
        let inner = block.inner(area);
        block.render(area, buf);
        let cfg = self.config();
        let mut lines = throttle_lines(self.last_sent(), inner.width);
        lines.push(Line::from(vec![
            Span::raw("0x0014 every ").dim(),
            Span::raw(format!("{} ms", cfg.tick.as_millis())),
            Span::raw(", timeout ").dim(),
            Span::raw(format!("{} ms", cfg.motor_timeout.as_millis())),
        ]));
        let s = self.sticks();
        lines.push(
            Line::from(format!(
                "sticks lx {} ly {} rx {} ry {}",
                s.lx, s.ly, s.rx, s.ry
            ))
            .dim(),
        );
        Paragraph::new(lines).render(inner, buf);
    }
}

fn render_tiny(app: &App, area: Rect, buf: &mut Buffer) {
    let t = current_throttles(app);
    let lines = vec![
        Line::from("roverhat").bold(),
        Line::from("q quit · Space kill"),
        Line::from(format!(
            "M {} {} {} {}",
            t[0].get(),
            t[1].get(),
            t[2].get(),
            t[3].get()
        )),
        Line::from("enlarge the terminal").dim(),
    ];
    Paragraph::new(lines)
        .wrap(Wrap { trim: true })
        .render(area, buf);
}

fn render_dashboard(app: &App, area: Rect, buf: &mut Buffer) {
    let help = help_lines(app);
    let help_h = u16::try_from(help.len()).unwrap_or(1);
    let panels_h = if area.height >= 20 { 6 } else { 5 };
    let [header, charts, panels, footer] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(0),
        Constraint::Length(panels_h),
        Constraint::Length(help_h),
    ])
    .areas(area);
    render_header(app, "dashboard", header, buf);
    match app.arena() {
        // Over the twin: the arena beside the charts, when there is room.
        Some(view) if charts.width >= 70 && charts.height >= 8 => {
            let side = (charts.width / 3).max(30);
            let [left, right] =
                Layout::horizontal([Constraint::Min(0), Constraint::Length(side)]).areas(charts);
            render_charts(app, left, buf);
            crate::arena::render_arena(view, right, buf);
        }
        _ => render_charts(app, charts, buf),
    }
    render_panels(app, panels, buf, Panels::All);
    Paragraph::new(help).render(footer, buf);
}

fn render_teleop_screen(app: &App, area: Rect, buf: &mut Buffer) {
    let help = help_lines(app);
    let help_h = u16::try_from(help.len()).unwrap_or(1);
    let [header, main, panels, footer] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(0),
        Constraint::Length(if area.height >= 16 { 6 } else { 0 }),
        Constraint::Length(help_h),
    ])
    .areas(area);
    render_header(app, "teleop", header, buf);
    match app.teleop() {
        Some(tp) => tp.render(main, buf),
        None => {
            let block = Block::bordered().title(" throttle % ");
            let inner = block.inner(main);
            block.render(main, buf);
            Paragraph::new(throttle_lines(current_throttles(app), inner.width)).render(inner, buf);
        }
    }
    render_panels(app, panels, buf, Panels::LinkAndDevice);
    Paragraph::new(help).render(footer, buf);
}

fn render_header(app: &App, what: &str, area: Rect, buf: &mut Buffer) {
    let dev = app.device_info();
    let mut spans = vec![
        Span::raw(format!(" roverhat {what} ")).bold().reversed(),
        Span::raw(" "),
    ];
    if let Some(r) = app.reconnecting() {
        spans.push(Span::raw(" LINK DOWN ").bold().reversed().red());
        spans.push(
            Span::raw(format!(
                " reconnecting (attempt {}, next in {:.1} s): {} · nothing is driven · ",
                r.attempts + 1,
                r.next_attempt_in.as_secs_f64(),
                r.error
            ))
            .red(),
        );
    }
    if !dev.transport.is_empty() {
        spans.push(Span::raw(dev.transport.clone()));
        spans.push(Span::raw(" · ").dim());
    }
    spans.push(Span::raw("telemetry "));
    spans.push(if dev.telemetry {
        Span::raw("on").green().bold()
    } else {
        Span::raw("off").yellow()
    });
    spans.push(Span::raw(" · ").dim());
    spans.push(Span::raw(format!("{} samples / 30 s", app.history().len())).dim());
    Line::from(spans).render(area, buf);
}

fn help_lines(app: &App) -> Vec<Line<'static>> {
    let key = |k: &'static str| Span::raw(k).bold().cyan();
    let text = |t: &'static str| Span::raw(t);
    let mut lines = vec![Line::from(vec![
        key("q"),
        text("/"),
        key("Esc"),
        text(" quit  "),
        key("Space"),
        text(" kill  "),
        key("t"),
        text(" telemetry on/off"),
    ])];
    if let Some(tp) = app.teleop() {
        let mut spans = match tp.mode() {
            DriveMode::Tank => vec![
                text("tank: "),
                key("W/S"),
                text(" left  "),
                key("↑/↓"),
                text(" right  "),
                key("m"),
                text(" arcade  "),
            ],
            DriveMode::Arcade => vec![
                text("arcade: "),
                key("W/S ↑/↓"),
                text(" drive  "),
                key("A/D ←/→"),
                text(" turn  "),
                key("m"),
                text(" tank  "),
            ],
        };
        spans.extend([key("1-9 0"), text(" speed  "), key("+/-"), text(" step")]);
        lines.push(Line::from(spans));
    }
    lines
}

/// The throttles to show: what the teleop last sent, else what the latest
/// sample says was commanded.
fn current_throttles(app: &App) -> [Throttle; 4] {
    if let Some(tp) = app.teleop() {
        return tp.last_sent();
    }
    app.history()
        .latest()
        .map_or([Throttle::ZERO; 4], |(_, s)| s.throttle)
}

// ---- charts ----

/// A chart's content, built before rendering because datasets borrow it.
struct Plot {
    title: Vec<Span<'static>>,
    /// Latest values, one group a series, shown while they fit the title.
    values: Vec<Vec<Span<'static>>>,
    series: Vec<(Color, Vec<(f64, f64)>)>,
    marks: Vec<Vec<(f64, f64)>>,
    bounds: [f64; 2],
    labels: Vec<String>,
}

fn render_charts(app: &App, area: Rect, buf: &mut Buffer) {
    if area.height < 3 || area.width < 8 {
        return;
    }
    let plots = [
        accel_plot(app),
        gyro_plot(app),
        tof_plot(app),
        current_plot(app),
    ];
    let cells: Vec<Rect> = if area.height >= 10 {
        let [top, bottom] =
            Layout::vertical([Constraint::Ratio(1, 2), Constraint::Ratio(1, 2)]).areas(area);
        let halves = |r: Rect| -> [Rect; 2] {
            Layout::horizontal([Constraint::Ratio(1, 2), Constraint::Ratio(1, 2)]).areas(r)
        };
        halves(top).into_iter().chain(halves(bottom)).collect()
    } else {
        Layout::horizontal([Constraint::Ratio(1, 4); 4])
            .split(area)
            .iter()
            .copied()
            .collect()
    };
    for (plot, cell) in plots.iter().zip(cells) {
        render_plot(plot, cell, buf);
    }
}

fn render_plot(plot: &Plot, area: Rect, buf: &mut Buffer) {
    let mut datasets: Vec<Dataset<'_>> = plot
        .marks
        .iter()
        .map(|pts| {
            Dataset::default()
                .marker(Marker::Dot)
                .graph_type(GraphType::Scatter)
                .style(Style::default().fg(Color::DarkGray))
                .data(pts)
        })
        .collect();
    datasets.extend(plot.series.iter().map(|(colour, pts)| {
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::default().fg(*colour))
            .data(pts)
    }));
    let window = WINDOW.as_secs_f64();
    let mut x_axis = Axis::default()
        .bounds([-window, 0.0])
        .style(Style::default().fg(Color::DarkGray));
    if area.height >= 12 {
        x_axis = x_axis.labels(["-30 s", "-15 s", "now"]);
    }
    let y_axis = Axis::default()
        .bounds(plot.bounds)
        .labels(plot.labels.iter().map(|l| Span::raw(l.clone())))
        .style(Style::default().fg(Color::DarkGray));
    let mut title = plot.title.clone();
    let room = usize::from(area.width.saturating_sub(2));
    let mut used: usize = title.iter().map(Span::width).sum();
    for group in &plot.values {
        let w: usize = group.iter().map(Span::width).sum();
        if used + w + 1 > room {
            break;
        }
        used += w;
        title.extend(group.iter().cloned());
    }
    title.push(Span::raw(" "));
    Chart::new(datasets)
        .block(Block::bordered().title(Line::from(title)))
        .x_axis(x_axis)
        .y_axis(y_axis)
        .legend_position(None)
        .render(area, buf);
}

fn latest(app: &App) -> Option<&Sample> {
    app.history().latest().map(|(_, s)| s)
}

/// The smallest entry of `steps` at least `v`, else the last.
fn step_up(v: f64, steps: &[f64]) -> f64 {
    steps
        .iter()
        .copied()
        .find(|s| *s >= v)
        .or_else(|| steps.last().copied())
        .unwrap_or(1.0)
}

/// A number without trailing zeros: 0.825, 6.6, 500.
fn num(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_owned()
    } else {
        s.to_owned()
    }
}

fn symmetric(bound: f64) -> ([f64; 2], Vec<String>) {
    (
        [-bound, bound],
        vec![format!("-{}", num(bound)), "0".to_owned(), num(bound)],
    )
}

fn max_abs(app: &App, pick: impl Fn(&Sample) -> f64) -> f64 {
    app.history()
        .iter()
        .map(|(_, s)| pick(s).abs())
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
}

fn axis_title(name: &str, unit: &str, extra: Option<Span<'static>>) -> Vec<Span<'static>> {
    let mut spans = vec![
        Span::raw(format!(" {name} ")).bold(),
        Span::raw(format!("({unit})")),
    ];
    if let Some(e) = extra {
        spans.push(Span::raw(" "));
        spans.push(e);
    }
    spans
}

fn value_groups(values: &[(String, Color, Option<f32>)]) -> Vec<Vec<Span<'static>>> {
    values
        .iter()
        .map(|(label, colour, v)| {
            vec![
                Span::raw(" "),
                Span::styled(label.clone(), Style::default().fg(*colour)),
                Span::raw(match v {
                    Some(v) => format!(" {v:+.2}"),
                    None => " -".to_owned(),
                }),
            ]
        })
        .collect()
}

fn three_axis_plot(
    app: &App,
    name: &str,
    unit: &str,
    pick: fn(&Sample) -> [f32; 3],
    min_bound: f64,
    steps: &[f64],
) -> Plot {
    let now = app.now();
    let series = (0..3)
        .map(|i| {
            let pts = app
                .history()
                .series(now, |s| pick(s).get(i).map(|v| f64::from(*v)));
            (AXIS_COLOURS.get(i).copied().unwrap_or(Color::White), pts)
        })
        .collect();
    let peak = (0..3)
        .map(|i| max_abs(app, |s| pick(s).get(i).map_or(0.0, |v| f64::from(*v))))
        .fold(min_bound, f64::max);
    let (bounds, labels) = symmetric(step_up(peak, steps));
    let last = latest(app).map(pick);
    let values: Vec<_> = ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(i, n)| {
            (
                (*n).to_owned(),
                AXIS_COLOURS.get(i).copied().unwrap_or(Color::White),
                last.and_then(|l| l.get(i).copied()),
            )
        })
        .collect();
    Plot {
        title: axis_title(name, unit, None),
        values: value_groups(&values),
        series,
        marks: Vec::new(),
        bounds,
        labels,
    }
}

fn accel_plot(app: &App) -> Plot {
    three_axis_plot(
        app,
        "accel",
        "g",
        |s| s.accel_g,
        1.0,
        &[1.0, 2.0, 4.0, 8.0, 16.0],
    )
}

fn gyro_plot(app: &App) -> Plot {
    three_axis_plot(
        app,
        "gyro",
        "dps",
        |s| s.gyro_dps,
        10.0,
        &[10.0, 25.0, 50.0, 100.0, 250.0, 500.0, 1000.0],
    )
}

fn tof_plot(app: &App) -> Plot {
    let now = app.now();
    let pts = app.history().series(now, |s| s.tof_mm.map(f64::from));
    let peak = pts.iter().map(|(_, y)| *y).fold(100.0, f64::max);
    let top = step_up(
        peak,
        &[
            100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0, 10_000.0, 65_535.0,
        ],
    );
    let last = latest(app).map(|s| s.tof_mm);
    let value = match last {
        Some(Some(mm)) => Span::raw(format!("{mm} mm")).bold(),
        Some(None) => Span::raw("off (MODI disabled)").dim(),
        None => Span::raw("-").dim(),
    };
    Plot {
        title: vec![
            Span::raw(" TOF distance ").bold(),
            Span::raw("(mm) "),
            value,
        ],
        values: Vec::new(),
        series: vec![(Color::LightBlue, pts)],
        marks: Vec::new(),
        bounds: [0.0, top],
        labels: vec!["0".to_owned(), num(top / 2.0), num(top)],
    }
}

fn current_plot(app: &App) -> Plot {
    let now = app.now();
    let fs: [f32; 4] = latest(app).map_or([0.825; 4], Sample::full_scale_a);
    let mut scales: Vec<f64> = fs.iter().map(|v| f64::from(*v)).collect();
    scales.sort_by(f64::total_cmp);
    scales.dedup();
    let top_fs = scales.last().copied().unwrap_or(0.825);
    let peak = (0..4)
        .map(|i| max_abs(app, |s| s.current_a.get(i).map_or(0.0, |v| f64::from(*v))))
        .fold(top_fs, f64::max);
    let (bounds, labels) = symmetric(peak);
    let series = (0..4)
        .map(|i| {
            let pts = app
                .history()
                .series(now, |s| s.current_a.get(i).map(|v| f64::from(*v)));
            (MOTOR_COLOURS.get(i).copied().unwrap_or(Color::White), pts)
        })
        .collect();
    // The full scale of each gain in use, as dotted lines at +/-FS.
    let window = WINDOW.as_secs_f64();
    let marks = scales
        .iter()
        .map(|fs| {
            (0..=60)
                .flat_map(|k| {
                    let x = -window + f64::from(k) * window / 60.0;
                    [(x, *fs), (x, -*fs)]
                })
                .collect()
        })
        .collect();
    let fs_text = scales.iter().map(|v| num(*v)).collect::<Vec<_>>().join("/");
    let last = latest(app).map(|s| s.current_a);
    let values: Vec<_> = (0..4)
        .map(|i| {
            (
                format!("M{}", i + 1),
                MOTOR_COLOURS.get(i).copied().unwrap_or(Color::White),
                last.and_then(|l| l.get(i).copied()),
            )
        })
        .collect();
    Plot {
        title: axis_title(
            "current",
            "A",
            Some(Span::raw(format!("FS ±{fs_text}")).dark_gray()),
        ),
        values: value_groups(&values),
        series,
        marks,
        bounds,
        labels,
    }
}

// ---- panels ----

#[derive(Clone, Copy, PartialEq, Eq)]
enum Panels {
    All,
    LinkAndDevice,
}

fn render_panels(app: &App, area: Rect, buf: &mut Buffer, which: Panels) {
    if area.height < 3 {
        return;
    }
    let link_and_device = |r: Rect, buf: &mut Buffer| {
        let [link, dev] =
            Layout::horizontal([Constraint::Ratio(1, 2), Constraint::Ratio(1, 2)]).areas(r);
        render_link(app, link, buf);
        render_device(app, dev, buf);
    };
    match which {
        Panels::All => {
            let [thr, rest] =
                Layout::horizontal([Constraint::Ratio(1, 3), Constraint::Ratio(2, 3)]).areas(area);
            render_throttle_panel(app, thr, buf);
            link_and_device(rest, buf);
        }
        Panels::LinkAndDevice => link_and_device(area, buf),
    }
}

fn render_throttle_panel(app: &App, area: Rect, buf: &mut Buffer) {
    let title = match app.teleop() {
        Some(tp) => format!(
            " throttle % · {} {} % ",
            tp.mode().name(),
            tp.speed().percent()
        ),
        None => " throttle % ".to_owned(),
    };
    let block = Block::bordered().title(title.bold());
    let inner = block.inner(area);
    block.render(area, buf);
    Paragraph::new(throttle_lines(current_throttles(app), inner.width)).render(inner, buf);
}

/// One line a motor: `M1 ······│███····· +50`, the bar centred on zero.
fn throttle_lines(throttles: [Throttle; 4], width: u16) -> Vec<Line<'static>> {
    let bar_w = usize::from(width.saturating_sub(8));
    throttles
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let mut spans = vec![Span::styled(
                format!("M{} ", i + 1),
                Style::default().fg(MOTOR_COLOURS.get(i).copied().unwrap_or(Color::White)),
            )];
            spans.extend(centred_bar(i32::from(t.get()), bar_w));
            spans.push(Span::raw(format!(" {:>+4}", t.get())));
            Line::from(spans)
        })
        .collect()
}

fn centred_bar(percent: i32, width: usize) -> Vec<Span<'static>> {
    if width < 3 {
        return Vec::new();
    }
    let half = (width - 1) / 2;
    let half_i = i32::try_from(half).unwrap_or(0);
    let n = usize::try_from((percent.abs().min(100) * half_i + 50) / 100).unwrap_or(0);
    let fill = if percent >= 0 {
        Color::Green
    } else {
        Color::Red
    };
    let empty = |k: usize| Span::raw("·".repeat(k)).dark_gray();
    let full = |k: usize| Span::styled("█".repeat(k), Style::default().fg(fill));
    let left_half = half;
    let right_half = width - 1 - half;
    let (left, right) = if percent < 0 {
        (vec![empty(left_half - n), full(n)], vec![empty(right_half)])
    } else {
        (
            vec![empty(left_half)],
            vec![
                full(n.min(right_half)),
                empty(right_half - n.min(right_half)),
            ],
        )
    };
    let mut spans = left;
    spans.push(Span::raw("│"));
    spans.extend(right);
    spans
}

fn ms(d: Option<Duration>) -> String {
    match d {
        Some(d) => format!("{:.1} ms", d.as_secs_f64() * 1000.0),
        None => "-".to_owned(),
    }
}

fn render_link(app: &App, area: Rect, buf: &mut Buffer) {
    let block = Block::bordered().title(" link ".bold());
    let inner = block.inner(area);
    block.render(area, buf);
    let lines = match app.link_stats() {
        None => vec![Line::from("no statistics yet").dim()],
        Some(l) => {
            let warn = |v: u64| {
                let s = Span::raw(v.to_string());
                if v > 0 {
                    s.yellow().bold()
                } else {
                    s
                }
            };
            vec![
                Line::from(vec![
                    Span::raw("cmd/s ").dim(),
                    Span::raw(format!("{:.1}", l.commands_per_sec)).bold(),
                ]),
                Line::from(vec![
                    Span::raw("rtt p50 ").dim(),
                    Span::raw(ms(l.latency_p50)),
                    Span::raw(" p99 ").dim(),
                    Span::raw(ms(l.latency_p99)),
                ]),
                Line::from(vec![
                    Span::raw("timeouts ").dim(),
                    warn(l.timeouts),
                    Span::raw(" CRC drops ").dim(),
                    warn(l.crc_drops),
                ]),
                Line::from(vec![Span::raw("resets ").dim(), warn(l.resets)]),
            ]
        }
    };
    Paragraph::new(lines).render(inner, buf);
}

fn led_span(led: Rgb) -> Span<'static> {
    if led.is_lit() {
        Span::styled("██", Style::default().fg(Color::Rgb(led.r, led.g, led.b)))
    } else {
        Span::raw("░░").dark_gray()
    }
}

fn render_device(app: &App, area: Rect, buf: &mut Buffer) {
    let block = Block::bordered().title(" BLE role / LEDs ".bold());
    let inner = block.inner(area);
    block.render(area, buf);
    let dev = app.device_info();
    let role = match (dev.role, dev.leds) {
        (Some(r), Some(leds)) => match led_state(r, &leds) {
            Some(state) => format!("{} ({state})", r.name()),
            None => r.name().to_owned(),
        },
        (Some(r), None) => r.name().to_owned(),
        (None, _) => "unknown".to_owned(),
    };
    let mut led_line = vec![Span::raw("LED ").dim()];
    match dev.leds {
        Some(leds) => {
            for (i, led) in leds.iter().enumerate() {
                led_line.push(Span::raw(format!("{}", i + 1)).dim());
                led_line.push(led_span(*led));
                led_line.push(Span::raw(" "));
            }
        }
        None => led_line.push(Span::raw("n/a").dim()),
    }
    let mut names = vec![Span::raw("    ").dim()];
    if let Some(leds) = dev.leds {
        names.push(Span::raw(leds.iter().map(|l| l.name()).collect::<Vec<_>>().join(" ")).dim());
    }
    let lines = vec![
        Line::from(vec![Span::raw("role ").dim(), Span::raw(role).bold()]),
        Line::from(led_line),
        Line::from(names),
        Line::from(vec![
            Span::raw("telemetry ").dim(),
            if dev.telemetry {
                Span::raw("on").green()
            } else {
                Span::raw("off").yellow()
            },
        ]),
    ];
    Paragraph::new(lines).render(inner, buf);
}
