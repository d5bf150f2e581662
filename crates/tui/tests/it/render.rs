//! Rendering of the dashboard and the teleop view with ratatui's
//! `TestBackend`: layouts, units, values, key help, and no panic at any size.

use std::time::Duration;

use ratatui::backend::TestBackend;
use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::widgets::Widget;
use ratatui::Terminal;
use roverhat_protocol::command::{CsaGain, Throttle};
use roverhat_tui::{
    App, DeviceInfo, Event, Key, KeyCode, LinkHealth, Rgb, Role, Sample, Teleop, View,
};

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

/// 30 s of made-up telemetry at 10 samples a second, deterministic.
fn fill(app: &mut App) {
    for i in 0..=300u32 {
        let t = f64::from(i) / 10.0;
        let w = (t * 0.7).sin() as f32;
        let v = (t * 1.3).cos() as f32;
        app.push_sample(
            ms(u64::from(i) * 100),
            Sample {
                accel_g: [0.1 * w, -0.05 * v, 1.0 + 0.02 * w],
                gyro_dps: [12.0 * v, -3.0 * w, 40.0 * w],
                tof_mm: (i % 50 < 40).then(|| 300 + (i % 40) as u16 * 5),
                current_a: [0.4 * w, 0.3 * v, 0.9 * w, -0.2 * v],
                csa_gains: [CsaGain::G2, CsaGain::G2, CsaGain::G1, CsaGain::G2],
                throttle: [
                    Throttle::saturating(50),
                    Throttle::saturating(-25),
                    Throttle::saturating(50),
                    Throttle::saturating(-25),
                ],
            },
        );
    }
    app.set_link_stats(LinkHealth {
        commands_per_sec: 87.25,
        latency_p50: Some(Duration::from_micros(5_900)),
        latency_p99: Some(Duration::from_micros(7_140)),
        timeouts: 2,
        crc_drops: 1,
        resets: 0,
    });
    app.set_device_info(DeviceInfo {
        transport: "sim tcp 127.0.0.1:7000".into(),
        telemetry: true,
        role: Some(Role::Central),
        leds: Some([Rgb::BLUE, Rgb::BLUE, Rgb::OFF, Rgb::OFF]),
    });
}

fn dashboard() -> App {
    let mut app = App::new();
    fill(&mut app);
    app
}

fn driving_dashboard() -> App {
    let mut app = App::new().with_teleop(Teleop::default());
    fill(&mut app);
    // Hold W: the left side at 50 %.
    let _ = app.handle_event(ms(30_000), Event::Key(Key::char('w')));
    app
}

fn draw(app: &App, w: u16, h: u16) -> Terminal<TestBackend> {
    let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
    term.draw(|f| f.render_widget(app, f.area())).unwrap();
    term
}

fn text(term: &Terminal<TestBackend>) -> String {
    let buf = term.backend().buffer();
    let mut out = String::new();
    for y in 0..buf.area.height {
        for x in 0..buf.area.width {
            out.push_str(buf[(x, y)].symbol());
        }
        out.push('\n');
    }
    out
}

fn assert_has(screen: &str, needles: &[&str]) {
    for n in needles {
        assert!(screen.contains(n), "missing {n:?} in\n{screen}");
    }
}

#[test]
fn dashboard_shows_titles_units_and_values() {
    for (w, h) in [(80, 24), (120, 40), (160, 48)] {
        let screen = text(&draw(&dashboard(), w, h));
        assert_has(
            &screen,
            &[
                "roverhat dashboard",
                "sim tcp 127.0.0.1:7000",
                "telemetry on",
                "accel",
                "(g)",
                "gyro",
                "(dps)",
                "TOF distance",
                "(mm)",
                "current",
                "(A)",
                "throttle %",
                "link",
                "cmd/s",
                "87.2",
                "5.9 ms",
                "7.1 ms",
                "BLE role / LEDs",
                "Central (Scanning)",
                // Key help.
                "q/Esc quit",
                "Space kill",
                "t telemetry on/off",
            ],
        );
    }
}

#[test]
fn current_chart_marks_the_full_scale() {
    let screen = text(&draw(&dashboard(), 120, 40));
    // Two gains in use: both full scales named, the larger one is the bound.
    assert_has(&screen, &["FS ±0.825/1.65", "1.65", "-1.65"]);
    // The latest values appear in the titles.
    assert_has(&screen, &["M1 ", "z +1.0", "400 mm"]);
    // All channels at the default gain: the bound is 0.825 A.
    let mut app = App::new();
    app.push_sample(ms(0), Sample::default());
    let screen = text(&draw(&app, 120, 40));
    assert_has(&screen, &["FS ±0.825", "0.825", "-0.825"]);
}

#[test]
fn wide_layout_has_time_labels_and_stats() {
    let screen = text(&draw(&dashboard(), 160, 48));
    assert_has(
        &screen,
        &["-30 s", "now", "timeouts 2", "CRC drops 1", "resets 0"],
    );
    let screen = text(&draw(&dashboard(), 120, 40));
    assert_has(
        &screen,
        &["timeouts 2", "CRC drops 1", "resets 0", "rtt p50"],
    );
}

#[test]
fn throttle_gauges_show_commanded_values() {
    let screen = text(&draw(&dashboard(), 80, 24));
    assert_has(&screen, &["M1 ", " +50", " -25"]);
    // With driving on, the gauges show what the teleop sent.
    let screen = text(&draw(&driving_dashboard(), 80, 24));
    assert_has(&screen, &["tank 50 %", " +50", "  +0"]);
}

#[test]
fn teleop_keys_are_shown_when_driving() {
    let screen = text(&draw(&dashboard(), 80, 24));
    assert!(!screen.contains("W/S"), "{screen}");
    let mut app = driving_dashboard();
    let screen = text(&draw(&app, 80, 24));
    assert_has(
        &screen,
        &[
            "tank:", "W/S", "left", "↑/↓", "right", "m", "1-9 0", "speed",
        ],
    );
    let _ = app.handle_event(ms(30_010), Event::Key(Key::char('m')));
    let screen = text(&draw(&app, 80, 24));
    assert_has(&screen, &["arcade:", "A/D ←/→", "turn"]);
}

#[test]
fn empty_dashboard_says_so() {
    let screen = text(&draw(&App::new(), 80, 24));
    assert_has(
        &screen,
        &[
            "no statistics yet",
            "role unknown",
            "LED n/a",
            "telemetry off",
            "0 samples",
        ],
    );
}

#[test]
fn tof_off_is_labelled() {
    let mut app = App::new();
    app.push_sample(
        ms(0),
        Sample {
            tof_mm: None,
            ..Sample::default()
        },
    );
    assert_has(&text(&draw(&app, 120, 40)), &["off (MODI disabled)"]);
}

#[test]
fn teleop_view_is_compact() {
    let mut app = driving_dashboard().with_view(View::Teleop);
    let screen = text(&draw(&app, 60, 16));
    assert_has(
        &screen,
        &[
            "roverhat teleop",
            "teleop · tank · speed 50 %",
            "M1",
            "+50",
            "0x0014 every 100 ms",
            "timeout 250 ms",
            "Space kill",
            "W/S",
            "link",
        ],
    );
    let _ = app.handle_event(ms(30_020), Event::Key(Key::char('q')));
    let screen = text(&draw(&app, 60, 16));
    assert_has(&screen, &["STOPPED"]);
    // Without a teleop the view still shows the throttles.
    let screen = text(&draw(&dashboard().with_view(View::Teleop), 60, 16));
    assert_has(&screen, &["throttle %", "+50"]);
}

#[test]
fn teleop_widget_renders_alone() {
    let mut tp = Teleop::default();
    let _ = tp.handle_key(ms(0), &Key::new(KeyCode::Up));
    let mut buf = Buffer::empty(Rect::new(0, 0, 50, 9));
    (&tp).render(buf.area, &mut buf);
    let screen: String = buf.content().iter().map(|c| c.symbol()).collect();
    assert!(screen.contains("M2"), "{screen}");
    assert!(screen.contains("+50"), "{screen}");
    assert!(screen.contains("sticks lx 0"), "{screen}");
}

#[test]
fn no_panic_at_any_small_size() {
    let apps = [
        App::new(),
        dashboard(),
        driving_dashboard(),
        driving_dashboard().with_view(View::Teleop),
        App::new().with_view(View::Teleop),
    ];
    for app in &apps {
        for w in 0..=45u16 {
            for h in 0..=20u16 {
                // Directly into a buffer, also at an offset.
                let mut buf = Buffer::empty(Rect::new(3, 2, w, h));
                app.render(buf.area, &mut buf);
                // Asked to draw beyond the buffer: clipped, not a panic.
                app.render(Rect::new(0, 0, w + 5, h + 5), &mut buf);
            }
        }
        for (w, h) in [(1, 1), (10, 5), (80, 24), (160, 48), (300, 100)] {
            let _ = draw(app, w, h);
        }
    }
}

#[test]
fn tiny_terminals_still_show_how_to_leave() {
    let screen = text(&draw(&driving_dashboard(), 30, 6));
    assert_has(&screen, &["q quit", "Space kill", "M 50 0 50 0"]);
    let one = text(&draw(&dashboard(), 1, 1));
    assert_eq!(one, "r\n");
}

#[test]
fn extreme_values_render() {
    let mut app = App::new();
    app.push_sample(
        ms(0),
        Sample {
            accel_g: [f32::NAN, f32::INFINITY, -1e30],
            gyro_dps: [f32::MAX, f32::MIN, 0.0],
            tof_mm: Some(u16::MAX),
            current_a: [f32::NAN, 100.0, -100.0, 0.0],
            csa_gains: [CsaGain::G0_25; 4],
            throttle: [Throttle::MIN, Throttle::MAX, Throttle::ZERO, Throttle::MIN],
        },
    );
    app.set_link_stats(LinkHealth {
        commands_per_sec: f64::NAN,
        latency_p50: Some(Duration::MAX),
        latency_p99: None,
        timeouts: u64::MAX,
        crc_drops: u64::MAX,
        resets: u64::MAX,
    });
    for (w, h) in [(80, 24), (120, 40), (41, 12)] {
        let screen = text(&draw(&app, w, h));
        assert!(screen.contains("-100"), "{screen}");
    }
}

#[test]
fn snapshot_dashboard_80x24() {
    insta::assert_snapshot!(
        "dashboard_80x24",
        draw(&driving_dashboard(), 80, 24).backend()
    );
}

#[test]
fn snapshot_teleop_60x16() {
    let app = driving_dashboard().with_view(View::Teleop);
    insta::assert_snapshot!("teleop_60x16", draw(&app, 60, 16).backend());
}
