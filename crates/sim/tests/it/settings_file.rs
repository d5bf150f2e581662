//! `rover sim`'s settings file (`--nvm`): named in the banner, a file that
//! is not a settings image refused and left unchanged unless
//! `--nvm-overwrite` says otherwise, and no directory ever created.

use roverhat_sim::nvm::DEFAULT_CAPACITY;
use roverhat_sim::serve::Server;

use crate::common::{args, temp_dir};

#[test]
fn nvm_on_a_text_file_is_refused_and_the_file_unchanged() {
    let dir = temp_dir("nvm-text");
    let path = dir.join("notes.txt");
    let text = b"# my notes, not a settings image\nkeep me\n".to_vec();
    std::fs::write(&path, &text).unwrap();
    let p = path.to_str().unwrap();
    let e = Server::new(&args(&["--nvm", p, "--tcp", "127.0.0.1:0"])).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("not a settings image"), "{msg}");
    assert!(msg.contains(p) && msg.contains("--nvm-overwrite"), "{msg}");
    assert_eq!(std::fs::read(&path).unwrap(), text, "the file was changed");

    // Told to overwrite, the twin starts on an erased store there, names
    // the file in its banner, and keeps its settings in it.
    let server = Server::new(&args(&[
        "--nvm",
        p,
        "--nvm-overwrite",
        "--tcp",
        "127.0.0.1:0",
    ]))
    .unwrap();
    let banner = server.banner();
    assert!(banner.starts_with("tcp: "), "{banner}");
    assert!(banner.ends_with(&format!("nvm: {p}\n")), "{banner}");
    drop(server);
    let image = std::fs::read(&path).unwrap();
    assert_eq!(image.len(), DEFAULT_CAPACITY);
    // And the image is taken as one next time, without the flag.
    let server = Server::new(&args(&["--nvm", p, "--tcp", "127.0.0.1:0"])).unwrap();
    drop(server);
    assert_eq!(std::fs::read(&path).unwrap(), image);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn nvm_in_a_missing_directory_is_an_error() {
    let dir = temp_dir("nvm-nodir");
    let path = dir.join("no").join("such").join("nvm.bin");
    let p = path.to_str().unwrap();
    let e = Server::new(&args(&["--nvm", p, "--tcp", "127.0.0.1:0"])).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("does not exist"), "{msg}");
    assert!(
        msg.contains(dir.join("no").join("such").to_str().unwrap()),
        "{msg}"
    );
    assert!(!dir.join("no").exists(), "a directory was created");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_banner_names_the_settings_file() {
    let server = Server::new(&args(&["--nvm", ":memory:", "--tcp", "127.0.0.1:0"])).unwrap();
    assert!(
        server.banner().ends_with("nvm: :memory:\n"),
        "{}",
        server.banner()
    );
    drop(server);
    // The default file, under $XDG_DATA_HOME, is said to be shared.
    let a = args(&["--tcp", "127.0.0.1:0"]);
    let line = a.nvm_banner().unwrap();
    assert!(
        line.starts_with("nvm: ") && line.contains("sim-nvm.bin"),
        "{line}"
    );
    assert!(line.contains("shared default"), "{line}");
}
