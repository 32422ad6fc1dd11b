//! Wake-ups for event-stream readers. The event log itself lives in the store (that is what
//! Last-Event-ID replays from); this hub only tells the SSE tasks of this process that a scan has
//! something new, so they read the store at once instead of at their next poll.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use tokio::sync::broadcast;

#[derive(Debug, Clone)]
pub struct EventHub {
    tx: broadcast::Sender<i64>,
    closing: Arc<AtomicBool>,
}

impl Default for EventHub {
    fn default() -> Self {
        EventHub {
            tx: broadcast::channel(1024).0,
            closing: Arc::new(AtomicBool::new(false)),
        }
    }
}

impl EventHub {
    /// Scan `scan_id` has new events.
    pub fn notify(&self, scan_id: i64) {
        let _ = self.tx.send(scan_id);
    }

    /// Every reader should look again (a token was revoked: streams check theirs when woken).
    pub fn notify_all(&self) {
        let _ = self.tx.send(Self::ALL);
    }

    /// What [`Self::notify_all`] sends: no scan has this id.
    pub const ALL: i64 = -1;

    /// The service is stopping: every stream sends what the log holds and ends.
    pub fn close(&self) {
        self.closing.store(true, Ordering::SeqCst);
        self.notify_all();
    }

    pub fn is_closing(&self) -> bool {
        self.closing.load(Ordering::SeqCst)
    }

    pub fn subscribe(&self) -> broadcast::Receiver<i64> {
        self.tx.subscribe()
    }
}
