# The processes of host A (one vehicle computer) sharing /dev/shm for
# iceoryx2 (ipc: host), plus a remote monitor. Build the image from this
# repository (Debian with the packages of deploy/setup.sh and the release
# binaries in /usr/local/bin); the machines of this project run no Docker
# engine, so this file is an example, not part of CI.
services:
  perception:
    image: cis:latest
    command: ["perception-stub"]
    ipc: host
  planner:
    image: cis:latest
    command: ["planner", "--audit", "/out/audit.jsonl"]
    ipc: host
    volumes: ["./out:/out"]
  vehicle-sim:
    image: cis:latest
    command: ["vehicle-sim", "--run", "3", "--out", "/out/trajectory.json"]
    ipc: host
    volumes: ["./out:/out"]
  bridge:
    image: cis:latest
    command: ["bridge", "--vehicle-id", "veh1", "--zenoh-config", "/etc/cis/bridge.json5", "--json-mirror"]
    ipc: host
    ports: ["7447:7447"]
    volumes: ["./zenoh/bridge.json5:/etc/cis/bridge.json5:ro"]
  # Host B in real life: here a container on another network namespace.
  monitor:
    image: cis:latest
    command: ["cis-monitor", "--connect", "tcp/bridge:7447", "--vehicle-id", "veh1"]
    depends_on: [bridge]
