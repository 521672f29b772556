# usvcosim across containers (and hosts): a Zenoh router, the runner (clock, supervisor, summary)
# and one container per service of the default scenario. Configure with environment variables:
#   RUN_ID          the run id every participant joins (default compose-run)
#   SCENARIO        scenario file inside the containers (default: the built-in default scenario)
#   ZENOH_ENDPOINT  the router every participant connects to (default tcp/zenoh:7447)
#   ZENOH_MODE      peer (default) or client: client routes all traffic through the router, which
#                   is what you want when the services run on several hosts
#   OUT             host folder for the run's files (default ./out)
# Run on one host:   RUN_ID=trial-1 docker compose -f compose/docker-compose.yml up --build
# See README, "Deployment", for several hosts and for real netem delay.
name: usvcosim

x-service: &service
  image: usvcosim:latest
  environment:
    USVCOSIM_LISTEN_HOST: 0.0.0.0
    USVCOSIM_ZENOH_MODE: ${ZENOH_MODE:-peer}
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
    command: ["-l", "tcp/0.0.0.0:7447", "--cfg", "scouting/multicast/enabled:false"]
    ports:
      - "7447:7447"

  runner:
    <<: *service
    build:
      context: ..
      dockerfile: Dockerfile
    command: ["run", "${SCENARIO:-/opt/usvcosim/scenarios/default.toml}", "--out", "/out",
              "--connect", "${ZENOH_ENDPOINT:-tcp/zenoh:7447}", "--run-id", "${RUN_ID:-compose-run}",
              "--external", "all", "--quiet"]

  # one plant per vessel (plant.placement = "per-vessel"): each boat's simulator can sit on its own host.
  # Services may share a container's process (they hand each other their messages in memory), e.g. a
  # boat's plant and controller: command: ["service", "plant@odin", "controller@odin", ...] in one
  # container instead of two (README, "Deployment": which services share a process).
  plant-odin:
    <<: *service
    command: ["service", "plant@odin", "--connect", "${ZENOH_ENDPOINT:-tcp/zenoh:7447}",
              "--run", "${RUN_ID:-compose-run}", "--scenario", "${SCENARIO:-/opt/usvcosim/scenarios/default.toml}",
              "--out", "/out"]

  plant-frigg:
    <<: *service
    command: ["service", "plant@frigg", "--connect", "${ZENOH_ENDPOINT:-tcp/zenoh:7447}",
              "--run", "${RUN_ID:-compose-run}", "--scenario", "${SCENARIO:-/opt/usvcosim/scenarios/default.toml}",
              "--out", "/out"]

  traffic:
    <<: *service
    command: ["service", "traffic", "--connect", "${ZENOH_ENDPOINT:-tcp/zenoh:7447}", "--run", "${RUN_ID:-compose-run}",
              "--scenario", "${SCENARIO:-/opt/usvcosim/scenarios/default.toml}", "--out", "/out"]

  colav:
    <<: *service
    command: ["service", "colav", "--connect", "${ZENOH_ENDPOINT:-tcp/zenoh:7447}", "--run", "${RUN_ID:-compose-run}",
              "--scenario", "${SCENARIO:-/opt/usvcosim/scenarios/default.toml}", "--out", "/out"]

  controller-odin:
    <<: *service
    command: ["service", "controller@odin", "--connect", "${ZENOH_ENDPOINT:-tcp/zenoh:7447}",
              "--run", "${RUN_ID:-compose-run}", "--scenario", "${SCENARIO:-/opt/usvcosim/scenarios/default.toml}",
              "--out", "/out"]
    # real network delay on this container's link (needs NET_ADMIN), e.g. the radio of Odin:
    # cap_add: [NET_ADMIN]
    # entrypoint: ["sh", "-c", "tc qdisc add dev eth0 root netem delay 250ms 20ms loss 1% && exec usvcosim \"$$@\"", "--"]

  controller-frigg:
    <<: *service
    command: ["service", "controller@frigg", "--connect", "${ZENOH_ENDPOINT:-tcp/zenoh:7447}",
              "--run", "${RUN_ID:-compose-run}", "--scenario", "${SCENARIO:-/opt/usvcosim/scenarios/default.toml}",
              "--out", "/out"]

  recorder:
    <<: *service
    command: ["service", "recorder", "--connect", "${ZENOH_ENDPOINT:-tcp/zenoh:7447}", "--run", "${RUN_ID:-compose-run}",
              "--scenario", "${SCENARIO:-/opt/usvcosim/scenarios/default.toml}", "--out", "/out"]
