# The SITL stack as three containers on one network: the plant, the flight controller
# and the ground-station CLI. Containers do not share loopback, so everything binds
# 0.0.0.0 and names its peers by service name:
#   fc -> sim:4560      HIL (the plant answers the address the FC sends from)
#   fc -> gcs:14550     GCS telemetry (the gcs service listens there)
#   fc -> host:14540    API telemetry to a MAVSDK program on the host, listening as
#                       usual on udpin://0.0.0.0:14540
#
#   docker compose up --build
#   QUAD_CONTROLLER=lqr docker compose up    (the control law: pid, lqr, lqg, mpc, smc)
#
# Several vehicles (the "fleet" profile, instead of sim and fc: the same host ports):
#   QUAD_VEHICLES=3 docker compose --profile fleet up fleet
# runs `quadsitl up --vehicles N` in one container: vehicle K (instance K - 1) has system
# id K, its FC's sockets on 18570 + K - 1 (GCS) and 14580 + K - 1 (API), published on
# the host for the first ten; every vehicle's GCS telemetry goes to the host's 14550
# (one QGroundControl or MAVProxy there sees them all) and vehicle K's API telemetry to
# the host's 14540 + K - 1 (one MAVSDK program per vehicle, udpin://0.0.0.0:1454x).
#
# Tools on the host:
#   MAVSDK:          add_any_connection("udpin://0.0.0.0:14540")  (telemetry comes to it)
#                    or "udpout://127.0.0.1:14580"                 (it talks first)
#   MAVProxy:        mavproxy.py --master=udpout:127.0.0.1:18570
#   QGroundControl:  QUAD_GCS_HOST=host.docker.internal docker compose up sim fc
#                    (telemetry to the host's 14550, where QGroundControl listens), or a
#                    UDP comm link with server 127.0.0.1:18570
# The FC answers whoever talks to it, so the ports it binds (18570, 14580) are the ones
# published on the host; 14550 and 14540 are the listeners' ports (the gcs container's,
# the host tools'): publishing them would take them from QGroundControl and MAVSDK.

x-image: &image
  build: .
  image: quadsitl:latest
  networks: [sitl]
  init: true
  stop_signal: SIGINT
  stop_grace_period: 5s

services:
  sim:
    <<: *image
    command: ["python", "-m", "simulator", "--realtime", "--bind", "0.0.0.0",
              "--port", "4560"]
    expose: ["4560/udp"]

  fc:
    <<: *image
    command: ["python", "-m", "firmware_py",
              "--sim", "sim:4560",
              "--hil-bind", "0.0.0.0:0",
              "--gcs-bind", "0.0.0.0:18570",
              "--gcs", "${QUAD_GCS_HOST:-gcs}:14550",
              "--api-bind", "0.0.0.0:14580",
              "--api", "host.docker.internal:14540",
              "--autopilot", "ardupilot",
              "--controller", "${QUAD_CONTROLLER:-pid}"]
    # Not on gcs: `docker compose up sim fc` starts these two only. Without the gcs
    # service (or before its name resolves) the FC runs on and looks --gcs up again
    # every 5 s; peers that talk first are answered meanwhile.
    depends_on: [sim]
    restart: on-failure
    extra_hosts: ["host.docker.internal:host-gateway"]  # Linux; Docker Desktop has it
    expose: ["18570/udp", "14580/udp"]
    ports:
      - "18570:18570/udp"
      - "14580:14580/udp"

  gcs:
    <<: *image
    # The ground-station CLI's live view: `quad-gcs --url udpin:0.0.0.0:14550 watch`
    # (quad-gcs is gcs.__main__:main; `python -m gcs` runs the same). It waits up to
    # 60 s for the flight controller's first heartbeat (containers start in any order).
    # Other commands: `docker compose run --rm gcs python -m gcs --url udpin:0.0.0.0:14550
    # status` (stop the watching service first: one listener per port).
    command: ["python", "-m", "gcs", "--url", "udpin:0.0.0.0:14550", "--timeout", "60",
              "watch"]
    expose: ["14550/udp"]

  fleet:
    <<: *image
    profiles: [fleet]
    command: ["python", "-m", "quadsitl", "up", "--vehicles", "${QUAD_VEHICLES:-3}",
              "--bind", "0.0.0.0",
              "--gcs-host", "${QUAD_GCS_HOST:-host.docker.internal}",
              "--controller", "${QUAD_CONTROLLER:-pid}"]
    extra_hosts: ["host.docker.internal:host-gateway"]  # Linux; Docker Desktop has it
    stop_grace_period: 20s  # every vehicle's two processes, stopped in parallel
    expose: ["18570-18579/udp", "14580-14589/udp"]
    ports:  # up to ten vehicles; QUAD_VEHICLES above 10 are reachable in the network only
      - "18570-18579:18570-18579/udp"
      - "14580-14589:14580-14589/udp"

networks:
  sitl:
    driver: bridge
