//! Who gets a connection: connections that never authenticate have a
//! budget and a deadline of their own, apart from the lab's sessions
//! (issue 20, defect 9: 128 idle connections, renewed every 10 s, kept the
//! lab and every new client out).
#![allow(clippy::unwrap_used)]

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use piezolab_core::protocol::lab::{self, ClientMsg};
use tokio_tungstenite::tungstenite::Error as WsError;

mod common;

use common::lab::Lab;
use common::serve::Bridge;

/// Whether the server closed `s` (EOF or reset) within `wait`.
fn closed_within(s: &mut TcpStream, wait: Duration) -> bool {
    s.set_read_timeout(Some(wait)).unwrap();
    let mut buf = [0; 4096];
    loop {
        match s.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return false;
            }
            Err(_) => return true,
        }
    }
}

/// Connects to the lab's WebSocket and says Hello (its Welcome first);
/// the handshake's error if the bridge refuses the upgrade.
async fn lab_client(b: &Bridge) -> Result<Lab, WsError> {
    let mut c = Lab::try_connect(b).await?;
    c.say_hello().await;
    Ok(c)
}

/// A second Hello on a session: refused as out of order, with an Error.
async fn second_hello_is_refused(c: &mut Lab) {
    let reply = c
        .request(ClientMsg::Hello {
            version: lab::VERSION,
            name: "again".into(),
        })
        .await;
    assert!(reply.is_err(), "{reply:?}");
}

/// 160 connections that never authenticate (more than the old cap of 128
/// for all connections), each holding half a request: a lab client still
/// connects and is welcomed, and the flood's oldest connections are the
/// ones closed, with one log line for the episode. (Every connection past
/// the 128th was closed at once, the lab client's too.)
#[tokio::test]
async fn unauthenticated_connections_keep_nobody_out() {
    let b = Bridge::start(&["--header-timeout-ms", "60000", "--idle-timeout-ms", "60000"]);
    let mut flood: Vec<TcpStream> = (0..160)
        .map(|_| {
            let mut s = TcpStream::connect(b.addr).unwrap();
            s.write_all(b"GET / HTTP/1.1\r\n").unwrap();
            s
        })
        .collect();
    let ws = lab_client(&b).await.unwrap();
    // The newest of the flood are still open; the oldest were closed.
    assert!(!closed_within(
        flood.last_mut().unwrap(),
        Duration::from_millis(100)
    ));
    assert!(closed_within(&mut flood[0], Duration::from_secs(10)));
    assert_eq!(
        b.log_lines("unauthenticated connections open (their limit)")
            .len(),
        1,
        "{}",
        b.stderr()
    );
    drop(ws);
}

/// A connection that stays unauthenticated is closed at its deadline (here
/// 300 ms; the header and idle timeouts are a minute), whether silent or
/// busy with requests; an authorised WebSocket outlives it.
#[tokio::test]
async fn unauthenticated_connections_have_a_deadline() {
    let b = Bridge::start(&[
        "--unauthenticated-deadline-ms",
        "300",
        "--header-timeout-ms",
        "60000",
        "--idle-timeout-ms",
        "60000",
    ]);
    let mut ws = lab_client(&b).await.unwrap();
    let mut silent = TcpStream::connect(b.addr).unwrap();
    silent.write_all(b"GET / HTTP/1.1\r\n").unwrap();
    let t0 = Instant::now();
    assert!(closed_within(&mut silent, Duration::from_secs(20)));
    // A busy keep-alive connection: one request every 50 ms, each answered,
    // until the server closes it.
    let mut busy = TcpStream::connect(b.addr).unwrap();
    busy.set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    let req = format!("GET / HTTP/1.1\r\nHost: {}\r\n\r\n", b.host());
    let mut answered = 0;
    let mut buf = vec![0; 1 << 16];
    loop {
        if busy.write_all(req.as_bytes()).is_err() {
            break;
        }
        match busy.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(_) => answered += 1,
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "never closed");
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(answered >= 1);
    // The session has been up for longer than the deadline: still served.
    second_hello_is_refused(&mut ws).await;
}

/// The lab's sessions have their own cap (here 1): an authorised upgrade
/// beyond it is refused with 503, one log line for the episode; the
/// session that holds the place is served on.
#[tokio::test]
async fn session_cap_refuses_upgrades_with_503() {
    let b = Bridge::start(&["--max-connections", "1"]);
    let mut first = lab_client(&b).await.unwrap();
    for _ in 0..3 {
        match lab_client(&b).await {
            Err(WsError::Http(resp)) => assert_eq!(resp.status(), 503),
            Err(e) => panic!("{e}"),
            Ok(_) => panic!("a second session was admitted"),
        }
    }
    assert_eq!(b.log_lines("lab sessions open (the limit)").len(), 1);
    second_hello_is_refused(&mut first).await;
    drop(first);
    let t0 = Instant::now();
    loop {
        match lab_client(&b).await {
            Ok(_) => break,
            Err(_) => {
                assert!(
                    t0.elapsed() < Duration::from_secs(10),
                    "never admitted again"
                );
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
    }
    b.wait_log("below the session limit again");
}
