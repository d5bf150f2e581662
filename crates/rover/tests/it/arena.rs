//! The twin made visible: over `--sim` the dashboard shows the arena, the
//! rover's pose and the track it drove.

use std::time::{Duration, Instant};

use roverhat::sim::{SimHandle, TwinConfig};
use roverhat::Rover;
use roverhat_tui::{App, Event, Key, KeyCode, Teleop};

use roverhat_cli::drive::render_text;
use roverhat_cli::keys::NoInput;
use roverhat_cli::session::{Session, SessionConfig};

#[test]
fn the_sim_dashboard_shows_pose_arena_and_track() {
    let twin = SimHandle::new(TwinConfig::default())
        .unwrap()
        .with_speed(5.0);
    let rover = Rover::new(twin.transport()).with_config(twin.client_config());
    let app = App::new().with_teleop(Teleop::default());
    let mut s = Session::new(rover, Some(twin.clone()), app, SessionConfig::dashboard());
    s.begin().unwrap();
    // The twin starts in the middle of its 3 m x 2 m arena, facing +x.
    let start = s.app().arena().expect("an arena over the twin").pose();
    assert!((start.x_m - 1.5).abs() < 1e-6 && (start.y_m - 1.0).abs() < 1e-6);
    assert_eq!(s.app().arena().unwrap().size().width_m, 3.0);
    // Both sides forward for a moment.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(400) {
        s.handle(Event::Key(Key::char('w'))).unwrap();
        s.handle(Event::Key(Key::new(KeyCode::Up))).unwrap();
        s.turn(&mut NoInput, Duration::from_millis(20)).unwrap();
    }
    s.handle(Event::Key(Key::char(' '))).unwrap();
    s.turn(&mut NoInput, Duration::from_millis(20)).unwrap();
    let view = s.app().arena().unwrap();
    let truth = twin.view().pose;
    assert!(view.pose().x_m > start.x_m + 0.05, "{:?}", view.pose());
    assert!(
        (view.pose().x_m - truth.x_m).abs() < 0.05,
        "{:?} vs {truth:?}",
        view.pose()
    );
    assert!(view.track().len() > 3, "{}", view.track().len());
    let screen = render_text(s.app(), 120, 32, false);
    assert!(screen.contains(" twin x "), "{screen}");
    assert!(screen.contains("heading"), "{screen}");
    s.finish().unwrap();
}

#[test]
fn a_real_board_shows_no_arena() {
    let device = roverhat::testing::FakeDevice::new();
    let mut s = Session::new(
        Rover::new(device.transport()),
        None,
        App::new(),
        SessionConfig::dashboard(),
    );
    s.begin().unwrap();
    s.turn(&mut NoInput, Duration::from_millis(20)).unwrap();
    assert!(s.app().arena().is_none());
    assert!(!render_text(s.app(), 120, 32, false).contains(" twin x "));
    s.finish().unwrap();
}
