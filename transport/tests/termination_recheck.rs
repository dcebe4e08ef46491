//! A WaitSet with the termination re-check never blocks longer than
//! [`TERMINATION_RECHECK`] without events, so a SIGTERM that landed between
//! iceoryx2's check of the flag and its blocking wait is seen at the next
//! tick. Without the tick the same wait blocks until an event comes.

use std::time::{Duration, Instant};

use cis_transport::{attach_termination_recheck, TERMINATION_RECHECK};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

#[test]
fn a_wait_without_events_ends_at_the_recheck() {
    let node = NodeBuilder::new().create::<ipc::Service>().expect("node");
    let name = format!("cis_test_recheck_{}", std::process::id());
    let event = node
        .service_builder(&name.as_str().try_into().expect("service name"))
        .event()
        .open_or_create()
        .expect("event service");
    let listener = event.listener_builder().create().expect("listener");
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .expect("waitset");
    let _listening = waitset.attach_notification(&listener).expect("attach");

    // Without the tick nothing would end this wait but the timeout.
    let started = Instant::now();
    let bound = 10 * TERMINATION_RECHECK;
    let woke = waitset
        .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, bound)
        .expect("wait");
    assert_eq!(woke, WaitSetRunResult::AllEventsHandled);
    assert!(started.elapsed() >= bound, "{:?}", started.elapsed());

    let _recheck = attach_termination_recheck(&waitset).expect("recheck");
    let started = Instant::now();
    let woke = waitset
        .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, bound)
        .expect("wait");
    let waited = started.elapsed();
    assert_eq!(woke, WaitSetRunResult::AllEventsHandled);
    assert!(
        waited >= TERMINATION_RECHECK / 2 && waited < bound - Duration::from_millis(500),
        "woke after {waited:?}"
    );
}
