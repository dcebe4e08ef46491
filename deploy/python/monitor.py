#!/usr/bin/env python3
"""Follow one vehicle's planning cycles from Python, through the bridge's
JSON mirror (`bridge --json-mirror`), with no Rust code.

    python3 deploy/python/monitor.py --connect tcp/<bridge-host>:7447 [--vehicle-id veh1]
        [--mode peer|client] [--config FILE.json5] [--cycles N] [--json] [--validate]
        [--latest]

Straight from a bridge: `--connect tcp/<bridge-host>:7447` (a peer, as the
bridge is). Through a Zenoh router: `--mode client --connect
tcp/<router-host>:7447`. An endpoint is needed: the bridge turns multicast
scouting off, so the Python client's default discovery never finds it.

`--latest` asks once for the latest message of every topic (through a
router whose storage keeps them, deploy/zenoh/router.json5) and exits.

Each cycle prints once its audit and plan are in (they travel on different
keys, so either may come first). `--validate` fetches every topic's JSON
Schema from the bridge (`cis/<id>/schema/**`) and checks every message
against it. Exit 0 when done, 1 if a message failed its schema, 3 if
nothing arrived within --give-up-after.
"""

import argparse
import json
import queue
import struct
import sys
import time

import zenoh

# The attachment of every sample: the source message's header,
# little-endian sequence u64, CLOCK_MONOTONIC stamp ns u64, publisher id
# u32, wire version u16.
ATTACHMENT = struct.Struct("<QQIH")


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="Zenoh endpoint of the bridge or router, e.g. tcp/10.0.0.1:7447 (repeatable)")
    parser.add_argument("--config", metavar="FILE", help="Zenoh configuration (JSON5) instead of the defaults")
    parser.add_argument("--mode", choices=["peer", "client"], default="peer",
                        help="peer: straight to a bridge; client: through a router (default peer)")
    parser.add_argument("--vehicle-id", default="veh1", help="the vehicle's key chunk: cis/<id>/json/*")
    parser.add_argument("--cycles", type=int, help="stop after this many planning cycles")
    parser.add_argument("--idle-timeout", type=float, default=5.0, metavar="S",
                        help="stop when nothing arrived for this long, s (default 5)")
    parser.add_argument("--give-up-after", type=float, default=30.0, metavar="S",
                        help="exit 3 if nothing arrived within this long, s (default 30)")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument("--latest", action="store_true",
                        help="print the latest message of every topic (one get, answered by a router's "
                             "storage; --vehicle-id '*' for every vehicle) and exit")
    parser.add_argument("--validate", action="store_true",
                        help="check every message against its topic's JSON Schema from the bridge")
    return parser.parse_args(argv)


def open_session(args):
    config = zenoh.Config.from_file(args.config) if args.config else zenoh.Config()
    if not args.config:
        config.insert_json5("mode", json.dumps(args.mode))
        # Our bridges do not answer multicast scouting: say where they are.
        config.insert_json5("scouting/multicast/enabled", "false")
    if args.connect:
        config.insert_json5("connect/endpoints", json.dumps(args.connect))
    return zenoh.open(config)


def fetch_validators(session, vehicle_id, wait_s):
    """Every topic's JSON Schema from the bridge's queryable, as validators."""
    import jsonschema

    deadline = time.monotonic() + wait_s
    while True:
        validators = {}
        for reply in session.get(f"cis/{vehicle_id}/schema/**", timeout=2.0):
            if reply.ok is None:
                continue
            topic = str(reply.ok.key_expr).rsplit("/", 1)[-1]
            schema = json.loads(reply.ok.payload.to_string())
            jsonschema.Draft202012Validator.check_schema(schema)
            validators[topic] = jsonschema.Draft202012Validator(schema)
        if validators or time.monotonic() > deadline:
            return validators
        time.sleep(0.2)


class TopicStats:
    def __init__(self):
        self.received = self.lost = self.reordered = self.invalid = 0
        self.last = None  # (publisher id, sequence)

    def count(self, header):
        sequence, _stamp_ns, publisher_id, _version = header
        self.received += 1
        if self.last and self.last[0] == publisher_id and sequence != 0:
            if sequence <= self.last[1]:
                self.reordered += 1
                return
            self.lost += sequence - self.last[1] - 1
        self.last = (publisher_id, sequence)


def print_cycle(args, audit, plan, state):
    peak = plan["peak_slip_deg"] if plan else None
    if args.json:
        print(json.dumps({
            "cycle": audit["cycle"],
            "kind": audit["kind"],
            "solve_status": audit["solve_status"],
            "iterations": audit["iterations"],
            "planned_peak_slip_deg": peak,
            "cycle_ns": audit["cycle_ns"],
            "deadline_met": audit["deadline_met"],
            "state": state["state"] if state else None,
        }), flush=True)
        return
    position = f"x {state['state'][0]:7.2f} y {state['state'][1]:6.2f}" if state else ""
    peak_text = f"{peak:.3f} deg" if peak is not None else "-"
    print(f"cycle {audit['cycle']:3} {audit['kind']:<9} {audit['solve_status']:<22} "
          f"it {audit['iterations']:3}  peak {peak_text:>10}  "
          f"cycle {audit['cycle_ns'] * 1e-6:7.2f} ms  {position}", flush=True)


def latest(args, session):
    """One `get` on the JSON mirror: a router's storage answers with the
    latest sample of every key it holds. One JSON object per line."""
    replies = 0
    for reply in session.get(f"cis/{args.vehicle_id}/json/**", timeout=args.give_up_after):
        if reply.ok is None:
            continue
        replies += 1
        print(json.dumps({"key": str(reply.ok.key_expr),
                          "message": json.loads(reply.ok.payload.to_string())}), flush=True)
    session.close()
    if replies == 0:
        print(f"monitor.py: no reply to cis/{args.vehicle_id}/json/** "
              "(is a router with a storage there?)", file=sys.stderr)
        return 3
    return 0


def run(args):
    session = open_session(args)
    if args.latest:
        return latest(args, session)
    validators = fetch_validators(session, args.vehicle_id, args.give_up_after) if args.validate else {}
    if args.validate and not validators:
        print(f"monitor.py: no schema from cis/{args.vehicle_id}/schema/** "
              "(is the endpoint right, and is the bridge up?)", file=sys.stderr)
        return 3
    arrivals = queue.Queue()
    subscriber = session.declare_subscriber(f"cis/{args.vehicle_id}/json/*", arrivals.put)
    print(f"monitor.py: subscribed to cis/{args.vehicle_id}/json/*"
          + (f", {len(validators)} schemas" if validators else ""), file=sys.stderr, flush=True)

    stats, plans, latest_state, waiting = {}, {}, None, None
    cycles, started, last_sample = 0, time.monotonic(), None
    while args.cycles is None or cycles < args.cycles:
        try:
            sample = arrivals.get(timeout=0.2)
        except queue.Empty:
            now = time.monotonic()
            if last_sample is None and now - started > args.give_up_after:
                print("monitor.py: nothing received", file=sys.stderr)
                return 3
            if last_sample is not None and now - last_sample > args.idle_timeout:
                break
            continue
        last_sample = time.monotonic()
        topic = str(sample.key_expr).rsplit("/", 1)[-1]
        entry = stats.setdefault(topic, TopicStats())
        if sample.attachment is not None and len(sample.attachment) == ATTACHMENT.size:
            entry.count(ATTACHMENT.unpack(sample.attachment.to_bytes()))
        message = json.loads(sample.payload.to_string())
        validator = validators.get(topic)
        if validator is not None:
            errors = list(validator.iter_errors(message))
            if errors:
                entry.invalid += 1
                print(f"monitor.py: {topic} message fails its schema: {errors[0].message}", file=sys.stderr)
        if topic == "state":
            latest_state = message
        elif topic == "plan":
            # A cycle's plan and audit come from the same state: in real
            # time the plan's cycle is the next one (the cycle its command
            # is for), so they pair by the state's sequence, not the cycle.
            key = message["source_state_sequence"]
            plans[key] = message
            for old in [k for k in plans if k < key - 40]:
                del plans[old]
            if waiting and waiting[0]["state_sequence"] == key:
                print_cycle(args, waiting[0], message, waiting[1])
                cycles, waiting = cycles + 1, None
        elif topic == "audit":
            if waiting:  # its plan never came
                print_cycle(args, waiting[0], None, waiting[1])
                cycles, waiting = cycles + 1, None
            if message["state_sequence"] in plans:
                print_cycle(args, message, plans[message["state_sequence"]], latest_state)
                cycles += 1
            else:
                waiting = (message, latest_state)
    if waiting and (args.cycles is None or cycles < args.cycles):
        print_cycle(args, waiting[0], None, waiting[1])
        cycles += 1
    subscriber.undeclare()
    session.close()
    summary = {topic: {k: v for k, v in vars(s).items() if k != "last"}
               for topic, s in sorted(stats.items())}
    if args.json:
        print(json.dumps({"summary": {"cycles": cycles, "topics": summary}}), flush=True)
    else:
        print(f"monitor.py: {cycles} planning cycles")
        for topic, s in summary.items():
            print(f"  {topic:<8} received {s['received']:5}  lost {s['lost']:3}  "
                  f"reordered {s['reordered']:3}  invalid {s['invalid']:3}")
    return 1 if any(s["invalid"] for s in summary.values()) else 0


if __name__ == "__main__":
    sys.exit(run(parse_args(sys.argv[1:])))
