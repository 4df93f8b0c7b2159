//! Both names of the Foxglove WebSocket subprotocol on one port.
//!
//! The `foxglove` crate's server negotiates the protocol by its current name,
//! `foxglove.sdk.v1`, and answers a client that offers only the old name,
//! `foxglove.websocket.v1` (Lichtblick, older Foxglove Studio builds, many
//! hand-written clients), with HTTP 400. The messages are the same under
//! both names. [`CompatProxy`] listens on the user's address and, per
//! connection, passes the bytes through to the crate's server on a loopback
//! port, with one change to the opening handshake: a request that offers
//! `foxglove.websocket.v1` but not `foxglove.sdk.v1` is passed on offering
//! `foxglove.sdk.v1`, and the server's answer names `foxglove.websocket.v1`
//! back, as the client asked. After the handshake it copies bytes both ways
//! unchanged (two threads per client, off the control loop: the recorder's
//! writer thread only ever `try_send`s to the server).

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// The protocol's current name, the one the `foxglove` crate accepts.
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";
/// Its old name, offered alone by older clients.
pub const SUBPROTOCOL_OLD: &str = "foxglove.websocket.v1";
/// The longest HTTP head (request or response) the proxy reads.
const MAX_HEAD: usize = 16 * 1024;
/// How often the accept loop looks at the stop flag.
const POLL: Duration = Duration::from_millis(50);

/// The listener in front of the crate's server.
pub struct CompatProxy {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl CompatProxy {
    /// Listens on `addr` (port 0: any free port) and passes each client on
    /// to `inner`.
    pub fn start(addr: SocketAddr, inner: SocketAddr) -> io::Result<CompatProxy> {
        let listener = TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::Builder::new()
            .name("srx-live-proxy".into())
            .spawn(move || accept_loop(&listener, inner, &s))?;
        Ok(CompatProxy {
            addr,
            stop,
            thread: Some(thread),
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops accepting (clients already connected end when the server closes).
    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for CompatProxy {
    fn drop(&mut self) {
        self.stop();
    }
}

fn accept_loop(listener: &TcpListener, inner: SocketAddr, stop: &AtomicBool) {
    while !stop.load(Ordering::Acquire) {
        match listener.accept() {
            Ok((client, _)) => {
                let _ = std::thread::Builder::new()
                    .name("srx-live-client".into())
                    .spawn(move || {
                        if let Err(e) = serve(client, inner) {
                            tracing::debug!("live: a client connection ended: {e}");
                        }
                    });
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => std::thread::sleep(POLL),
            Err(e) => {
                tracing::warn!("live: accept failed: {e}");
                std::thread::sleep(POLL);
            }
        }
    }
}

fn serve(mut client: TcpStream, inner: SocketAddr) -> io::Result<()> {
    client.set_nonblocking(false)?;
    client.set_nodelay(true)?;
    let mut server = TcpStream::connect(inner)?;
    server.set_nodelay(true)?;
    let (head, rest) = read_head(&mut client)?;
    let (head, old_name) = offer_current_name(&head);
    server.write_all(head.as_bytes())?;
    server.write_all(&rest)?;
    let (answer, rest) = read_head(&mut server)?;
    let answer = if old_name { answer_old_name(&answer) } else { answer };
    client.write_all(answer.as_bytes())?;
    client.write_all(&rest)?;
    let (mut c2, mut s2) = (client.try_clone()?, server.try_clone()?);
    let up = std::thread::Builder::new().name("srx-live-up".into()).spawn(move || {
        let _ = io::copy(&mut c2, &mut s2);
        let _ = s2.shutdown(Shutdown::Write);
    })?;
    let _ = io::copy(&mut server, &mut client);
    let _ = client.shutdown(Shutdown::Both);
    let _ = up.join();
    Ok(())
}

/// Reads an HTTP head (up to and with the blank line) and whatever came
/// after it in the same reads.
fn read_head(s: &mut TcpStream) -> io::Result<(String, Vec<u8>)> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        if let Some(end) = find(&buf, b"\r\n\r\n") {
            let rest = buf.split_off(end + 4);
            let head = String::from_utf8(buf).map_err(|_| io::Error::other("an HTTP head that is not UTF-8"))?;
            return Ok((head, rest));
        }
        if buf.len() > MAX_HEAD {
            return Err(io::Error::other("an HTTP head over 16 KiB"));
        }
        let n = s.read(&mut chunk)?;
        if n == 0 {
            return Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                "closed during the handshake",
            ));
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// The subprotocols a head's `Sec-WebSocket-Protocol` lines offer.
fn offered(head: &str) -> Vec<String> {
    head.split("\r\n")
        .filter_map(|l| l.split_once(':'))
        .filter(|(k, _)| k.trim().eq_ignore_ascii_case("sec-websocket-protocol"))
        .flat_map(|(_, v)| v.split(',').map(|p| p.trim().to_owned()).collect::<Vec<_>>())
        .collect()
}

/// The request as the crate's server accepts it: if it offers the old name
/// and not the current one, its protocol lines offer the current one
/// instead. Returns the head and whether it did that.
pub fn offer_current_name(head: &str) -> (String, bool) {
    let names = offered(head);
    if names.iter().any(|n| n == SUBPROTOCOL) || !names.iter().any(|n| n == SUBPROTOCOL_OLD) {
        return (head.to_owned(), false);
    }
    (replace_protocol_lines(head, SUBPROTOCOL), true)
}

/// The server's answer to a client that asked for the old name: the
/// protocol it chose, named as the client named it.
pub fn answer_old_name(head: &str) -> String {
    if offered(head).iter().any(|n| n == SUBPROTOCOL) {
        replace_protocol_lines(head, SUBPROTOCOL_OLD)
    } else {
        head.to_owned()
    }
}

fn replace_protocol_lines(head: &str, value: &str) -> String {
    let mut out = String::with_capacity(head.len() + 8);
    let mut done = false;
    for line in head.split_inclusive("\r\n") {
        let is_protocol = line
            .split_once(':')
            .is_some_and(|(k, _)| k.trim().eq_ignore_ascii_case("sec-websocket-protocol"));
        if !is_protocol {
            out.push_str(line);
        } else if !done {
            out.push_str("Sec-WebSocket-Protocol: ");
            out.push_str(value);
            out.push_str("\r\n");
            done = true;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const OLD: &str =
        "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n";

    #[test]
    fn a_request_offering_only_the_old_name_offers_the_current_one() {
        let (head, old) = offer_current_name(OLD);
        assert!(old);
        assert_eq!(offered(&head), vec![SUBPROTOCOL.to_owned()]);
        assert!(head.starts_with("GET / HTTP/1.1\r\nHost: x\r\n") && head.ends_with("\r\n\r\n"));
        let answer = "HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n";
        assert_eq!(offered(&answer_old_name(answer)), vec![SUBPROTOCOL_OLD.to_owned()]);
    }

    #[test]
    fn a_request_offering_the_current_name_or_neither_passes_unchanged() {
        let both = OLD.replace("foxglove.websocket.v1", "foxglove.websocket.v1, foxglove.sdk.v1");
        assert_eq!(offer_current_name(&both), (both.clone(), false));
        let none = "GET / HTTP/1.1\r\nHost: x\r\n\r\n";
        assert_eq!(offer_current_name(none), (none.to_owned(), false));
    }
}
