# usvcosim across containers and hosts, written by `usvcosim compose` from the definition a netns
# run starts its processes by (services/runtime/containers.py): change that, not this file.
# Every host's processes on one Docker host, a router for all.
# Configure with environment variables:
#   RUN_ID          the run id every participant joins (default compose-run)
#   SCENARIO        scenario file inside the containers (default: /opt/usvcosim/scenarios/default.toml)
#   ZENOH_ENDPOINT  the router every participant connects to (default tcp/zenoh:7447)
#   ZENOH_MODE      client (default: every service a client of the router, as over hosts) or peer
#   OUT             host folder for the run's files (default ./out)
# Run on one host:   RUN_ID=trial-1 docker compose -f compose/docker-compose.yml up --build
# See docs/deployment.md for several hosts, and for real netem delay.

name: usvcosim

x-service: &service
  image: usvcosim:latest
  environment:
    USVCOSIM_ZENOH_MODE: "${ZENOH_MODE:-client}"
    USVCOSIM_LISTEN_HOST: "0.0.0.0"
  volumes:
    - ${OUT:-./out}:/out
  # a realtime scenario's loop services take SCHED_FIFO (deployment.realtime_priority = "auto") only
  # with this capability; without it they run normally and say so (lockstep runs never ask)
  cap_add: [SYS_NICE]
  depends_on:
    - zenoh
  restart: "no"

services:
  zenoh:
    image: eclipse/zenoh:1.10.2
    command:
      - "-l"
      - "tcp/0.0.0.0:7447"
      - "--cfg"
      - "scouting/multicast/enabled:false"
    ports:
      - "7447:7447"

  runner:
    <<: *service
    build:
      context: ..
      dockerfile: Dockerfile
    command:
      - "run"
      - "${SCENARIO:-/opt/usvcosim/scenarios/default.toml}"
      - "--out=/out"
      - "--connect=${ZENOH_ENDPOINT:-tcp/zenoh:7447}"
      - "--run-id=${RUN_ID:-compose-run}"
      - "--external=all"
      - "--quiet"

  traffic-colav:
    <<: *service
    command:
      - "service"
      - "traffic"
      - "colav"
      - "--connect=${ZENOH_ENDPOINT:-tcp/zenoh:7447}"
      - "--run=${RUN_ID:-compose-run}"
      - "--scenario=${SCENARIO:-/opt/usvcosim/scenarios/default.toml}"
      - "--out=/out"

  odin:
    <<: *service
    command:
      - "service"
      - "controller@odin"
      - "plant@odin"
      - "--connect=${ZENOH_ENDPOINT:-tcp/zenoh:7447}"
      - "--run=${RUN_ID:-compose-run}"
      - "--scenario=${SCENARIO:-/opt/usvcosim/scenarios/default.toml}"
      - "--out=/out"

  frigg:
    <<: *service
    command:
      - "service"
      - "controller@frigg"
      - "plant@frigg"
      - "--connect=${ZENOH_ENDPOINT:-tcp/zenoh:7447}"
      - "--run=${RUN_ID:-compose-run}"
      - "--scenario=${SCENARIO:-/opt/usvcosim/scenarios/default.toml}"
      - "--out=/out"

  recorder:
    <<: *service
    command:
      - "service"
      - "recorder"
      - "--connect=${ZENOH_ENDPOINT:-tcp/zenoh:7447}"
      - "--run=${RUN_ID:-compose-run}"
      - "--scenario=${SCENARIO:-/opt/usvcosim/scenarios/default.toml}"
      - "--out=/out"
