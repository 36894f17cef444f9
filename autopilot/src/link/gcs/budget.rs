//! The receive budget of the links, per tick (2 ms): frames in all, and frames per peer, so
//! that one sender's flood (e.g. datagrams of 64 PARAM_REQUEST_LISTs) can neither hold the
//! stack's lock from the control loop nor starve the other peers and the telemetry. A
//! datagram from a peer whose share is spent is dropped before it is decoded (no lock, no
//! reply); a datagram that brings more frames than the peer has left is cut to its share.
//!
//! Reply work follows from it: every frame is answered with at most a few messages, and
//! the long answers (parameter lists, log lists and data, FTP bursts) are sent on the tick, a
//! bounded number per requester.

use std::net::SocketAddr;

/// Frames decoded and served per tick, all peers together (128 000 a second).
pub const FRAMES_PER_TICK: u32 = 256;

/// Frames served per tick from one peer (16 000 a second: one-frame datagrams from every
/// known client are far below it).
pub const FRAMES_PER_PEER: u32 = 32;

/// Peers tracked per tick; more distinct senders in one tick share the total only.
const PEERS_PER_TICK: usize = 32;

/// What each peer used in the current tick.
#[derive(Debug, Default)]
pub struct RecvBudget {
    total: u32,
    peers: Vec<(SocketAddr, u32)>,
    /// Datagrams dropped (over budget) since the counter was last taken.
    dropped: u64,
}

impl RecvBudget {
    /// A new tick: every peer's share is whole again.
    pub fn reset(&mut self) {
        self.total = 0;
        self.peers.clear();
    }

    /// Whether any frame can still be served this tick.
    pub fn open(&self) -> bool {
        self.total < FRAMES_PER_TICK
    }

    fn used(&self, peer: SocketAddr) -> u32 {
        self.peers
            .iter()
            .find(|(p, _)| *p == peer)
            .map_or(0, |(_, n)| *n)
    }

    /// Whether a datagram from `peer` is decoded at all (else it is dropped, and counted).
    pub fn admit(&mut self, peer: SocketAddr) -> bool {
        let ok = self.open() && self.used(peer) < FRAMES_PER_PEER;
        if !ok {
            self.dropped += 1;
        }
        ok
    }

    /// Charge `peer` for the frames of a datagram, cutting them to its share; returns how
    /// many are kept.
    pub fn charge<T>(&mut self, peer: SocketAddr, frames: &mut Vec<T>) -> usize {
        let left = FRAMES_PER_PEER
            .saturating_sub(self.used(peer))
            .min(FRAMES_PER_TICK.saturating_sub(self.total));
        frames.truncate(left as usize);
        let n = frames.len() as u32;
        self.total += n;
        if let Some((_, used)) = self.peers.iter_mut().find(|(p, _)| *p == peer) {
            *used += n;
        } else if self.peers.len() < PEERS_PER_TICK {
            self.peers.push((peer, n));
        }
        frames.len()
    }

    /// Datagrams dropped since the last call.
    pub fn take_dropped(&mut self) -> u64 {
        std::mem::take(&mut self.dropped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn a_flooding_peer_gets_its_share_and_another_peer_still_gets_served() {
        let mut b = RecvBudget::default();
        let mut flood = vec![0u8; 64];
        assert!(b.admit(addr(1)));
        assert_eq!(b.charge(addr(1), &mut flood), FRAMES_PER_PEER as usize);
        // The flooder's next datagrams in this tick are dropped before decoding.
        assert!(!b.admit(addr(1)));
        assert!(!b.admit(addr(1)));
        assert_eq!(b.take_dropped(), 2);
        // Another peer is served.
        assert!(b.admit(addr(2)));
        let mut one = vec![0u8; 1];
        assert_eq!(b.charge(addr(2), &mut one), 1);
        // Next tick the flooder has its share again.
        b.reset();
        assert!(b.admit(addr(1)));
    }

    #[test]
    fn the_total_per_tick_bounds_many_peers() {
        let mut b = RecvBudget::default();
        let mut served = 0;
        for port in 0..100u16 {
            if b.admit(addr(port)) {
                let mut f = vec![0u8; 64];
                served += b.charge(addr(port), &mut f);
            }
        }
        assert_eq!(served, FRAMES_PER_TICK as usize);
        assert!(!b.open());
    }
}
