//! Hostile files, recordings and clients (issue 23): bounded reads, strict fixed-length
//! arrays, `recover` that destroys nothing, `view` on damaged recordings, the live server
//! under slow and many clients.

use std::path::{Path, PathBuf};

use crate::app::{stderr_fail, tmp};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

#[test]
fn endless_files_are_refused_fast_naming_the_bound() {
    let photo = crate::shared_dir().join("spec/frames.png");
    let photo = s(&photo);
    let q = ["--q", "0", "1", "0", "0"];
    let cases: [&[&str]; 6] = [
        &["circle", "--no-run", "--task", "/dev/zero"],
        &["model", "check", "/dev/zero"],
        &["detect", photo, "--params", "/dev/zero"],
        &["detect", photo, "--colour-model", "/dev/zero"],
        &[
            "detect",
            photo,
            "--intrinsics",
            "/dev/zero",
            q[0],
            q[1],
            q[2],
            q[3],
            q[4],
        ],
        &[
            "detect",
            photo,
            "--model",
            "/dev/zero",
            q[0],
            q[1],
            q[2],
            q[3],
            q[4],
        ],
    ];
    for args in cases {
        let t = std::time::Instant::now();
        let e = stderr_fail(args);
        assert!(
            t.elapsed().as_secs_f64() < 5.0,
            "{args:?} took {:?}",
            t.elapsed()
        );
        assert!(
            e.contains("longer than") && e.contains(" bytes"),
            "{args:?}: {e}"
        );
    }
}

#[test]
fn a_task_file_with_a_longer_centre_is_refused_naming_the_field() {
    let d = tmp("longcentre");
    let f = d.join("circle.toml");
    for (text, got) in [
        ("centre_mm = [150.0, 0.0, 1.0, 2.0]\n", "4 values"),
        ("centre_mm = [150, 0, 120, 9e9, \"x\"]\n", "5 values"),
    ] {
        std::fs::write(&f, text).unwrap();
        let e = stderr_fail(&["circle", "--no-run", "--task", s(&f)]);
        assert!(
            e.contains("centre_mm") && e.contains(got) && e.contains("exactly 3"),
            "{e}"
        );
    }
}

#[test]
fn model_check_refuses_every_fixed_array_of_the_wrong_length() {
    let d = tmp("longmodel");
    let good = std::fs::read_to_string(repo().join("models/dtu.toml")).unwrap();
    let cases = [
        (
            "translation_mm = [0.0, 0.0, 0.0]",
            "translation_mm = [0.0, 0.0, 0.0, 5.0]",
            "tool.translation_mm",
        ),
        (
            "gravity_m_s2 = [0.0, 0.0, -9.81]",
            "gravity_m_s2 = [0.0, 0.0, -9.81, 1.0]",
            "gravity_m_s2",
        ),
        (
            "com_m = [0.0, -0.02, 0.0]",
            "com_m = [0.0, -0.02, 0.0, 0.0]",
            "link[0].com_m",
        ),
        (
            "optical_rotation = [[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]",
            "optical_rotation = [[0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]",
            "camera.optical_rotation",
        ),
        (
            "gravity_m_s2 = [0.0, 0.0, -9.81]",
            "gravity_m_s2 = [0.0, -9.81]",
            "gravity_m_s2",
        ),
    ];
    for (from, to, field) in cases {
        assert!(good.contains(from), "{from}");
        let p = d.join("bad.toml");
        std::fs::write(&p, good.replacen(from, to, 1)).unwrap();
        let e = stderr_fail(&["model", "check", s(&p)]);
        assert!(e.contains(field) && e.contains('3'), "{to}: {e}");
    }
}

#[test]
fn an_endless_standard_input_is_refused_naming_the_bound() {
    let t = std::time::Instant::now();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_arm-cli"))
        .args(["model", "eval"])
        .stdin(std::fs::File::open("/dev/zero").unwrap())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("longer than") && e.contains(" bytes"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());
}

/// A short recording of a circle run on the simulated arm.
fn recording(d: &Path) -> PathBuf {
    let rec = d.join("run.mcap");
    crate::app::stdout_ok(&["circle", "--fast", "--record", s(&rec)]);
    rec
}

#[test]
fn recover_never_destroys_a_file() {
    let d = tmp("recover-safe");
    let rec = recording(&d);
    let size = std::fs::metadata(&rec).unwrap().len();
    let precious = d.join("precious.mcap");
    std::fs::write(&precious, b"precious").unwrap();
    let bad = d.join("bad.txt");
    std::fs::write(&bad, b"not a recording").unwrap();
    // A failing recovery, with or without --force, leaves an existing output as it was.
    for force in [false, true] {
        let mut args = vec!["recover", s(&bad), "--out", s(&precious)];
        if force {
            args.push("--force");
        }
        let e = stderr_fail(&args);
        assert!(e.contains("not an MCAP") || e.contains("exists"), "{e}");
        assert_eq!(std::fs::read(&precious).unwrap(), b"precious");
    }
    // A valid input does not replace an existing output without --force...
    let e = stderr_fail(&["recover", s(&rec), "--out", s(&precious)]);
    assert!(e.contains("exists") && e.contains("--force"), "{e}");
    assert_eq!(std::fs::read(&precious).unwrap(), b"precious");
    // ...and does with it.
    let out = crate::app::stdout_ok(&["recover", s(&rec), "--out", s(&precious), "--force"]);
    assert!(out.contains("complete"), "{out}");
    assert!(std::fs::read(&precious).unwrap().starts_with(b"\x89MCAP"));
    // Never onto the input: not by its own name, a hard link or a symlink, even forced.
    let hard = d.join("hard.mcap");
    std::fs::hard_link(&rec, &hard).unwrap();
    let soft = d.join("soft.mcap");
    std::os::unix::fs::symlink(&rec, &soft).unwrap();
    for out in [&rec, &hard, &soft] {
        let e = stderr_fail(&["recover", s(&rec), "--out", s(out), "--force"]);
        assert!(e.contains("is the recording itself"), "{e}");
        assert_eq!(std::fs::metadata(&rec).unwrap().len(), size);
    }
    // No temporary file is left beside the outputs.
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}

#[test]
fn recover_reports_a_damaged_chunk_and_never_says_complete() {
    let d = tmp("recover-crc");
    let rec = recording(&d);
    let bytes = std::fs::read(&rec).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let c = &summary.chunk_indexes[0];
    let mut b = bytes.clone();
    b[(c.chunk_start_offset + c.chunk_length - c.compressed_size / 2) as usize] ^= 0x04;
    let damaged = d.join("damaged.mcap");
    std::fs::write(&damaged, &b).unwrap();
    let fixed = d.join("fixed.mcap");
    let run = crate::arm_cli(&["recover", s(&damaged), "--out", s(&fixed)]);
    let out = String::from_utf8_lossy(&run.stdout);
    assert!(out.contains("damaged: chunk 1"), "{out}");
    assert!(!out.contains("it was rewritten as it was"), "{out}");
    // Damage is told by the exit status too (scripts notice), and the salvage is written.
    assert_eq!(run.status.code(), Some(3), "{out}");
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("was damaged") && err.contains("exit status 3"),
        "{err}"
    );
    assert!(
        mcap::Summary::read(&std::fs::read(&fixed).unwrap())
            .unwrap()
            .is_some()
    );
    // A sound recording and a killed one (cut inside its last record) exit 0.
    let again = d.join("again.mcap");
    crate::app::stdout_ok(&["recover", s(&rec), "--out", s(&again)]);
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let out = crate::app::stdout_ok(&["recover", s(&cut), "--out", s(&d.join("cut-fixed.mcap"))]);
    assert!(out.contains("cut short"), "{out}");
    // --help says so.
    let help = crate::app::stdout_ok(&["recover", "--help"]);
    assert!(help.contains("Exit status") && help.contains("3"), "{help}");
}

fn names_in(d: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn a_run_never_records_over_a_file() {
    let d = tmp("record-safe");
    let precious = d.join("precious.mcap");
    let p = s(&precious);
    let runs: [&[&str]; 4] = [
        &["circle", "--fast", "--record", p],
        &["move", "150", "0", "120", "--fast", "--record", p],
        &["home", "--fast", "--record", p],
        &["probe", "--fast", "--record", p],
    ];
    std::fs::write(&precious, b"precious").unwrap();
    for args in runs {
        let e = stderr_fail(args);
        assert!(
            e.contains("exists") && e.contains("--force"),
            "{args:?}: {e}"
        );
        assert_eq!(std::fs::read(&precious).unwrap(), b"precious", "{args:?}");
        assert_eq!(names_in(&d), ["precious.mcap"], "{args:?}");
    }
    // --force replaces it, through a file beside it renamed at the end.
    for args in runs {
        let mut forced = args.to_vec();
        forced.push("--force");
        crate::app::stdout_ok(&forced);
        let bytes = std::fs::read(&precious).unwrap();
        assert!(
            mcap::Summary::read(&bytes).unwrap().is_some(),
            "{args:?}: a complete recording"
        );
        assert_eq!(names_in(&d), ["precious.mcap"], "{args:?}");
    }
    // A killed run's leftover is never replaced, even forced: it names recover.
    let partial = d.join("precious.mcap.partial");
    std::fs::write(&partial, b"half of a killed run").unwrap();
    for force in [false, true] {
        let mut args = vec!["circle", "--fast", "--record", p];
        if force {
            args.push("--force");
        }
        let e = stderr_fail(&args);
        assert!(e.contains("killed") && e.contains("arm-cli recover"), "{e}");
        assert_eq!(std::fs::read(&partial).unwrap(), b"half of a killed run");
    }
}

fn wait_for(path: &Path, min_len: u64) {
    let t = std::time::Instant::now();
    while std::fs::metadata(path).map_or(true, |m| m.len() < min_len) {
        assert!(
            t.elapsed().as_secs() < 60,
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

fn signal(child: &std::process::Child, sig: &str) {
    let ok = std::process::Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill runs")
        .success();
    assert!(ok, "kill {sig}");
}

#[test]
fn a_killed_run_leaves_no_half_file_under_the_name_and_ctrl_c_keeps_the_recording() {
    let d = tmp("record-kill");
    for (sig, name) in [("-KILL", "killed.mcap"), ("-INT", "interrupted.mcap")] {
        let path = d.join(name);
        let partial = d.join(format!("{name}.partial"));
        // The real-time circle lasts 8 s: stopped in the middle.
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_arm-cli"))
            .args(["circle", "--record", s(&path)])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("arm-cli runs");
        wait_for(&partial, 20_000);
        assert!(
            !path.exists(),
            "{name}: under its name before the run ended"
        );
        signal(&child, sig);
        let status = child.wait().unwrap();
        if sig == "-KILL" {
            // Nothing half-written under the name; the partial recovers.
            assert!(!path.exists(), "{name}");
            let out = crate::app::stdout_ok(&["recover", s(&partial), "--out", s(&path)]);
            assert!(out.contains("/joint_states"), "{out}");
        } else {
            // Ctrl-C ends the run: the recording is finished and named.
            assert!(!status.success());
            assert!(!partial.exists(), "{name}: left as .partial");
            let bytes = std::fs::read(&path).unwrap();
            assert!(mcap::Summary::read(&bytes).unwrap().is_some(), "{name}");
        }
    }
}

#[test]
fn view_reads_a_recording_with_any_flipped_bit_without_a_panic() {
    let d = tmp("view-flips");
    let rec = recording(&d);
    let bytes = std::fs::read(&rec).unwrap();
    let whole = arm::cmd::live::recording_json(&bytes, &rec).expect("the sound file shows");
    let t = std::time::Instant::now();
    let step = (bytes.len() / 60).max(1);
    let at: Vec<usize> = (8..200)
        .step_by(8)
        .chain((200..bytes.len()).step_by(step))
        .collect();
    let (mut shown, mut refused) = (0, 0);
    for (k, &i) in at.iter().enumerate() {
        let mut b = bytes.clone();
        b[i] ^= 1 << (k % 8);
        match arm::cmd::live::recording_json(&b, &rec) {
            Ok(json) => {
                assert!(
                    json.len() <= whole.len() + 64,
                    "flip at {i}: more than there was"
                );
                shown += 1;
            }
            Err(e) => {
                assert!(!format!("{e:#}").is_empty());
                refused += 1;
            }
        }
    }
    // Most single flips land in a chunk: the rest of the recording still shows.
    assert!(shown > refused, "{shown} shown, {refused} refused");
    assert!(t.elapsed().as_secs_f64() < 10.0, "{:?}", t.elapsed());
}

/// The first line of what `addr` answers to `request` (within 3 s).
fn first_line(addr: std::net::SocketAddr, request: &[u8]) -> String {
    use std::io::{Read as _, Write as _};
    let Ok(mut s) = std::net::TcpStream::connect(addr) else {
        return "cannot connect".to_owned();
    };
    s.set_read_timeout(Some(std::time::Duration::from_secs(3)))
        .unwrap();
    if s.write_all(request).is_err() {
        return "cannot send".to_owned();
    }
    let mut got = Vec::new();
    let mut buf = [0u8; 512];
    while !got.contains(&b'\n') {
        match s.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => got.extend_from_slice(&buf[..n]),
        }
    }
    String::from_utf8_lossy(&got)
        .lines()
        .next()
        .unwrap_or("")
        .to_owned()
}

#[test]
fn slowloris_connections_lock_no_one_out_of_the_page_or_foxglove() {
    use std::io::{ErrorKind, Read as _, Write as _};
    use std::net::{SocketAddr, TcpStream};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::{Duration, Instant};
    const HANDSHAKE: &[u8] = b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n";
    let live = arm::live::Live::start("127.0.0.1:0", &arm_core::ArmModel::dtu()).unwrap();
    let (page, fox) = (live.page_addr, live.foxglove_addr);
    let stop = Arc::new(AtomicBool::new(false));
    let stopped = stop.clone();
    // 200 on the page and 48 on the Foxglove port (three times its cap), each sending one
    // byte of a head that never ends every 2 s, and coming back at once when dropped.
    let attacker = std::thread::spawn(move || {
        let open = |a: SocketAddr| {
            let mut s = TcpStream::connect(a).ok()?;
            s.write_all(b"GET / HTTP/1.1\r\nX-Slow: ").ok()?;
            s.set_nonblocking(true).ok()?;
            Some(s)
        };
        let mut conns: Vec<(SocketAddr, Option<TcpStream>)> = std::iter::repeat_n(page, 200)
            .chain(std::iter::repeat_n(fox, 48))
            .map(|a| (a, open(a)))
            .collect();
        let mut reconnects = 0;
        while !stopped.load(Ordering::SeqCst) {
            for (a, c) in &mut conns {
                let alive = c.as_mut().is_some_and(|s| {
                    let mut b = [0u8; 512];
                    let open =
                        matches!(s.read(&mut b), Err(e) if e.kind() == ErrorKind::WouldBlock);
                    open && s.write_all(b"a").is_ok()
                });
                if !alive {
                    *c = open(*a);
                    reconnects += 1;
                }
            }
            for _ in 0..20 {
                if stopped.load(Ordering::SeqCst) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        reconnects
    });
    std::thread::sleep(Duration::from_millis(300));
    let t0 = Instant::now();
    let mut worst = Duration::ZERO;
    let mut failures = Vec::new();
    // Past the head deadline twice: the slow clients are dropped and come back.
    while t0.elapsed() < Duration::from_secs(12) {
        let t = Instant::now();
        let p = first_line(page, b"GET / HTTP/1.1\r\nHost: x\r\n\r\n");
        let w = first_line(fox, HANDSHAKE);
        worst = worst.max(t.elapsed());
        if !p.starts_with("HTTP/1.1 200") || !w.starts_with("HTTP/1.1 101") {
            failures.push(format!(
                "at {:.1} s: page {p:?}, Foxglove {w:?}",
                t0.elapsed().as_secs_f64()
            ));
        }
        std::thread::sleep(Duration::from_millis(700));
    }
    stop.store(true, Ordering::SeqCst);
    let reconnects = attacker.join().unwrap();
    assert!(failures.is_empty(), "{failures:#?}");
    assert!(worst < Duration::from_secs(2), "{worst:?}");
    // The server did drop them at its deadline (they came back).
    assert!(reconnects >= 200, "{reconnects} reconnections");
}
