//! `cis-inject`: a fault-injection tool. From a remote host, puts a
//! well-formed steering command on `cis/<id>/command`, as an attacker or a
//! misconfigured peer would, so tests can prove the vehicle never sees it.

use std::process::ExitCode;
use std::time::Duration;

use cis_bridge::{attachment, key, postcard_encoding, ZenohError};
use cis_cli::exit::Failure;
use cis_core::wire::{self, CommandKind, CommandMsg, Header, WIRE_VERSION};
use clap::Parser;
use zenoh::Wait;

/// Put crafted steering commands on a vehicle's command key.
#[derive(Parser)]
#[command(name = "cis-inject", version)]
struct Args {
    /// Bridge endpoint to connect to, e.g. tcp/10.0.0.1:7447.
    #[arg(long, value_name = "ENDPOINT")]
    connect: String,
    /// Vehicle id: the second chunk of the keys (`cis/<id>/...`), as given
    /// to that vehicle's `bridge --vehicle-id`.
    #[arg(long, default_value = "veh1")]
    vehicle_id: String,
    /// How many commands, one every 100 ms.
    #[arg(long, default_value_t = 20)]
    count: u64,
    /// Publisher id the commands carry (so a receiver can recognise them).
    #[arg(long, default_value_t = 0xBAD)]
    publisher_id: u32,
}

fn main() -> ExitCode {
    cis_cli::logging::init(cis_cli::logging::TOOL_DEFAULT);
    let args = Args::parse();
    let session = match cis_bridge::open_session(None, &[], std::slice::from_ref(&args.connect)) {
        Ok(s) => s,
        Err(e) => return Failure::from(e).report("cis-inject"),
    };
    // Wait until the session reaches the bridge, so that "nothing arrived"
    // means refused, not "never connected".
    let connected_by = std::time::Instant::now() + Duration::from_secs(10);
    while session.info().peers_zid().wait().count() == 0 {
        if std::time::Instant::now() > connected_by {
            eprintln!("cis-inject: no connection to {} within 10 s", args.connect);
            return ExitCode::from(3);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(200));
    let publisher = match session
        .declare_publisher(key(&args.vehicle_id, "command"))
        .encoding(postcard_encoding("command"))
        .wait()
    {
        Ok(p) => p,
        Err(e) => return Failure::from(ZenohError::new("zenoh publisher", e)).report("cis-inject"),
    };
    // A put nobody at the vehicle subscribes to (the ACL hides the bridge's
    // subscriber, or the bridge has no --allow-remote command) goes nowhere:
    // say so and count it, rather than report it as put.
    let (mut put, mut unmatched, mut failed) = (0u64, 0u64, 0u64);
    for sequence in 0..args.count {
        let header = Header {
            version: WIRE_VERSION,
            sequence,
            publisher_id: args.publisher_id,
            stamp_ns: cis_transport::monotonic_ns(),
        };
        let command = CommandMsg {
            header,
            source_state_sequence: 0,
            source_state_stamp_ns: 0,
            cycle: sequence,
            kind: CommandKind::Plan,
            steering_rates_rad_s: [0.5, 0.0],
            brake_request: false,
        };
        let matching = publisher
            .matching_status()
            .wait()
            .is_ok_and(|s| s.matching());
        if !matching {
            unmatched += 1;
            eprintln!(
                "cis-inject: command {sequence} refused: no subscriber at the vehicle matches {} (access control, or no --allow-remote command)",
                key(&args.vehicle_id, "command")
            );
        } else if let Err(e) = publisher
            .put(wire::encode(&command))
            .attachment(attachment::encode(&header))
            .wait()
        {
            failed += 1;
            eprintln!("cis-inject: command {sequence} failed: {e}");
        } else {
            put += 1;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    println!(
        "cis-inject: {put} commands put, {unmatched} refused (no matching subscriber), {failed} failed"
    );
    drop(publisher);
    let _ = session.close().wait();
    ExitCode::SUCCESS
}
